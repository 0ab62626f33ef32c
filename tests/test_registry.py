"""The controller table: every row builds a controller of the protocol, and one row added here is
a controller of the CLI, the replay, the report and the simulator without editing another file."""

from __future__ import annotations

import dataclasses
import inspect
import json
from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.control import registry
from logtool.control.base import CommandLimits, Controller, HorizonController
from logtool.control.config import CommonConfig
from logtool.errors import ConfigError
from logtool.sysid.arx import SEED_PLANT

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]

#: the names the CLI took before the table (README, docs/replay.md), in the report's order
NAMES = ("autopilot", "pid", "pid-table-2.1", "pid-flown", "mrac", "dmc", "admc", "admc-smooth")
GAINS = {"kp": 0.5, "ki": 0.25, "kd": 0.0}


def _build(name: str):
    params = GAINS if registry.spec(name).gains == "flown" else {}
    return registry.make_controller(name, SEED_PLANT.ts_s, model=SEED_PLANT, **params)


def test_the_table_keeps_every_cli_name_and_the_default_comparison():
    assert registry.names() == NAMES
    assert registry.default_names() == ("autopilot", "pid", "mrac", "dmc", "admc", "admc-smooth")
    assert [s.name for s in registry.specs() if s.has_horizons] == ["dmc", "admc", "admc-smooth"]
    assert [s.name for s in registry.specs() if s.supervised] == ["admc", "admc-smooth"]


@pytest.mark.parametrize("name", NAMES)
def test_every_row_builds_a_controller_of_the_protocol(name):
    row = registry.spec(name)
    c = _build(name)
    assert isinstance(c, Controller), f"{name}: {type(c).__name__} is not a Controller"
    assert c.name == name and c.ts_s == SEED_PLANT.ts_s
    assert isinstance(c.config, row.config_class)
    # the replay steps every controller with the same signature (replay.loop.run_loop)
    step = inspect.signature(c.step).parameters
    assert list(step)[:3] == ["reference_m", "measurement_m", "disturbance"], (name, list(step))
    assert step["disturbance"].default is None
    assert isinstance(c, HorizonController) == row.has_horizons, name
    if row.has_horizons:
        assert (c.p, c.c) == ((4, 2) if name == "admc-smooth" else (5, 5))
        assert c.n_model == (8 if name == "admc-smooth" else c.s_nominal.size)
    c.reset(2.0, 2.0)
    u = c.step(2.0, 2.0, disturbance=0.0) if row.takes_disturbance else c.step(2.0, 2.0)
    assert u == pytest.approx(2.0, abs=0.2), f"{name}: at the equilibrium the command stays near the reference"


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
    assert [c for c, _ in mod.CONTROLLERS] == ["pid", "mrac", "admc", "admc-smooth"]
    assert flown == {c for c, _ in mod.CONTROLLERS}, "the committed sample flights are the table's sample rows"
    assert dict(mod.CONTROLLERS)["pid"] == GAINS


def test_register_refuses_a_duplicate_and_a_bad_row():
    with pytest.raises(ConfigError, match="already registered"):
        registry.register(registry.spec("pid"))
    with pytest.raises(ConfigError, match="colour"):
        registry.ControllerSpec("x", CommonConfig, lambda *a: None, "x", "blue")
    with pytest.raises(ConfigError, match="gains"):
        registry.ControllerSpec("x", CommonConfig, lambda *a: None, "x", "#000000", gains="guessed")
    with pytest.raises(ConfigError, match="unknown controller 'nope'"):
        registry.unregister("nope")


# ---------------------------------------------------------------- one file, one row, one test
@dataclass(frozen=True)
class POnlyConfig(CommonConfig):
    """A proportional controller's one gain."""

    kp: float = 0.8

    def validate(self) -> "POnlyConfig":
        self._validate_common()
        if not (self.kp >= 0.0):
            raise ConfigError(f"kp={self.kp!r}: expected a gain >= 0")
        return self


