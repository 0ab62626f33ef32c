"""A simulated delivery fleet: vehicles x days x flights, two of them wearing out.

:func:`plan_fleet` lays out every flight of a :class:`FleetConfig`;
:func:`write_fleet` flies and writes them (``DIR/<vehicle>/<vehicle>-<date>-<n>.bin``
with its ``.truth.json``) and ``DIR/fleet.json``, the fleet's own truth: which
vehicles degrade and how.

Each vehicle has a serial number (``BRD_SERIAL_NUM`` 1001, 1002, ...; its
vehicle id ``sn1001`` ...) and its own, constant, build scatter: mass
+/-3 %, battery internal resistance 25-35 mOhm, vibration levels +/-15 %.
Each flight is a short delivery (``duration_s``, default 60 s): take-off,
hover, the parcel (0.25-0.40 kg) dropped at 24-28 s, hover, landing, with
the day's weather (gust standard deviation 0.1-0.6 m/s, +/-0.05 per
flight) and the maintenance messages (``BAT``, ``VIBE``, ``RATE``, ``GPS``).
Flights are spread over each day from 08:00 UTC.

Two vehicles degrade, linearly in time from the first day (f = 0) to the last
(f = 1):

* the second vehicle (``worn_motor``): motor 3's thrust factor falls from
  1 to ``1 - motor_wear`` (default 0.25; the hover throttle rises by about
  7 %, motor 3 runs higher than the others, and the vibration rises);
* the last vehicle (``aging_battery``): its battery's internal resistance
  rises by ``battery_aging`` (default 1.5, i.e. to 2.5 times its first value;
  the voltage sag under the hover load rises with it).

The others stay as built.  The fleet is a pure function of ``seed``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._jsonio import write_json
from ..errors import ConfigError
from .airframe import AirframeParams
from .battery import BatteryParams
from .flight import FlightConfig
from .vehicle import VehicleParams

FLEET_SCHEMA = "logtool.sim-fleet"
FLEET_VERSION = 1
WORN_MOTOR = 2  # motor number (1-based) that wears on the worn-motor vehicle
DAY_START_H = 8.0
DAY_SPAN_H = 10.0


@dataclass(frozen=True)
class FleetConfig:
    """Size, seed and degradation of a simulated fleet (see the module docstring)."""

    vehicles: int = 8
    days: int = 20
    flights_per_day: int = 3
    seed: int = 1
    start_date: str = "2026-11-02"
    duration_s: float = 60.0
    motor_wear: float = 0.25
    battery_aging: float = 1.5
    controller: str = "pid"

    def __post_init__(self) -> None:
        for name, lo in (("vehicles", 3), ("days", 2), ("flights_per_day", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"--{name.replace('_', '-')} {v!r}: expected a whole number >= {lo}"
                                  + (" (two vehicles degrade, at least one stays healthy)" if name == "vehicles" else ""))
        if self.vehicles > 999 or self.days > 3650 or self.flights_per_day > 24:
            raise ConfigError(f"fleet {self.vehicles} vehicles x {self.days} days x {self.flights_per_day} flights: "
                              "expected at most 999 vehicles, 3650 days, 24 flights a day")
        try:
            _dt.date.fromisoformat(self.start_date)
        except (TypeError, ValueError):
            raise ConfigError(f"--start-date {self.start_date!r}: expected a date YYYY-MM-DD") from None
        if not (0.0 <= self.motor_wear <= 0.5):
            raise ConfigError(f"motor_wear = {self.motor_wear!r}: expected 0..0.5 (the fraction of thrust lost)")
        if not (0.0 <= self.battery_aging <= 5.0):
            raise ConfigError(f"battery_aging = {self.battery_aging!r}: expected 0..5 (relative rise of resistance)")

    @property
    def worn_motor_vehicle(self) -> str:
        return vehicle_id(1)

    @property
    def aging_battery_vehicle(self) -> str:
        return vehicle_id(self.vehicles - 1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def vehicle_id(index: int) -> str:
    """The id of the vehicle with serial number ``1001 + index`` (the ingest's rule gives it too)."""
    return f"sn{1001 + index}"


@dataclass(frozen=True)
class PlannedFlight:
    vehicle: str
    day: int
    number: int
    path: str
    config: FlightConfig


def plan_fleet(cfg: FleetConfig, out_dir: str | Path = ".") -> list[PlannedFlight]:
    """Every flight of the fleet with its :class:`FlightConfig`, in vehicle, day, flight order."""
    out_dir = Path(out_dir)
    start = _dt.datetime.fromisoformat(cfg.start_date).replace(tzinfo=_dt.timezone.utc)
    builds = np.random.default_rng([cfg.seed, 0])
    weather = np.random.default_rng([cfg.seed, 1]).uniform(0.1, 0.6, size=cfg.days)
    plan = []
    for v in range(cfg.vehicles):
        vid = vehicle_id(v)
        mass = 0.55 * (1.0 + float(builds.uniform(-0.03, 0.03)))
        r0 = float(builds.uniform(0.025, 0.035))
        vib = 1.0 + float(builds.uniform(-0.15, 0.15))
        rng = np.random.default_rng([cfg.seed, 2, v])
        for d in range(cfg.days):
            for k in range(cfg.flights_per_day):
                slot = DAY_SPAN_H / cfg.flights_per_day
                hour = DAY_START_H + k * slot + float(rng.uniform(0.0, 0.5 * slot))
                when = start + _dt.timedelta(days=d, hours=hour)
                f = (d + (hour - DAY_START_H) / 24.0) / (cfg.days - 1)
                scale = [1.0] * 4
                if vid == cfg.worn_motor_vehicle:
                    scale[WORN_MOTOR - 1] = 1.0 - cfg.motor_wear * f
                res = r0 * (1.0 + cfg.battery_aging * f) if vid == cfg.aging_battery_vehicle else r0
                af = AirframeParams()
                config = FlightConfig(
                    load_kg=round(float(rng.uniform(0.25, 0.40)), 2),
                    release_t_s=round(float(rng.uniform(24.0, 28.0)), 1),
                    duration_s=cfg.duration_s,
                    seed=int(rng.integers(0, 2**31 - 1)),
                    controller=cfg.controller,
                    gust_m_s=round(max(0.0, float(weather[d] + rng.uniform(-0.05, 0.05))), 3),
                    vehicle=VehicleParams(mass_kg=round(mass, 4), motor_thrust_scale=tuple(scale)),
                    battery=BatteryParams(internal_resistance_ohm=res),
                    airframe=dataclasses.replace(af, vibe_xy_m_s2=af.vibe_xy_m_s2 * vib,
                                                 vibe_z_m_s2=af.vibe_z_m_s2 * vib),
                    maintenance_messages=True,
                    utc_start=when.strftime("%Y-%m-%dT%H:%M:%SZ"),
                    serial_number=1001 + v,
                )
                name = f"{vid}-{when:%Y%m%d}-{k + 1}.bin"
                plan.append(PlannedFlight(vid, d, k + 1, str(out_dir / vid / name), config))
    return plan


def _fly(item: PlannedFlight) -> str:
    from .flight import simulate
    from .write import write_flight

    path, _ = write_flight(simulate(item.config), item.path)
    return str(path)


def fleet_truth(cfg: FleetConfig) -> dict:
    """``fleet.json``: the configuration and which vehicles degrade, how."""
    return {
        "config": cfg.to_dict(),
        "vehicles": [vehicle_id(v) for v in range(cfg.vehicles)],
        "degrading": {
            cfg.worn_motor_vehicle: f"motor {WORN_MOTOR} thrust factor falls linearly to "
                                    f"{1.0 - cfg.motor_wear:g} of nominal by the last day",
            cfg.aging_battery_vehicle: f"battery internal resistance rises linearly to "
                                       f"{1.0 + cfg.battery_aging:g} times its first value by the last day",
        },
    }


def write_fleet(cfg: FleetConfig, out_dir: str | Path, jobs: int = 1, progress=None) -> list[str]:
    """Fly every flight of ``cfg`` into ``out_dir`` (``jobs`` processes); the paths written.

    All or nothing: the fleet is written into a temporary folder beside ``out_dir``
    and put in its place at the end (:func:`logtool._jsonio.atomic_dir`), so a failure
    leaves the previous output as it was; a folder holding files logtool did not
    write there is refused before any flight is flown.
    """
    from .._jsonio import atomic_dir
    from .._parallel import run_jobs

    out = Path(out_dir)
    with atomic_dir(out, kind="fleet") as tmp:
        plan = plan_fleet(cfg, tmp)
        for vid in {p.vehicle for p in plan}:
            (tmp / vid).mkdir(exist_ok=True)
        written = run_jobs(_fly, plan, jobs=jobs, progress=progress)
        write_json(tmp / "fleet.json", fleet_truth(cfg), FLEET_SCHEMA, FLEET_VERSION)
    return [str(out / Path(p).relative_to(tmp)) for p in written]

__all__ = ["FleetConfig", "PlannedFlight", "plan_fleet", "write_fleet", "fleet_truth", "vehicle_id",
           "FLEET_SCHEMA", "FLEET_VERSION"]
