"""Identification on the project's simulated flights, against their truth sidecars.

Tolerances: validation fit >= 80 %, DC gain and time constant within
10 % of the truth's.  The time constant compared is the 63.2 % rise time
(``t63_s``), the seed's definition of the time constant (section 3.2.10);
the ARX221 is a reduced model of the simulator's 5th-order closed loop, so its
slowest pole is reported beside (``dominant_time_constant_s``) but is not the
figure compared.  RLS: a1 moves across the release by at least 0.04 and
settles within 3 s (1.5 memory lengths ts/(1 - lambda) = 2 s at 25 Hz).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.sysid import ArxModel
from logtool.workflows.identify import load_model
from logtool.sysid.model import t63

from tests.conftest import SAMPLE_LOGS

CHOSEN = ["pid_300g_s1", "pid_400g_s1", "pid_400g_s2", "pid_400g_s3", "mrac_300g_s2", "admc_400g_s1", "admc-smooth_300g_s3"]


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
        # the same definition on both sides (sysid.model.t63, interpolated): the sidecar's
        # t63_s is the first sample past 63.2 %, up to one sample later
        true_t63 = t63(ArxModel.from_dict(tb["arx"]))
        np.testing.assert_allclose(best["t63_s"], true_t63, rtol=0.10, err_msg=f"{p.name}: time constant (t63)")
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


def test_after_release_model_from_airborne_holding_data(identified):
    """After-release models on the 100 s flights: DC gain within 10 % of the sidecar's
    truth (1.00), validated on their own last third (fit >= 80 %, the rule's 70 % passes),
    and their data end before the landing descent (sidecar: landing from duration - 14 s)."""
    for p, truth, m in identified:
        ta = truth["truth_model"]["after_release"]
        a = m.doc["after_release"]
        np.testing.assert_allclose(a["dc_gain"], ta["dc_gain"], rtol=0.10, err_msg=f"{p.name}: after DC gain")
        np.testing.assert_allclose(a["t63_s"], ta["t63_s"], rtol=0.10, err_msg=f"{p.name}: after t63")
        assert a["validation_fit_percent"] >= 80.0 and a["validates"] is True, (p.name, a["validates_reason"])
        land_t = truth["config"]["duration_s"] - 14.0
        assert max(s[1] for s in a["segments"]) < land_t, f"{p.name}: after-release data reach the landing"
        assert min(s[0] for s in a["segments"]) > truth["release_t_s"] + 5.0, p.name
        assert sum(s[1] - s[0] for s in a["segments"]) >= 25.0, f"{p.name}: {a['segments']}"
        assert m.doc["before_release"]["validates"] is True, p.name


def test_release_disturbance_response(identified):
    """The flight's release disturbance (free-run residual of the before model, fitted by a
    step-driven model): the altitude rises by ~0.25-0.45 m within 1-3 s of the release
    (the sidecars' rise is 0.25-0.4 m) and returns, whatever outer controller flew; the
    0.4 kg load pushes harder than the 0.3 kg one (same seed)."""
    peaks = {}
    for p, truth, m in identified:
        rd = m.doc["release_disturbance"]
        assert rd["t_release_s"] == pytest.approx(truth["release_t_s"], abs=0.11), p.name
        assert rd["fit_percent"] >= 85.0, f"{p.name}: fit {rd['fit_percent']:.1f}%"
        assert rd["stable"] is True and rd["plant_model"] == "before_release"
        assert 0.2 < rd["peak_m"] < 0.5 and 1.0 < rd["peak_t_s"] < 3.0, (p.name, rd["peak_m"], rd["peak_t_s"])
        assert abs(rd["final_m"]) < 0.5 * rd["peak_m"], f"{p.name}: the response does not return"
        assert len(rd["t_s"]) == len(rd["response_m"]) == len(rd["residual_m"])
        m_d = m.release_disturbance  # the section with the file's one ts_s
        np.testing.assert_allclose(m_d.step_response(len(rd["t_s"])), rd["response_m"], atol=1e-9)  # what the replay adds
        peaks[(truth["controller"]["name"], truth["load_kg"], truth["seed"])] = rd["peak_m"]
    for (c, load, seed), pk in peaks.items():
        if load == 0.3 and (c, 0.4, seed) in peaks:
            assert peaks[(c, 0.4, seed)] > pk


def test_identify_each_writes_one_model_per_log(flights, tmp_path):
    from logtool.workflows.identify import identify_each

    out = tmp_path / "models"
    bad = tmp_path / "broken.bin"
    bad.write_bytes(b"not a log")
    paths = [str(p) for p in flights[:2]] + [str(bad)]
    res = identify_each(paths, out, jobs=2, output="CTUN.Alt")
    assert [r.log for r in res] == paths
    assert res[0].ok and res[1].ok and not res[2].ok and "broken.bin" not in (res[2].out or "")
    for r, p in zip(res[:2], flights[:2]):
        assert r.out == str(out / f"{p.stem}.model.json")
        assert load_model(r.out).doc["source"]["logs"][0]["path"] == str(p)
    assert not (out / "broken.model.json").exists()
    # the library pipeline gives the same model as the parallel batch
    from logtool.workflows.identify import identify_logs

    one = identify_logs([flights[0]], output="CTUN.Alt")
    assert one.doc["arx"] == load_model(res[0].out).doc["arx"]


def test_identify_each_cli(flights, tmp_path):
    out = tmp_path / "m"
    bad = tmp_path / "broken.bin"
    bad.write_bytes(b"not a log")
    r = CliRunner().invoke(app, ["identify", *map(str, flights[:2]), str(bad), "--each", "--out", str(out),
                                 "--jobs", "2"])
    assert r.exit_code == 1
    errs = [ln for ln in r.stderr.splitlines() if ln.startswith("logtool: error:")]
    assert len(errs) == 1 and "broken.bin" in errs[0], r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{p.stem}.model.json" for p in flights[:2])
    assert "2 of 3 logs identified" in r.stdout
    ok = CliRunner().invoke(app, ["identify", str(flights[0]), "--each", "--out", str(out)])
    assert ok.exit_code == 0, ok.stderr
    r2 = CliRunner().invoke(app, ["identify", str(flights[0]), "--each"])
    assert r2.exit_code == 1 and "--out" in r2.stderr
    f = tmp_path / "file.json"
    f.write_text("{}")
    r3 = CliRunner().invoke(app, ["identify", str(flights[0]), "--each", "--out", str(f)])
    assert r3.exit_code == 1 and "not a folder" in r3.stderr
    r4 = CliRunner().invoke(app, ["identify", str(flights[0]), "--jobs", "2", "--out", str(tmp_path / "x.json")])
    assert r4.exit_code == 1 and "--each" in r4.stderr
