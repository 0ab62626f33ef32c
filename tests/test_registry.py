"""The controller table: every row, built in or from an installed package's entry point, passes the
conformance tests below (parametrised over the table, so a new row needs no edit here), and is a
controller of the CLI, the replay, the report and the simulator without editing another file."""

from __future__ import annotations

import dataclasses
import inspect
import json
import warnings
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.control import registry
from logtool.control.base import Controller, HorizonController
from logtool.control.config import CommonConfig
from logtool.errors import ConfigError, LogtoolWarning
from logtool.sysid.arx import SEED_PLANT

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
#: a fake installed distribution: ``p_only.py`` and the ``logtool_p_only-0.1.dist-info`` that declares
#: its row as the entry point ``p-only = p_only:ROW`` (docs/controllers.md)
PLUGINS = ROOT / "tests" / "plugins"

#: the names the CLI took before the table (README, docs/replay.md), in the report's order: kept as
#: they are whatever rows are added after them
NAMES = ("autopilot", "pid", "pid-table-2.1", "pid-flown", "mrac", "dmc", "admc", "admc-smooth")
GAINS = {"kp": 0.5, "ki": 0.25, "kd": 0.0}
#: every row of the table, the entry points' included: the conformance tests below run on each,
#: so a new row is tested without editing this file
ROWS = registry.specs()


def _params(row) -> dict:
    """What building ``row`` needs beyond the model: the flown gains of a ``flown`` row."""
    return dict(GAINS) if row.gains == "flown" else {}


def _build(row):
    return registry.make_controller(row.name, SEED_PLANT.ts_s, model=SEED_PLANT, **_params(row))


def _ids(row) -> str:
    return row.name


def test_the_table_keeps_every_cli_name_and_the_default_comparison():
    builtin = [s for s in registry.specs() if s.name in NAMES]
    assert [s.name for s in builtin] == list(NAMES), "the built-in rows keep their names and order"
    assert [s.name for s in builtin if s.default] == ["autopilot", "pid", "mrac", "dmc", "admc", "admc-smooth"]
    assert [s.name for s in builtin if s.has_horizons] == ["dmc", "admc", "admc-smooth"]
    assert [s.name for s in builtin if s.supervised] == ["admc", "admc-smooth"]
    assert registry.default_names() == tuple(s.name for s in registry.specs() if s.default)


@pytest.mark.parametrize("row", ROWS, ids=_ids)
def test_every_row_builds_a_controller_of_the_protocol(row):
    name = row.name
    c = _build(row)
    assert isinstance(c, Controller), f"{name}: {type(c).__name__} is not a Controller"
    assert c.name == name and c.ts_s == SEED_PLANT.ts_s
    assert isinstance(c.config, row.config_class) and isinstance(c.config, CommonConfig), name
    # the replay steps every controller with the same signature (replay.loop.run_loop)
    step = inspect.signature(c.step).parameters
    assert list(step)[:3] == ["reference_m", "measurement_m", "disturbance"], (name, list(step))
    assert step["disturbance"].default is None
    assert isinstance(c, HorizonController) == row.has_horizons, name
    if row.has_horizons:
        config = registry.make_config(name)
        assert (c.p, c.c) == (config.p, config.c), name
        assert c.n_model == (config.n_model if config.n_model is not None else c.s_nominal.size), name
    c.reset(2.0, 2.0)
    u = c.step(2.0, 2.0, disturbance=0.0) if row.takes_disturbance else c.step(2.0, 2.0)
    assert u == pytest.approx(2.0, abs=0.2), f"{name}: at the equilibrium the command stays near the reference"


