"""``logtool simulate``: output files, determinism, and bad input."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from logtool.cli import app

FAST = ["--duration", "60", "--release-at", "30"]


def _run(args):
    return CliRunner().invoke(app, ["simulate", *args])


def test_writes_log_and_sidecar(tmp_path):
    out = tmp_path / "f.bin"
    r = _run(["--out", str(out), "--load", "0.3", "--seed", "5", "--param", "kp=0.5", "--param", "ki=0.25",
              "--param", "kd=0", *FAST])
    assert r.exit_code == 0, r.stderr
    truth = json.loads((tmp_path / "f.truth.json").read_text())
    assert truth["load_kg"] == 0.3 and truth["seed"] == 5
    assert truth["controller"] == {"name": "pid", "params": {"kp": 0.5, "ki": 0.25, "kd": 0}, "ts_s": 0.04}
    assert truth["release_t_s"] == pytest.approx(30.0, abs=0.0025)
    tm = truth["truth_model"]["before_release"]
    assert tm["dc_gain"] == pytest.approx(1.0, abs=1e-6) and tm["dominant_time_constant_s"] > 0
    assert out.stat().st_size > 1000
    assert "rise" in r.stdout


def test_same_seed_same_bytes(tmp_path):
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    assert _run(["--out", str(a), "--seed", "3", *FAST]).exit_code == 0
    assert _run(["--out", str(b), "--seed", "3", *FAST]).exit_code == 0
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize(
    "args, needle, code",
    [
        (["--load", "-0.2"], "negative", 1),
        (["--release-at", "55"], "after the landing", 1),
        (["--release-at", "70"], "after the end of the flight", 1),
        # a choice of --controller: a usage error naming the choices
        (["--controller", "nope"], "'nope': expected one of autopilot, pid", 2),
        (["--param", "kp"], "NAME=VALUE", 1),
    ],
)
def test_bad_input_one_line_no_file(tmp_path, args, needle, code):
    out = tmp_path / "x.bin"
    r = _run(["--out", str(out), *FAST, *args])
    assert r.exit_code == code, r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("logtool: error:"), r.stderr
    assert needle in lines[0]
    assert list(tmp_path.iterdir()) == [], "a bad run left files behind"


def test_unwritable_output_path(tmp_path):
    (tmp_path / "file").write_text("mine\n")
    for out in (tmp_path / "file" / "x.bin", tmp_path):
        r = _run(["--out", str(out), *FAST])
        assert r.exit_code == 1
        assert r.stderr.startswith("logtool: error:") and len(r.stderr.strip().splitlines()) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_missing_output_folder_is_created(tmp_path):
    """As every command's --out: a missing folder is made (mkdir -p)."""
    r = _run(["--out", str(tmp_path / "missing" / "x.bin"), *FAST])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "missing" / "x.bin").exists()


def test_failed_sidecar_removes_the_log(tmp_path, monkeypatch):
    from logtool.errors import OutputError
    from logtool.sim import write as sim_write

    def boom(*a, **k):
        raise OutputError("cannot write sidecar: disk full")

    monkeypatch.setattr(sim_write, "write_truth_file", boom)
    r = _run(["--out", str(tmp_path / "y.bin"), *FAST])
    assert r.exit_code == 1 and "disk full" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_failed_sidecar_keeps_the_previous_pair(tmp_path, monkeypatch):
    # A failed run never destroys an output (DEVELOPERS.md): rewriting an existing
    # flight whose sidecar cannot be written leaves the old log beside its old sidecar.
    from logtool.errors import OutputError
    from logtool.sim import write as sim_write

    out = tmp_path / "y.bin"
    assert _run(["--out", str(out), "--seed", "1", *FAST]).exit_code == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def boom(*a, **k):
        raise OutputError("cannot write sidecar: disk full")

    monkeypatch.setattr(sim_write, "write_truth_file", boom)
    r = _run(["--out", str(out), "--seed", "2", *FAST])
    assert r.exit_code == 1 and "disk full" in r.stderr
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def _tree(folder):
    """Every file under ``folder`` (relative name -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


FLEET = ["--fleet", "--vehicles", "3", "--days", "2", "--flights-per-day", "1", "--duration", "45"]


@pytest.mark.long  # a fleet simulated twice (about 25 s)
def test_a_failed_fleet_leaves_the_previous_output_as_it_was(tmp_path, monkeypatch):
    # issue 21, "all or nothing": the fleet is written beside --out and swapped in at the end
    from logtool.errors import OutputError
    from logtool.sim import fleet

    out = tmp_path / "fleet"
    r = _run([*FLEET, "--seed", "1", "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    before = _tree(out)
    assert len([n for n in before if n.endswith(".bin")]) == 6 and "fleet.json" in before
    fly, calls = fleet._fly, []

    def fly_then_fail(item):
        calls.append(item)
        if len(calls) == 4:
            raise OutputError(f"cannot write {item.path}: No space left on device")
        return fly(item)

    monkeypatch.setattr(fleet, "_fly", fly_then_fail)
    r = _run([*FLEET, "--seed", "2", "--out", str(out)])
    assert r.exit_code == 1 and "No space left on device" in r.stderr, r.stderr
    assert len(calls) == 4
    assert _tree(out) == before  # not one flight of the second fleet
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fleet"]  # no temporary folder left
    monkeypatch.setattr(fleet, "_fly", fly)
    r = _run([*FLEET, "--seed", "2", "--out", str(out)])  # logtool's own folder: replaced as a whole
    assert r.exit_code == 0, r.stderr
    after = _tree(out)
    assert sorted(after) == sorted(before) and after != before


def test_a_fleet_into_a_folder_of_the_users_is_refused_before_flying(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    r = _run([*FLEET, "--out", str(out)])
    assert r.exit_code == 1 and "notes.txt" in r.stderr, r.stderr
    assert _tree(out) == {"notes.txt": b"mine"}
