"""logtool report through the CLI: the command line and every bad input it must refuse."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from logtool._jsonio import write_json
from logtool.cli import app
from logtool.report import data as D

from test_report import make_results

# --------------------------------------------------------------------------- CLI and bad input
runner = CliRunner()


def _err(result) -> str:
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("logtool: error: ")
    assert "Traceback" not in result.stderr
    return lines[0]


def test_cli_report(tmp_path):
    res = make_results(tmp_path, n_per_group=1)
    r = runner.invoke(app, ["report", str(tmp_path), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "rep" / "index.html").exists()
    assert str(tmp_path / "rep" / "index.html") in r.stdout
    text = (tmp_path / "rep" / "index.html").read_text()
    assert f"logtool report {tmp_path} --out {tmp_path / 'rep'}" in text
    assert D.sha256_file(res) in text


def test_cli_no_input(tmp_path):
    r = runner.invoke(app, ["report", "--out", str(tmp_path / "rep")])
    assert r.exit_code == 1
    assert "no input files" in _err(r)
    assert not (tmp_path / "rep").exists()


def test_cli_other_schema_version(tmp_path):
    bad = tmp_path / "old.json"
    bad.write_text(json.dumps({"schema": "logtool.model", "schema_version": 0}))
    r = runner.invoke(app, ["report", str(bad), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 1
    assert "schema version 0" in _err(r)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"schema": "logtool.truth", "schema_version": 1}))
    r = runner.invoke(app, ["report", str(other), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 1
    assert "'logtool.truth'" in _err(r)
    assert not (tmp_path / "rep").exists()


def test_cli_results_without_flights(tmp_path):
    p = write_json(tmp_path / "results.json", {"records": [], "flights": [], "traces": []},
                   "logtool.results", 1)
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 1
    assert "no flights" in _err(r)


def test_cli_unwritable_output(tmp_path):
    res = make_results(tmp_path, n_per_group=1)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = runner.invoke(app, ["report", str(res), "--out", str(blocker / "rep")])
    assert r.exit_code == 1
    assert "cannot write" in _err(r)
    r = runner.invoke(app, ["report", str(res), "--out", str(blocker)])
    assert r.exit_code == 1
    assert "is a file" in _err(r)
    assert blocker.read_text() == "x"


def test_cli_missing_input(tmp_path):
    r = runner.invoke(app, ["report", str(tmp_path / "nope.json"), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 1
    assert "nope.json" in _err(r)


@pytest.mark.long  # three reports built (about 20 s)
def test_cli_folders_stand_for_their_files(tmp_path):
    from test_report import make_model

    (tmp_path / "eval").mkdir()
    make_results(tmp_path / "eval", n_per_group=1)
    (tmp_path / "models").mkdir()
    make_model(tmp_path / "models", "a.model.json")
    make_model(tmp_path / "models", "b.model.json")
    r = runner.invoke(app, ["report", str(tmp_path / "eval"), str(tmp_path / "models"),
                            "--out", str(tmp_path / "rep"), "--dpi", "40"])
    assert r.exit_code == 0, r.stderr
    text = (tmp_path / "rep" / "index.html").read_text()
    assert "Identified models (2)" in text and "1 results file" in text
    (tmp_path / "empty").mkdir()
    r = runner.invoke(app, ["report", str(tmp_path / "empty"), "--out", str(tmp_path / "rep2")])
    assert r.exit_code == 1
    assert "without results.json or *.model.json" in _err(r)


def test_cli_hand_edited_results_with_bad_lists(tmp_path):
    # a results file whose 'records' is not a list of objects: one line, exit 1 (not an internal error)
    p = write_json(tmp_path / "results.json",
                   {"records": "oops", "flights": [{"log": "x.bin"}], "traces": []}, "logtool.results", 1)
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 1, r.stderr
    assert "'records' is not a list of objects" in _err(r)
    assert not (tmp_path / "rep").exists()
