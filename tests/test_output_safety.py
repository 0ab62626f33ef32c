"""Nothing outside --out is ever touched (issue 21): the marker is not trusted, writes are all or nothing.

The cases are the issue's: a planted ``.logtool-output.json`` listing a user's
file by a relative name, by ``..``, by an absolute path or through a link;
``--out`` that is a symbolic link; the half-writes (a user's folder named
``index.html`` under ``report --overwrite``, a folder at ``results.csv``);
``evaluate`` into a folder of the user's; the files' mode under the umask.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings

import pytest
from typer.testing import CliRunner

from logtool import _jsonio
from logtool._jsonio import MARKER_NAME, atomic_dir, atomic_paths, check_output_dir, write_json
from logtool.cli import app
from logtool.errors import LogtoolWarning, OutputError, SchemaError

# the input of every report here: a model file, the smallest whole report (its pages, figures, BokehJS and
# marker; about 1 s against 5 s for a results file's): the folder is what these tests are about
from test_report import make_model

runner = CliRunner()


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _plant(folder, files, version=2):
    """A marker as someone else could write it: ``files`` maps names to the bytes whose hash it records."""
    folder.mkdir(parents=True, exist_ok=True)
    listed = {name: _sha(data) for name, data in files.items()} if version == 2 else list(files)
    (folder / MARKER_NAME).write_text(json.dumps({"schema": "logtool.output", "schema_version": version,
                                                  "files": listed}))


def _snapshot(root):
    """Every entry under ``root`` (links not followed) with its bytes: what a failed run must not change."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = os.path.join(dirpath, name)
            rel = os.path.relpath(p, root)
            if os.path.islink(p):
                out[rel] = ("link", os.readlink(p))
            elif os.path.isdir(p):
                out[rel] = ("dir",)
            else:
                with open(p, "rb") as f:
                    out[rel] = ("file", f.read())
    return out


def _write_page(tmp, text="<p>logtool</p>"):
    (tmp / "index.html").write_text(text)


def _one_error(r):
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.exit_code == 1, r.stderr
    assert lines and lines[-1].startswith("logtool: error: ") and "Traceback" not in r.stderr, r.stderr
    assert ".tmp" not in lines[-1], lines[-1]  # no internal temporary named
    return lines[-1]


# -- the marker is not trusted ------------------------------------------------------------------------------


def test_planted_marker_relative_name_of_a_users_file_is_refused_without_overwrite(tmp_path):
    out = tmp_path / "shared"
    _plant(out, {"notes.txt": b"anything"})
    (out / "notes.txt").write_text("my notes\n")
    with pytest.raises(OutputError, match="notes.txt"):
        check_output_dir(out, kind="report")
    with pytest.raises(OutputError, match="--overwrite"):
        with atomic_dir(out, kind="report") as tmp:
            _write_page(tmp)
    assert (out / "notes.txt").read_text() == "my notes\n"


def test_planted_marker_version_1_list_proves_nothing(tmp_path):
    out = tmp_path / "old"
    _plant(out, {"notes.txt": b""}, version=1)
    (out / "notes.txt").write_text("my notes\n")
    with pytest.raises(OutputError, match="notes.txt"):
        check_output_dir(out, kind="report")


@pytest.mark.parametrize("how", ["dotdot", "absolute", "through_link"])
def test_planted_marker_naming_a_file_outside_the_folder_never_removes_it(tmp_path, how):
    """``../victim.txt``, ``/abs/victim.txt`` and ``link/victim.txt``: listed with the victim's true hash."""
    victim_dir = tmp_path / "elsewhere"
    victim_dir.mkdir()
    victim = victim_dir / "victim.txt"
    victim.write_bytes(b"precious\n")
    out = tmp_path / "received"
    out.mkdir()
    name = {"dotdot": "../elsewhere/victim.txt", "absolute": str(victim), "through_link": "link/victim.txt"}[how]
    if how == "through_link":
        (out / "link").symlink_to(victim_dir)
    _plant(out, {name: b"precious\n"})
    before = _snapshot(tmp_path / "elsewhere")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with atomic_dir(out, overwrite=True, kind="report") as tmp:
            _write_page(tmp)
    assert victim.read_bytes() == b"precious\n"
    assert _snapshot(tmp_path / "elsewhere") == before
    said = [str(w.message) for w in caught if issubclass(w.category, LogtoolWarning)]
    assert any(name in s and "left as it is" in s for s in said), said
    if how == "through_link":
        assert (out / "link").is_symlink()  # the user's link is the user's


