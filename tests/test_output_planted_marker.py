"""A planted marker never costs the user a file (issue 21, part 1), even one that records the file's true hash.

A ``.logtool-output.json`` anyone can write may list a user's own file (``notes.txt``, ``thesis.pdf``) with
its exact SHA-256.  logtool removes or replaces only files whose names its command writes into that kind of
folder (``logtool._jsonio.OUTPUT_KINDS``: ``index.html``, ``figures/*.png``, ``results.json``...) *and* whose
hash matches; anything else stays and is named.  Each way around that rule is a case here: ``..`` inside a
logtool name, case tricks, look-alike names, hard links, a listed name that is a folder, a user's folder of
a logtool name, and logtool writing a name its own table does not list.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings

import pytest
from typer.testing import CliRunner

from logtool._jsonio import MARKER_NAME, OUTPUT_KINDS, atomic_dir, check_output_dir
from logtool.cli import app
from logtool.errors import LogtoolWarning, OutputError

from test_output_safety import _evaluate, _one_error, _snapshot, _write_page
from test_report import make_results

runner = CliRunner()
THESIS = b"%PDF-1.7 my thesis, three years of work\n"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _plant_true(folder, files: dict, folders=()):
    """A marker recording the true SHA-256 of each of ``files`` (names -> the bytes on disk)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / MARKER_NAME).write_text(json.dumps({"schema": "logtool.output", "schema_version": 2,
                                                  "files": {n: _sha(b) for n, b in files.items()},
                                                  "folders": list(folders)}))


def _users_folder(tmp_path, files: dict):
    """A folder holding the user's ``files`` and a marker that lists each (and its folders) with its true hash."""
    out = tmp_path / "shared"
    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    _plant_true(out, files, folders=sorted({n.rsplit("/", 1)[0] for n in files if "/" in n}))
    return out


def _report_in(tmp_path):
    (tmp_path / "in").mkdir(exist_ok=True)
    make_results(tmp_path / "in", n_per_group=1)
    return str(tmp_path / "in")


def _caught_messages(caught) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, LogtoolWarning)]


# -- a user's file listed with its true hash ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["notes.txt", "thesis.pdf", "data/results.txt"])
def test_planted_marker_with_the_true_hash_of_a_users_file_refuses_without_overwrite(tmp_path, name):
    out = _users_folder(tmp_path, {name: THESIS})
    with pytest.raises(OutputError, match=name):
        check_output_dir(out, kind="report")
    with pytest.raises(OutputError, match="--overwrite"):
        with atomic_dir(out, kind="report") as tmp:
            _write_page(tmp)
    assert (out / name).read_bytes() == THESIS


@pytest.mark.parametrize("name", ["notes.txt", "thesis.pdf", "figures/notes.txt"])
def test_planted_marker_with_the_true_hash_of_a_users_file_keeps_it_under_overwrite(tmp_path, name):
    out = _users_folder(tmp_path, {name: THESIS})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with atomic_dir(out, overwrite=True, kind="report") as tmp:
            (tmp / "figures").mkdir()
            _write_page(tmp)
    assert (out / name).read_bytes() == THESIS
    assert (out / "index.html").is_file()
    assert any(name in m and "left as it is" in m for m in _caught_messages(caught)), _caught_messages(caught)


