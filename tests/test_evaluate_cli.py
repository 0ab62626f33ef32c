"""logtool evaluate through the CLI: results files, Table 4.3, and every bad input the issue names."""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest
from typer.testing import CliRunner

from logtool._jsonio import read_json, write_json
from logtool.cli import app
from logtool.sysid import SEED_PLANT

from conftest import real_log

runner = CliRunner()
PLANT = dataclasses.replace(SEED_PLANT, ts_s=0.1)


def _err(result) -> str:
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("logtool: error: ") and "Traceback" not in result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from logtool.sim.flight import FlightConfig, simulate
    from logtool.sim.write import write_flight

    d = tmp_path_factory.mktemp("ev")
    model = d / "seed.json"
    write_json(model, {"arx": PLANT.to_dict(), "source": {"logs": []}}, "logtool.model", 1)
    v2 = d / "v2.json"
    write_json(v2, {"arx": PLANT.to_dict()}, "logtool.model", 2)
    rel, _ = write_flight(simulate(FlightConfig(duration_s=40, release_t_s=22, controller="pid", seed=3)),
                          d / "released.bin")
    return {"dir": d, "model": model, "v2": v2, "rel": rel}


def test_evaluate_models_and_logs(files, tmp_path):
    out = tmp_path / "out"
    r = runner.invoke(app, ["evaluate", str(files["model"]), str(files["rel"]), "--load", "0.4",
                            "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    assert "Table 4.3" in r.stdout and "E_M" in r.stdout
    doc = read_json(out / "results.json", "logtool.results", 1)
    recs = doc["records"]
    replays = [x for x in recs if x["source"] == "replay"]
    flights = [x for x in recs if x["source"] == "flight"]
    assert sorted({x["controller"] for x in replays}) == sorted(["pid", "mrac", "dmc", "admc", "admc-smooth"])
    assert {x["signal"] for x in flights} == {"measured", "filtered"}
    # labels: controller from the sidecar, load from --load (given once)
    assert all(x["controller"] == "pid" and x["load_kg"] == 0.4 for x in flights)
    for key in ("source", "log", "controller", "load_kg", "scenario", "max_error_m", "steady_state_error_m",
                "compensation_time_s", "overshoot_pct", "iae", "ise", "itae", "step_time_us", "stable"):
        assert all(key in x for x in recs), key
    assert all(isinstance(x["step_time_us"], float) for x in replays)
    assert doc["flights"][0]["release_events"] and doc["traces"]
    assert {e["kind"] for e in doc["inputs"]} == {"model", "log"}
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(recs) and rows[0]["source"] == recs[0]["source"]


def test_jobs_give_the_same_records(files, tmp_path):
    docs = []
    for jobs in ("1", "2"):
        out = tmp_path / f"j{jobs}"
        r = runner.invoke(app, ["evaluate", str(files["model"]), str(files["rel"]), "--controllers", "pid,dmc",
                                "--jobs", jobs, "--out", str(out)])
        assert r.exit_code == 0, r.stderr
        docs.append(read_json(out / "results.json", "logtool.results", 1))
    strip = lambda d: [{k: v for k, v in x.items() if k != "step_time_us"} for x in d["records"]]
    assert strip(docs[0]) == strip(docs[1])


def test_missing_model_file(files, tmp_path):
    out = tmp_path / "out"
    r = runner.invoke(app, ["evaluate", str(tmp_path / "nope.json"), "--out", str(out)])
    assert r.exit_code == 1 and "no such file" in _err(r)
    assert not out.exists()


def test_model_of_another_schema_version(files, tmp_path):
    r = runner.invoke(app, ["evaluate", str(files["v2"]), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "version 2" in _err(r)


def test_unknown_controller(files, tmp_path):
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "pid,lqr", "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "unknown controller 'lqr'" in _err(r)


@pytest.mark.parametrize(
    "config,match",
    [({"dmc": {"p": 5, "c": 6}}, "c=6"), ({"admc": {"alpha": 1.0}}, "alpha"), ({"dmc": {"r": -0.1}}, "r=-0.1"),
     ({"admc": {"lam": 0.0}}, "lambda"), ({"admc": {"lam": 1.2}}, "lambda"), ({"lqr": {}}, "unknown section"),
     ({"replay": {"post_s": 0}}, "post_s")],
)
def test_invalid_parameters(files, tmp_path, config, match):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(config))
    out = tmp_path / "o"
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--config", str(cfg), "--out", str(out)])
    assert r.exit_code == 1 and match in _err(r)
    assert not out.exists()


def test_non_positive_sample_time(files, tmp_path):
    m = tmp_path / "ts0.json"
    d = PLANT.to_dict()
    d["ts_s"] = 0.0
    write_json(m, {"arx": d}, "logtool.model", 1)
    r = runner.invoke(app, ["evaluate", str(m), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "ts_s" in _err(r)


def test_log_without_release_is_skipped_others_go_on(files, tmp_path):
    norel = real_log("copter-3.4.4-rc1.bin")  # a real flight with no load release
    out = tmp_path / "o"
    r = runner.invoke(app, ["evaluate", str(norel), str(files["rel"]), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    assert "no load-release event" in r.stderr and norel.name in r.stderr
    doc = read_json(out / "results.json", "logtool.results", 1)
    assert {x["log"] for x in doc["records"]} == {str(files["rel"])}
    # alone, nothing to evaluate: one error line, exit 1
    r2 = runner.invoke(app, ["evaluate", str(norel), "--out", str(tmp_path / "o2")])
    assert r2.exit_code == 1 and "no load-release event" in r2.stderr.splitlines()[-1]


def test_divergent_replay_is_a_record_not_a_failure(files, tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"pid": {"kp": 400.0, "max_correction_m": 1e6}}))
    out = tmp_path / "o"
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "pid,dmc", "--scenario", "step",
                            "--load", "0", "--config", str(cfg), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    doc = read_json(out / "results.json", "logtool.results", 1)
    pid = [x for x in doc["records"] if x["controller"] == "pid"][0]
    assert pid["stable"] is False and pid["diverged_at_s"] is not None
    assert "unstable" in r.stdout


def test_existing_results_untouched_on_error(files, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "results.json").write_text("keep")
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "nope", "--out", str(out)])
    assert r.exit_code == 1
    assert (out / "results.json").read_text() == "keep"


def test_disturbance_option(files, tmp_path):
    from logtool.sysid import ArxModel

    dist = ArxModel(2, 3, 1, a=(-1.86, 0.865), b=(0.012, -0.012, 0.0), ts_s=0.1)
    m = tmp_path / "rel.json"
    write_json(m, {"arx": PLANT.to_dict(), "preferred": "arx", "before_release": PLANT.to_dict(),
                   "after_release": dict(PLANT.to_dict(), validation_fit_percent=90.0),
                   "release_disturbance": {"model": dist.to_dict(), "fit_percent": 95.0, "peak_m": 0.3,
                                           "peak_t_s": 1.5}}, "logtool.model", 1)
    r = runner.invoke(app, ["evaluate", str(m), "--controllers", "pid", "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.stderr
    recs = read_json(tmp_path / "a" / "results.json", "logtool.results", 1)["records"]
    assert [x["load_mode"] for x in recs] == ["release-response"]  # one run: the flight's own release
    r = runner.invoke(app, ["evaluate", str(m), "--controllers", "pid", "--disturbance", "mass",
                            "--out", str(tmp_path / "b")])
    assert r.exit_code == 0, r.stderr
    recs = read_json(tmp_path / "b" / "results.json", "logtool.results", 1)["records"]
    assert sorted(x["load_kg"] for x in recs) == [0.3, 0.4] and {x["load_mode"] for x in recs} == {"input-step"}
    with open(tmp_path / "b" / "results.csv", newline="") as f:
        assert "load_mode" in next(csv.reader(f))
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--disturbance", "release", "--out", str(tmp_path / "c")])
    assert r.exit_code == 1 and "release" in _err(r) and not (tmp_path / "c").exists()
    r = runner.invoke(app, ["evaluate", str(m), "--disturbance", "wind", "--out", str(tmp_path / "d")])
    assert r.exit_code == 1 and "disturbance" in _err(r)