def test_planted_marker_outside_names_refused_without_overwrite_in_the_cli(tmp_path):
    """``report --out that-folder --overwrite`` with the issue's marker deletes neither file."""
    (tmp_path / "in").mkdir()
    make_model(tmp_path / "in", "flight.model.json")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "received"
    _plant(out, {"../victim.txt": b"precious\n", str(victim): b"precious\n"})
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    assert victim.read_text() == "precious\n"
    assert "../victim.txt" in r.stderr and "left as it is" in r.stderr


def test_planted_marker_as_the_issue_wrote_it_keeps_both_victims_under_overwrite(tmp_path):
    """The issue's marker word for word (no schema, a plain list of ``../victim.txt`` and an absolute path):
    ``report --out that-folder --overwrite`` deletes neither file and writes its report."""
    (tmp_path / "in").mkdir()
    make_model(tmp_path / "in", "flight.model.json")
    victim, absolute = tmp_path / "victim.txt", tmp_path / "abs" / "victim"
    absolute.parent.mkdir()
    victim.write_text("precious\n")
    absolute.write_text("precious too\n")
    out = tmp_path / "that-folder"
    out.mkdir()
    (out / MARKER_NAME).write_text(json.dumps({"files": ["../victim.txt", str(absolute)]}))
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.stderr
    assert victim.read_text() == "precious\n" and absolute.read_text() == "precious too\n"
    assert (out / "index.html").is_file()


def test_planted_marker_listing_a_users_file_in_the_cli_costs_nothing(tmp_path):
    """The issue's second case: ``report`` without --overwrite into a folder whose marker lists the user's file."""
    (tmp_path / "in").mkdir()
    make_model(tmp_path / "in", "flight.model.json")
    out = tmp_path / "shared"
    _plant(out, {"thesis.tex": b"not its bytes"})
    (out / "thesis.tex").write_text("\\documentclass{article}\n")
    before = _snapshot(tmp_path)
    line = _one_error(runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out)]))
    assert "thesis.tex" in line and "--overwrite" in line
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("marker", ['{"schema": "logtool.output", "schema_version": 2, "files": {"notes.txt": "é"}}',
                                    '{"schema": "logtool.output", "schema_version": 2, "files": {"notes.txt": 1}}',
                                    '{"schema": "logtool.output", "schema_version": 2, "files": ["notes.txt"]}',
                                    '{"schema": "logtool.output", "schema_version": 2, "files": {}, "folders": 3}',
                                    "[" * 100000, '{"files": ' + "9" * 5000 + "}", "\xff", ""])
def test_a_garbled_marker_proves_nothing_and_crashes_nothing(tmp_path, marker):
    out = tmp_path / "shared"
    out.mkdir()
    (out / MARKER_NAME).write_text(marker, encoding="utf-8", errors="surrogateescape")
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(OutputError, match="notes.txt"):
        check_output_dir(out, kind="report")
    with atomic_dir(out, overwrite=True, kind="report") as tmp:
        _write_page(tmp)
    assert (out / "notes.txt").read_text() == "mine\n"


def test_edited_file_is_no_longer_logtools(tmp_path):
    """A report file the user edited after the run is the user's: not replaced without --overwrite."""
    out = tmp_path / "rep"
    with atomic_dir(out, kind="report") as tmp:
        _write_page(tmp)
    with atomic_dir(out, kind="report") as tmp:  # all logtool's: replaced as a whole
        _write_page(tmp, "<p>second</p>")
    assert (out / "index.html").read_text() == "<p>second</p>"
    (out / "index.html").write_text("<p>my edits</p>")
    with pytest.raises(OutputError, match="index.html"):
        check_output_dir(out, kind="report")
    assert (out / "index.html").read_text() == "<p>my edits</p>"


def test_stale_files_are_removed_only_when_proven(tmp_path):
    """Under --overwrite, files of the previous run not written again go only when their hash matches."""
    out = tmp_path / "rep"
    with atomic_dir(out, kind="report") as tmp:
        (tmp / "figures").mkdir()
        (tmp / "figures" / "old.png").write_bytes(b"png")
        (tmp / "figures" / "edited.png").write_bytes(b"png")
    (out / "figures" / "edited.png").write_bytes(b"the user's drawing")
    (out / "notes.txt").write_text("mine\n")
    with pytest.warns(LogtoolWarning, match="figures/edited.png"):
        with atomic_dir(out, overwrite=True, kind="report") as tmp:
            _write_page(tmp)
    assert not (out / "figures" / "old.png").exists()
    assert (out / "figures" / "edited.png").read_bytes() == b"the user's drawing"
    assert (out / "notes.txt").read_text() == "mine\n"