@pytest.mark.parametrize("row", ROWS, ids=_ids)
def test_every_row_is_a_plain_record_with_a_valid_config(row):
    d = row.to_dict()
    assert json.loads(json.dumps(d)) == d and d["name"] == row.name
    config = registry.make_config(row.name)
    assert type(config) is row.config_class and config.validate() == config
    assert {k: getattr(config, k) for k in row.defaults} == dict(row.defaults), "the row's defaults are applied"
    assert json.loads(json.dumps(config.to_dict(), allow_nan=True)) is not None
    with pytest.raises(ConfigError, match=f"unknown parameter.*for controller '{row.name}'"):
        registry.make_config(row.name, no_such_parameter=1.0)


def test_every_row_is_a_cli_choice_with_its_label():
    names = "|".join(registry.names())
    h = runner.invoke(app, ["evaluate", "--help"], terminal_width=400)
    assert h.exit_code == 0 and f"<{names}>" in h.stdout, h.stdout
    sim = "|".join(registry.names(simulated=True))
    assert f"<{sim}>" in runner.invoke(app, ["simulate", "--help"], terminal_width=400).stdout


@pytest.mark.parametrize("row", ROWS, ids=_ids)
def test_every_row_has_its_colour_label_and_place_in_the_report(row):
    from logtool.report import figures as F

    assert F.controller_colour(row.name) == row.colour == F.CONTROLLER_COLOURS[row.name]
    assert F.controller_label(row.name) == row.label
    assert F.controller_order(["zz", row.name]) == [row.name, "zz"], "a row comes before an unknown name"
    assert F.controller_order(list(reversed(registry.names()))) == list(registry.names())


@pytest.mark.filterwarnings("ignore::logtool.errors.NumericalWarning")  # the seed's DMC horizon replaced
@pytest.mark.parametrize("row", ROWS, ids=_ids)
def test_every_row_replays_on_the_seed_plant(row):
    from logtool.replay.run import plant_models, replay
    from logtool.replay.scenarios import ReplayConfig

    models = plant_models("seed-foptd")
    if row.gains == "flown":  # the replay takes a flown row's gains from the log's sidecar
        models = dataclasses.replace(models, flown_gains=GAINS, flown_note="given by the test")
    recs, traces = replay(models, [row.name], "input-step", 0.4, rcfg=ReplayConfig(timing=False))
    assert [r["controller"] for r in recs] == [row.name] and traces[0]["controller"] == row.name
    rec = recs[0]
    # whether it holds the load is the controller's business (Table 2.1's thrust-loop gains do not,
    # on an altitude command): the record says which, with its indices or its reason
    if rec["stable"]:
        assert rec["max_error_m"] >= 0.0 and rec["iae"] >= 0.0, rec
    else:
        assert rec["unstable_reason"] and rec["max_error_m"] is None, rec
    assert (rec["p"] is not None) == row.has_horizons, rec
    assert (rec["kp"] is not None) == (row.gains not in (None, "zero")), rec


@pytest.mark.parametrize("row", [r for r in ROWS if r.simulated], ids=_ids)
def test_the_simulator_builds_every_simulated_row(row):
    from logtool.sim.flight import FlightConfig, make_flight_controller

    c = make_flight_controller(FlightConfig(controller=row.name, controller_params=_params(row)))
    assert isinstance(c, Controller) and c.name == row.name


def test_a_controller_takes_its_config_object():
    # the constructors build no config from the table: a config, or overrides of its class's defaults
    from logtool.control.config import DmcConfig, PidConfig
    from logtool.control.pid import PID

    assert PID(0.1, config=PidConfig(kp=2.0)).config == PidConfig(kp=2.0) == PID(0.1, kp=2.0).config
    with pytest.raises(ConfigError, match=r"^controller 'pid': config and parameter\(s\) kd, kp given: "
                                          "expected one of them$"):
        PID(0.1, config=PidConfig(), kp=1.0, kd=0.0)
    with pytest.raises(ConfigError, match=r"^controller 'pid': config=DmcConfig\(...\): expected a PidConfig$"):
        PID(0.1, config=DmcConfig())
    with pytest.raises(ConfigError, match="^kp=null for controller 'pid': expected a value$"):
        PID(0.1, kp=None)
    assert PID(0.1, tau_d_s=None).config.tau_d_s is None, "a field annotated '| None' takes a null"


