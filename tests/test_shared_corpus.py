"""The corpus check (real logs): every real log in ../shared/logs through inspect, identify, evaluate and report.

Each command gives a result or a one-line refusal; none gives a traceback or an
internal error.  ``identify`` prints its candidate segments either way.  The
model of copter-3.3-althold.bin is pinned against tests/golden (its ARX221
coefficients, validation fit, static baseline and verdict, with the
tolerances written there).  Skipped when ../shared/logs is absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from tests.conftest import SHARED_LOGS, one_fast, real_log

GOLDEN = Path(__file__).parent / "golden" / "copter-3.3-althold.golden.json"
LOGS = sorted(p.name for p in SHARED_LOGS.glob("*.bin")) if SHARED_LOGS.is_dir() else []


def _run(*args):
    return CliRunner().invoke(app, [*map(str, args)])


def _result_or_refusal(r, what: str) -> bool:
    """True for a result (exit 0), False for a one-line refusal (exit 1); anything else fails."""
    out = r.stdout + r.stderr
    assert "Traceback" not in out and "internal error" not in out, (what, out[-2000:])
    assert r.exit_code in (0, 1), (what, r.exit_code, out[-2000:])
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("logtool: error:")]
    if r.exit_code == 1:
        assert len(errors) == 1, (what, r.stderr)
        return False
    assert not errors, (what, r.stderr)
    return True


@pytest.mark.skipif(not LOGS, reason=f"{SHARED_LOGS} is absent (real logs are not part of a user's clone)")
@pytest.mark.parametrize("name", one_fast(LOGS))  # 10-25 s a log: one in make test, all in test-long
def test_every_command_on_every_real_log(name, tmp_path):
    log = SHARED_LOGS / name
    assert _result_or_refusal(_run("inspect", log), "inspect")
    model = tmp_path / f"{log.stem}.model.json"
    r = _run("identify", log, "--out", model)
    made = _result_or_refusal(r, "identify")
    assert "candidate segments" in r.stdout, r.stdout
    if made:
        doc = json.loads(model.read_text())
        assert doc["verdict"] in ("accepted", "caution", "rejected") and doc["verdict_reasons"]
        assert "verdict:" in r.stdout
    ev = tmp_path / "eval"
    r = _run("evaluate", *([model] if made else []), log, "--out", ev)
    evaluated = _result_or_refusal(r, "evaluate")
    if evaluated:
        r = _run("report", ev, *([model] if made else []), "--out", tmp_path / "report")
        _result_or_refusal(r, "report")
    if made:  # the model's own report even when evaluate refused it
        _result_or_refusal(_run("report", model, "--out", tmp_path / "model-report"), "report (model)")


def test_golden_model_of_the_althold_log(tmp_path):
    log = real_log("copter-3.3-althold.bin")
    g = json.loads(GOLDEN.read_text())
    tol = g["tolerances"]
    out = tmp_path / "m.json"
    r = _run("identify", log, "--out", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["ts_s"] == g["ts_s"] and doc["preferred"] == g["preferred"]
    assert abs(doc["source"]["n_samples"] - g["n_samples"]) <= tol["n_samples_atol"]
    for k in ("na", "nb", "nk"):
        assert doc["arx"][k] == g["arx"][k]
    for k in ("a", "b"):
        np.testing.assert_allclose(doc["arx"][k], g["arx"][k], atol=tol["coefficients_atol"],
                                   err_msg=f"ARX221 {k} against the golden file")
    np.testing.assert_allclose(doc["arx"]["offset"], g["arx"]["offset"], atol=tol["offset_atol_m"])
    np.testing.assert_allclose(doc["arx"]["dc_gain"], g["arx"]["dc_gain"], atol=tol["dc_gain_atol"])
    for k, v in g["fit_percent"].items():
        np.testing.assert_allclose(doc["fit_percent"][k], v, atol=tol["fit_atol_pct"], err_msg=f"fit {k}")
    assert doc["verdict"] == g["verdict"], doc["verdict_reasons"]
    for start in g["caution_reasons_start"]:
        assert any(x.startswith(start) for x in doc["verdict_reasons"]), (start, doc["verdict_reasons"])