def test_marker_records_each_files_hash(tmp_path):
    out = tmp_path / "rep"
    with atomic_dir(out, kind="report") as tmp:
        (tmp / "figures").mkdir()
        (tmp / "figures" / "a.png").write_bytes(b"a")
        _write_page(tmp)
    doc = json.loads((out / MARKER_NAME).read_text())
    assert doc["schema_version"] == 2
    assert doc["files"] == {"figures/a.png": _sha(b"a"), "index.html": _sha(b"<p>logtool</p>")}
    assert doc["folders"] == ["figures"]


# -- --out that is a symbolic link ---------------------------------------------------------------------------


def test_symlinked_out_is_refused_and_leaves_no_litter(tmp_path):
    (tmp_path / "in").mkdir()
    make_model(tmp_path / "in", "flight.model.json")
    target = tmp_path / "target"
    with atomic_dir(target, kind="report") as tmp:
        _write_page(tmp, "<p>stale report</p>")
    link = tmp_path / "link"
    link.symlink_to(target)
    before = _snapshot(tmp_path)
    r = runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(link)])
    line = _one_error(r)
    assert "symbolic link" in line and str(link) in line
    assert _snapshot(tmp_path) == before  # the link, its target and no .link.old.PID
    with pytest.raises(OutputError, match="symbolic link"):
        with atomic_dir(link, overwrite=True, kind="report") as tmp:
            _write_page(tmp)
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("command", [
    ["evaluate", "--plant", "seed-foptd", "--controllers", "pid", "--load", "0.4", "--no-timing"],
    ["simulate", "--fleet", "--vehicles", "3", "--days", "2", "--flights-per-day", "1"],
], ids=["evaluate", "simulate-fleet"])
def test_symlinked_out_is_refused_and_leaves_no_litter_in_every_folder_command(tmp_path, command):
    """As ``report`` (above): the other commands that write a folder refuse a link, its target untouched
    (``fleet report``: tests/test_fleet_safety.py)."""
    target = tmp_path / "target"
    target.mkdir()
    (target / "notes.txt").write_text("the user's\n")
    link = tmp_path / "link"
    link.symlink_to(target)
    before = _snapshot(tmp_path)
    line = _one_error(runner.invoke(app, [*command, "--out", str(link)]))
    assert "symbolic link" in line and str(link) in line
    assert _snapshot(tmp_path) == before


def test_symlinked_out_file_is_replaced_never_written_through(tmp_path):
    """A single-file ``--out`` (a model file, a log) that is a link: the link is replaced by the file, as
    ``mv`` would; what it pointed to keeps its bytes, and no temporary is left beside either."""
    target = tmp_path / "thesis.tex"
    target.write_text("\\documentclass{article}\n")
    link = tmp_path / "out.json"
    link.symlink_to(target)
    write_json(link, {"a": 1}, "logtool.test", 1)
    assert target.read_text() == "\\documentclass{article}\n"
    assert not link.is_symlink() and json.loads(link.read_text())["a"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "thesis.tex"]


# -- all or nothing ------------------------------------------------------------------------------------------


def test_report_overwrite_with_a_users_folder_named_index_html_changes_nothing(tmp_path):
    (tmp_path / "in").mkdir()
    make_model(tmp_path / "in", "flight.model.json")
    out = tmp_path / "mine"
    (out / "index.html").mkdir(parents=True)
    (out / "index.html" / "draft.txt").write_text("draft\n")
    (out / "notes.txt").write_text("notes\n")
    before = _snapshot(tmp_path)
    line = _one_error(runner.invoke(app, ["report", str(tmp_path / "in"), "--out", str(out), "--overwrite"]))
    assert "index.html" in line and "nothing was written" in line
    assert _snapshot(tmp_path) == before  # no marker, no figures merged beside, no temporary left


def _evaluate(out, *extra):
    return runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--controllers", "pid", "--load", "0.4",
                               "--no-timing", "--out", str(out), *extra])


