"""The fleet dataset kept safe (issue 21, parts 4 and 6): the writer lock, failures always keyed and retried,
damaged, foreign and deleted Parquet files found by ``fleet check`` and never a crash, vehicle names kept as
given, dataset paths taken literally; Dask's errors as logtool's (a failures row and one stderr line).

The logs are a small simulated fleet (:mod:`logtool.sim.fleet`); each expected value is what the dataset held
before the damage (the reference is the same dataset, undamaged).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.fleet.check import QUARANTINE, scan
from logtool.fleet.repair import check
from logtool.fleet.dataset import Dataset, folder_text, folder_value
from logtool.fleet.ingest import ingest
from logtool.fleet.lock import LOCK_NAME
from logtool.fleet.query import read_table
from logtool.fleet.review import review_log
from logtool.sim.fleet import FleetConfig, write_fleet

from conftest import fleet_rows

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fleet_logs(tmp_path_factory) -> list[Path]:
    out = tmp_path_factory.mktemp("fleet")
    write_fleet(FleetConfig(vehicles=3, days=2, flights_per_day=1, seed=5), out, jobs=2)
    logs = sorted(out.rglob("*.bin"))
    assert len(logs) == 6
    return logs


@pytest.fixture(scope="module")
def reference(fleet_logs, tmp_path_factory) -> Path:
    ds = tmp_path_factory.mktemp("ref") / "ds"
    r = ingest(fleet_logs[:4], ds, scheduler="synchronous")
    assert (r.committed, r.failed) == (4, 0)
    return ds




def _copy(reference: Path, tmp_path: Path) -> Path:
    ds = tmp_path / "ds"
    shutil.copytree(reference, ds)
    return ds


# ----------------------------------------------------------------------------- the lock

_HOLDER = """
import sys, time
from pathlib import Path
from logtool.fleet.ingest import ingest
from logtool.fleet.review import review_log
started, go = Path(sys.argv[2]), Path(sys.argv[3])
def review(path, vehicle=None):
    started.write_text("in")
    while not go.exists():
        time.sleep(0.05)
    return review_log(path, vehicle)