def test_gains_rows_and_model_need():
    assert registry.pid_gains("pid-table-2.1").kp == 8.15  # Table 2.1
    assert registry.pid_gains("autopilot") is None and registry.pid_gains("dmc") is None
    assert registry.needs_model("dmc") and registry.needs_model("pid") and not registry.needs_model("pid", GAINS)
    assert not registry.needs_model("pid-table-2.1") and not registry.needs_model("autopilot")
    with pytest.raises(ConfigError, match="needs an identified model"):
        registry.make_controller("dmc", 0.01)
    with pytest.raises(ConfigError, match="takes no measured disturbance"):
        registry.make_controller("pid-table-2.1", 0.01, disturbance_step=[1.0])


def test_sample_logs_are_the_rows_with_sample_params():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_sample_logs", ROOT / "scripts" / "make_sample_logs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    flown = {p.name.split("_")[0] for p in (ROOT / "sample_logs").glob("*.bin")}
    sampled = [s.name for s in registry.specs() if s.sample_params is not None]
    assert [c for c, _ in mod.CONTROLLERS] == sampled
    assert flown == set(sampled), "the committed sample flights are the table's sample rows " \
                                  "(python scripts/make_sample_logs.py after adding one)"
    assert dict(mod.CONTROLLERS)["pid"] == GAINS


def test_register_refuses_a_duplicate_and_a_bad_row():
    with pytest.raises(ConfigError, match="already registered"):
        registry.register(registry.spec("pid"))
    with pytest.raises(ConfigError, match="gains"):
        registry.ControllerSpec("x", CommonConfig, lambda *a: None, "x", "#000000", gains="guessed")
    with pytest.raises(ConfigError, match="config_class=<class 'dict'>: expected a config dataclass"):
        registry.ControllerSpec("x", dict, lambda *a: None, "x", "#000000")
    with pytest.raises(ConfigError, match="factory=None: expected a callable"):
        registry.ControllerSpec("x", CommonConfig, None, "x", "#000000")
    with pytest.raises(ConfigError, match="label='': expected a description"):
        registry.ControllerSpec("x", CommonConfig, lambda *a: None, "", "#000000")
    with pytest.raises(ConfigError, match="unknown controller 'nope'"):
        registry.unregister("nope")


@pytest.mark.parametrize("name", ["p only", "P-only", "", " pid", "a,b", "-x", "x-", "a--b", "2pid", "pid;rm",
                                  "pid|x", "péd", None, 3])
def test_a_name_the_cli_cannot_take_is_refused(name):
    with pytest.raises(ConfigError) as e:
        registry.ControllerSpec(name, CommonConfig, lambda *a: None, "x", "#000000")
    assert str(e.value) == (f"controller name {name!r}: expected a CLI-safe identifier: lower-case letters and "
                            "digits, words joined by one '-', '_' or '.', starting with a letter (e.g. 'p-only')")


@pytest.mark.parametrize("name", ["x", "p-only", "pid-table-2.1", "admc_smooth2"])
def test_a_cli_safe_name_is_taken(name):
    assert registry.ControllerSpec(name, CommonConfig, lambda *a: None, "x", "#000000").name == name


@pytest.mark.parametrize("colour", ["#zzzzzz", "blue", "#fff", "#1f77b4 ", "1f77b4#", "#1f77b4ff", None])
def test_a_colour_that_is_not_rrggbb_is_refused(colour):
    with pytest.raises(ConfigError) as e:
        registry.ControllerSpec("x", CommonConfig, lambda *a: None, "x", colour)
    assert str(e.value) == (f"controller 'x': colour={colour!r}: expected '#rrggbb', '#' and six hexadecimal "
                            "digits (e.g. '#1f77b4')")


