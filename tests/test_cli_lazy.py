"""The lazy command line: every command's --help and usage errors import no numerics (nor rich).

``benchmarks/cli_startup.py`` times them (target < 0.3 s each); this file checks
the cause (no numpy, scipy, pandas, matplotlib or pymavlink imported before the
command line is parsed) and that the command line's copies of the numerics' name
lists (so that --help need not import their modules) are the same as the originals.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from logtool.cli.app import COMMANDS

NUMERICS = ("numpy", "scipy", "pandas", "matplotlib", "pymavlink")
#: also slow to import and not needed to parse: rich (cli/_rich.py), and pydantic, which typer 0.29
#: imports to check a value (cli/app.py's _HelpFlag keeps --help a plain flag)
HEAVY = (*NUMERICS, "rich", "pydantic")

_CODE = """
import sys
from typer.testing import CliRunner
from logtool.cli import app
r = CliRunner().invoke(app, {args!r})
print(r.exit_code)
print(sorted(m for m in {heavy!r} if m in sys.modules))
"""

#: every leaf command, as its words
LEAVES = [[n] for n in COMMANDS if n != "fleet"] + [["fleet"], ["fleet", "ingest"], ["fleet", "query"],
                                                     ["fleet", "report"]]


def _imports(args: list[str], heavy=HEAVY) -> tuple[int, str]:
    out = subprocess.run([sys.executable, "-c", _CODE.format(args=args, heavy=heavy)], capture_output=True,
                         text=True, check=True).stdout.split("\n")
    return int(out[0]), out[1]


@pytest.mark.parametrize("words", LEAVES, ids=" ".join)
def test_help_imports_no_numerics(words):
    code, heavy = _imports([*words, "--help"])
    assert code == 0 and heavy == "[]", (words, code, heavy)


@pytest.mark.parametrize("words", LEAVES, ids=" ".join)
def test_usage_error_imports_no_numerics(words):
    code, heavy = _imports([*words, "--no-such-option"])
    assert code == 2 and heavy == "[]", (words, code, heavy)


def test_a_bad_choice_imports_no_numerics():
    # typer checks the value through pydantic before the parser refuses it: numerics only here
    code, heavy = _imports(["evaluate", "--controllers", "pid,lqr", "--out", "x"], NUMERICS)
    assert code == 2 and heavy == "[]", heavy


def test_the_command_lines_copies_are_the_numerics_lists():
    from logtool.cli import choices, export, simulate
    from logtool.replay import plants, scenarios
    from logtool.sim.flight import FlightConfig
    from logtool.sysid import data, pipeline
    from logtool.workflows import export as wexport

    assert choices.OFFSET_MODES == data.OFFSET_MODES
    assert choices.FOPTD_METHODS == pipeline.FOPTD_METHODS
    assert choices.PLANT_NAMES == plants.PLANT_NAMES
    assert (choices.SCENARIOS, choices.DISTURBANCES, choices.HORIZONS) == (
        scenarios.SCENARIOS, scenarios.DISTURBANCES, scenarios.HORIZONS)
    assert (export.TARGETS, export.SECTIONS) == (wexport.TARGETS, wexport.SECTIONS)
    flight = FlightConfig()
    for key, value in vars(simulate._DEFAULT).items():
        assert getattr(flight, key) == value, (key, value, getattr(flight, key))


def test_every_command_module_is_a_command_app():
    """COMMANDS' "module:attribute" names a Typer that typer.main.get_command turns into the command."""
    from logtool.cli.app import load_command

    for name in COMMANDS:
        cmd = load_command(name)
        assert cmd.name == name and "Example:" in (cmd.help or ""), name