@pytest.mark.long  # a whole report through the CLI (about 10 s); the marker's own cases above are its fast form
def test_planted_marker_with_the_true_hash_of_thesis_pdf_in_the_report_cli(tmp_path):
    """``report`` and ``report --overwrite`` into a folder whose marker records thesis.pdf's own hash."""
    inp = _report_in(tmp_path)
    out = _users_folder(tmp_path, {"thesis.pdf": THESIS})
    line = _one_error(runner.invoke(app, ["report", inp, "--out", str(out)]))
    assert "thesis.pdf" in line and "--overwrite" in line
    r = runner.invoke(app, ["report", inp, "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    assert (out / "thesis.pdf").read_bytes() == THESIS
    assert "thesis.pdf" in r.stderr and "left as it is" in r.stderr
    # the second --overwrite run: the marker is logtool's now and does not list the thesis
    r = runner.invoke(app, ["report", inp, "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    assert (out / "thesis.pdf").read_bytes() == THESIS
    assert "thesis.pdf" not in json.loads((out / MARKER_NAME).read_text())["files"]


def test_planted_marker_with_the_true_hash_of_notes_txt_in_the_evaluate_cli(tmp_path):
    out = _users_folder(tmp_path, {"notes.txt": b"my notes\n", "index.html": b"<p>my page</p>"})
    line = _one_error(_evaluate(out))
    assert "notes.txt" in line and "--overwrite" in line
    r = _evaluate(out, "--overwrite")
    assert r.exit_code == 0, r.stderr
    assert (out / "notes.txt").read_bytes() == b"my notes\n"
    assert (out / "index.html").read_bytes() == b"<p>my page</p>"  # a report's name, not evaluate's
    assert (out / "results.json").is_file()


def test_planted_marker_listing_a_report_name_in_a_results_folder_proves_nothing(tmp_path):
    """Each kind of folder has its own names: a ``figures/a.png`` is not evaluate's."""
    out = _users_folder(tmp_path, {"figures/a.png": b"my drawing"})
    with pytest.raises(OutputError, match="figures/a.png"):
        check_output_dir(out, kind="results")
    check_output_dir(out, kind="report")  # as a report folder, the same file would be logtool's


# -- the ways around the names ------------------------------------------------------------------------------


@pytest.mark.parametrize("listed", ["figures/../notes.txt", "figures/./notes.txt", "./notes.txt", "figures//x.png",
                                    "figures/", "/notes.txt", "figures\\..\\notes.txt"])
def test_planted_marker_listing_dotdot_inside_a_logtool_folder_never_removes(tmp_path, listed):
    out = tmp_path / "shared"
    (out / "figures").mkdir(parents=True)
    (out / "notes.txt").write_bytes(THESIS)
    (out / "figures" / "x.png").write_bytes(THESIS)
    _plant_true(out, {listed: THESIS, "figures/x.png": THESIS}, folders=["figures"])
    with pytest.raises(OutputError, match="notes.txt"):
        check_output_dir(out, kind="report")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with atomic_dir(out, overwrite=True, kind="report") as tmp:
            _write_page(tmp)
    assert (out / "notes.txt").read_bytes() == THESIS
    assert any(listed in m for m in _caught_messages(caught)), _caught_messages(caught)


@pytest.mark.parametrize("name", ["INDEX.HTML", "Index.Html", "RESULTS.JSON", "figures/A.PNG", "Figures/a.png",
                                  "index.html\u200b", "\u0131ndex.html", "index.htm", "index.html.txt",
                                  "results.json.bak", ".results.json"])
def test_planted_marker_case_tricks_and_look_alike_names_prove_nothing(tmp_path, name):
    """Names are matched case for case and character for character (on a case-insensitive file system
    ``INDEX.HTML`` is still not the name logtool wrote)."""
    out = _users_folder(tmp_path, {name: THESIS})
    for kind in ("report", "results"):
        with pytest.raises(OutputError, match="cannot prove"):
            check_output_dir(out, kind=kind)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        with atomic_dir(out, overwrite=True, kind="results") as tmp:
            (tmp / "results.json").write_text("{}")
    assert (out / name).read_bytes() == THESIS


def test_output_kinds_match_case_for_case_and_one_name_per_star():
    report, results = OUTPUT_KINDS["report"], OUTPUT_KINDS["results"]
    assert report.file("index.html") and report.file("figures/box_plot_2.png") and report.folder("figures")
    assert not report.file("figures/sub/a.png")  # a star is one name, never a path
    assert not report.file("figures/.png") and not report.file("figures/..png") and not report.file("notes.txt")
    assert not report.file("INDEX.HTML") and not report.folder("Figures") and not report.folder("notes")
    assert results.file("results.json") and not results.file("Results.json") and not results.file("index.html")


def test_planted_marker_hard_link_to_a_users_file_is_never_removed(tmp_path):
    """A stale ``figures/old.png`` that is a hard link of the user's file, its true hash recorded: logtool
    never makes a hard link, so it is not logtool's; left and named."""
    victim = tmp_path / "thesis.pdf"
    victim.write_bytes(THESIS)
    out = tmp_path / "shared"
    (out / "figures").mkdir(parents=True)
    os.link(victim, out / "figures" / "old.png")
    _plant_true(out, {"figures/old.png": THESIS}, folders=["figures"])
    with pytest.raises(OutputError, match="figures/old.png"):
        check_output_dir(out, kind="report")
    with pytest.warns(LogtoolWarning, match="figures/old.png"):
        with atomic_dir(out, overwrite=True, kind="report") as tmp:
            _write_page(tmp)
    assert (out / "figures" / "old.png").read_bytes() == THESIS
    assert victim.read_bytes() == THESIS and os.stat(victim).st_nlink == 2


def test_planted_marker_hard_link_at_a_name_logtool_writes_keeps_the_users_bytes(tmp_path):
    """``index.html`` a hard link of the user's file: --overwrite replaces the name, never the bytes behind it."""
    victim = tmp_path / "thesis.pdf"
    victim.write_bytes(THESIS)
    out = tmp_path / "shared"
    out.mkdir()
    os.link(victim, out / "index.html")
    _plant_true(out, {"index.html": THESIS})
    with pytest.raises(OutputError, match="index.html"):
        check_output_dir(out, kind="report")  # not proven: refused without --overwrite
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogtoolWarning)
        with atomic_dir(out, overwrite=True, kind="report") as tmp:
            _write_page(tmp, "<p>new</p>")
    assert victim.read_bytes() == THESIS
    assert (out / "index.html").read_text() == "<p>new</p>"


def test_planted_marker_name_that_is_a_folder_proves_nothing(tmp_path):
    """``figures`` listed as a file and ``index.html`` as a folder: both are the user's folders."""
    out = tmp_path / "shared"
    (out / "figures").mkdir(parents=True)
    (out / "index.html").mkdir()
    (out / "index.html" / "draft.txt").write_bytes(THESIS)
    (out / MARKER_NAME).write_text(json.dumps({"schema": "logtool.output", "schema_version": 2,
                                               "files": {"figures": _sha(b"")}, "folders": ["index.html"]}))
    with pytest.raises(OutputError, match="index.html"):
        check_output_dir(out, kind="report")
    before = _snapshot(tmp_path)
    with pytest.raises(OutputError, match="index.html is a folder"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogtoolWarning)
            with atomic_dir(out, overwrite=True, kind="report") as tmp:
                _write_page(tmp)
    assert _snapshot(tmp_path) == before


def test_planted_marker_users_folder_of_a_logtool_name_keeps_its_files(tmp_path):
    """The user's ``figures/`` (listed as logtool's folder) holding the user's plot: never emptied."""
    out = _users_folder(tmp_path, {"figures/mine.png": b"my plot"})
    (out / MARKER_NAME).write_text(json.dumps({"schema": "logtool.output", "schema_version": 2,
                                               "files": {}, "folders": ["figures"]}))
    with pytest.raises(OutputError, match="figures/mine.png"):
        check_output_dir(out, kind="report")
    with atomic_dir(out, overwrite=True, kind="report") as tmp:
        _write_page(tmp)
    assert (out / "figures" / "mine.png").read_bytes() == b"my plot"


def test_planted_marker_symlink_at_a_logtool_name_is_never_followed(tmp_path):
    victim = tmp_path / "thesis.pdf"
    victim.write_bytes(THESIS)
    out = tmp_path / "shared"
    out.mkdir()
    (out / "results.json").symlink_to(victim)
    _plant_true(out, {"results.json": THESIS})
    with pytest.raises(OutputError, match="results.json"):
        check_output_dir(out, kind="results")
    assert victim.read_bytes() == THESIS


def test_atomic_dir_refuses_to_write_a_name_its_kind_does_not_list(tmp_path):
    """A name logtool writes must be one it can prove the next time: else an internal error, nothing moved."""
    out = tmp_path / "ev"
    with atomic_dir(out, kind="results") as tmp:
        (tmp / "results.json").write_text("{}")
    before = _snapshot(tmp_path)
    with pytest.raises(RuntimeError, match="notes.txt.*OUTPUT_KINDS"):
        with atomic_dir(out, kind="results") as tmp:
            (tmp / "results.json").write_text("{}")
            (tmp / "notes.txt").write_text("not evaluate's")
    assert _snapshot(tmp_path) == before
    with pytest.raises(ValueError, match="no output kind"):
        check_output_dir(out, kind="nonsense")
