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
    "args, needle",
    [
        (["--load", "-0.2"], "negative"),
        (["--release-at", "55"], "after the landing"),
        (["--release-at", "70"], "after the end of the flight"),
        (["--controller", "nope"], "nope"),
        (["--param", "kp"], "NAME=VALUE"),
    ],
)
def test_bad_input_one_line_no_file(tmp_path, args, needle):
    out = tmp_path / "x.bin"
    r = _run(["--out", str(out), *FAST, *args])
    assert r.exit_code == 1, r.stdout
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
