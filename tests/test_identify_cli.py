"""`logtool identify` end to end: model file, summary, bad input (one line, non-zero exit)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.errors import SchemaError
from logtool.sysid import SEED_PLANT, ArxModel
from logtool.workflows.identify import load_model
from logtool.sysid.arx import min_samples
from tests.oddlogs import minimal_writer


def _log(path, u, y, t, extra_nan=None):
    """A minimal DataFlash log with CTUN.DAlt (u) and CTUN.Alt (y) at times t (s)."""
    w = minimal_writer()
    w.define(130, "CTUN", "Qff", "TimeUS,DAlt,Alt", "smm", "F00")
    for ti, ui, yi in zip(t, u, y):
        w.write("CTUN", int(round(ti * 1e6)), float(ui), float(yi))
    return w.save(path)


def _prbs(n, hold, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.choice([2.0, 3.0], n // hold + 1), hold)[:n]


@pytest.fixture
def seed_log(tmp_path):
    # seed plant (eq. 2.54-2.55) at ts = 0.1 s, PRBS command around 2.5 m, small noise
    n = 3000
    t = 1.0 + 0.1 * np.arange(n)
    u = _prbs(n, 25, 1)
    y = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1).simulate(u)
    y = y + 0.002 * np.random.default_rng(2).normal(size=n)
    return _log(tmp_path / "seed.bin", u, y, t)


def _run(*args):
    return CliRunner().invoke(app, ["identify", *map(str, args)])


def _one_error_line(result):
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("logtool: error:")]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    return lines[0]


def test_identify_writes_model_file(seed_log, tmp_path):
    out = tmp_path / "m.json"
    r = _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--out", out)
    assert r.exit_code == 0, r.stderr
    assert "static baseline" in r.stdout and "verdict" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["schema"] == "logtool.model" and doc["schema_version"] == 3
    for key in ("source", "arx", "refined", "fit_percent", "residuals", "foptd", "dmc_tuning",
                "step_response", "rls", "validation_data"):
        assert key in doc, key
    src = doc["source"]
    assert src["input"] == "CTUN.DAlt" and src["output"] == "CTUN.Alt"
    assert len(src["logs"][0]["sha256"]) == 64
    # the sample time once, at the top (schema version 2)
    assert doc["ts_s"] == pytest.approx(0.1)
    assert all("ts_s" not in doc[k] for k in ("source", "arx", "refined", "dmc_tuning"))
    # white output noise biases plain ARX; the output-error refinement removes the bias
    np.testing.assert_allclose(doc["refined"]["a"], [-1.8, 0.81], rtol=0.02, err_msg="seed plant a (refined)")
    assert doc["refined"]["dc_gain"] == pytest.approx(1.0, rel=0.02)
    assert doc["preferred"] == "refined", doc["preferred_reason"]
    assert doc["fit_percent"]["validation"] > 90
    assert doc["fit_percent"]["validation"] > doc["fit_percent"]["validation_static_baseline"]
    assert doc["beats_static_baseline"] is True
    assert doc["stable"] is True
    m = load_model(out)
    assert m.best.na == 2 and m.dmc.p > m.dmc.c


def test_identify_json_stdout(seed_log, tmp_path):
    out = tmp_path / "m.json"
    r = _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--out", out, "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["schema"] == "logtool.model"
    assert doc["fit_percent"]["labels"]["validation"].startswith("ARX free-run")


def test_load_model_rejects_other_version(tmp_path, seed_log):
    out = tmp_path / "m.json"
    assert _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--out", out).exit_code == 0
    doc = json.loads(out.read_text())
    doc["schema_version"] = 99
    out.write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match="version 99"):
        load_model(out)


def test_validate_on_other_log(seed_log, tmp_path):
    n = 1500
    t = 1.0 + 0.1 * np.arange(n)
    u = _prbs(n, 30, 7)
    y = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1).simulate(u)
    other = _log(tmp_path / "other.bin", u, y, t)
    out = tmp_path / "m.json"
    r = _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--validate", other, "--out", out)
    assert r.exit_code == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["fit_percent"]["validation"] > 90
    assert any(lg.get("role") == "validation" for lg in doc["source"]["logs"])


def test_too_few_samples(tmp_path, seed_log):
    r = _run(seed_log, "--from", 10, "--to", 10.5, "--output", "CTUN.Alt", "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    line = _one_error_line(r)
    assert f"needs at least {min_samples(2, 2, 1)} samples" in line
    assert not (tmp_path / "m.json").exists()


def test_no_excitation(tmp_path):
    n = 600
    t = 1.0 + 0.1 * np.arange(n)
    u = np.full(n, 2.5)
    y = 2.5 + 0.01 * np.random.default_rng(0).normal(size=n)
    p = _log(tmp_path / "flat.bin", u, y, t)
    r = _run(p, "--from", 2, "--to", 60, "--output", "CTUN.Alt", "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    assert "not persistently exciting" in _one_error_line(r)
    assert not (tmp_path / "m.json").exists()


def test_segment_outside_log(seed_log, tmp_path):
    r = _run(seed_log, "--from", 500, "--to", 600, "--output", "CTUN.Alt", "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    line = _one_error_line(r)
    assert "outside the log" in line and "500-600" in line


def test_nan_samples_dropped_and_reported(tmp_path):
    n = 3000
    t = 1.0 + 0.1 * np.arange(n)
    u = _prbs(n, 25, 3)
    y = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1).simulate(u)
    y[[500, 1501, 2200]] = np.nan
    p = _log(tmp_path / "nan.bin", u, y, t)
    out = tmp_path / "m.json"
    r = _run(p, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--out", out)
    assert r.exit_code == 0, r.stderr
    doc = json.loads(out.read_text())
    assert any("dropped 3 NaN" in n for n in doc["source"]["notes"])


def test_too_many_nans_refused(tmp_path):
    n = 1000
    t = 1.0 + 0.1 * np.arange(n)
    u = _prbs(n, 25, 4)
    y = u.copy()
    y[::2] = np.nan
    p = _log(tmp_path / "nans.bin", u, y, t)
    r = _run(p, "--from", 2, "--to", 90, "--output", "CTUN.Alt", "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    assert "NaN samples" in _one_error_line(r)


def test_gap_splits_segments(tmp_path):
    n = 3000
    t = 1.0 + 0.1 * np.arange(n)
    u = _prbs(n, 25, 5)
    y = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1).simulate(u)
    keep = (t < 100) | (t > 130)  # 30 s without messages
    p = _log(tmp_path / "gap.bin", u[keep], y[keep], t[keep])
    out = tmp_path / "m.json"
    r = _run(p, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--out", out)
    assert r.exit_code == 0, r.stderr
    doc = json.loads(out.read_text())
    assert len(doc["source"]["segments"]) == 2
    assert any("gap" in n for n in doc["source"]["notes"])
    assert doc["fit_percent"]["validation"] > 90


def test_unstable_model_reported(tmp_path):
    n = 400
    t = 1.0 + 0.1 * np.arange(n)
    u = np.random.default_rng(6).normal(size=n) + 2.0
    m = ArxModel(2, 2, 1, a=(-2.05, 1.06), b=(0.05, 0.0), ts_s=0.1)  # poles 1.0, 1.05 -> unstable
    y = m.simulate(u, y0=[0.0, 0.0])
    p = _log(tmp_path / "unstable.bin", u, y, t)
    out = tmp_path / "m.json"
    r = _run(p, "--from", 1, "--to", 40, "--output", "CTUN.Alt", "--out", out, "--no-refine")
    assert r.exit_code == 0, r.stderr
    assert "unstable" in r.stderr.lower()
    assert "UNSTABLE" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["stable"] is False and doc["arx"]["stable"] is False
    assert doc["foptd"] is None and doc["dmc_tuning"] is None


def test_foptd_fit_not_converging(seed_log, tmp_path):
    r = _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--foptd", "least-squares",
             "--foptd-max-nfev", 2, "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    assert "did not converge" in _one_error_line(r)
    assert not (tmp_path / "m.json").exists()


def test_foptd_max_nfev_not_positive(seed_log, tmp_path):
    # scipy refuses max_nfev = 0 with a ValueError: the option is checked first, one line, exit 1
    r = _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--foptd", "least-squares",
             "--foptd-max-nfev", 0, "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    assert "--foptd-max-nfev 0" in _one_error_line(r)
    assert not (tmp_path / "m.json").exists()


def test_na_zero_refused(seed_log, tmp_path):
    # ARX0nb has no a1 for the RLS summary: one line naming --na, not "parameter 'a1'" from deep inside
    r = _run(seed_log, "--from", 2, "--to", 290, "--output", "CTUN.Alt", "--na", 0, "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    assert "--na 0" in _one_error_line(r)
    assert not (tmp_path / "m.json").exists()


def test_bad_options(seed_log, tmp_path):
    r = _run(seed_log, "--offset", "bogus", "--out", tmp_path / "m.json")
    assert r.exit_code == 2 and "--offset" in _one_error_line(r)  # a fixed choice: a usage error
    r = _run(seed_log, "--from", 50, "--to", 10, "--out", tmp_path / "m.json")
    assert r.exit_code == 1 and "from < to" in _one_error_line(r)
    r = _run(tmp_path / "missing.bin")
    assert r.exit_code == 1 and "no such file" in _one_error_line(r)


def test_two_logs_merged_as_experiments(seed_log, tmp_path):
    # a second flight at another altitude datum: merged, each keeps its own offset
    n = 2000
    t = 1.0 + 0.1 * np.arange(n)
    u = _prbs(n, 25, 8) + 5.0
    y = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1).simulate(u) + 0.7
    second = _log(tmp_path / "second.bin", u, y, t)
    out = tmp_path / "m.json"
    r = _run(seed_log, second, "--from", 2, "--to", 190, "--output", "CTUN.Alt", "--out", out)
    assert r.exit_code == 0, r.stderr
    doc = json.loads(out.read_text())
    assert len(doc["source"]["logs"]) == 2
    assert len(doc["source"]["segments"]) == 2
    assert len(doc["arx"]["segment_offsets"]) == 2
    assert doc["fit_percent"]["validation"] > 90


def test_each_refuses_two_logs_with_one_model_name(seed_log, tmp_path):
    other = tmp_path / "sub"
    other.mkdir()
    twin = other / seed_log.name
    twin.write_bytes(seed_log.read_bytes())
    r = _run(seed_log, twin, "--each", "--out", tmp_path / "models")
    assert r.exit_code == 1 and "same model file" in _one_error_line(r)
    assert not (tmp_path / "models").exists()
    # one log, --each: a model file named after it, and the same model as without --each
    r = _run(seed_log, "--each", "--out", tmp_path / "models", "--no-refine", "--from", 2, "--to", 290)
    assert r.exit_code == 0, r.stderr
    r2 = _run(seed_log, "--out", tmp_path / "single.json", "--no-refine", "--from", 2, "--to", 290)
    assert r2.exit_code == 0, r2.stderr
    a = load_model(tmp_path / "models" / "seed.model.json").doc["arx"]
    assert a == load_model(tmp_path / "single.json").doc["arx"]


def test_each_refuses_bad_options_before_making_the_folder(seed_log, tmp_path):
    # one check of --offset/--foptd, up front: not once per log inside the worker processes
    from logtool.errors import ConfigError
    from logtool.workflows.identify import identify_each

    for bad in ({"offset": "bogus"}, {"foptd": "bogus"}):
        with pytest.raises(ConfigError, match="--offset|--foptd"):
            identify_each([seed_log], tmp_path / "models", **bad)
        r = _run(seed_log, "--each", "--out", tmp_path / "models", *(f"--{k}={v}" for k, v in bad.items()))
        assert r.exit_code == 2 and f"--{next(iter(bad))}" in _one_error_line(r)  # usage error
    assert not (tmp_path / "models").exists()


def test_named_load_channel_missing_is_an_error(seed_log, tmp_path):
    # --load-channel names the release signal: one the log lacks is refused, not taken for "no releases"
    from tests.conftest import SAMPLE_LOGS

    out = tmp_path / "m.json"
    cases = [(seed_log, "RCIN.C7", "--from", 2, "--to", 290)]  # explicit segment, no RCIN in the log
    flight = SAMPLE_LOGS / "pid_400g_s1.bin"
    if flight.exists():  # automatic segment, releases cut out of it: RCIN has no C99
        cases.append((flight, "RCIN.C99"))
    for log, channel, *extra in cases:
        r = _run(log, "--output", "CTUN.Alt", "--load-channel", channel, *extra, "--out", out)
        assert r.exit_code == 1, r.stdout
        assert channel.split(".")[0] in _one_error_line(r)
        assert not out.exists()
