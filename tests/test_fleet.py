"""logtool fleet: the simulated fleet, ingest on Dask, the dataset's guarantees, query, drift and report.

One small simulated fleet (3 vehicles x 6 days x 1 flight, 60-s flights) is
made once for the module; the fleet's truth (which vehicles degrade) comes
from :mod:`logtool.sim.fleet`.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.fleet.dataset import TABLES, Dataset
from logtool.fleet.ingest import ingest
from logtool.fleet.query import read_table
from logtool.fleet.review import review_log, vehicle_identity
from logtool.fleet.trends import METRIC_BY_NAME, drift_test
from logtool.gpstime import gps_week_ms, parse_utc, utc_from_gps
from logtool.sim.fleet import FleetConfig, plan_fleet, write_fleet

FLEET = FleetConfig(vehicles=3, days=6, flights_per_day=1, seed=7)
N_LOGS = 18
runner = CliRunner()


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fleet")
    write_fleet(FLEET, out, jobs=2)
    return out


@pytest.fixture(scope="module")
def serial_dataset(fleet_dir, tmp_path_factory) -> Path:
    ds = tmp_path_factory.mktemp("ds") / "serial"
    result = ingest([fleet_dir], ds, scheduler="synchronous")
    assert (result.found, result.committed, result.failed) == (N_LOGS, N_LOGS, 0), result
    return ds


def _rows(ds: Path) -> dict:
    """Every table's rows, sorted, as plain text (the dataset's content, whatever the file layout)."""
    out = {}
    for t in TABLES:
        df = read_table(ds, f"SELECT * FROM {t} ORDER BY ALL")
        out[t] = df.astype(str).values.tolist()
    return out


# ----------------------------------------------------------------------------- simulator
def test_gps_time_round_trip_and_reference_week():
    # GPS week 1930 began on Sunday 2017-01-01 00:00:00 UTC (GPS then ran 18 s ahead of UTC)
    week, ms = gps_week_ms(parse_utc("2017-01-01T00:00:00Z"))
    assert (week, ms) == (1930, 18_000)
    t = parse_utc("2026-11-02T08:31:07Z")
    assert utc_from_gps(*gps_week_ms(t)) == t


def test_fleet_logs_carry_identity_gps_time_and_maintenance_messages(fleet_dir):
    from logtool.io import read_log

    plan = plan_fleet(FLEET, fleet_dir)
    assert len(plan) == N_LOGS and all(Path(p.path).is_file() for p in plan)
    worn = [p for p in plan if p.vehicle == FLEET.worn_motor_vehicle][-1]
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
def test_local_cluster_rows_equal_serial_rows_and_a_second_ingest_adds_none(fleet_dir, serial_dataset, tmp_path):
    ds = tmp_path / "cluster"
    result = ingest([fleet_dir], ds, workers=2)
    assert result.workers == 2 and result.committed == N_LOGS
    rows = _rows(ds)
    assert rows == _rows(serial_dataset)
    assert len(rows["flights"]) == N_LOGS and len(rows["models"]) == N_LOGS
    # the same logs again (synchronous: nothing to schedule), and one under a new name: nothing added
    shutil.copy(next(fleet_dir.glob("sn1001/*.bin")), tmp_path / "renamed.bin")
    again = ingest([fleet_dir, tmp_path / "renamed.bin"], ds, scheduler="synchronous")
    assert (again.skipped, again.duplicates, again.committed) == (N_LOGS, 1, 0)
    assert _rows(ds) == rows


def test_a_run_killed_after_half_the_logs_resumes_to_the_same_dataset(fleet_dir, serial_dataset, tmp_path):
    ds = tmp_path / "resumed"
    # the ingest kills its own process (SIGKILL: no clean-up) once half the logs are committed
    script = textwrap.dedent(f"""
        import os, signal
        from logtool.fleet.ingest import ingest
        def progress(done, total):
            if done == {N_LOGS // 2}:
                os.kill(os.getpid(), signal.SIGKILL)
        ingest([{str(fleet_dir)!r}], {str(ds)!r}, scheduler="synchronous", progress=progress)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert len(Dataset(ds).committed()) == N_LOGS // 2
    # a log whose rows were renamed into place but whose marker was not: invisible, and redone
    done = sorted(Dataset(ds).committed())[0]
    (ds / "_committed" / f"{done}.parquet").unlink()
    assert len(read_table(ds, "SELECT * FROM flights")) == N_LOGS // 2 - 1
    result = ingest([fleet_dir], ds, scheduler="synchronous")
    assert result.committed == N_LOGS - (N_LOGS // 2 - 1)
    assert _rows(ds) == _rows(serial_dataset)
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


def test_a_corrupt_log_is_one_failures_row_and_the_run_goes_on(fleet_dir, tmp_path):
    logs = tmp_path / "sn2001"
    logs.mkdir()
    good = next(fleet_dir.glob("sn1003/*.bin"))
    shutil.copy(good, logs / "good.bin")
    rng = np.random.default_rng(3)
    (logs / "garbage.bin").write_bytes(rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    result = ingest([logs], tmp_path / "ds", scheduler="synchronous")
    assert (result.committed, result.failed) == (2, 1)
    fails = read_table(tmp_path / "ds", "SELECT * FROM failures")
    assert len(fails) == 1
    row = fails.iloc[0]
    assert row["log_path"].endswith("garbage.bin") and row["vehicle"] == "sn2001" and row["date"] == "unknown"
    assert "\n" not in row["reason"] and row["reason"], row["reason"]
    assert len(read_table(tmp_path / "ds", "SELECT * FROM flights")) == 1
    # run again: the failure is committed too, nothing added
    again = ingest([logs], tmp_path / "ds", scheduler="synchronous")
    assert again.committed == 0 and len(read_table(tmp_path / "ds", "SELECT * FROM failures")) == 1


def test_review_of_a_truncated_log_never_raises(fleet_dir, tmp_path):
    src = next(fleet_dir.glob("sn1001/*.bin")).read_bytes()
    cut = tmp_path / "cut.bin"
    cut.write_bytes(src[: len(src) // 3])
    r = review_log(cut)
    assert r.failed or r.tables["flights"], "a truncated log gives rows or one failures row"


def test_vehicle_identity_rule(tmp_path):
    p = tmp_path / "van-7" / "x.bin"
    assert vehicle_identity({"BRD_SERIAL_NUM": 4242.0, "SYSID_THISMAV": 3.0}, p) == "sn4242"
    assert vehicle_identity({"BRD_SERIAL_NUM": 0.0, "SYSID_THISMAV": 3.0}, p) == "sysid3"
    assert vehicle_identity({"SYSID_THISMAV": 1.0}, p) == "van-7"
    assert vehicle_identity({"BRD_SERIAL_NUM": 4242.0}, p, override="spare") == "spare"


# ----------------------------------------------------------------------------- query
def test_fleet_query_answers_a_group_by_over_vehicles(serial_dataset):
    sql = "SELECT vehicle, count(*) AS flights, avg(battery_res_ohm) AS res FROM flights GROUP BY vehicle ORDER BY vehicle"
    r = runner.invoke(app, ["fleet", "query", str(serial_dataset), sql, "--format", "json"])
    assert r.exit_code == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [x["vehicle"] for x in rows] == ["sn1001", "sn1002", "sn1003"]
    assert all(x["flights"] == 6 for x in rows)
    # the aging battery's mean resistance is above both healthy ones (it rises 2.5 times)
    res = {x["vehicle"]: x["res"] for x in rows}
    assert res["sn1003"] > 1.3 * max(res["sn1001"], res["sn1002"]), res
    r = runner.invoke(app, ["fleet", "query", str(serial_dataset), sql, "--format", "csv"])
    assert r.exit_code == 0 and r.stdout.splitlines()[0] == "vehicle,flights,res" and len(r.stdout.splitlines()) == 4
    r = runner.invoke(app, ["fleet", "query", str(serial_dataset), sql])
    assert r.exit_code == 0 and "sn1002" in r.stdout and "3 row(s)" in r.stdout


def test_views_are_named_after_the_tables(serial_dataset):
    for t in TABLES:
        r = runner.invoke(app, ["fleet", "query", str(serial_dataset), f"SELECT count(*) AS n FROM {t}",
                                "--format", "json"])
        assert r.exit_code == 0, (t, r.stderr)
    n = json.loads(runner.invoke(app, ["fleet", "query", str(serial_dataset),
                                       "SELECT count(*) AS n FROM releases", "--format", "json"]).stdout)[0]["n"]
    assert n == 2 * N_LOGS  # one release per flight, measured and filtered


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
])
def test_fleet_bad_input_is_one_error_line(args, message, serial_dataset, tmp_path, fleet_dir):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "sub").mkdir()
    (tmp_path / "nologs").mkdir()
    shutil.copy(next(fleet_dir.glob("sn1001/*.bin")), tmp_path / "sub" / "a.bin")
    args = [a.format(ds=serial_dataset, tmp=tmp_path) for a in args]
    r = runner.invoke(app, args)
    # an unknown fixed choice is a usage error (2), the rest user errors (1)
    assert r.exit_code == (2 if "--format" in args else 1), (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("logtool: error:") and message in lines[0], r.stderr


# ----------------------------------------------------------------------------- drift and report
def test_drift_test_flags_a_real_large_trend_only():
    rng = np.random.default_rng(0)
    days = np.arange(20.0)
    m = METRIC_BY_NAME["battery_res_ohm"]  # relative threshold 25 %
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
    assert 'src="data:image/png;base64,' in html and "http://" not in html.replace("http://www.w3.org", "")


@pytest.mark.parametrize("name, date", [("copter-3.6.4-auto-mission.bin", "2019-03-27"),
                                        ("copter-4.6.2-short.bin", "2025-09-02")])
def test_real_logs_are_reviewed_with_their_gps_date(name, date):
    from conftest import real_log

    # the first 3D-fix GPS row, read with pymavlink (GWk, GMS, minus 18 leap seconds): 2019-03-27 14:53:18.6
    # and 2025-09-02 12:58:54.2 UTC
    r = review_log(real_log(name))
    assert not r.failed, r.tables["failures"]
    (flight,) = r.tables["flights"]
    assert (flight["start_utc_source"], flight["date"]) == ("gps", date)
    assert len(r.tables["models"]) == 1  # a model, or the one-line reason identification refused the log


def test_docs_describe_every_column_of_every_table():
    from logtool.fleet.dataset import COLUMNS

    doc = (Path(__file__).resolve().parents[1] / "docs" / "fleet.md").read_text()
    for table, cols in COLUMNS.items():
        part = doc.split(f"### `{table}`")[1].split("###")[0]
        missing = [n for n, _, _ in cols if f"| `{n}` |" not in part]
        assert not missing, f"docs/fleet.md, table {table}: columns {missing} not described"


def test_ingest_on_an_existing_cluster_by_its_address(fleet_dir, dask_cluster, tmp_path):
    logs = sorted(fleet_dir.glob("sn1001/*.bin"))[:2]
    result = ingest(logs, tmp_path / "ds", scheduler=dask_cluster.scheduler_address)
    assert result.committed == 2 and result.scheduler == dask_cluster.scheduler_address
    assert len(read_table(tmp_path / "ds", "SELECT * FROM flights")) == 2


def test_a_file_holding_two_boots_is_two_flights_with_their_own_dates(fleet_dir, tmp_path):
    # two flights of one vehicle on two days, their bytes one after the other: the time since boot restarts
    first, second = sorted(fleet_dir.glob("sn1001/*.bin"))[:2]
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