r = ingest(sys.argv[4:], sys.argv[1], scheduler="synchronous", review=review)
print(r.committed)
"""


def _spawn(args: list[str], **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the first ingest never started reviewing"
        time.sleep(0.05)


@pytest.mark.long  # two ingests at once (about 20 s); the lock's own tests are its fast form
def test_two_concurrent_ingests_the_second_refuses_naming_the_first(fleet_logs, tmp_path):
    ds, started, go = tmp_path / "ds", tmp_path / "started", tmp_path / "go"
    logs = [str(p) for p in fleet_logs[:2]]
    first = _spawn(["-c", _HOLDER, str(ds), str(started), str(go), *logs])
    try:
        _wait_for(started, first)
        second = _spawn(["-m", "logtool", "fleet", "ingest", *logs, "--out", str(ds), "--scheduler", "synchronous"])
        out, err = second.communicate(timeout=120)
        assert second.returncode == 1, (out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert f"pid {first.pid} on host {socket.gethostname()}" in lines[0] and "fleet ingest" in lines[0]
        # --wait: the second waits for the first and then finds everything committed
        waiting = _spawn(["-m", "logtool", "fleet", "ingest", *logs, "--out", str(ds), "--scheduler", "synchronous",
                          "--wait", "--json"])
        time.sleep(1.0)
        assert waiting.poll() is None, waiting.communicate()
        go.write_text("go")
        out1, err1 = first.communicate(timeout=300)
        assert first.returncode == 0 and out1.strip() == "2", (out1, err1)
        out2, err2 = waiting.communicate(timeout=300)
        assert waiting.returncode == 0, err2
        doc = json.loads(out2)
        assert (doc["committed"], doc["skipped"]) == (0, 2), doc
    finally:
        go.write_text("go")
        for p in (first,):
            if p.poll() is None:
                p.kill()
                p.wait()
    assert not (ds / LOCK_NAME).exists()
    assert len(read_table(ds, "SELECT * FROM flights")) == 2


def test_a_stale_lock_of_a_dead_process_is_taken_over_with_a_warning(reference, fleet_logs, tmp_path):
    ds = _copy(reference, tmp_path)  # logs 0-3; the ingest below adds log 4
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (ds / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(), "command": "fleet ingest",
                                            "started_utc": "2026-01-01T00:00:00+00:00"}))
    r = runner.invoke(app, ["fleet", "ingest", str(fleet_logs[4]), "--out", str(ds), "--scheduler", "synchronous"])
    assert r.exit_code == 0, r.output
    assert f"taking over the lock of a run that is gone (pid {dead.pid}" in r.stderr
    assert not (ds / LOCK_NAME).exists()
    # a lock of another host is never taken over
    (ds / LOCK_NAME).write_text(json.dumps({"pid": 1, "host": "elsewhere.example", "command": "fleet compact"}))
    r = runner.invoke(app, ["fleet", "compact", str(ds)])
    assert r.exit_code == 1 and "in use by pid 1 on host elsewhere.example (fleet compact" in r.stderr, r.output


# ----------------------------------------------------------------------------- failures keyed, retried

def test_a_path_keyed_failure_is_keyed_visible_and_retried(fleet_logs, tmp_path):
    ds, logs = tmp_path / "ds", tmp_path / "sn7001"
    logs.mkdir()
    fifo = logs / "pipe.bin"
    os.mkfifo(fifo)
    r = ingest([fifo, fleet_logs[0]], ds, scheduler="synchronous")  # a FIFO would block a read: never read
    assert (r.committed, r.failed) == (2, 1), r
    fails = read_table(ds, "SELECT log_hash, log_path, reason FROM failures")
    assert len(fails) == 1 and fails["log_hash"][0].startswith("path-") and "not a regular file" in fails["reason"][0]
    committed = read_table(ds, "SELECT log_hash, status FROM committed WHERE status = 'failed'")
    assert committed["log_hash"].tolist() == fails["log_hash"].tolist()
    # the next run reviews it again: still failing, one row, not two
    again = ingest([fifo, fleet_logs[0]], ds, scheduler="synchronous")
    assert (again.committed, again.failed, again.skipped) == (0, 1, 1), again
    assert len(read_table(ds, "SELECT * FROM failures")) == 1
    # the file is readable now: reviewed, and its failure is gone
    fifo.unlink()
    shutil.copy(fleet_logs[1], fifo)
    fixed = ingest([fifo, fleet_logs[0]], ds, scheduler="synchronous")
    assert (fixed.committed, fixed.failed) == (1, 0), fixed
    assert len(read_table(ds, "SELECT * FROM failures")) == 0
    assert sorted(read_table(ds, "SELECT log_name FROM flights")["log_name"]) == sorted(["pipe.bin",
                                                                                        fleet_logs[0].name])
    assert read_table(ds, "SELECT count(*) AS n FROM committed WHERE log_hash LIKE 'path-%'")["n"][0] == 0
    # a failure whose path then holds a copy of a committed log: a duplicate, and its failure is gone too
    other = logs / "other.bin"
    os.mkfifo(other)
    assert ingest([other], ds, scheduler="synchronous").failed == 1
    other.unlink()
    shutil.copy(fleet_logs[0], other)
    dup = ingest([other], ds, scheduler="synchronous")
    assert (dup.committed, dup.duplicates, dup.failed) == (0, 1, 0), dup
    assert len(read_table(ds, "SELECT * FROM failures")) == 0


def review_raising(path, vehicle=None):
    """A review that raises (an exception escaping a task: Dask would print its 'Compute Failed' traceback)."""
    raise RuntimeError("boom\nsecond line of the message")


def review_killing_worker(path, vehicle=None):
    """A review whose worker dies (no exception, no clean-up)."""
    os._exit(17)


@pytest.mark.long  # a Dask cluster whose task fails (about 25 s)
def test_a_failed_task_is_a_failures_row_and_one_stderr_line(fleet_logs, tmp_path, capfd):
    import dask

    sys.path.insert(0, str(Path(__file__).parent))  # the workers import this module's reviews
    ds = tmp_path / "ds"
    r = ingest(fleet_logs[:1], ds, workers=1, review=review_raising)
    assert (r.committed, r.failed, r.lost_tasks) == (1, 1, 0), r
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.warns(UserWarning) as caught:
            lost = ingest(fleet_logs[1:2], ds, workers=1, review=review_killing_worker)
    assert (lost.committed, lost.failed, lost.lost_tasks) == (1, 1, 1), lost
    said = [str(w.message) for w in caught if "review task" in str(w.message)]
    assert len(said) == 1 and "KilledWorker" in said[0] and "\n" not in said[0], said
    err = capfd.readouterr().err
    assert "Compute Failed" not in err and "Traceback" not in err, err
    fails = read_table(ds, "SELECT log_hash, reason FROM failures ORDER BY reason")
    assert len(fails) == 2 and all(h.startswith("path-") for h in fails["log_hash"])
    assert "RuntimeError: boom second line" in fails["reason"][1] and "KilledWorker" in fails["reason"][0]
    # both are retried by the next run, which reviews them
    fixed = ingest(fleet_logs[:2], ds, scheduler="synchronous")
    assert (fixed.committed, fixed.failed) == (2, 0), fixed
    assert len(read_table(ds, "SELECT * FROM failures")) == 0 and len(read_table(ds, "SELECT * FROM flights")) == 2


# ----------------------------------------------------------------------------- damaged, foreign, deleted files

def _a_flights_file(ds: Path) -> Path:
    return Dataset(ds).data_files("flights")[0]


@pytest.mark.long  # ingests, damages and re-ingests a dataset on a Dask cluster (about 30 s)
def test_a_truncated_parquet_file_then_fleet_check(reference, tmp_path):
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    victim = _a_flights_file(ds)
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    q = runner.invoke(app, ["fleet", "query", str(ds), "SELECT count(*) AS n FROM flights", "--json"])
    assert q.exit_code == 0, q.output
    assert json.loads(q.stdout)[0]["n"] < len(want["flights"]) and "not a readable Parquet file" in q.stderr
    rep = runner.invoke(app, ["fleet", "report", str(ds), "--out", str(tmp_path / "rep")])
    assert rep.exit_code == 0, rep.output
    c = runner.invoke(app, ["fleet", "check", str(ds), "--json"])
    assert c.exit_code == 1
    doc = json.loads(c.stdout)
    assert [d["file"] for d in doc["damaged"]] == [victim.relative_to(ds).as_posix()] and doc["missing"]
    fixed = runner.invoke(app, ["fleet", "check", str(ds), "--repair"])
    assert fixed.exit_code == 0, fixed.output
    assert (ds / QUARANTINE / victim.relative_to(ds)).is_file()
    assert fleet_rows(ds) == want
    assert scan(Dataset(ds)).clean


def test_ingest_into_a_damaged_dataset_heals_it(reference, fleet_logs, tmp_path):
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    victim = _a_flights_file(ds)
    victim.write_bytes(b"PAR1 not parquet")
    r = runner.invoke(app, ["fleet", "ingest", *map(str, fleet_logs[:4]), "--out", str(ds),
                            "--scheduler", "synchronous"])
    assert r.exit_code == 0, r.output
    assert "moved to _quarantine/" in r.stderr
    assert fleet_rows(ds) == want


def test_a_deleted_parquet_file_then_fleet_check(reference, tmp_path):
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    victim = _a_flights_file(ds)
    victim.unlink()
    n = read_table(ds, "SELECT count(*) AS n FROM flights")["n"][0]
    assert n < len(want["flights"])
    found = check(ds)
    assert not found.damaged and found.missing
    r = runner.invoke(app, ["fleet", "check", str(ds)])
    assert r.exit_code == 1 and "missing: " in r.stdout
    repaired = check(ds, repair=True)
    assert repaired.reingested == len(found.missing) and not repaired.gone
    assert fleet_rows(ds) == want and check(ds).clean


def test_a_deleted_parquet_file_is_restored_by_the_next_ingest(reference, fleet_logs, tmp_path):
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    _a_flights_file(ds).unlink()
    r = ingest(fleet_logs[:4], ds, scheduler="synchronous")
    assert r.committed >= 1
    assert fleet_rows(ds) == want


@pytest.mark.parametrize("table", ["events", "releases"])
def test_a_deleted_events_or_releases_fragment_then_fleet_check(table, reference, tmp_path):
    """The manifest's row counts are the truth: a deleted events or releases fragment is found, a query warns,
    --repair reviews its logs again."""
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    victim = Dataset(ds).data_files(table)[0]
    lost_keys = set(pq.read_table(victim, columns=["log_hash"])["log_hash"].to_pylist())
    victim.unlink()
    found = check(ds)
    assert not found.damaged and {m["log_hash"] for m in found.missing} == lost_keys
    assert all(m["lost"].startswith(f"{table}: 0 of ") for m in found.missing), found.missing
    r = runner.invoke(app, ["fleet", "check", str(ds)])
    assert r.exit_code == 1 and f"{table}: 0 of " in r.stdout, r.output
    q = runner.invoke(app, ["fleet", "query", str(ds), f"SELECT count(*) AS n FROM {table}", "--json"])
    assert q.exit_code == 0 and "have lost their rows" in q.stderr, q.output
    assert json.loads(q.stdout)[0]["n"] < len(want[table])
    repaired = check(ds, repair=True)
    assert repaired.reingested == len(lost_keys) and not repaired.gone
    assert fleet_rows(ds) == want and check(ds).clean


def test_a_damaged_releases_fragment_then_fleet_check(reference, tmp_path):
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    victim = Dataset(ds).data_files("releases")[0]
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 3])
    found = check(ds)
    assert [d["file"] for d in found.damaged] == [victim.relative_to(ds).as_posix()]
    assert found.missing and all(m["lost"].startswith("releases: 0 of ") for m in found.missing)
    check(ds, repair=True)
    assert fleet_rows(ds) == want and check(ds).clean
    assert (ds / QUARANTINE / victim.relative_to(ds)).is_file()


def test_the_manifest_counts_each_logs_rows_per_table(reference):
    from logtool.fleet.dataset import ROW_COUNTS

    for table, col in ROW_COUNTS.items():
        got = read_table(reference, f"SELECT c.log_hash, c.{col} AS want, count(t.log_hash) AS have FROM committed c "
                                    f"LEFT JOIN {table} t USING (log_hash) GROUP BY ALL")
        assert (got["want"] == got["have"]).all() and len(got) == 4, (table, got)
    assert read_table(reference, "SELECT sum(n_releases_rows) AS n FROM committed")["n"][0] > 0


def test_a_manifest_without_row_counts_is_checked_by_the_required_tables(reference, tmp_path):
    """A dataset committed before the counts: its manifests have no n_<table>_rows columns; still read and
    checked (a log without flights rows is missing)."""
    from logtool.fleet.dataset import ROW_COUNTS

    ds = _copy(reference, tmp_path)
    for f in Dataset(ds).manifests():
        t = pq.read_table(f)
        pq.write_table(t.drop_columns(list(ROW_COUNTS.values())), f)
    assert check(ds).clean
    assert read_table(ds, "SELECT count(n_events_rows) AS n FROM committed")["n"][0] == 0
    _a_flights_file(ds).unlink()
    found = check(ds)
    assert found.missing and all(m["lost"] == "no flights or models rows" for m in found.missing), found.missing


def test_a_foreign_parquet_file_is_left_out_and_quarantined(reference, fleet_logs, tmp_path):
    want = fleet_rows(reference)
    other = tmp_path / "other"
    ingest(fleet_logs[4:], other, scheduler="synchronous")
    ds = _copy(reference, tmp_path)
    stray = _a_flights_file(other)
    vehicle_month = _a_flights_file(ds).parent
    shutil.copy(stray, vehicle_month / stray.name)  # rows no manifest of this dataset committed
    wrong = pq.read_table(Dataset(ds).data_files("releases")[0])
    pq.write_table(wrong, vehicle_month / "wrong-schema.parquet")  # a releases file among the flights
    assert len(read_table(ds, "SELECT * FROM flights")) == len(want["flights"])
    found = check(ds)
    reasons = {Path(d["file"]).name: d["reason"] for d in found.damaged}
    assert "foreign" in reasons[stray.name] and "is not one of the table's" in reasons["wrong-schema.parquet"]
    check(ds, repair=True)
    assert fleet_rows(ds) == want and check(ds).clean
    assert (ds / QUARANTINE / vehicle_month.relative_to(ds) / "wrong-schema.parquet").is_file()


def test_a_copy_of_a_fragment_beside_it_is_left_out_and_quarantined(reference, tmp_path):
    """``cp x.parquet 'x copy.parquet'``: its rows are committed and in the right folder, but beyond the
    manifest's count; the copy (not named by its content) is left out, never counted twice."""
    want = fleet_rows(reference)
    ds = _copy(reference, tmp_path)
    original = Dataset(ds).data_files("events")[0]
    shutil.copy(original, original.with_name("x copy.parquet"))
    found = check(ds)
    assert [(d["file"], d["reason"][:7]) for d in found.damaged] == [
        (original.with_name("x copy.parquet").relative_to(ds).as_posix(), "a copy:")] and not found.missing
    assert len(read_table(ds, "SELECT * FROM events")) == len(want["events"])
    check(ds, repair=True)
    assert fleet_rows(ds) == want and check(ds).clean and original.is_file()


