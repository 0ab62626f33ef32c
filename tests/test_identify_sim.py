"""Identification on the project's simulated flights, against their truth sidecars.

Tolerances (issue 4): validation fit >= 80 %, DC gain and time constant within
10 % of the truth's.  The time constant compared is the 63.2 % rise time
(``t63_s``), the seed's definition of the time constant (section 3.2.10);
the ARX221 is a reduced model of the simulator's 5th-order closed loop, so its
slowest pole is reported beside (``dominant_time_constant_s``) but is not the
figure compared.  RLS: a1 moves across the release by at least 0.04 and
settles within 3 s (1.5 memory lengths ts/(1 - lambda) = 2 s at 25 Hz).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.sysid import load_model

from tests.conftest import SAMPLE_LOGS

CHOSEN = ["pid_300g_s1", "pid_400g_s2", "pid_400g_s3", "mrac_300g_s2", "admc_400g_s1", "admc-smooth_300g_s3"]


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    paths = [SAMPLE_LOGS / f"{name}.bin" for name in CHOSEN]
    paths = [p for p in paths if p.exists() and p.with_name(p.stem + ".truth.json").exists()]
    if not paths:  # sample logs not made yet: fly one with the simulator
        from logtool import sim

        out = tmp_path_factory.mktemp("sim") / "pid_400g_s1.bin"
        bin_path, _ = sim.write_flight(sim.simulate(sim.FlightConfig(load_kg=0.4, seed=1)), out)
        paths = [bin_path]
    return paths


@pytest.fixture(scope="module")
def identified(flights, tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("models")
    results = []
    for p in flights:
        truth = json.loads(p.with_name(p.stem + ".truth.json").read_text())
        out = out_dir / f"{p.stem}.model.json"
        r = CliRunner().invoke(app, ["identify", str(p), "--output", truth["channels"]["altitude"], "--out", str(out)])
        assert r.exit_code == 0, r.stderr
        results.append((p, truth, load_model(out)))
    return results


def test_validation_fit_dc_gain_time_constant(identified):
    for p, truth, m in identified:
        tb = truth["truth_model"]["before_release"]
        fits = m.fit_percent
        key = "refined_validation" if m.doc["preferred"] == "refined" else "validation"
        assert fits[key] >= 80.0, f"{p.name}: validation fit {fits[key]:.1f}% < 80%"
        assert fits[key] > fits["validation_static_baseline"], p.name
        best = m.doc["refined"] if m.doc["preferred"] == "refined" else m.doc["arx"]
        np.testing.assert_allclose(best["dc_gain"], tb["dc_gain"], rtol=0.10, err_msg=f"{p.name}: DC gain")
        np.testing.assert_allclose(best["t63_s"], tb["t63_s"], rtol=0.10, err_msg=f"{p.name}: time constant (t63)")
        assert m.doc["stable"] is True


def test_release_models_and_rls(identified):
    for p, truth, m in identified:
        assert m.before_release is not None and m.after_release is not None, p.name
        rel = m.doc["rls"]["releases"]
        assert len(rel) == 1, p.name
        r = rel[0]
        assert r["t_s"] == pytest.approx(truth["release_t_s"], abs=0.5), p.name
        assert abs(r["delta_a1"]) >= 0.04, f"{p.name}: a1 moved by {r['delta_a1']:.3f} across the release"
        assert r["settling_time_s"] is not None and r["settling_time_s"] <= 3.0, f"{p.name}: {r}"
        t = np.asarray(m.doc["rls"]["t_s"])
        a1 = np.asarray(m.doc["rls"]["a1"])
        assert t.size == a1.size and t.size <= 2000


def test_model_drives_a_controller(identified):
    # the model file is what the controllers take: make_controller(name, ts_s, model=ArxModel)
    from logtool.control.registry import make_controller

    p, _truth, m = identified[0]
    c = make_controller("dmc", m.best.ts_s, model=m.best)
    c.reset(3.0, 3.0)
    assert np.isfinite(c.step(3.2, 3.0))
