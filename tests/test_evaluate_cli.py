"""logtool evaluate through the CLI: results files, Table 4.3, and every bad input it must refuse."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import pytest
from typer.testing import CliRunner

from logtool._jsonio import read_json, write_json
from logtool.cli import app
from logtool.control.registry import default_names
from logtool.sysid import SEED_PLANT

from conftest import real_log
from test_report import report_text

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
    v3 = d / "v3.json"  # a version this logtool does not read
    write_json(v3, {"arx": PLANT.to_dict()}, "logtool.model", 4)  # 3 is read since the loops (issue 18)
    rel, _ = write_flight(simulate(FlightConfig(duration_s=40, release_t_s=22, controller="pid", seed=3)),
                          d / "released.bin")
    return {"dir": d, "model": model, "v3": v3, "rel": rel}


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
    assert sorted({x["controller"] for x in replays}) == sorted(default_names())  # the table's default rows
    assert {x["signal"] for x in flights} == {"measured", "filtered"}
    # labels: controller from the sidecar, load from --load (given once)
    assert all(x["controller"] == "pid" and x["load_kg"] == 0.4 for x in flights)
    for key in ("source", "log", "controller", "load_kg", "scenario", "max_error_m", "steady_state_error_m",
                "compensation_time_s", "overshoot_pct", "iae", "ise", "itae", "step_time_us", "stable"):
        assert all(key in x for x in recs), key
    assert all(isinstance(x["step_time_us"], float) for x in replays)
    assert doc["flights"][0]["release_events"] and doc["traces"]
    assert {e["kind"] for e in doc["inputs"]} == {"model", "log"}
    from logtool._jsonio import sha256_file

    log_entry = [e for e in doc["inputs"] if e["kind"] == "log"][0]
    assert doc["flights"][0]["sha256"] == log_entry["sha256"] == sha256_file(files["rel"])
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
    def strip(d):
        return [{k: v for k, v in x.items() if k != "step_time_us"} for x in d["records"]]

    assert strip(docs[0]) == strip(docs[1])


@pytest.mark.long  # the evaluation run twice (about 15 s)
def test_no_timing_gives_the_same_results_file_twice(files, tmp_path):
    # `make demo` leaves git status clean: without the step times (Table 4.4), the same
    # inputs give the same results file, byte for byte, and the report says why Table 4.4 is empty
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        r = runner.invoke(app, ["evaluate", str(files["model"]), str(files["rel"]), "--controllers", "pid,dmc",
                                "--no-timing", "--out", str(out)])
        assert r.exit_code == 0, r.stderr
        outs.append(out)
    doc = read_json(outs[0] / "results.json", "logtool.results", 1)
    assert doc["config"]["replay"]["timing"] is False
    assert all(x["step_time_us"] is None for x in doc["records"])
    assert (outs[0] / "results.json").read_bytes() == (outs[1] / "results.json").read_bytes()
    rep = tmp_path / "rep"
    r = runner.invoke(app, ["report", str(outs[0] / "results.json"), "--out", str(rep)])
    assert r.exit_code == 0, r.stderr
    assert "not measured (logtool evaluate --no-timing)" in report_text(rep)


def test_missing_model_file(files, tmp_path):
    out = tmp_path / "out"
    r = runner.invoke(app, ["evaluate", str(tmp_path / "nope.json"), "--out", str(out)])
    assert r.exit_code == 1 and "no such file" in _err(r)
    assert not out.exists()


def test_model_of_another_schema_version(files, tmp_path):
    r = runner.invoke(app, ["evaluate", str(files["v3"]), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "version 4" in _err(r)


def test_unknown_controller(files, tmp_path):
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "pid,lqr", "--out", str(tmp_path / "o")])
    # a choice of --controllers: a usage error in one line, naming the value and the choices
    assert r.exit_code == 2 and "'lqr': expected names from autopilot, pid" in _err(r)
    assert len(_err(r).strip().splitlines()) == 1


@pytest.mark.parametrize(
    "config,match",
    [({"dmc": {"p": 5, "c": 6}}, "c=6"), ({"admc": {"alpha": 1.0}}, "alpha"), ({"dmc": {"r": -0.1}}, "r=-0.1"),
     ({"admc": {"lam": 0.0}}, "lambda"), ({"admc": {"lam": 1.2}}, "lambda"), ({"lqr": {}}, "unknown section"),
     ({"replay": {"post_s": 0}}, "post_s"),
     # NaN and infinity pass json.loads; a NaN gain made a NaN command, a NaN k_gain froze the supervisor
     ({"pid": {"kp": math.nan}}, "kp=nan"), ({"mrac": {"gamma": math.inf}}, "gamma=inf"),
     ({"admc": {"k_gain": math.nan}}, "k_gain=nan"), ({"admc": {"rho": math.inf}}, "rho=inf"),
     ({"admc": {"deadband_a1": math.nan}}, "deadband_a1=nan")],
)
def test_invalid_parameters(files, tmp_path, config, match):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(config))
    out = tmp_path / "o"
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--config", str(cfg), "--out", str(out)])
    assert r.exit_code == 1 and match in _err(r)
    assert not out.exists()


@pytest.mark.parametrize("load", ["inf", "nan", "-0.1"])
def test_bad_load(files, tmp_path, load):
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--load", load, "--out", str(tmp_path / "o")])
    assert r.exit_code == 1 and "--load" in _err(r) and "mass >= 0 kg" in _err(r)
    assert not (tmp_path / "o").exists()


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
    # the skip is said once, in the error line, not again as a warning
    assert r2.stderr.count("no load-release event") == 1, r2.stderr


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


@pytest.mark.parametrize("args,code", [(["--controllers", "nope"], 2), (["--load", "-1"], 1)])
def test_existing_results_untouched_on_error(files, tmp_path, args, code):
    # a usage error (an unknown choice, exit 2) and a user's error (exit 1) both leave the old results
    out = tmp_path / "o"
    out.mkdir()
    (out / "results.json").write_text("keep")
    r = runner.invoke(app, ["evaluate", str(files["model"]), *args, "--out", str(out)])
    assert r.exit_code == code, r.stderr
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
    # not one of the choices: a usage error naming them
    r = runner.invoke(app, ["evaluate", str(m), "--disturbance", "wind", "--out", str(tmp_path / "d")])
    assert r.exit_code == 2 and "'--disturbance': 'wind': expected one of auto, release, mass" in _err(r)


@pytest.mark.parametrize("missing", ["fit_percent", "peak_m", "peak_t_s"])
def test_a_release_disturbance_without_its_fit_or_peak_is_replayed(tmp_path, missing):
    # found by the JSON fuzz (benchmarks/fuzz.py --mode json --seed 23, 2026-12-22): a model file whose
    # release_disturbance lacks fit_percent made evaluate's note format None (an internal error)
    from logtool.sysid import ArxModel

    dist = ArxModel(2, 3, 1, a=(-1.86, 0.865), b=(0.012, -0.012, 0.0), ts_s=0.1)
    rel = {"model": dist.to_dict(), "fit_percent": 95.0, "peak_m": 0.3, "peak_t_s": 1.5}
    del rel[missing]
    m = tmp_path / "rel.json"
    write_json(m, {"arx": PLANT.to_dict(), "preferred": "arx", "before_release": PLANT.to_dict(),
                   "after_release": dict(PLANT.to_dict(), validation_fit_percent=90.0),
                   "release_disturbance": rel}, "logtool.model", 1)
    r = runner.invoke(app, ["evaluate", str(m), "--controllers", "pid", "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.stderr
    note = read_json(tmp_path / "a" / "results.json", "logtool.results", 1)["records"][0]["note"]
    assert "nan" in note, note  # the unknown figure said as not a number, the rest of the note kept


# ---------------------------------------------------------------- --horizons seed|model
def _records(out):
    return read_json(out / "results.json", "logtool.results", 1)["records"]


def test_horizons_option_changes_the_records(files, tmp_path):
    ctrls = "pid,dmc,admc,admc-smooth"
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", ctrls, "--load", "0.4",
                            "--out", str(tmp_path / "seed")])
    assert r.exit_code == 0, r.stderr
    seed = {x["controller"]: x for x in _records(tmp_path / "seed")}
    assert {k: (v["p"], v["c"], v["horizons"]) for k, v in seed.items()} == {
        "pid": (None, None, "seed"), "dmc": (5, 5, "seed"), "admc": (5, 5, "seed"), "admc-smooth": (4, 2, "seed")}
    assert seed["admc-smooth"]["n_model"] == 8
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", ctrls, "--load", "0.4",
                            "--horizons", "model", "--out", str(tmp_path / "model")])
    assert r.exit_code == 0, r.stderr
    recs = _records(tmp_path / "model")
    model = {x["controller"]: x for x in recs}
    # no dmc_tuning in this file: eq. 3.106 on the seed plant's FOPTD at 0.1 s gives p 82 (test_replay.py)
    assert {k: (v["p"], v["c"], v["horizons"]) for k, v in model.items()} == {
        "pid": (None, None, "model"), "dmc": (82, 5, "model"), "admc": (82, 5, "model"),
        "admc-smooth": (82, 2, "model")}
    assert model["admc-smooth"]["n_model"] == model["dmc"]["n_model"] > 82
    # every key of the results file is still there, and the CSV has the new columns
    from logtool.replay.batch import RECORD_KEYS

    assert all(set(RECORD_KEYS) <= set(x) for x in recs)
    with open(tmp_path / "model" / "results.csv", newline="") as f:
        assert {"p", "c", "n_model", "horizons", "max_error_m", "plant_switched"} <= set(csv.DictReader(f).fieldnames)


def test_horizons_bad_value_and_explicit_config_wins(files, tmp_path):
    out = tmp_path / "bad"
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--horizons", "long", "--out", str(out)])
    assert r.exit_code == 2  # a choice: a usage error
    line = _err(r)
    assert "'--horizons': 'long': expected one of seed, model" in line
    assert not out.exists()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"dmc": {"p": 30}, "admc-smooth": {"c": 1}}))
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "dmc,admc-smooth", "--load", "0.4",
                            "--horizons", "model", "--config", str(cfg), "--out", str(tmp_path / "cfg")])
    assert r.exit_code == 0, r.stderr
    h = {x["controller"]: (x["p"], x["c"]) for x in _records(tmp_path / "cfg")}
    assert h == {"dmc": (30, 5), "admc-smooth": (82, 1)}
    # the replay section of --config may choose them too; the option wins over it
    cfg.write_text(json.dumps({"replay": {"horizons": "model"}}))
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "dmc", "--load", "0.4",
                            "--config", str(cfg), "--out", str(tmp_path / "c2")])
    assert r.exit_code == 0, r.stderr
    assert _records(tmp_path / "c2")[0]["p"] == 82
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "dmc", "--load", "0.4",
                            "--config", str(cfg), "--horizons", "seed", "--out", str(tmp_path / "c3")])
    assert r.exit_code == 0, r.stderr
    assert _records(tmp_path / "c3")[0]["p"] == 5


def test_model_horizons_shorten_dmc_compensation_on_a_sample_flight(tmp_path):
    """The seed's p = 5 covers 0.2 s of a ~2 s response at ts 0.04 s; the model's own p does not."""
    from conftest import SAMPLE_LOGS

    log = SAMPLE_LOGS / "pid_400g_s1.bin"
    if not log.exists():
        pytest.skip(f"{log} is absent (made by scripts/make_sample_logs.py)")
    model = tmp_path / "pid_400g_s1.model.json"
    r = runner.invoke(app, ["identify", str(log), "--out", str(model)])
    assert r.exit_code == 0, r.stderr
    tuning = json.loads(model.read_text())["dmc_tuning"]
    got = {}
    p5 = tmp_path / "p5.json"
    p5.write_text(json.dumps({"dmc": {"p": 5}}))
    for h, extra in (("seed", ["--config", str(p5)]), ("model", []), ("default", [])):
        r = runner.invoke(app, ["evaluate", str(model), "--controllers", "dmc", "--out", str(tmp_path / h)]
                          + (["--horizons", h] if h != "default" else []) + extra)
        assert r.exit_code == 0, r.stderr
        (got[h],) = _records(tmp_path / h)
        if h == "default":
            # p 5 sees under 5 % of this response: replaced by the tuning rule's, with a warning
            assert "warning" in r.stderr and "seed horizon replaced: p 5 (0.2 s) sees" in r.stderr, r.stderr
    assert got["seed"]["p"] == 5 and not got["seed"]["seed_horizon_replaced"]
    assert got["model"]["p"] == min(tuning["p"], got["model"]["n_model"])
    assert got["default"]["p"] == got["model"]["p"] and got["default"]["seed_horizon_replaced"]
    # measured (0.4 kg release response, noise 0.0005 m): seed p 5: E_M 0.28 m, T_C 4.36 s;
    # model p 283 (5 x 2.19 s / 0.04 s + 9): E_M 0.17 m, T_C 1.04 s
    assert got["model"]["compensation_time_s"] < 0.5 * got["seed"]["compensation_time_s"]
    assert got["model"]["max_error_m"] < got["seed"]["max_error_m"] - 0.05


@pytest.mark.parametrize("replay_cfg,name", [
    ({"altitude_m": "x"}, "altitude_m"), ({"altitude_m": 1e400}, "altitude_m"), ({"seed": -1}, "seed"),
    ({"noise_m": True}, "noise_m"), ({"step_m": "x"}, "step_m"), ({"sine_m": None}, "sine_m"),
    ({"measured_disturbance": "yes"}, "measured_disturbance"),
])
def test_bad_replay_values_are_one_error_line(files, tmp_path, replay_cfg, name):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"replay": replay_cfg}))
    r = runner.invoke(app, ["evaluate", str(files["model"]), "--controllers", "pid", "--scenario", "step",
                            "--load", "0", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert r.exit_code == 1
    line = _err(r)
    assert f"replay {name}=" in line and "internal error" not in line, line
    assert not (tmp_path / "o").exists()
