"""``fleet query`` is locked down by default (issue 21): the dataset's files only, no writes, no extensions."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.fleet.ingest import ingest

SAMPLE = Path(__file__).resolve().parent.parent / "sample_logs" / "pid_300g_s1.bin"

runner = CliRunner()


@pytest.fixture(scope="module")
def ingested(tmp_path_factory) -> Path:
    """A dataset of one committed log (a sample flight, renamed one.bin, of vehicle v1), ingested in this
    process once for the module (a review is about 1 s)."""
    logs = tmp_path_factory.mktemp("logs")  # beside, not in, the folder the probes check
    shutil.copyfile(SAMPLE, logs / "one.bin")
    ds = tmp_path_factory.mktemp("ingested") / "fleet.ds"
    ingest([logs / "one.bin"], ds, scheduler="synchronous", vehicle="v1")
    return ds


@pytest.fixture
def dataset(ingested, tmp_path):
    """A copy of :func:`ingested` of the test's own, alone in its folder (a dataset is a folder: it moves)."""
    shutil.copytree(ingested, tmp_path / "fleet.ds", symlinks=True)
    return tmp_path / "fleet.ds"


def _query(ds, sql, *extra):
    return runner.invoke(app, ["fleet", "query", str(ds), sql, "--format", "json", *extra])


def _refused(r, *words):
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.exit_code == 1, (r.exit_code, r.stdout, r.stderr)
    assert len(lines) == 1 and lines[0].startswith("logtool: error: query refused"), r.stderr
    assert "--unsafe" in lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_locked_query_still_reads_the_datasets_views(dataset):
    r = _query(dataset, "SELECT vehicle, log_name FROM flights")
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout) == [{"vehicle": "v1", "log_name": "one.bin"}]
    r = _query(dataset, "WITH x AS (SELECT count(*) AS n FROM committed) SELECT n FROM x")
    assert r.exit_code == 0 and json.loads(r.stdout) == [{"n": 1}], r.stderr


def test_reading_etc_passwd_is_refused_without_unsafe(dataset):
    _refused(_query(dataset, "SELECT * FROM read_csv_auto('/etc/passwd')"), "/etc/passwd")
    # a path that climbs out of the dataset's folder is outside it too
    _refused(_query(dataset, f"SELECT * FROM read_csv_auto('{dataset}/../../../../etc/passwd')"))


def test_copy_to_is_refused_without_unsafe(dataset, tmp_path):
    for target in (tmp_path / "stolen.csv", dataset / "flights" / "x.csv"):
        _refused(_query(dataset, f"COPY (SELECT * FROM flights) TO '{target}'"), "COPY")
        assert not target.exists()
    # hidden behind a harmless first statement
    _refused(_query(dataset, f"SELECT 1; COPY (SELECT 1) TO '{tmp_path / 'two.csv'}'"), "COPY")
    assert not (tmp_path / "two.csv").exists()


@pytest.mark.parametrize("sql, kind", [("ATTACH '{tmp}/x.db' AS x", "ATTACH"), ("INSTALL httpfs", "INSTALL"),
                                       ("LOAD httpfs", "LOAD"), ("EXPORT DATABASE '{tmp}/exp'", "EXPORT"),
                                       ("SET enable_external_access = true", "SET"),
                                       ("CREATE TABLE t AS SELECT 1", "CREATE")])
def test_statements_that_write_or_reconfigure_are_refused(dataset, tmp_path, sql, kind):
    _refused(_query(dataset, sql.format(tmp=tmp_path)), kind)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fleet.ds"]


def test_files_reached_from_a_select_are_refused(dataset, tmp_path):
    """glob() and read_text() inside a SELECT go through the same file-system check."""
    _refused(_query(dataset, "SELECT * FROM glob('/etc/*')"))
    _refused(_query(dataset, "SELECT * FROM read_text('/etc/hostname')"))


def test_extension_autoinstall_is_off_without_unsafe(dataset):
    """The review found DuckDB's automatic extension install on: off (and autoload), the setting locked."""
    sql = ("SELECT current_setting('autoinstall_known_extensions') AS install, "
           "current_setting('autoload_known_extensions') AS load, "
           "current_setting('enable_external_access') AS external")
    r = _query(dataset, sql)
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout) == [{"install": False, "load": False, "external": False}]
    _refused(_query(dataset, "SET autoinstall_known_extensions = true"), "SET")


def test_unsafe_gives_the_full_duckdb(dataset, tmp_path):
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    r = _query(dataset, f"SELECT * FROM read_csv_auto('{other}')", "--unsafe")
    assert r.exit_code == 0 and json.loads(r.stdout) == [{"a": 1, "b": 2}], r.stderr
    out = tmp_path / "copy.csv"
    r = runner.invoke(app, ["fleet", "query", str(dataset), f"COPY (SELECT log_name FROM flights) TO '{out}'",
                            "--unsafe"])
    assert r.exit_code == 0, r.stderr
    assert out.read_text().splitlines() == ["log_name", "one.bin"]
