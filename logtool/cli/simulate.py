"""``logtool simulate``: fly a simulated load-drop flight and write it as a DataFlash log."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import List, Optional

import typer

from ..errors import ConfigError, OutputError
from ._rich import Console, Table
from .app import command_app
from .choices import Choices, simulated_controller_names

# The command's defaults are the simulator's (``FlightConfig()``), written out so that
# --help need not import the simulator's numerics; tests/test_cli_lazy.py fails when
# one differs from FlightConfig's.
_DEFAULT = SimpleNamespace(load_kg=0.4, release_t_s=40.0, controller="pid", gust_m_s=0.3, baro_noise_m=0.1,
                           rfnd_noise_m=0.02, seed=1, duration_s=100.0, nudges=True)


def _parse_params(items: list[str] | None) -> dict:
    params: dict = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--param {item!r}: expected NAME=VALUE (for instance kp=0.5)")
        name, value = item.split("=", 1)
        name = name.strip()
        try:
            params[name] = json.loads(value)
        except json.JSONDecodeError:
            params[name] = value
    return params


def _check_out(out: Path) -> Path:
    from .._jsonio import check_writable, output_dir

    if out.suffix.lower() != ".bin":
        raise ConfigError(f"--out {out}: expected a path ending in .bin")
    if out.is_dir():
        raise OutputError(f"cannot write {out}: it is a directory")
    # a missing folder is created, as by every command's --out; then probed (before the work)
    folder = out.parent if str(out.parent) else Path(".")
    check_writable(folder, f"--out {out}: folder", folder=True)
    output_dir(folder, f"--out {out}: folder")
    return check_writable(out)


app = command_app()


@app.command("simulate")
def simulate_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Output log (.bin); its sidecar <name>.truth.json goes beside it. "
                                                      "With --fleet, the fleet's folder."),
    load: float = typer.Option(_DEFAULT.load_kg, "--load", help="Payload mass (kg) released in flight (seed: 0.3 and 0.4)."),
    release_at: float = typer.Option(_DEFAULT.release_t_s, "--release-at", help="Release time, seconds since boot."),
    controller: str = typer.Option(_DEFAULT.controller, "--controller", parser=Choices(simulated_controller_names),
                                   help="Outer-loop controller (pid-flown and a pid with --param kp, ki and kd "
                                        "fly the given gains)."),
    param: Optional[List[str]] = typer.Option(None, "--param", help="Controller parameter NAME=VALUE (repeatable)."),
    gust: float = typer.Option(_DEFAULT.gust_m_s, "--gust", help="Vertical gust standard deviation (m/s)."),
    baro_noise: float = typer.Option(_DEFAULT.baro_noise_m, "--baro-noise", help="Barometer white noise (m, standard deviation)."),
    rfnd_noise: float = typer.Option(_DEFAULT.rfnd_noise_m, "--rfnd-noise", help="Rangefinder noise at short range (m)."),
    seed: int = typer.Option(_DEFAULT.seed, "--seed", help="Random seed; the same seed gives the same log, byte for byte."),
    duration: float = typer.Option(_DEFAULT.duration_s, "--duration", help="Flight length (s), at least 40."),
    nudges: bool = typer.Option(_DEFAULT.nudges, "--nudges/--no-nudges", help="Pilot's small altitude nudges in hover."),
    maintenance: bool = typer.Option(False, "--maintenance/--no-maintenance",
                                     help="Also log BAT, VIBE, RATE and GPS (always on with --fleet)."),
    fleet: bool = typer.Option(False, "--fleet", help="A fleet: vehicles x days x flights a day into --out (a folder); "
                                                      "two vehicles degrade (docs/fleet.md)."),
    vehicles: int = typer.Option(8, "--vehicles", help="With --fleet: number of vehicles (at least 3)."),
    days: int = typer.Option(20, "--days", help="With --fleet: days flown (at least 2)."),
    flights_per_day: int = typer.Option(3, "--flights-per-day", help="With --fleet: flights per vehicle and day."),
    start_date: str = typer.Option("2026-11-02", "--start-date", help="With --fleet: first day (UTC), YYYY-MM-DD."),
    jobs: int = typer.Option(1, "--jobs", help="With --fleet: processes flying the flights."),
    as_json: bool = typer.Option(False, "--json", help="Print the flight's table (or the fleet's summary) as JSON "
                                                       "on stdout."),
) -> None:
    """Simulate the seed's load-drop flight (section 4.5) and write a DataFlash log; or a fleet of them.

    Example:

    \b
        logtool simulate --load 0.4 --seed 1 --out flight.bin
        logtool simulate --fleet --vehicles 8 --days 20 --flights-per-day 3 --out fleet/
    """
    from ..sim import simulate, write_flight
    from ..sim.flight import FlightConfig

    if fleet:
        _fleet(out, vehicles, days, flights_per_day, seed, start_date, duration, controller, jobs, as_json)
        return
    out = _check_out(out)
    if load < 0:
        raise ConfigError(f"--load {load}: a mass cannot be negative (expected kg >= 0)")
    config = FlightConfig(load_kg=load, release_t_s=release_at, duration_s=duration, seed=seed,
                          controller=controller, controller_params=_parse_params(param), gust_m_s=gust,
                          baro_noise_m=baro_noise, rfnd_noise_m=rfnd_noise, nudges=nudges,
                          maintenance_messages=maintenance)
    flight = simulate(config)
    bin_path, truth_path = write_flight(flight, out)
    s = flight.summary
    if as_json:
        _print_json({"log": str(bin_path), "truth": str(truth_path), "load_kg": load, "controller": controller,
                     **{k: s.get(k) for k in _SUMMARY_KEYS}, "log_size_kb": bin_path.stat().st_size / 1000.0})
        return
    console = Console()
    t = Table(title=f"Simulated flight {bin_path.name}")
    t.add_column("quantity")
    t.add_column("value", justify="right")

    def row(label, value, fmt="{:.2f}"):
        t.add_row(label, "-" if value is None else fmt.format(value))

    row("load (kg)", load, "{:g}")
    row("controller", controller, "{}")
    row("release (s)", s.get("release_t_s"))
    row("altitude before release (m)", s.get("altitude_before_release_m"))
    row("altitude after release (m)", s.get("altitude_after_release_m"))
    row("rise (m)", s.get("rise_m"))
    row("settling time, +/-0.15 m (s)", s.get("settle_time_s"))
    row("log size (kB)", bin_path.stat().st_size / 1000.0, "{:.0f}")
    console.print(t)
    console.print(f"wrote {bin_path} and {truth_path}")


#: the flight summary's quantities in the table (and in ``--json``)
_SUMMARY_KEYS = ("release_t_s", "altitude_before_release_m", "altitude_after_release_m", "rise_m", "settle_time_s")


def _print_json(doc: dict) -> None:
    from .._jsonio import to_jsonable

    typer.echo(json.dumps(to_jsonable(doc), indent=2, allow_nan=False))


def _fleet(out: Path, vehicles: int, days: int, flights_per_day: int, seed: int, start_date: str,
           duration: float, controller: str, jobs: int, as_json: bool = False) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .._parallel import check_jobs
    from ..sim.fleet import FleetConfig, write_fleet
    from .app import stderr_is_terminal

    check_jobs(jobs)
    # the single flight's 100 s default is long for a fleet: short delivery flights unless asked
    cfg = FleetConfig(vehicles=vehicles, days=days, flights_per_day=flights_per_day, seed=seed,
                      start_date=start_date, duration_s=60.0 if duration == _DEFAULT.duration_s else duration,
                      controller=controller)
    if out.suffix.lower() == ".bin" or (out.exists() and not out.is_dir()):
        raise ConfigError(f"--out {out}: with --fleet, expected a folder")
    with Progress(TextColumn("simulate fleet"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True, disable=not stderr_is_terminal()) as bar:
        task = bar.add_task("flights", total=vehicles * days * flights_per_day)
        paths = write_fleet(cfg, out, jobs=jobs, progress=lambda d, t: bar.update(task, completed=d, total=t))
    if as_json:
        _print_json({"flights": len(paths), "vehicles": vehicles, "out": str(out), "truth": str(out / "fleet.json"),
                     "degrading": {"motor_wear": cfg.worn_motor_vehicle, "battery": cfg.aging_battery_vehicle}})
        return
    Console().print(f"wrote {len(paths)} flights of {vehicles} vehicles into {out} (fleet truth: {out / 'fleet.json'}); "
                    f"degrading: {cfg.worn_motor_vehicle} (motor wear), {cfg.aging_battery_vehicle} (battery)")