def test_evaluate_with_a_folder_at_results_csv_keeps_results_json(tmp_path):
    out = tmp_path / "ev"
    r = _evaluate(out)
    assert r.exit_code == 0, r.stderr
    (out / "results.csv").unlink()
    (out / "results.csv").mkdir()
    before = _snapshot(tmp_path)
    assert "results.csv" in _one_error(_evaluate(out))
    assert "results.csv" in _one_error(_evaluate(out, "--overwrite"))
    assert _snapshot(tmp_path) == before


def test_evaluate_refuses_a_users_results_json(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "results.json").write_text('{"my": "own"}\n')
    line = _one_error(_evaluate(out))
    assert "results.json" in line and "--overwrite" in line
    assert (out / "results.json").read_text() == '{"my": "own"}\n'
    r = _evaluate(out)  # still refused: nothing was written, so nothing became logtool's
    assert r.exit_code == 1


def test_evaluate_replaces_its_own_folder(tmp_path):
    out = tmp_path / "ev"
    assert _evaluate(out).exit_code == 0
    r = _evaluate(out)
    assert r.exit_code == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == [MARKER_NAME, "results.csv", "results.json"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary, no .old left


def test_failed_swap_puts_the_previous_output_back(tmp_path, monkeypatch):
    out = tmp_path / "rep"
    with atomic_dir(out, kind="report") as tmp:
        _write_page(tmp, "<p>previous</p>")
    before = _snapshot(tmp_path)
    real = os.replace

    def failing(src, dst):
        if str(src).endswith(".tmp"):
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(_jsonio.os, "replace", failing)
    with pytest.raises(OutputError, match="No space left"):
        with atomic_dir(out, kind="report") as tmp:
            _write_page(tmp, "<p>new</p>")
    monkeypatch.setattr(_jsonio.os, "replace", real)
    assert _snapshot(tmp_path) == before


def test_several_files_written_before_the_first_rename(tmp_path):
    """atomic_paths: the second destination is a folder, so the first file keeps its old bytes."""
    first, second = tmp_path / "a.bin", tmp_path / "a.truth.json"
    first.write_bytes(b"old")
    second.mkdir()
    with pytest.raises(OutputError, match="a.truth.json: it is a folder"):
        with atomic_paths(first, second) as (t1, t2):
            t1.write_bytes(b"new")
            t2.write_bytes(b"new")
    assert first.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "a.truth.json"]


def test_simulate_with_a_folder_at_the_sidecar_keeps_the_old_log(tmp_path):
    log = tmp_path / "x.bin"
    log.write_bytes(b"old log")
    (tmp_path / "x.truth.json").mkdir()
    r = runner.invoke(app, ["simulate", "--out", str(log), "--duration", "40", "--release-at", "20"])
    assert "x.truth.json" in _one_error(r)
    assert log.read_bytes() == b"old log"


# -- the files' mode is the umask's --------------------------------------------------------------------------


@pytest.mark.parametrize("umask, file_mode, folder_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700),
                                                           (0o002, 0o664, 0o775)])
def test_files_get_the_umasks_mode(tmp_path, umask, file_mode, folder_mode):
    old = os.umask(umask)
    try:
        out = tmp_path / "rep"
        with atomic_dir(out, kind="report") as tmp:
            _write_page(tmp)
        write_json(tmp_path / "doc.json", {"a": 1}, "logtool.test", 1)
    finally:
        os.umask(old)
    assert (out.stat().st_mode & 0o777) == folder_mode
    for p in (out / "index.html", out / MARKER_NAME, tmp_path / "doc.json"):
        assert (p.stat().st_mode & 0o777) == file_mode, p


def test_evaluate_results_get_the_umasks_mode(tmp_path):
    old = os.umask(0o022)
    try:
        assert _evaluate(tmp_path / "ev").exit_code == 0
    finally:
        os.umask(old)
    for name in ("results.json", "results.csv"):
        assert ((tmp_path / "ev" / name).stat().st_mode & 0o777) == 0o644


# -- sidecars: a damaged one is said, a load that is not a mass is refused -----------------------------------


@pytest.fixture
def flight(tmp_path):
    """A copy of a simulated sample flight (logtool's own) with its sidecar, to damage."""
    import shutil

    from conftest import SAMPLE_LOGS

    log = tmp_path / "flight.bin"
    shutil.copy(SAMPLE_LOGS / "pid_300g_s1.bin", log)
    shutil.copy(SAMPLE_LOGS / "pid_300g_s1.truth.json", tmp_path / "flight.truth.json")
    return log


@pytest.mark.parametrize("damage, why", [("truncated", "not valid JSON"), ("empty", "is empty"),
                                         ("blank", "is empty"), ("list", "holds a JSON list"),
                                         ("deep", "nested too deeply"), ("binary", "cannot be read")])