class POnly:
    """``u = r + kp (r - y)``, clipped: the smallest controller of the protocol."""

    name = "p-only"

    def __init__(self, ts_s: float, config: POnlyConfig) -> None:
        self.ts_s, self.config = ts_s, config
        self._limits = CommandLimits(config.max_correction_m, config.u_min_m, config.u_max_m)

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        pass

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        lo, hi = self._limits.bounds(reference_m)
        return min(max(reference_m + self.config.kp * (reference_m - measurement_m), lo), hi)


P_ONLY = registry.ControllerSpec("p-only", POnlyConfig, lambda ts_s, model, config: POnly(ts_s, config),
                                 "proportional only", "#e377c2")


def test_a_registered_controller_is_everywhere(tmp_path):
    from logtool.report import figures as F
    from logtool.replay.run import plant_models, replay
    from logtool.replay.scenarios import ReplayConfig
    from logtool.sim.flight import FlightConfig, make_flight_controller

    with registry.registered(P_ONLY):
        # the CLI's choices and help
        h = runner.invoke(app, ["evaluate", "--help"])
        assert "|admc-smooth|p-only>" in h.stdout, h.stdout
        assert "|p-only>" in runner.invoke(app, ["simulate", "--help"]).stdout
        # through the command, on the seed's FOPTD plant with an input-step load
        out = tmp_path / "ev"
        r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--controllers", "p-only,autopilot",
                                "--scenario", "input-step", "--load", "0.4", "--no-timing", "--out", str(out),
                                "--json"])
        assert r.exit_code == 0, r.stderr
        rows = {x["controller"]: x for x in json.loads(r.stdout)["rows"]}
        assert set(rows) == {"p-only", "autopilot"} and rows["p-only"]["n"] == 1
        # a proportional correction holds the altitude better than no outer controller at all
        assert rows["p-only"]["max_error_m"] < rows["autopilot"]["max_error_m"], rows
        recs = json.loads((out / "results.json").read_text())["records"]
        assert [x["controller"] for x in recs] == ["p-only", "autopilot"]
        assert recs[0]["p"] is None and recs[0]["kp"] is None and recs[0]["stable"] is True
        # through the replay API, with a parameter of its config
        recs2, traces = replay(plant_models("seed-foptd"), ["p-only"], "input-step", 0.4,
                               params={"p-only": {"kp": 0.0}}, rcfg=ReplayConfig(timing=False))
        auto = [x for x in recs if x["controller"] == "autopilot"][0]
        assert recs2[0]["max_error_m"] == pytest.approx(auto["max_error_m"], rel=1e-9), \
            "kp = 0 is the autopilot alone"
        assert traces[0]["controller"] == "p-only"
        # the report's colour, label and order; the simulator's controller
        assert F.controller_colour("p-only") == "#e377c2" and F.CONTROLLER_COLOURS["p-only"] == "#e377c2"
        assert F.controller_label("p-only") == "proportional only"
        assert F.controller_order(["p-only", "zz", "pid"]) == ["pid", "p-only", "zz"]
        assert isinstance(make_flight_controller(FlightConfig(controller="p-only")), POnly)
        with pytest.raises(ConfigError, match="unknown parameter"):
            registry.make_controller("p-only", 0.01, ki=1.0)
    # gone again: not a choice, not in the report's order
    assert "p-only" not in registry.names() and "p-only" not in F.CONTROLLER_ORDER
    r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--controllers", "p-only", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "'p-only': expected names from" in r.stderr


def test_the_row_is_a_frozen_record():
    row = registry.spec("admc-smooth")
    with pytest.raises(dataclasses.FrozenInstanceError):
        row.colour = "#000000"
    with pytest.raises(TypeError):
        row.defaults["p"] = 9  # a read-only view
    d = row.to_dict()
    assert d["config_class"] == "AdmcConfig" and d["defaults"]["p"] == 4 and d["has_horizons"] is True


def test_the_table_imports_no_numerics():
    # the CLI reads the choices from the table while `logtool --help` must stay fast
    import subprocess
    import sys

    code = ("import sys, logtool.control.registry as r; r.names(); "
            "print(sorted(m for m in ('numpy', 'scipy', 'pandas') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
