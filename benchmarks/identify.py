"""Identification benchmark: ARX221 on 1e6 samples, RLS on 1e5 samples, each vertical loop
(:mod:`logtool.sysid.loops`) on one hour of simulated flight, and ``logtool identify`` end to
end on it.

Targets on a 2-core machine: < 0.5 s, < 1 s, all loops together < 5 s, < 5 s.

The one-hour flight (3600 s, release at 1800 s) is simulated once into a
cache folder (10-20 s, not timed); the identify run is timed in a
fresh subprocess (imports included, as a user sees it).

    python benchmarks/identify.py [--cache DIR] [--repeat 3] [--duration 3600]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from logtool.sysid import SEED_PLANT, fit_arx, rls_arx  # noqa: E402


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _seed_plant_data(n: int, seed: int):
    """The seed's plant (eq. 2.54-2.55) driven by a +-1 input held 20 samples, 1 % output noise."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-1.0, 1.0], n // 20), 20)
    return u, SEED_PLANT.simulate(u) + 0.01 * rng.normal(size=n)


def bench_arx(repeat: int) -> float:
    u, y = _seed_plant_data(1_000_000, 0)
    return _best(lambda: fit_arx(u, y, na=2, nb=2, nk=1), repeat)


def bench_rls(repeat: int) -> float:
    u, y = _seed_plant_data(100_000, 1)
    return _best(lambda: rls_arx(u, y, na=2, nb=2, nk=1), repeat)


def make_hour(cache: Path, duration_s: float = 3600.0) -> list[Path]:
    from logtool import sim

    cache.mkdir(parents=True, exist_ok=True)
    p = cache / ("hour.bin" if duration_s == 3600.0 else f"flight-{duration_s:g}s.bin")
    if not p.exists():
        cfg = sim.FlightConfig(duration_s=duration_s, release_t_s=duration_s / 2, seed=100, load_kg=0.4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim.write_flight(sim.simulate(cfg), p)
    return [p]


def bench_loops(path: Path, repeat: int) -> dict:
    """Seconds per loop (best of ``repeat``): channels onto the grid, scans, baselines, band, verdict."""
    from logtool.io import read_log
    from logtool.sysid import loops
    from logtool.sysid.data import LogSource
    from logtool.sysid.pipeline import airborne_window

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(path)
        window = airborne_window(LogSource(log), 0.04)
        out = {}
        for name, pairs in loops.LOOPS:
            def one(name=name, pairs=pairs):
                loops.identify_loop(loops.loop_data(log, name, pairs, window))
            out[name] = _best(one, repeat)
    return out


def bench_cli(paths: list[Path], out: Path, repeat: int) -> float:
    cmd = [sys.executable, "-m", "logtool", "identify", *map(str, paths), "--output", "CTUN.Alt", "--out", str(out)]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
        if r.returncode != 0:
            raise SystemExit(f"logtool identify failed: {r.stderr.strip()}")
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "logtool-bench-identify")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=3600.0, help="simulated flight, s (3600: the target's)")
    args = ap.parse_args()
    t_arx = bench_arx(args.repeat)
    print(f"ARX221 least squares, 1e6 samples:          {t_arx:7.3f} s  (target < 0.5 s)")
    t_rls = bench_rls(args.repeat)
    print(f"RLS (lambda 0.98) ARX221, 1e5 samples:     {t_rls:7.3f} s  (target < 1 s)")
    paths = make_hour(args.cache, args.duration)
    per_loop = bench_loops(paths[0], args.repeat)
    for name, t in per_loop.items():
        print(f"loop {name:<8}, {args.duration:g} s simulated flight: {t:7.3f} s")
    print(f"all loops, {args.duration:g} s simulated flight:        {sum(per_loop.values()):7.3f} s  (target < 5 s "
          "at 3600 s)")
    t_cli = bench_cli(paths, args.cache / "hour.model.json", args.repeat)
    mb = sum(p.stat().st_size for p in paths) / 1e6
    print(f"logtool identify, {args.duration:g} s simulated flight ({mb:.0f} MB): {t_cli:7.3f} s  (target < 5 s "
          "at 3600 s)")


if __name__ == "__main__":
    main()
