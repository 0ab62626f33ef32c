"""Remake every flight of ``sample_logs/`` from its row of :data:`FLIGHTS`.

Usage::

    .venv/bin/python scripts/make_sample_logs.py            # all flights
    .venv/bin/python scripts/make_sample_logs.py --check    # regenerate aside, compare bytes (log and sidecar)

Each row is (controller, load_kg, seed, controller parameters).  A flight's
log is ``<controller>_<load in g>g_s<seed>.bin`` beside its
``.truth.json``.  Which controllers fly, with which parameters, is the
controller table's ``sample_params`` (``logtool/control/registry.py``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from logtool.control import registry  # noqa: E402
from logtool.sim import FlightConfig, simulate, write_flight  # noqa: E402

OUT = ROOT / "sample_logs"

#: (controller, its parameters) flown in the seed's final experiment (section 4.5): the rows of
#: the controller table with ``sample_params`` (PID and MRAC with the "adjusted PID" gains,
#: registry.ADJUSTED_PID; standard and smoothed ADMC with their defaults).
CONTROLLERS = [(s.name, dict(s.sample_params)) for s in registry.specs() if s.sample_params is not None]
LOADS_KG = (0.3, 0.4)  # the seed's two sand bags
SEEDS = (1, 2, 3)      # three flights for each controller and load

#: One row per flight: (controller, load_kg, seed, controller parameters).
FLIGHTS = [(c, load, seed, params) for c, params in CONTROLLERS for load in LOADS_KG for seed in SEEDS]


def flight_name(controller: str, load_kg: float, seed: int) -> str:
    return f"{controller}_{int(round(load_kg * 1000))}g_s{seed}.bin"


def config_for(controller: str, load_kg: float, seed: int, params: dict) -> FlightConfig:
    return FlightConfig(load_kg=load_kg, seed=seed, controller=controller, controller_params=dict(params))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="regenerate in a temporary folder and compare each log and sidecar with the files")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    bad = 0
    for controller, load, seed, params in FLIGHTS:
        name = flight_name(controller, load, seed)
        flight = simulate(config_for(controller, load, seed, params))
        path = args.out / name
        if args.check:
            with tempfile.TemporaryDirectory() as tmp:
                differ = [old.name for old, new in zip((path, path.with_name(path.stem + ".truth.json")),
                                                       write_flight(flight, Path(tmp) / name))
                          if not old.exists() or old.read_bytes() != new.read_bytes()]
            bad += bool(differ)
            print(f"{name}: {'DIFFERENT: ' + ', '.join(differ) if differ else 'same bytes'}")
            continue
        write_flight(flight, path)
        s = flight.summary
        print(f"{name}: {path.stat().st_size / 1000:.0f} kB, release {s['release_t_s']:.2f} s, "
              f"before {s['altitude_before_release_m']:.2f} m, rise {s['rise_m']:.2f} m, "
              f"settle {s['settle_time_s']} s")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