def test_a_damaged_manifest_and_schema_file_never_crash(reference, tmp_path):
    ds = _copy(reference, tmp_path)
    (ds / "flights" / "schema.parquet").write_bytes(b"")
    Dataset(ds).manifests()[0].write_bytes(b"garbage")
    q = runner.invoke(app, ["fleet", "query", str(ds), "SELECT count(*) AS n FROM flights", "--json"])
    assert q.exit_code == 0, q.output
    c = runner.invoke(app, ["fleet", "compact", str(ds)])
    assert c.exit_code == 0, c.output
    assert check(ds).clean


# ----------------------------------------------------------------------------- names and paths

def test_symlinked_out_of_fleet_report_is_refused_and_leaves_no_litter(reference, tmp_path):
    """``fleet report --out link``: refused before the work, as ``report`` (tests/test_output_safety.py)."""
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    r = runner.invoke(app, ["fleet", "report", str(reference), "--out", str(link)])
    assert r.exit_code == 1 and "symbolic link" in r.stderr and str(link) in r.stderr, r.output
    assert link.is_symlink() and list(target.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == [
        "link", "target"]


def test_vehicle_names_are_kept_as_given_and_encoded_reversibly(fleet_logs, tmp_path):
    names = ["a/b", "a_b", "a b", "\u00e9quipe-\u65e5\u672c"]
    ds = tmp_path / "ds"
    for name, log in zip(names, fleet_logs):
        r = runner.invoke(app, ["fleet", "ingest", str(log), "--out", str(ds), "--scheduler", "synchronous",
                                "--vehicle", name])
        assert r.exit_code == 0, r.output
    got = read_table(ds, "SELECT vehicle FROM flights ORDER BY vehicle")["vehicle"].tolist()
    assert got == sorted(names)
    folders = sorted(p.name for p in (ds / "flights").iterdir() if p.is_dir())
    assert folders == sorted(["a%2Fb", "a_b", "a%20b", "%C3%A9quipe-%E6%97%A5%E6%9C%AC"])
    assert sorted(folder_text(f) for f in folders) == sorted(names)
    for tricky in ("", ".", "..", ".hidden", "~", "%41", "x" * 100):
        assert folder_text(folder_value(tricky)) == tricky and not folder_value(tricky).startswith(".")
    c = runner.invoke(app, ["fleet", "check", str(ds)])
    assert c.exit_code == 0 and "fleet check: clean" in c.stdout, c.output


@pytest.mark.parametrize("name", ["ds[1]", "ds*", "ds?"])
def test_a_dataset_path_with_glob_characters_reads_no_other(name, reference, fleet_logs, tmp_path):
    shutil.copytree(reference, tmp_path / "ds1")  # a dataset a glob of the name would match (4 logs)
    ingest(fleet_logs[2:3], tmp_path / name, scheduler="synchronous")
    flights = read_table(tmp_path / name, "SELECT log_name FROM flights")["log_name"].tolist()
    assert flights == [fleet_logs[2].name]
    assert len(read_table(tmp_path / name, "SELECT * FROM committed")) == 1
    assert read_table(tmp_path / name, "SELECT count(*) AS n FROM failures")["n"][0] == 0


def test_review_of_a_fifo_never_blocks(tmp_path):
    fifo = tmp_path / "f.bin"
    os.mkfifo(fifo)
    r = review_log(fifo)
    assert r.failed and r.log_hash.startswith("path-")
    assert pa.array([r.tables["failures"][0]["log_hash"]]).null_count == 0


def review_with_unwritable_rows(path, vehicle=None):
    """A review whose rows Arrow cannot write (a boot number that is text)."""
    from logtool.fleet.review import Review

    return Review("f" * 64, str(path), "v1", {"flights": [{"log_hash": "f" * 64, "vehicle": "v1", "date": None,
                                                          "boot": "first"}]})


def test_a_task_whose_rows_cannot_be_written_is_a_failures_row(fleet_logs, tmp_path):
    ds = tmp_path / "ds"
    r = ingest(fleet_logs[:1], ds, scheduler="synchronous", review=review_with_unwritable_rows)
    assert (r.committed, r.failed) == (1, 1), r
    fails = read_table(ds, "SELECT log_hash, reason FROM failures")
    assert fails["log_hash"][0].startswith("path-") and "review task lost: Arrow" in fails["reason"][0], fails
    assert len(read_table(ds, "SELECT * FROM flights")) == 0