# ---------------------------------------------------------------- a controller from another package
@pytest.fixture
def builtin_table(monkeypatch):
    """The table as a fresh process has it before its first use: the built-in rows, entry points unread."""
    monkeypatch.setattr(registry, "_TABLE", {s.name: s for s in registry._BUILTIN})
    monkeypatch.setattr(registry, "_ENTRY_POINTS_READ", False)


def _install(monkeypatch, folder: Path) -> None:
    """Put ``folder`` (modules and a ``*.dist-info``) on ``sys.path``: an installed distribution."""
    monkeypatch.syspath_prepend(str(folder))


def test_an_installed_package_adds_a_controller_through_its_entry_point(builtin_table, monkeypatch, tmp_path):
    from logtool.replay.run import plant_models, replay
    from logtool.replay.scenarios import ReplayConfig
    from logtool.report import figures as F
    from logtool.sim.flight import FlightConfig, make_flight_controller

    _install(monkeypatch, PLUGINS)
    assert "p-only" not in registry._TABLE, "the entry points are read at the table's first use, not at import"
    builtin = tuple(s.name for s in registry._BUILTIN)
    assert registry.names() == builtin + ("p-only",), "an entry point's rows come after the built-in ones"
    import p_only

    assert registry.spec("p-only") is p_only.ROW
    # the CLI's choices and help
    assert f"<{'|'.join(builtin)}|p-only>" in runner.invoke(app, ["evaluate", "--help"], terminal_width=400).stdout
    assert "|p-only>" in runner.invoke(app, ["simulate", "--help"], terminal_width=400).stdout
    # through the command, on the seed's FOPTD plant with an input-step load
    out = tmp_path / "ev"
    r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--controllers", "p-only,autopilot",
                            "--scenario", "input-step", "--load", "0.4", "--no-timing", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.stderr
    rows = {x["controller"]: x for x in json.loads(r.stdout)["rows"]}
    assert set(rows) == {"p-only", "autopilot"} and rows["p-only"]["n"] == 1
    # a proportional correction holds the altitude better than no outer controller at all
    assert rows["p-only"]["max_error_m"] < rows["autopilot"]["max_error_m"], rows
    recs = json.loads((out / "results.json").read_text())["records"]
    assert [x["controller"] for x in recs] == ["p-only", "autopilot"]
    assert recs[0]["p"] is None and recs[0]["kp"] is None and recs[0]["stable"] is True
    # through the replay API, with a parameter of its config: kp = 0 is the autopilot alone
    recs2, traces = replay(plant_models("seed-foptd"), ["p-only"], "input-step", 0.4,
                           params={"p-only": {"kp": 0.0}}, rcfg=ReplayConfig(timing=False))
    auto = [x for x in recs if x["controller"] == "autopilot"][0]
    assert recs2[0]["max_error_m"] == pytest.approx(auto["max_error_m"], rel=1e-9), "kp = 0 is the autopilot alone"
    assert traces[0]["controller"] == "p-only"
    # the report's colour, label and order; the simulator's controller
    assert F.controller_colour("p-only") == "#e377c2" and F.controller_label("p-only") == "proportional only"
    assert F.controller_order(["p-only", "zz", "pid"]) == ["pid", "p-only", "zz"]
    assert isinstance(make_flight_controller(FlightConfig(controller="p-only")), p_only.POnly)
    with pytest.raises(ConfigError, match="unknown parameter"):
        registry.make_controller("p-only", 0.01, ki=1.0)
    # taken out again: not a choice, not in the report's order
    registry.unregister("p-only")
    assert "p-only" not in registry.names() and "p-only" not in F.CONTROLLER_ORDER
    r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--controllers", "p-only", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "'p-only': expected names from" in r.stderr