def test_damaged_sidecar_is_a_warning_naming_it(flight, damage, why):
    from logtool.io.sidecar import sidecar_labels

    sc = flight.with_name("flight.truth.json")
    assert sidecar_labels(flight) == {"controller": "pid", "load_kg": 0.3}
    text = sc.read_text()
    sc.write_bytes({"truncated": text[: len(text) // 2].encode(), "empty": b"", "blank": b" \n",
                    "list": b"[1, 2]", "deep": b"[" * 100000 + b"]" * 100000,
                    "binary": b"\xff\xfe\x00garbage"}[damage])
    with pytest.warns(LogtoolWarning, match=why) as caught:
        assert sidecar_labels(flight) == {}
    assert str(sc) in str(caught[0].message) and "labels" in str(caught[0].message)


def test_truncated_sidecar_is_said_on_stderr_by_evaluate(flight, tmp_path):
    sc = flight.with_name("flight.truth.json")
    sc.write_text(sc.read_text()[:100])
    r = runner.invoke(app, ["evaluate", str(flight), "--out", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.stderr
    assert any(line.startswith("logtool: warning: ") and "flight.truth.json" in line and "labels" in line
               for line in r.stderr.splitlines()), r.stderr


@pytest.mark.parametrize("load", [-1, 1e308, 1e4, "0.3", True])
@pytest.mark.parametrize("schema", [True, False])
def test_sidecar_load_that_is_not_a_mass_is_refused(flight, load, schema):
    """load_kg -1 or 1e308 (and a string, a bool, over a tonne), in logtool's sidecar and in another tool's."""
    from logtool.errors import SchemaError
    from logtool.io.sidecar import sidecar_labels

    sc = flight.with_name("flight.truth.json")
    doc = json.loads(sc.read_text()) if schema else {"controller": "pid"}
    doc["load_kg"] = load
    sc.write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match="load_kg") as exc:
        sidecar_labels(flight)
    assert "flight.truth.json" in str(exc.value)


def test_sidecar_load_at_the_bounds_is_read(flight):
    from logtool.io.sidecar import sidecar_labels

    sc = flight.with_name("flight.truth.json")
    for load in (0, 0.4, 1000):
        sc.write_text(json.dumps({"controller": "pid", "load_kg": load}))
        assert sidecar_labels(flight) == {"controller": "pid", "load_kg": float(load)}


# -- read_json: no file content is an internal error ---------------------------------------------------------


@pytest.mark.parametrize("text, why", [("[" * 100000 + "]" * 100000, "nested too deeply"),
                                       ('{"schema": "logtool.test", "schema_version": 1, "n": ' + "9" * 5000 + "}",
                                        "not a JSON"),
                                       ('{"schema": "logtool.test", "schema_version": 1, "n": 1', "not a JSON")])
def test_read_json_refuses_deep_nesting_and_huge_integers(tmp_path, text, why):
    p = tmp_path / "doc.json"
    p.write_text(text)
    with pytest.raises(SchemaError, match=why):
        _jsonio.read_json(p, "logtool.test", 1)


def test_a_report_file_the_user_deleted_is_not_warned_about(tmp_path):
    out = tmp_path / "rep"
    with atomic_dir(out, kind="report") as tmp:
        (tmp / "figures").mkdir()
        (tmp / "figures" / "a.png").write_bytes(b"a")
        _write_page(tmp)
    (out / "figures" / "a.png").unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at all
        with atomic_dir(out, kind="report") as tmp:
            _write_page(tmp, "<p>again</p>")
    assert (out / "index.html").read_text() == "<p>again</p>"


def test_identify_each_writes_every_model_before_moving_any(tmp_path):
    """A folder at the second log's model path: refused before the first model is moved in."""
    from conftest import SAMPLE_LOGS

    logs = [SAMPLE_LOGS / "pid_300g_s1.bin", SAMPLE_LOGS / "pid_300g_s2.bin"]
    out = tmp_path / "models"
    (out / "pid_300g_s2.model.json").mkdir(parents=True)
    (out / "notes.txt").write_text("mine\n")
    before = _snapshot(tmp_path)
    line = _one_error(runner.invoke(app, ["identify", *map(str, logs), "--each", "--out", str(out)]))
    assert "pid_300g_s2.model.json" in line and "folder" in line
    assert _snapshot(tmp_path) == before  # no first model, no temporary left
