"""The command line as a whole: lazy start-up, --version, examples, exit codes, EPIPE.

Exit codes (logtool.cli.app): 0 success, 1 an error the user can cause (one line),
2 a usage error (one line), 70 an internal error (EX_SOFTWARE), 130 Ctrl-C.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import pytest
from typer.testing import CliRunner

from logtool import __version__
from logtool.cli import app
from logtool.cli.app import COMMANDS, EXIT_INTERNAL, EXIT_USAGE
from tests.conftest import SAMPLE_LOGS


def _run(*args):
    return CliRunner().invoke(app, list(map(str, args)))


def test_help_lists_every_command_and_imports_no_numerics():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from logtool.cli import app\n"
        "r = CliRunner().invoke(app, ['--help'])\n"
        "assert r.exit_code == 0, r.output\n"
        "heavy = sorted(m for m in ('numpy', 'scipy', 'pandas', 'matplotlib', 'pymavlink') if m in sys.modules)\n"
        "print(heavy)\n"
        "print(r.stdout)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    first, _, listing = out.partition("\n")
    assert first == "[]", f"--help imported {first}"
    for name in COMMANDS:
        assert f"  {name} " in listing, f"{name} missing from --help:\n{listing}"


def test_version():
    r = _run("--version")
    assert r.exit_code == 0 and r.stdout.strip() == f"logtool {__version__}"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_has_an_example_and_plain_flags(name):
    r = _run(name, "--help")
    assert r.exit_code == 0, r.output
    assert "Example:" in r.stdout and f"logtool {name} " in r.stdout, r.stdout
    assert "<bool>" not in r.stdout and "list[" not in r.stdout, r.stdout
    for sub in getattr(app_group_command(name), "commands", {}):  # a group's own commands too
        rs = _run(name, sub, "--help")
        assert rs.exit_code == 0 and "Example:" in rs.stdout and f"logtool {name} {sub} " in rs.stdout, rs.stdout
        assert "<bool>" not in rs.stdout and "list[" not in rs.stdout, rs.stdout


def app_group_command(name):
    import typer.main

    group = typer.main.get_command(app)
    return group.get_command(None, name)


@pytest.mark.parametrize("args", [("identify", "--bogus"), ("bogus",), ("identify",), ("inspect", "a", "b")])
def test_usage_error_is_one_line_exit_2(args):
    r = _run(*args)
    assert r.exit_code == EXIT_USAGE, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("logtool: error: ") and "--help" in lines[0], r.stderr
    assert r.stdout == ""


def test_internal_error_has_its_own_exit_code(monkeypatch):
    import logtool.summary as mod  # logtool.cli.inspect imports it when the command runs

    def broken(*a, **k):
        raise RuntimeError("a bug")

    monkeypatch.setattr(mod, "summarize", broken)
    r = _run("inspect", SAMPLE_LOGS / "pid_400g_s1.bin")
    assert r.exit_code == EXIT_INTERNAL, r.output
    assert r.stderr.strip().splitlines() == [
        "logtool: error: internal error: RuntimeError: a bug "
        "(set LOGTOOL_DEBUG=1 for the traceback and please report it)"]


def test_a_file_another_object_left_open_is_not_a_warning_line(monkeypatch):
    # CI of 2026-12-22: a pymavlink reader a test left open was collected during an inspect
    # run, and 'unclosed file <...rt.bin>' became a warning line of a clean log.
    import logtool.summary as mod

    real = mod.summarize

    def leaky(*a, **k):
        warnings.warn("unclosed file <_io.BufferedReader name='elsewhere.bin'>", ResourceWarning,
                      stacklevel=2)
        return real(*a, **k)

    monkeypatch.setattr(mod, "summarize", leaky)
    r = _run("inspect", SAMPLE_LOGS / "pid_400g_s1.bin")
    assert r.exit_code == 0, r.output
    assert "unclosed" not in r.stderr


@pytest.mark.parametrize("args", [["report", "--help"], ["--help"], ["identify", "--help"]])
def test_closed_pipe_is_quiet(args):
    # `logtool report --help | head` with the reader gone before logtool writes
    p = subprocess.Popen([sys.executable, "-m", "logtool", *args],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert err == "", err


def test_bare_command_prints_the_help():
    r = _run()
    assert r.exit_code == EXIT_USAGE and "Commands:" in r.output and "error" not in r.output


@pytest.mark.parametrize("name", ["identify", "evaluate", "report", "simulate", "reproduce"])
def test_out_has_the_short_form(name):
    r = _run(name, "--help")
    assert r.exit_code == 0 and "-o, --out" in r.stdout, r.stdout


# The program (python -m logtool, the console script) leaves without the interpreter's teardown
# (logtool.cli._leave): the exit status, the output and the exit functions must be those of a normal exit.
_PROGRAM = r"""
import atexit, os, sys, threading
sys.argv = ["logtool", *sys.argv[1:]]
atexit.register(lambda: open(os.environ["MARK"], "w").write("exit functions ran"))
if os.environ.get("THREAD"):
    threading.Thread(target=lambda: threading.Event().wait(0.5)).start()
from logtool.cli import run
run()
"""


_EXITS = [(["--version"], 0), (["inspect", str(SAMPLE_LOGS / "pid_300g_s1.bin")], 0),
          (["inspect", "no-such.bin"], 1), (["inspect", "--no-such-flag"], EXIT_USAGE)]


# each case is two interpreters (about 2 s); a thread alive takes the normal exit whatever the command, so
# with a thread one command in make test (a whole inspect, code 0), every one in make test-long
@pytest.mark.parametrize("args, code, thread", [
    *(pytest.param(a, c, "", id=f"{a[0]}-{c}") for a, c in _EXITS),
    *(pytest.param(a, c, "1", id=f"{a[0]}-{c}-thread", marks=() if a[0] == "inspect" and c == 0
                   else pytest.mark.long) for a, c in _EXITS)])
def test_the_program_exits_with_its_code_its_output_and_its_exit_functions(args, code, thread, tmp_path):
    mark = tmp_path / "mark"
    env = {**__import__("os").environ, "MARK": str(mark), "THREAD": thread}
    r = subprocess.run([sys.executable, "-c", _PROGRAM, *args], capture_output=True, text=True, env=env, timeout=120)
    normal = subprocess.run([sys.executable, "-c", _PROGRAM, *args], capture_output=True, text=True,
                            env={**env, "LOGTOOL_FULL_EXIT": "1", "MARK": str(tmp_path / "mark2")}, timeout=120)
    assert r.returncode == code == normal.returncode, (r.returncode, normal.returncode, r.stderr)
    assert r.stdout == normal.stdout and r.stdout.strip() if code == 0 else True, r.stdout
    assert r.stderr == normal.stderr, (r.stderr, normal.stderr)
    assert mark.read_text() == "exit functions ran"
