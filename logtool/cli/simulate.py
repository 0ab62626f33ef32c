"""``logtool simulate``: fly a simulated load-drop flight and write it as a DataFlash log."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Table

from .._jsonio import check_writable, output_dir
from ..errors import ConfigError, OutputError
from ..sim.flight import FlightConfig
from .app import app

# The command's defaults are the simulator's, so the two cannot drift apart.
_DEFAULT = FlightConfig()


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
    if out.suffix.lower() != ".bin":
        raise ConfigError(f"--out {out}: expected a path ending in .bin")
    if out.is_dir():
        raise OutputError(f"cannot write {out}: it is a directory")
    # a missing folder is created, as by every command's --out; then probed (before the work)
    folder = out.parent if str(out.parent) else Path(".")
    check_writable(folder, f"--out {out}: folder", folder=True)
    output_dir(folder, f"--out {out}: folder")
    return check_writable(out)


@app.command("simulate")
def simulate_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Output log (.bin); its sidecar <name>.truth.json goes beside it."),
    load: float = typer.Option(_DEFAULT.load_kg, "--load", help="Payload mass (kg) released in flight (seed: 0.3 and 0.4)."),
    release_at: float = typer.Option(_DEFAULT.release_t_s, "--release-at", help="Release time, seconds since boot."),
    controller: str = typer.Option(_DEFAULT.controller, "--controller", help="Outer-loop controller: pid, mrac, dmc, admc, admc-smooth."),
    param: Optional[List[str]] = typer.Option(None, "--param", help="Controller parameter NAME=VALUE (repeatable)."),
    gust: float = typer.Option(_DEFAULT.gust_m_s, "--gust", help="Vertical gust standard deviation (m/s)."),
    baro_noise: float = typer.Option(_DEFAULT.baro_noise_m, "--baro-noise", help="Barometer white noise (m, standard deviation)."),
    rfnd_noise: float = typer.Option(_DEFAULT.rfnd_noise_m, "--rfnd-noise", help="Rangefinder noise at short range (m)."),
    seed: int = typer.Option(_DEFAULT.seed, "--seed", help="Random seed; the same seed gives the same log, byte for byte."),
    duration: float = typer.Option(_DEFAULT.duration_s, "--duration", help="Flight length (s), at least 40."),
    nudges: bool = typer.Option(_DEFAULT.nudges, "--nudges/--no-nudges", help="Pilot's small altitude nudges in hover."),
) -> None:
    """Simulate the seed's load-drop flight (section 4.5) and write a DataFlash log.

    Example:

    \b
        logtool simulate --load 0.4 --seed 1 --out flight.bin
    """
    from ..sim import simulate, write_flight

    out = _check_out(out)
    if load < 0:
        raise ConfigError(f"--load {load}: a mass cannot be negative (expected kg >= 0)")
    config = FlightConfig(load_kg=load, release_t_s=release_at, duration_s=duration, seed=seed,
                          controller=controller, controller_params=_parse_params(param), gust_m_s=gust,
                          baro_noise_m=baro_noise, rfnd_noise_m=rfnd_noise, nudges=nudges)
    flight = simulate(config)
    bin_path, truth_path = write_flight(flight, out)
    s = flight.summary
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
