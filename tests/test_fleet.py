"""logtool fleet: the simulated fleet, ingest on Dask, the dataset's guarantees, query, drift and report.

One small simulated fleet (3 vehicles x 6 days x 1 flight, 60-s flights) is
made once for the module; the fleet's truth (which vehicles degrade) comes
from :mod:`logtool.sim.fleet`.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.fleet.dataset import TABLES, Dataset, columns
from logtool.fleet.ingest import ingest
from logtool.fleet.query import read_table
from logtool.fleet.review import review_log, vehicle_identity
from logtool.fleet.trends import drift_test, metric_by_name
from logtool.gpstime import gps_week_ms, parse_utc, utc_from_gps
from logtool.sim.fleet import FleetConfig, plan_fleet, write_fleet

from conftest import fleet_rows

#: the fleet of the long tests (batches of 3 logs, runs killed at the 4th); the others take SMALL's
FLEET = FleetConfig(vehicles=3, days=6, flights_per_day=1, seed=7)
N_LOGS = 18
#: the fleet of make test's tests: the same three vehicles (the worn motor, the aging battery, a healthy one)
#: over two days, a third of FLEET's simulation and reviews
SMALL = FleetConfig(vehicles=3, days=2, flights_per_day=1, seed=7)
N_SMALL = 6
runner = CliRunner()


def _fleet(config: FleetConfig, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fleet")
    write_fleet(config, out, jobs=2)
    return out


def _serial(fleet: Path, n: int, tmp_path_factory, **kw) -> Path:
    ds = tmp_path_factory.mktemp("ds") / "serial"
    result = ingest([fleet], ds, scheduler="synchronous", **kw)
    assert (result.found, result.committed, result.failed) == (n, n, 0), result
    return ds


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory) -> Path:
    return _fleet(FLEET, tmp_path_factory)


@pytest.fixture(scope="module")
def serial_dataset(fleet_dir, tmp_path_factory) -> Path:
    return _serial(fleet_dir, N_LOGS, tmp_path_factory)


@pytest.fixture(scope="module")
def small_dir(tmp_path_factory) -> Path:
    return _fleet(SMALL, tmp_path_factory)


@pytest.fixture(scope="module")
def small_dataset(small_dir, tmp_path_factory) -> Path:
    # a batch a log: two files a vehicle's folder, which fleet compact merges
    return _serial(small_dir, N_SMALL, tmp_path_factory, batch_size=1)




# ----------------------------------------------------------------------------- simulator
def test_gps_time_round_trip_and_reference_week():
    # GPS week 1930 began on Sunday 2017-01-01 00:00:00 UTC (GPS then ran 18 s ahead of UTC)
    week, ms = gps_week_ms(parse_utc("2017-01-01T00:00:00Z"))
    assert (week, ms) == (1930, 18_000)
    t = parse_utc("2026-11-02T08:31:07Z")
    assert utc_from_gps(*gps_week_ms(t)) == t


def test_fleet_logs_carry_identity_gps_time_and_maintenance_messages(small_dir):
    from logtool.io import read_log

    plan = plan_fleet(SMALL, small_dir)
    assert len(plan) == N_SMALL and all(Path(p.path).is_file() for p in plan)
    worn = [p for p in plan if p.vehicle == SMALL.worn_motor_vehicle][-1]
    log = read_log(worn.path)
    try:
        for name in ("CTUN", "RCOU", "BAT", "VIBE", "RATE", "GPS"):
            assert name in log, f"{name} missing from the fleet log"
        assert "ThH" in log["CTUN"] and "Res" in log["BAT"] and "VibeZ" in log["VIBE"]
        assert vehicle_identity(log.params, worn.path) == worn.vehicle
        from logtool.fleet.review import utc_start

        start, source = utc_start(log, log.t_start_s, worn.path)
        assert source == "gps"
        assert abs((start - parse_utc(worn.config.utc_start)).total_seconds()) < 0.01
        # the worn motor (motor 2, thrust factor 0.75 on the last day) runs higher than the others in hover
        rc = log["RCOU"]
        air = rc[(rc["t"] > 15) & (rc["t"] < 40)]
        means = air[["C1", "C2", "C3", "C4"]].mean()
        assert means["C2"] - means.drop("C2").max() > 50, means.to_dict()
    finally:
        log.close()


def test_simulate_fleet_cli_refuses_a_fleet_without_a_healthy_vehicle(tmp_path):
    r = runner.invoke(app, ["simulate", "--fleet", "--vehicles", "2", "--out", str(tmp_path / "f")])
    assert r.exit_code == 1
    assert "--vehicles 2: expected a whole number >= 3" in r.stderr
    r = runner.invoke(app, ["simulate", "--fleet", "--out", str(tmp_path / "f.bin")])
    assert r.exit_code == 1 and "with --fleet, expected a folder" in r.stderr


# ----------------------------------------------------------------------------- ingest
@pytest.mark.long  # starts its own 2-worker cluster (about a minute); the shared-cluster tests are its fast form
def test_local_cluster_rows_equal_serial_rows_and_a_second_ingest_adds_none(fleet_dir, serial_dataset, tmp_path):
    ds = tmp_path / "cluster"
    copy = tmp_path / "copy" / "same-bytes.bin"  # the same log twice in one run: committed once
    copy.parent.mkdir()
    original = sorted(fleet_dir.glob("sn1003/*.bin"))[-1]
    shutil.copy(original, copy)
    shutil.copy(original.with_name(original.stem + ".truth.json"), copy.with_name("same-bytes.truth.json"))
    result = ingest([fleet_dir, copy], ds, workers=2, batch_size=3)
    assert (result.workers, result.committed, result.duplicates, result.batches) == (2, N_LOGS, 1, 7), result
    rows = fleet_rows(ds)
    assert fleet_rows(ds, paths=False) == fleet_rows(serial_dataset, paths=False)
    assert len(rows["flights"]) == N_LOGS and len(rows["models"]) == N_LOGS
    # the same logs again (synchronous: nothing to schedule), and one under a new name: nothing added
    shutil.copy(next(fleet_dir.glob("sn1001/*.bin")), tmp_path / "renamed.bin")
    again = ingest([fleet_dir, tmp_path / "renamed.bin"], ds, scheduler="synchronous")
    # skipped unread by path, or hashed as a duplicate where the run above kept the copy's path
    assert (again.skipped + again.duplicates, again.committed) == (N_LOGS + 1, 0), again
    assert again.skipped >= N_LOGS - 1
    assert fleet_rows(ds) == rows


_KILL = """
import os, signal
from logtool.fleet.dataset import Dataset
from logtool.fleet.ingest import ingest
commit, move = Dataset.commit_batch, Dataset._move_fragments
n = [0]
def kill_at(point):
    if n[0] == 4 and point == {point!r}:
        os.kill(os.getpid(), signal.SIGKILL)  # no clean-up: as if the machine lost power
