"""Remake every flight of ``sample_logs/`` from its row of :data:`FLIGHTS`.

Usage::

    .venv/bin/python scripts/make_sample_logs.py            # all flights
    .venv/bin/python scripts/make_sample_logs.py --check    # regenerate aside, compare bytes (log and sidecar)

Each row is (controller, load_kg, seed, controller parameters).  A flight's
log is ``<controller>_<load in g>g_s<seed>.bin`` beside its
``.truth.json``.  The controllers developer adds rows for mrac / admc /
admc-smooth as those controllers land.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from logtool.sim import FlightConfig, simulate, write_flight  # noqa: E402

OUT = ROOT / "sample_logs"

#: The "adjusted PID" of the seed's final experiment (section 4.5.2, whose gains
#: the seed does not give): the outer altitude loop on top of the inner loop.
#: Table 2.1's gains (kp 8.15) were tuned for thrust, not for an altitude command,
#: and make the outer loop so stiff that the release hardly shows.
ADJUSTED_PID = {"kp": 0.5, "ki": 0.25, "kd": 0.0}

#: (controller, its parameters) flown in the seed's final experiment (section 4.5).
CONTROLLERS = [
    ("pid", ADJUSTED_PID),
    # Adaptive PID (section 4.5.3): "the PID part is maintained", so the same
    # adjusted gains, with the MIT-rule gain adaptation of logtool.control.mrac.
    ("mrac", ADJUSTED_PID),
    # Standard ADMC (section 4.5.4) with the defaults of logtool.control.config
    # (p 5, c 5, r 0.5, alpha 0.7, RLS lambda 0.98 / rho 1000, eq. 4.1 supervisor).
    ("admc", {}),
    # Smoothed ADMC (section 4.5.5, Table 4.2: p 4, c 2, r 0.5, alpha 0.82, 8 points).
    ("admc-smooth", {}),
]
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