def test_a_broken_entry_point_is_a_warning_and_the_others_load(builtin_table, monkeypatch, tmp_path):
    dist = tmp_path / "logtool_broken-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: logtool-broken\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[logtool.controllers]\nmissing = no_such_module_for_logtool:ROW\nnot-a-row = broken_rows:NOT_A_ROW\n"
        "clash = broken_rows:CLASH\nbad-name = broken_bad_name:ROW\nfine = broken_rows:FINE\n")
    (tmp_path / "broken_rows.py").write_text(
        "from logtool.control.config import CommonConfig\nfrom logtool.control.registry import ControllerSpec\n"
        "from logtool.control.autopilot import Autopilot\n"
        "NOT_A_ROW = 42\n"
        "def build(ts_s, model, config):\n    return Autopilot(ts_s, config=config)\n"
        "CLASH = ControllerSpec('pid', CommonConfig, build, 'a second pid', '#000000')\n"
        "FINE = [ControllerSpec('fine-row', CommonConfig, build, 'loads beside the broken ones', '#010203')]\n")
    (tmp_path / "broken_bad_name.py").write_text(
        "from logtool.control.config import CommonConfig\nfrom logtool.control.registry import ControllerSpec\n"
        "ROW = ControllerSpec('p only', CommonConfig, print, 'a name with a space', '#000000')\n")
    _install(monkeypatch, tmp_path)
    builtin_pid = registry._TABLE["pid"]
    with pytest.warns(LogtoolWarning) as caught:
        names = registry.names()
    # (other installed distributions may add rows too: PYTHONPATH=tests/plugins adds p-only)
    assert names[:len(NAMES)] == NAMES and "fine-row" in names and "p only" not in names, names
    messages = sorted(str(w.message) for w in caught if "(broken_" in str(w.message) or "(no_such" in str(w.message))
    assert len(messages) == 4, messages
    assert messages[0].startswith("controller entry point 'bad-name' (broken_bad_name:ROW) skipped: ConfigError: "
                                  "controller name 'p only': expected a CLI-safe identifier"), messages
    assert messages[1] == ("controller entry point 'clash' (broken_rows:CLASH): controller 'pid' is already in "
                           "the table; its row is skipped")
    assert messages[2].startswith("controller entry point 'missing' (no_such_module_for_logtool:ROW) skipped: "
                                  "ModuleNotFoundError"), messages
    assert messages[3] == ("controller entry point 'not-a-row' (broken_rows:NOT_A_ROW) skipped: ConfigError: "
                           "it gives int: expected a ControllerSpec or a list of them")
    assert registry.spec("pid") is builtin_pid, "an entry point never replaces a row"
    # read once: the table is used again without reading (or warning) again
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert registry.make_controller("fine-row", 0.01).step(1.0, 0.5) == 1.0
        assert runner.invoke(app, ["evaluate", "--help"]).exit_code == 0


def test_a_row_registered_in_code_is_in_the_table_for_its_block(monkeypatch):
    _install(monkeypatch, PLUGINS)
    import p_only

    row = dataclasses.replace(p_only.ROW, name="p-only-in-code")
    with registry.registered(row):
        assert registry.names()[-1] == "p-only-in-code"
        assert isinstance(registry.make_controller("p-only-in-code", 0.01, kp=0.5), p_only.POnly)
    assert "p-only-in-code" not in registry.names()


def test_the_row_is_a_frozen_record():
    row = registry.spec("admc-smooth")
    with pytest.raises(dataclasses.FrozenInstanceError):
        row.colour = "#000000"
    with pytest.raises(TypeError):
        row.defaults["p"] = 9  # a read-only view
    d = row.to_dict()
    assert d["config_class"] == "AdmcConfig" and d["defaults"]["p"] == 4 and d["has_horizons"] is True


def test_the_table_imports_no_numerics_and_reads_the_entry_points_at_its_first_use():
    # the CLI reads the choices from the table while `logtool --help` must stay fast
    import os
    import subprocess
    import sys

    code = ("import sys, logtool.control.registry as r; read = r._ENTRY_POINTS_READ; n = r.names(); "
            "print(read, n[-1], sorted(m for m in ('numpy', 'scipy', 'pandas') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(PLUGINS)]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip() == "False p-only []", out
