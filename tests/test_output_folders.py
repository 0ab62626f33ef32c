"""Output folders: nothing the user had in an --out folder is ever deleted or changed."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from logtool._jsonio import MARKER_NAME
from logtool.cli import app

import pytest

from conftest import SAMPLE_LOGS
from test_report import make_results

runner = CliRunner()


@pytest.fixture
def seed_log():
    return SAMPLE_LOGS / "pid_300g_s1.bin"


def _results(tmp_path):
    (tmp_path / "in").mkdir()
    return make_results(tmp_path / "in", n_per_group=1)


def _user_files(folder):
    """The user's own files: a note and a subfolder with a LaTeX file (the case that was lost)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "notes.txt").write_text("my notes\n")
    (folder / "paper").mkdir()
    (folder / "paper" / "main.tex").write_text("\\documentclass{article}\n")
    (folder / "index.html").write_text("<p>my own page</p>\n")


def _assert_user_files_intact(folder, *, index_kept=True):
    assert (folder / "notes.txt").read_text() == "my notes\n"
    assert (folder / "paper" / "main.tex").read_text() == "\\documentclass{article}\n"
    if index_kept:
        assert (folder / "index.html").read_text() == "<p>my own page</p>\n"


def test_report_refuses_a_folder_with_user_files_and_leaves_them(tmp_path):
    _results(tmp_path)
    out = tmp_path / "mine"
    _user_files(out)
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out)])
    assert r.exit_code == 1, r.stderr
    err = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("logtool: error: ") and "--overwrite" in err[0], r.stderr
    assert "notes.txt" in err[0]
    _assert_user_files_intact(out)
    assert sorted(p.name for p in out.iterdir()) == ["index.html", "notes.txt", "paper"]


@pytest.mark.long  # reports built twice (about 8 s); test_output_safety's overwrite cases are its fast form
def test_report_overwrite_writes_only_its_own_files(tmp_path):
    _results(tmp_path)
    out = tmp_path / "mine"
    _user_files(out)
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    # the report's index.html replaces the one of the same name; the rest is the user's, kept
    _assert_user_files_intact(out, index_kept=False)
    assert "logtool post-flight review" in (out / "index.html").read_text()
    assert list((out / "figures").glob("*.png"))
    marker = json.loads((out / MARKER_NAME).read_text())
    assert "notes.txt" not in marker["files"] and "index.html" in marker["files"]
    # a second run with --overwrite keeps the user's files again
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    _assert_user_files_intact(out, index_kept=False)


@pytest.mark.long  # reports built three times (about 8 s)
def test_report_replaces_its_own_folder_and_an_empty_one(tmp_path):
    _results(tmp_path)
    out = tmp_path / "rep"
    out.mkdir()  # empty: may be replaced
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    assert (out / MARKER_NAME).exists()
    (out / "figures" / "stale.png").write_bytes(b"")  # not listed in the marker: the user's
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out)])
    assert r.exit_code == 1 and "figures/stale.png" in r.stderr
    (out / "figures" / "stale.png").unlink()
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out)])
    assert r.exit_code == 0, r.stderr  # only what logtool wrote: replaced without --overwrite


def test_evaluate_and_identify_write_only_their_files(tmp_path, seed_log):
    """identify --each --out and evaluate --out --overwrite add their files and keep the user's."""
    out = tmp_path / "mine"
    _user_files(out)
    r = runner.invoke(app, ["identify", str(seed_log), "--each", "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    model = out / f"{seed_log.stem}.model.json"
    assert model.exists()
    _assert_user_files_intact(out)
    # evaluate refuses a folder of the user's, as report does; --overwrite writes into it and keeps the rest
    r = runner.invoke(app, ["evaluate", str(model), str(seed_log), "--out", str(out)])
    assert r.exit_code == 1 and "--overwrite" in r.stderr and "notes.txt" in r.stderr, r.stderr
    assert not (out / "results.json").exists()
    r = runner.invoke(app, ["evaluate", str(model), str(seed_log), "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    assert (out / "results.json").exists() and (out / "results.csv").exists()
    _assert_user_files_intact(out)


@pytest.mark.long  # every command run end to end (about 20 s)
def test_every_command_creates_a_missing_output_folder(tmp_path, seed_log):
    """identify (one model), identify --each, evaluate, report and simulate: all mkdir -p."""
    m = tmp_path / "a" / "b" / "m.json"
    r = runner.invoke(app, ["identify", str(seed_log), "--out", str(m)])
    assert r.exit_code == 0, r.stderr
    assert m.exists()
    r = runner.invoke(app, ["identify", str(seed_log), "--each", "--out", str(tmp_path / "c" / "d")])
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(app, ["evaluate", str(m), str(seed_log), "--out", str(tmp_path / "e" / "f")])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "e" / "f" / "results.json").exists()
    r = runner.invoke(app, ["report", str(tmp_path / "e" / "f"), "--out", str(tmp_path / "g" / "h")])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "g" / "h" / "index.html").exists()
    r = runner.invoke(app, ["simulate", "--out", str(tmp_path / "i" / "j" / "x.bin"), "--duration", "40", "--release-at", "20"])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "i" / "j" / "x.bin").exists()


def test_output_folder_that_is_a_file_is_one_line(tmp_path, seed_log):
    f = tmp_path / "file"
    f.write_text("mine\n")
    for args in (["identify", str(seed_log), "--out", str(f / "m.json")],
                 ["simulate", "--out", str(f / "x.bin")],
                 ["identify", str(seed_log), "--each", "--out", str(f)]):
        r = runner.invoke(app, args)
        assert r.exit_code == 1, (args, r.stderr)
        assert r.stderr.startswith("logtool: error: ") and "Traceback" not in r.stderr
    assert f.read_text() == "mine\n"
