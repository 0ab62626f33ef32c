"""Fixed-choice options and the --out/--json rule of DEVELOPERS.md, over every command."""

from __future__ import annotations

import json

import pytest
import typer
import typer.main
from typer.testing import CliRunner

from logtool.cli import app
from logtool.cli.app import COMMANDS, EXIT_USAGE, _choices
from logtool.sim.flight import FlightConfig

runner = CliRunner()

#: commands whose --out is optional, each with its documented reason (DEVELOPERS.md, "Options")
OUT_OPTIONAL = {
    "identify": "the model file goes beside its first log unless --out names it",
    "reproduce": "its result is the table on stdout; --out also writes reproduce.json",
}
#: commands that write no file (fleet compact rewrites the dataset it is given, in place)
NO_OUT = {"inspect", "fleet query", "fleet compact", "fleet check"}


def _commands() -> dict:
    """Every leaf command as ``{"evaluate": cmd, "fleet query": cmd, ...}`` (each module imported)."""
    group = typer.main.get_command(app)
    ctx = typer.Context(group)
    out = {}
    for name in COMMANDS:
        cmd = group.get_command(ctx, name)
        subs = getattr(cmd, "commands", None)
        if subs:
            for sub, c in subs.items():
                out[f"{name} {sub}"] = c
        else:
            out[name] = cmd
    return out


COMMAND_NAMES = sorted(_commands())


def _option(cmd, flag: str):
    return next((p for p in cmd.params if flag in getattr(p, "opts", ())), None)


def test_every_command_is_listed():
    assert {"inspect", "identify", "evaluate", "report", "reproduce", "simulate", "export", "fleet ingest", "fleet query",
            "fleet report", "fleet compact", "fleet check"} == set(COMMAND_NAMES)


@pytest.mark.parametrize("name", COMMAND_NAMES)
def test_json_on_every_command(name):
    opt = _option(_commands()[name], "--json")
    assert opt is not None, f"{name} has no --json"
    assert opt.is_flag and opt.default is False, f"{name}: --json must be an off-by-default flag"


@pytest.mark.parametrize("name", COMMAND_NAMES)
def test_out_is_o_and_required_unless_documented(name):
    opt = _option(_commands()[name], "--out")
    if name in NO_OUT:
        assert opt is None, f"{name} writes no file: no --out"
        return
    assert opt is not None and "-o" in opt.opts, f"{name}: expected -o/--out"
    assert opt.required == (name not in OUT_OPTIONAL), (name, opt.required, OUT_OPTIONAL.get(name))


#: (command line without the bad value, the bad value): every fixed-choice option of logtool/cli/*.py
BAD_CHOICES = [
    (["evaluate", "--plant", "seed-foptd", "--controllers"], "pid,lqr"),
    (["evaluate", "--plant", "seed-foptd", "--scenario"], "landing"),
    (["evaluate", "--plant", "seed-foptd", "--disturbance"], "wind"),
    (["evaluate", "--plant", "seed-foptd", "--horizons"], "long"),
    (["evaluate", "--plant"], "seed-lqr"),
    (["evaluate", "--plant", "seed-foptd", "--controller"], "lqr"),
    (["simulate", "--controller"], "lqr"),
    (["identify", "x.bin", "--offset"], "median"),
    (["identify", "x.bin", "--foptd"], "guess"),
    (["fleet", "query", "ds", "SELECT 1", "--format"], "xml"),
    (["export", "m.json", "--to"], "matlab"),
    (["export", "m.json", "--to", "json", "--section"], "best"),
]


@pytest.mark.parametrize("args,bad", BAD_CHOICES, ids=[" ".join(a[:1] + a[-1:]) for a, _ in BAD_CHOICES])
def test_a_bad_choice_is_one_usage_line(tmp_path, args, bad):
    out = [] if "--out" not in _options_of(args) else ["--out", str(tmp_path / "o.bin")]
    r = runner.invoke(app, [*args, bad, *out])
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == EXIT_USAGE, (r.exit_code, r.stderr)
    assert len(lines) == 1 and lines[0].startswith("logtool: error: Invalid value for"), r.stderr
    wrong = bad.split(",")[-1]
    assert f"'{wrong}': expected" in lines[0], lines[0]
    assert not (tmp_path / "o.bin").exists()


def _options_of(args) -> set:
    cmds = _commands()
    name = "fleet query" if args[0] == "fleet" else args[0]
    return {o for p in cmds[name].params for o in getattr(p, "opts", ())}


@pytest.mark.parametrize("name", COMMAND_NAMES)
def test_choice_options_show_their_choices(name):
    cmd = _commands()[name]
    text = runner.invoke(app, [*name.split(), "--help"]).stdout
    for p in cmd.params:
        c = _choices(p)
        if c is not None:
            assert c.metavar() in text and "|".join(c.values()) in c.metavar(), (name, p.opts, text)


def test_evaluate_without_out_is_a_usage_error():
    r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd"])
    assert r.exit_code == EXIT_USAGE and "Missing option '--out'" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_evaluate_json_is_the_table(tmp_path):
    args = ["evaluate", "--plant", "seed-foptd", "--controllers", "autopilot,pid", "--scenario", "input-step",
            "--load", "0.4", "--no-timing", "--out", str(tmp_path / "ev")]
    doc = json.loads(runner.invoke(app, [*args, "--json"]).stdout)
    table = runner.invoke(app, args).stdout
    assert doc["records"] == 2 and doc["results"].endswith("results.json") and doc["unstable"] == []
    for row in doc["rows"]:
        # the same numbers as the printed table (two decimals there)
        assert f"{row['controller']} (0.4 kg)" in table and f"{row['max_error_m']:.2f}" in table


def test_simulate_json(tmp_path):
    out = tmp_path / "f.bin"
    r = runner.invoke(app, ["simulate", "--out", str(out), "--duration", "60", "--release-at", "30", "--json"])
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["log"] == str(out) and doc["controller"] == "pid" and doc["load_kg"] == FlightConfig().load_kg
    assert doc["release_t_s"] == pytest.approx(30.0, abs=0.0025) and doc["rise_m"] > 0


def test_fleet_query_json_and_format_conflict(tmp_path):
    r = runner.invoke(app, ["fleet", "query", str(tmp_path), "SELECT 1", "--json", "--format", "csv"])
    assert r.exit_code == 1 and "--json is --format json" in r.stderr, r.stderr