def commit_batch(self, batch, names):
    n[0] += 1
    kill_at("before the commit point")
    commit(self, batch, names)
def move_fragments(self, names):
    kill_at("after the commit point")
    move(self, names)
Dataset.commit_batch, Dataset._move_fragments = commit_batch, move_fragments
ingest([{logs!r}], {ds!r}, scheduler="synchronous", batch_size=3)
"""


def _plain_flights(ds: Path) -> int:
    import pyarrow.parquet as pq

    return pq.read_table(ds / "flights").num_rows


@pytest.mark.parametrize("point, committed, visible", [("before the commit point", 9, 9),
                                                        ("after the commit point", 12, 9)])
@pytest.mark.long  # kills an ingest on a Dask cluster twice (about a minute); test_fleet_safety's lock and failure tests are its fast form
def test_a_run_killed_at_a_commit_resumes_to_the_same_dataset(point, committed, visible, fleet_dir, serial_dataset,
                                                              tmp_path):
    ds = tmp_path / "resumed"
    # the ingest kills its own process at its 4th batch of 3 logs, before or after the manifest's rename
    script = _KILL.format(point=point, logs=str(fleet_dir), ds=str(ds))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert len(Dataset(ds).committed()) == committed
    assert _plain_flights(ds) == visible  # a plain reader sees whole batches, committed ones only
    assert any((ds / "_staging").iterdir())
    result = ingest([fleet_dir], ds, scheduler="synchronous")
    assert result.committed == N_LOGS - committed
    assert fleet_rows(ds) == fleet_rows(serial_dataset)
    assert not any((ds / "_staging").iterdir())


@pytest.fixture(scope="module")
def dask_cluster():
    """One 2-worker local Dask cluster for the tests that ingest on an existing cluster.

    Shared because a cluster's start and stop (worker processes that then import
    logtool) take seconds; the tests leave it as they found it (a killed worker is
    replaced by its nanny).  ``ingest``'s own cluster (``workers=``) is tested apart.
    """
    import logging

    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster:
        yield cluster


@pytest.mark.long  # a Dask cluster with a worker killed (about 30 s)
def test_a_worker_killed_mid_task_does_not_lose_the_log(fleet_dir, dask_cluster, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    picked = sorted(fleet_dir.glob("sn1002/*.bin"))[:2]
    for p in picked:
        shutil.copy(p, logs / p.name)
    # only the first log's review kills its worker (the other's marker is there already)
    Path(str(logs / picked[1].name) + ".killed-once").write_text("not this one\n")
    sys.path.insert(0, str(Path(__file__).parent))
    from fleet_tasks import review_killing_worker_once

    result = ingest([logs], tmp_path / "ds", scheduler=dask_cluster.scheduler_address, review=review_killing_worker_once)
    assert Path(str(logs / picked[0].name) + ".killed-once").exists(), "the task never ran"
    assert (result.committed, result.failed) == (2, 0), result
    flights = read_table(tmp_path / "ds", "SELECT log_name FROM flights ORDER BY log_name")
    assert flights["log_name"].tolist() == sorted(p.name for p in picked)


@pytest.mark.long  # an ingest on a Dask cluster (about 20 s)
def test_workers_that_cannot_see_the_dataset_send_their_fragments(fleet_dir, serial_dataset, tmp_path, monkeypatch):
    import logtool.fleet.ingest as ingest_module

    real_exists, real_batch = ingest_module.os.path.exists, ingest_module.review_batch
    sent = []

    def batch(*args, **kw):  # a worker of another machine: it does not find the client's probe file
        r = real_batch(*args, **kw)
        sent.append(r.payload is not None and not r.staged)
        return r
    monkeypatch.setattr(ingest_module.os.path, "exists", lambda p: False if "probe-" in str(p) else real_exists(p))
    monkeypatch.setattr(ingest_module, "review_batch", batch)
    logs = sorted(fleet_dir.glob("sn1002/*.bin"))
    result = ingest(logs, tmp_path / "ds", scheduler="synchronous", batch_size=2)
    assert result.committed == len(logs) and sent == [True] * 3, sent
    want = {t: [r for r in rows if "sn1002" in r] for t, rows in fleet_rows(serial_dataset).items()}
    assert fleet_rows(tmp_path / "ds") == want


def test_a_corrupt_log_is_one_failures_row_and_the_run_goes_on(small_dir, tmp_path):
    logs = tmp_path / "sn2001"
    logs.mkdir()
    good = next(small_dir.glob("sn1003/*.bin"))
    shutil.copy(good, logs / "good.bin")
    rng = np.random.default_rng(3)
    (logs / "garbage.bin").write_bytes(rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    result = ingest([logs], tmp_path / "ds", scheduler="synchronous")
    assert (result.committed, result.failed) == (2, 1)
    fails = read_table(tmp_path / "ds", "SELECT * FROM failures")
    assert len(fails) == 1
    row = fails.iloc[0]
    assert row["log_path"].endswith("garbage.bin") and row["vehicle"] == "sn2001" and row["date"] is pd.NaT
    assert "\n" not in row["reason"] and row["reason"], row["reason"]
    assert len(read_table(tmp_path / "ds", "SELECT * FROM flights")) == 1
    # run again: the failure is committed too, nothing added
    again = ingest([logs], tmp_path / "ds", scheduler="synchronous")
    assert again.committed == 0 and len(read_table(tmp_path / "ds", "SELECT * FROM failures")) == 1


def test_review_of_a_truncated_log_never_raises(small_dir, tmp_path):
    src = next(small_dir.glob("sn1001/*.bin")).read_bytes()
    cut = tmp_path / "cut.bin"
    cut.write_bytes(src[: len(src) // 3])
    r = review_log(cut)
    assert r.failed or r.tables["flights"], "a truncated log gives rows or one failures row"


def test_vehicle_identity_rule(tmp_path):
    p = tmp_path / "van-7" / "x.bin"
    uid = ["Frame: QUAD/X", "CubeOrange 002E0046 3030510A 33303739"]
    assert vehicle_identity({"BRD_SERIAL_NUM": 4242.0, "SYSID_THISMAV": 3.0}, p, messages=uid) == "sn4242"
    assert vehicle_identity({"BRD_SERIAL_NUM": 0.0, "SYSID_THISMAV": 3.0}, p, messages=uid) == \
        "fc-002e00463030510a33303739"
    assert vehicle_identity({"BRD_SERIAL_NUM": 0.0, "SYSID_THISMAV": 3.0}, p) == "sysid3"
    assert vehicle_identity({"SYSID_THISMAV": 1.0}, p, messages=["CubeOrange 002E0046"]) == "van-7"
    assert vehicle_identity({"BRD_SERIAL_NUM": 4242.0}, p, override="spare") == "spare"


def _identity_log(path: Path, params: dict, messages: list[str]) -> Path:
    from logtool.io.writer import DataFlashWriter

    w = DataFlashWriter()
    w.define(32, "PARM", "QNff", "TimeUS,Name,Value,Default")
    w.define(59, "MSG", "QZ", "TimeUS,Message")
    w.define(64, "BARO", "QBf", "TimeUS,I,Alt")
    for k, (name, value) in enumerate(params.items()):
        w.write("PARM", 1000 + k, name, value, 0.0)
    for k, text in enumerate(messages):
        w.write("MSG", 2000 + k, text)
    for k in range(20):
        w.write("BARO", 10_000 * (k + 1), 0, 0.1 * k)
    path.parent.mkdir(parents=True, exist_ok=True)
    return w.save(path)


@pytest.mark.parametrize("params, messages, vehicle, rule, evidence", [
    ({"BRD_SERIAL_NUM": 77.0, "SYSID_THISMAV": 5.0}, ["Pixhawk6X 003E0026 3033510B 35303731"], "sn77",
     "brd_serial_num", "BRD_SERIAL_NUM = 77"),
    ({"BRD_SERIAL_NUM": 0.0, "SYSID_THISMAV": 5.0}, ["ChibiOS: 6a85082c", "Pixhawk6X 003E0026 3033510B 35303731"],
     "fc-003e00263033510b35303731", "fc_uid", "MSG 'Pixhawk6X 003E0026 3033510B 35303731'"),
    ({"SYSID_THISMAV": 5.0}, ["Frame: QUAD/X"], "sysid5", "sysid_thismav", "SYSID_THISMAV = 5"),
    ({"SYSID_THISMAV": 1.0}, [], "hangar-b", "folder", "folder 'hangar-b'"),
])
def test_vehicle_identity_of_writer_made_logs(params, messages, vehicle, rule, evidence, tmp_path):
    from logtool.io import read_log
    from logtool.io.vehicle import identify_vehicle, log_messages

    path = _identity_log(tmp_path / "hangar-b" / "flight.bin", params, messages)
    log = read_log(path)
    try:
        who = identify_vehicle(log.params, log_messages(log), path)
    finally:
        log.close()
    assert (who.vehicle, who.rule) == (vehicle, rule)
    assert who.evidence.startswith(evidence), who.evidence


# the boot MSG naming the board and its id, read from each file (pymavlink's MAVLink dump shows the same text)
REAL_IDS = {
    "copter-3.3-althold.bin": ("logs", "folder"),  # 3.3 logs no board id
    "copter-3.4.4-rc1.bin": ("fc-004200353335510933373538", "fc_uid"),  # PX4v2 00420035 33355109 33373538
    "copter-3.6.4-auto-mission.bin": ("fc-002900193237511832363435", "fc_uid"),  # fmuv5
    "copter-4.1.3-althold-loiter-auto.bin": ("fc-003100273438510e32353533", "fc_uid"),  # CubeBlack
    "copter-4.3.6-loiter-rtl.bin": ("fc-002e00463030510a33303739", "fc_uid"),  # CubeOrange
    "copter-4.5.7-althold-poshold-a.bin": ("fc-003e00263033510b35303731", "fc_uid"),  # Pixhawk6X, one airframe
    "copter-4.5.7-althold-poshold-b.bin": ("fc-003e00263033510b35303731", "fc_uid"),  # the same, next flight
    "copter-4.6.2-short.bin": ("fc-0047002b3438510536363539", "fc_uid"),  # Pixhawk4
}


@pytest.mark.parametrize("name", sorted(REAL_IDS))
def test_vehicle_identity_of_the_real_logs(name):
    import warnings

    from conftest import real_log
    from logtool.io import read_log
    from logtool.io.vehicle import identify_vehicle, log_messages

    path = real_log(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the damage warnings of the real logs' cut-off ends
        log = read_log(path, types=("MSG",))
    try:
        who = identify_vehicle(log.params, log_messages(log), path)
    finally:
        log.close()
    assert (who.vehicle, who.rule) == REAL_IDS[name], who


# ----------------------------------------------------------------------------- query
def test_fleet_query_answers_a_group_by_over_vehicles(small_dataset):
    sql = "SELECT vehicle, count(*) AS flights, avg(battery_res_ohm) AS res FROM flights GROUP BY vehicle ORDER BY vehicle"
    r = runner.invoke(app, ["fleet", "query", str(small_dataset), sql, "--format", "json"])
    assert r.exit_code == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [x["vehicle"] for x in rows] == ["sn1001", "sn1002", "sn1003"]
    assert all(x["flights"] == SMALL.days for x in rows)
    # the aging battery's mean resistance is above both healthy ones (it rises 2.5 times)
    res = {x["vehicle"]: x["res"] for x in rows}
    assert res["sn1003"] > 1.3 * max(res["sn1001"], res["sn1002"]), res
    r = runner.invoke(app, ["fleet", "query", str(small_dataset), sql, "--format", "csv"])
    assert r.exit_code == 0 and r.stdout.splitlines()[0] == "vehicle,flights,res" and len(r.stdout.splitlines()) == 4
    r = runner.invoke(app, ["fleet", "query", str(small_dataset), sql])
    assert r.exit_code == 0 and "sn1002" in r.stdout and "3 row(s)" in r.stdout


def test_views_are_named_after_the_tables(small_dataset):
    for t in TABLES:
        r = runner.invoke(app, ["fleet", "query", str(small_dataset), f"SELECT count(*) AS n FROM {t}",
                                "--format", "json"])
        assert r.exit_code == 0, (t, r.stderr)
    n = json.loads(runner.invoke(app, ["fleet", "query", str(small_dataset),
                                       "SELECT count(*) AS n FROM releases", "--format", "json"]).stdout)[0]["n"]
    assert n == 2 * N_SMALL  # one release per flight, measured and filtered


@pytest.mark.parametrize("args, message", [
    (["fleet", "query", "{ds}", "SELECT nope FROM flights"], "query refused by DuckDB"),
    (["fleet", "query", "{ds}", "SELECT 1", "--format", "xml"], "'--format': 'xml': expected one of table, csv, json"),
    (["fleet", "query", "{tmp}", "SELECT 1"], "not a logtool fleet dataset"),
    (["fleet", "report", "{tmp}", "--out", "{tmp}/r"], "not a logtool fleet dataset"),
    (["fleet", "ingest", "{tmp}/missing.bin", "--out", "{tmp}/d"], "no such file or folder"),
    (["fleet", "ingest", "{tmp}/nologs", "--out", "{tmp}/empty"], "no logs found"),
    (["fleet", "ingest", "{ds}", "--out", "{tmp}/file.txt"], "exists and is not a folder"),
    (["fleet", "ingest", "{tmp}/sub", "--out", "{tmp}"], "is not empty and is not a fleet dataset"),
    (["fleet", "ingest", "{tmp}/sub", "--out", "{tmp}/d", "--workers", "0"], "--workers 0"),
    (["fleet", "ingest", "{tmp}/sub", "--out", "{tmp}/d", "--batch", "0"], "--batch 0: expected a positive number"),
    (["fleet", "compact", "{tmp}"], "not a logtool fleet dataset"),
    (["fleet", "query", "{tmp}/v1", "SELECT 1"], "schema version 1, this logtool reads version 2; ingest its logs"),
])
def test_fleet_bad_input_is_one_error_line(args, message, small_dataset, tmp_path, small_dir):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "sub").mkdir()
    (tmp_path / "nologs").mkdir()
    (tmp_path / "v1").mkdir()  # a dataset of the logtool before plain Parquet
    (tmp_path / "v1" / "dataset.json").write_text('{"schema": "logtool.fleet-dataset", "schema_version": 1}')
    shutil.copy(next(small_dir.glob("sn1001/*.bin")), tmp_path / "sub" / "a.bin")
    args = [a.format(ds=small_dataset, tmp=tmp_path) for a in args]
    r = runner.invoke(app, args)
    # an unknown fixed choice is a usage error (2), the rest user errors (1)
    assert r.exit_code == (2 if "--format" in args else 1), (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("logtool: error:") and message in lines[0], r.stderr


# ----------------------------------------------------------------------------- drift and report
def test_drift_test_flags_a_real_large_trend_only():
    rng = np.random.default_rng(0)
    days = np.arange(20.0)
    m = metric_by_name("battery_res_ohm")  # relative threshold 25 %
    rising = 0.03 * (1 + 0.05 * days) + rng.normal(0, 0.001, days.size)   # +95 % over 19 days
    flat = 0.03 + rng.normal(0, 0.003, days.size)
    small = 0.03 * (1 + 0.004 * days) + rng.normal(0, 0.0001, days.size)  # significant, +7.6 %
    d = drift_test("a", m, days, rising)
    assert d.flagged and d.ci_low > 0 and d.ci_low <= d.slope_per_day <= d.ci_high
    np.testing.assert_allclose(d.slope_per_day, 0.0015, rtol=0.1, err_msg="Theil-Sen slope of a 0.0015 Ohm/day line")
    assert not drift_test("b", m, days, flat).flagged
    s = drift_test("c", m, days, small)
    assert s.ci_low > 0 and not s.flagged and "small" in s.reason
    few = drift_test("d", m, days[:4], rising[:4])
    assert not few.flagged and few.slope_per_day is None and "not tested" in few.reason


@pytest.mark.long  # a whole simulated fleet ingested and reported (about 30 s); test_fleet_report.py is its fast form
def test_fleet_report_flags_exactly_the_two_degrading_vehicles(serial_dataset, tmp_path):
    out = tmp_path / "report"
    r = runner.invoke(app, ["fleet", "report", str(serial_dataset), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    drift = json.loads((out / "drift.json").read_text())
    keys = {"vehicle", "metric", "slope_per_day", "ci_low", "ci_high", "flagged"}
    assert drift and all(keys <= set(d) for d in drift)
    flagged = {d["vehicle"] for d in drift if d["flagged"]}
    assert flagged == {FLEET.worn_motor_vehicle, FLEET.aging_battery_vehicle}, [
        (d["vehicle"], d["metric"]) for d in drift if d["flagged"]]
    by = {(d["vehicle"], d["metric"]): d for d in drift}
    assert by[(FLEET.worn_motor_vehicle, "motor_divergence_us")]["flagged"]
    assert by[(FLEET.aging_battery_vehicle, "battery_res_ohm")]["flagged"]
    assert by[(FLEET.aging_battery_vehicle, "battery_res_ohm")]["ci_low"] > 0
    html = (out / "index.html").read_text()
    assert "drift flagged on: sn1002, sn1003" in html
    pages = list((out / "flights").glob("*.html"))
    assert len(pages) == N_LOGS and all(f'href="flights/{p.name}"' in html for p in pages)
    pngs = re.findall(r'src="(figures/trend_\w+\.png)"', html)  # each chart's static image, beside the page
    assert pngs and all((out / p).is_file() for p in pngs)
    assert 'src="static/bokeh-' in html and "http://" not in html.replace("http://www.w3.org", "")


@pytest.mark.parametrize("name, date", [("copter-3.6.4-auto-mission.bin", "2019-03-27"),
                                        ("copter-4.6.2-short.bin", "2025-09-02")])
def test_real_logs_are_reviewed_with_their_gps_date(name, date):
    from conftest import real_log

    # the first 3D-fix GPS row, read with pymavlink (GWk, GMS, minus 18 leap seconds): 2019-03-27 14:53:18.6
    # and 2025-09-02 12:58:54.2 UTC
    r = review_log(real_log(name))
    assert not r.failed, r.tables["failures"]
    (flight,) = r.tables["flights"]
    assert (flight["start_utc_source"], str(flight["date"])) == ("gps", date)
    assert len(r.tables["models"]) == 1  # a model, or the one-line reason identification refused the log


def test_docs_tables_are_those_built_from_the_tables():
    from logtool.fleet import docs

    text = (Path(__file__).resolve().parents[1] / "docs" / "fleet.md").read_text()
    assert docs.generated_part(text) == docs.render(), "docs/fleet.md is stale: run python -m logtool.fleet.docs"
    for table in TABLES:  # every column of every table
        assert all(f"| `{n}` |" in docs.render() for n, _, _, _ in columns(table)), table


@pytest.mark.long  # a Dask cluster started for it
def test_ingest_on_an_existing_cluster_by_its_address(fleet_dir, dask_cluster, tmp_path):
    logs = sorted(fleet_dir.glob("sn1001/*.bin"))[:2]
    result = ingest(logs, tmp_path / "ds", scheduler=dask_cluster.scheduler_address)
    assert result.committed == 2 and result.scheduler == dask_cluster.scheduler_address
    assert len(read_table(tmp_path / "ds", "SELECT * FROM flights")) == 2


def test_a_file_holding_two_boots_is_two_flights_with_their_own_dates(small_dir, tmp_path):
    # two flights of one vehicle on two days, their bytes one after the other: the time since boot restarts
    first, second = sorted(small_dir.glob("sn1001/*.bin"))[:2]
    both = tmp_path / "sn1001" / "two-boots.bin"
    both.parent.mkdir()
    both.write_bytes(first.read_bytes() + second.read_bytes())
    r = review_log(both)
    assert not r.failed, r.tables["failures"]
    assert [f["boot"] for f in r.tables["flights"]] == [1, 2]
    singles = [review_log(p).tables["flights"][0] for p in (first, second)]
    for f, one in zip(r.tables["flights"], singles):
        assert f["date"] == one["date"]
        assert abs((f["start_utc"] - one["start_utc"]).total_seconds()) < 0.01
        np.testing.assert_allclose(f["battery_res_ohm"], one["battery_res_ohm"], rtol=1e-9,
                                   err_msg="a boot's figures are those of the flight alone")
    assert [m["boot"] for m in r.tables["models"]] == [1, 2]
    assert {x["boot"] for x in r.tables["releases"]} == {1, 2}


# ----------------------------------------------------------------------------- plain Parquet, compaction
@pytest.fixture(scope="module")
def mixed_dataset(small_dir, tmp_path_factory) -> Path:
    """Two fleet flights, a flight without GPS time (a bundled sample, its file dated 2026-05-04) and a
    garbage log (a failures row with no date)."""
    import os

    from conftest import sample_log_paths

    logs = tmp_path_factory.mktemp("mixed-logs")
    for p in sorted(small_dir.glob("sn1001/*.bin"))[:2]:
        shutil.copy(p, logs / p.name)
    no_gps = logs / "hangar" / "no-gps.bin"
    no_gps.parent.mkdir()
    shutil.copy(sample_log_paths()[0], no_gps)
    os.utime(no_gps, (1_777_900_000, 1_777_900_000))  # 2026-05-04 13:06:40 UTC
    (logs / "garbage.bin").write_bytes(np.random.default_rng(5).integers(0, 256, 5_000, dtype=np.uint8).tobytes())
    ds = tmp_path_factory.mktemp("mixed") / "ds"
    result = ingest([logs], ds, scheduler="synchronous")
    assert (result.committed, result.failed) == (4, 1), result
    return ds


def _normal(schema) -> list:
    """Column names and types, large_string read as string (pandas' and polars' choice of offsets), and any
    time zone of a UTC-adjusted time stamp as UTC (Parquet stores only "adjusted to UTC"; DuckDB names its
    session's zone, Etc/UTC)."""
    import pyarrow as pa

    def norm(t):
        if pa.types.is_large_string(t):
            return pa.string()
        if pa.types.is_timestamp(t) and t.tz:
            return pa.timestamp(t.unit, tz="UTC")
        if pa.types.is_large_list(t) or pa.types.is_list(t):
            return pa.list_(norm(t.value_type))
        return t
    return [(f.name, norm(f.type)) for f in schema]


def _readers(folder: Path) -> dict:
    """The table read by four readers, none of them logtool, with no option but pandas' types (Arrow tables).

    pandas turns an int64 column with nulls into float64 by default (NumPy has no integer null);
    ``dtype_backend="pyarrow"`` keeps the file's types.
    """
    import duckdb
    import polars as pl
    import pyarrow as pa
    import pyarrow.parquet as pq

    glob = str(folder / "**" / "*.parquet")
    return {"pyarrow": pq.read_table(folder), "pandas": pa.Table.from_pandas(
                pd.read_parquet(folder, dtype_backend="pyarrow"), preserve_index=False),
            "polars": pl.read_parquet(glob).to_arrow(),
            "duckdb": duckdb.sql(f"SELECT * FROM read_parquet('{glob}')").to_arrow_table()}


@pytest.mark.parametrize("table", TABLES)
def test_any_parquet_reader_gets_the_same_rows_and_types(table, mixed_dataset, small_dataset):
    import pyarrow.parquet as pq

    from logtool.fleet.dataset import arrow_schema

    for ds in (mixed_dataset, small_dataset):  # small_dataset has no failures: an empty table
        got = _readers(ds / table)
        want = _normal(arrow_schema(table))
        for reader, t in got.items():
            assert _normal(t.schema) == want, (reader, table)
        keys = [n for n, _ in want if n in ("log_hash", "boot", "t_s", "signal", "release_index")]
        rows = {r: sorted(map(repr, t.select(keys + ["date"]).to_pylist())) for r, t in got.items()}
        assert len(set(map(tuple, rows.values()))) == 1, (table, {r: len(v) for r, v in rows.items()})
    field = pq.read_schema(mixed_dataset / "releases" / "schema.parquet").field("iae_m_s")
    assert field.metadata == {b"description": b"IAE, integral of |e| dt", b"unit": b"m s"}


def test_an_unknown_date_is_a_typed_null_and_a_flight_without_gps_has_its_file_date(mixed_dataset):
    import datetime as dt

    import pyarrow.parquet as pq

    flights = pq.read_table(mixed_dataset / "flights").to_pylist()
    no_gps = [f for f in flights if f["log_name"] == "no-gps.bin"]
    assert [(f["start_utc_source"], f["date"], f["vehicle"]) for f in no_gps] == [
        ("file_mtime", dt.date(2026, 5, 4), "hangar")]
    fails = pq.read_table(mixed_dataset / "failures")
    assert str(fails.schema.field("date").type) == "date32[day]" and fails["date"].to_pylist() == [None]
    assert not list(mixed_dataset.rglob("*unknown*")), "no folder or file holds a date as text"


def _files(ds: Path) -> int:
    return sum(1 for t in TABLES for _ in (ds / t).rglob("*.parquet"))


def test_fleet_compact_keeps_every_row_in_fewer_files(small_dataset, tmp_path):
    ds = tmp_path / "compacted"
    shutil.copytree(small_dataset, ds)
    before = fleet_rows(ds)
    n = _files(ds)
    r = runner.invoke(app, ["fleet", "compact", str(ds), "--json"])
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert fleet_rows(ds) == before
    assert doc["files_after"] < doc["files_before"] and _files(ds) < n
    assert doc["bytes_after"] < doc["bytes_before"], doc
    # one file per table, vehicle and month (the fleet's days are in one month), and one manifest
    assert all(len(list(folder.glob("*.parquet"))) == 1 for t in TABLES for folder in (ds / t).glob("*/*"))
    assert len(list((ds / "_committed").glob("*.parquet"))) == 1
    again = runner.invoke(app, ["fleet", "compact", str(ds)])
    assert again.exit_code == 0 and "0 folders merged" in again.stdout and fleet_rows(ds) == before


def test_a_compaction_killed_after_its_commit_point_is_finished_by_the_next_run(small_dataset, tmp_path):
    from logtool.fleet.compact import compact

    ds = tmp_path / "half-compacted"
    shutil.copytree(small_dataset, ds)
    before = fleet_rows(ds)
    calls = []
    real = Dataset.recover_plan

    def dies_once(self, work):  # the merged file renamed into place, the old files not yet deleted
        calls.append(work)
        if len(calls) == 1:
            raise KeyboardInterrupt
        real(self, work)
    Dataset.recover_plan = dies_once
    try:
        with pytest.raises(KeyboardInterrupt):
            compact(ds)
    finally:
        Dataset.recover_plan = real
    assert any(p.name.startswith("compact-") for p in (ds / "_staging").iterdir())
    compact(ds)  # finishes the plan (deletes the replaced files), then compacts the rest
    assert fleet_rows(ds) == before and not any((ds / "_staging").iterdir())


# ----------------------------------------------------------------------------- one row, one new metric
def _max_altitude(d):
    """The test's metric: the highest CTUN.Alt in the air."""
    from logtool.fleet.metrics import airborne_mask

    c = d.log["CTUN"]
    m = airborne_mask(c["t"].to_numpy(float), d.airborne)
    return float(c["Alt"].to_numpy(float)[m].max()) if m.any() else None


@pytest.mark.long  # a fleet ingested and reported with one more metric (about 30 s)
def test_a_new_fleet_metric_is_one_row(fleet_dir, tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from logtool.fleet import docs, metrics, trends
    from logtool.fleet.query import connect
    from logtool.io import read_log
    from logtool.report.fleet import build_fleet_report

    row = metrics.FleetMetric("max_altitude_m", "flights", _max_altitude, "m", 0.25, "highest CTUN.Alt in the air",
                              label="highest altitude")
    monkeypatch.setattr(metrics, "FLEET_METRICS", metrics.FLEET_METRICS + (row,))
    logs = sorted(fleet_dir.glob("sn1001/*.bin"))[:2]
    ingest(logs, tmp_path / "ds", scheduler="synchronous")
    got = pq.read_table(tmp_path / "ds" / "flights")
    assert got.schema.field("max_altitude_m").metadata[b"unit"] == b"m"
    log = read_log(logs[0])
    try:  # the value is the highest altitude of the hover (the simulated flights hover near 2 m)
        want = float(log["CTUN"]["Alt"].max())
    finally:
        log.close()
    first = [r for r in got.to_pylist() if r["log_name"] == logs[0].name][0]
    np.testing.assert_allclose(first["max_altitude_m"], want, atol=0.05, err_msg="max CTUN.Alt of the flight")
    con = connect(tmp_path / "ds")
    try:
        assert len(trends.trend_frames(con)["max_altitude_m"]) == 2
    finally:
        con.close()
    assert "| `max_altitude_m` | double | m | highest CTUN.Alt in the air |" in docs.render()
    build_fleet_report(tmp_path / "ds", tmp_path / "report")
    assert (tmp_path / "report" / "figures" / "trend_max_altitude_m.png").is_file()
    assert "flights.max_altitude_m" in (tmp_path / "report" / "index.html").read_text()


# ----------------------------------------------------------------------------- progress and --json
def test_fleet_ingest_shows_its_progress_and_prints_json(small_dir, tmp_path, monkeypatch):
    import logtool.cli.fleet as cli_fleet

    monkeypatch.setattr(cli_fleet, "stderr_is_terminal", lambda: True)
    logs = sorted(small_dir.glob("sn1002/*.bin"))[:2]
    r = runner.invoke(app, ["fleet", "ingest", *map(str, logs), "--out", str(tmp_path / "ds"),
                            "--scheduler", "synchronous", "--batch", "1", "--json"])
    assert r.exit_code == 0, r.stderr
    assert "fleet ingest" in r.stderr and "2/2" in r.stderr and "logs/s" in r.stderr, r.stderr
    doc = json.loads(r.stdout)
    assert (doc["committed"], doc["batches"]) == (2, 2)
    assert doc["wall_s"] >= doc["review_s"] > 0 and doc["commit_s"] > 0
