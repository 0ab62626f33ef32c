"""Sample times finer than the log, one file name per message, output paths checked before the work."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.errors import about
from tests.test_identify_cli import seed_log  # noqa: F401 - fixture

PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 64


def _run(*args):
    return CliRunner().invoke(app, [*map(str, args)])


def _error(result) -> str:
    assert result.exit_code == 1, (result.exit_code, result.output)
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("logtool: error:")]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output and "internal error" not in result.stderr
    return lines[0]


def test_ts_finer_than_the_log_is_refused(seed_log, tmp_path):  # noqa: F811
    # the log is at 0.1 s (10 Hz); 0.01 s was a ZeroDivisionError inside the RLS kernel
    line = _error(_run("identify", seed_log, "--ts", "0.01", "--out", tmp_path / "m.json"))
    assert "--ts 0.01" in line and "0.1 s" in line and "expected --ts >= 0.1" in line, line
    assert not (tmp_path / "m.json").exists()


def test_ts_at_the_log_rate_is_accepted(seed_log, tmp_path):  # noqa: F811
    r = _run("identify", seed_log, "--ts", "0.1", "--from", 2, "--to", 290, "--out", tmp_path / "m.json")
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("command", [
    ["inspect"], ["identify"], ["identify", "--each", "--out", "EACH"], ["evaluate", "--out", "EVAL"],
])
def test_file_named_once(tmp_path, command):
    fake = tmp_path / "fake.bin"
    fake.write_bytes(PNG)
    args = [str(tmp_path / a) if a in ("EACH", "EVAL") else a for a in command]
    line = _error(_run(*args[:1], fake, *args[1:]))
    assert "is a PNG image" in line, line
    assert line.count("fake.bin") == 1, line


def test_about_adds_the_path_only_when_missing():
    assert about("/a/b.bin", "b.bin: damaged") == "b.bin: damaged"
    assert about("/a/b.bin", "/a/b.bin: damaged") == "/a/b.bin: damaged"
    assert about("/a/b.bin", "no release") == "/a/b.bin: no release"


def _blocked(tmp_path) -> list[Path]:
    """Output paths that cannot be written: under a file, and (Linux) under /proc, even as root."""
    f = tmp_path / "a-file"
    f.write_text("x")
    out = [f / "sub" / "out"]
    if Path("/proc/self").exists():
        out.append(Path("/proc/logtool-no-such-dir/out"))
    return out


def test_identify_checks_out_before_reading(seed_log, tmp_path, monkeypatch):  # noqa: F811
    import logtool.workflows.identify as wf

    def never(*a, **k):
        raise AssertionError("identification ran before the output path was checked")

    monkeypatch.setattr(wf, "identify_file", never)
    monkeypatch.setattr(wf, "identify_each", never)
    for bad in _blocked(tmp_path):
        line = _error(_run("identify", seed_log, "--out", bad.with_suffix(".json")))
        assert "cannot write" in line, line
        line = _error(_run("identify", seed_log, "--each", "--out", bad))
        assert "cannot write" in line, line


def test_evaluate_and_report_check_out_before_the_work(seed_log, tmp_path, monkeypatch):  # noqa: F811
    import logtool.workflows.evaluate as ev  # logtool.cli.evaluate imports run_batch when the command runs
    import logtool.report as rep

    def never(*a, **k):
        raise AssertionError("the work ran before the output path was checked")

    monkeypatch.setattr(ev, "run_batch", never)
    monkeypatch.setattr(rep, "build_report", never)
    model = tmp_path / "m.json"
    assert _run("identify", seed_log, "--from", 2, "--to", 290, "--out", model).exit_code == 0
    for bad in _blocked(tmp_path):
        assert "cannot write" in _error(_run("evaluate", model, "--out", bad))
        assert "cannot write" in _error(_run("report", model, "--out", bad))
        assert "cannot write" in _error(_run("simulate", "--out", bad.with_suffix(".bin")))
