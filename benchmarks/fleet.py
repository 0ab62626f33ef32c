"""Fleet ingest benchmark: the same simulated logs ingested serially and on a 2-worker LocalCluster.

Generates (once, cached in ``benchmarks/_work/fleet-logs``) a simulated fleet
of at least 500 logs (default 10 vehicles x 25 days x 2 flights of 60 s,
:mod:`logtool.sim.fleet`), then ingests it twice into fresh datasets:

* ``--scheduler synchronous``: every review in this process, one after the other;
* a ``distributed.LocalCluster`` of 2 worker processes (one thread each).

It prints the wall time and logs/s of each, their ratio, the per-log cost
(serial seconds per log), the dataset's bytes per flight, checks that both
datasets hold the same rows, and the paper estimate for a fleet flying
``--per-day`` flights a day (default 1e5): workers = flights/day x per-log
cost / 86 400 s (at 100 % use; the README adds the margin), dataset bytes per
day = flights/day x bytes per flight.

    nice python benchmarks/fleet.py [--vehicles 10 --days 25 --flights-per-day 2] [--per-day 100000]
    nice python benchmarks/fleet.py --generate-only   # make the cached fleet now, time later
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "benchmarks" / "_work"
sys.path.insert(0, str(ROOT))
# as the CLI does: one BLAS thread per process, the parallelism is in the processes
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=10)
    ap.add_argument("--days", type=int, default=25)
    ap.add_argument("--flights-per-day", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--per-day", type=float, default=1e5)
    ap.add_argument("--generate-only", action="store_true", help="Make the cached fleet and stop (no timing).")
    args = ap.parse_args()

    import pyarrow as pa
    import pyarrow.parquet as pq

    from logtool.fleet.ingest import find_logs, ingest
    from logtool.fleet.query import read_table
    from logtool.fleet.dataset import TABLES
    from logtool.sim.fleet import FleetConfig, write_fleet

    cfg = FleetConfig(vehicles=args.vehicles, days=args.days, flights_per_day=args.flights_per_day, seed=11)
    n = args.vehicles * args.days * args.flights_per_day
    if n < 500:
        sys.exit(f"benchmark: {n} logs; the benchmark ingests at least 500")
    logs = WORK / f"fleet-logs-{args.vehicles}x{args.days}x{args.flights_per_day}"
    if not (logs / "fleet.json").is_file() or len(find_logs([logs])) != n:
        shutil.rmtree(logs, ignore_errors=True)
        t0 = time.perf_counter()
        write_fleet(cfg, logs, jobs=2)
        print(f"generated {n} logs in {time.perf_counter() - t0:.0f} s into {logs}")
    paths = find_logs([logs])
    if args.generate_only:
        return
    log_bytes = sum(os.path.getsize(p) for p in paths)
    print(f"{len(paths)} logs, {log_bytes / len(paths) / 1e3:.0f} kB each on average; "
          f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    timings = {}
    datasets = {}
    for name, kw in (("serial (--scheduler synchronous)", {"scheduler": "synchronous"}),
                     (f"LocalCluster, {args.workers} workers", {"workers": args.workers})):
        ds = WORK / ("ds-serial" if "serial" in name else "ds-cluster")
        shutil.rmtree(ds, ignore_errors=True)
        t0 = time.perf_counter()
        r = ingest(paths, ds, **kw)
        dt = time.perf_counter() - t0
        assert r.committed == len(paths) and r.failed == 0, r
        timings[name] = dt
        datasets[name] = ds
        print(f"{name}: {dt:.1f} s, {len(paths) / dt:.2f} logs/s "
              f"(load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())})")
    (serial_name, serial_s), (cluster_name, cluster_s) = timings.items()
    print(f"ratio (cluster logs/s over serial logs/s): {serial_s / cluster_s:.2f}")
    a, b = datasets.values()
    same = all(read_table(a, f"SELECT * FROM {t} ORDER BY ALL").astype(str).equals(
        read_table(b, f"SELECT * FROM {t} ORDER BY ALL").astype(str)) for t in TABLES)
    print(f"rows of the two datasets identical: {same}")
    ds_bytes = _folder_bytes(a)
    # the same rows with each table compacted into one file (what a periodic compaction would keep)
    compact = WORK / "ds-compacted"
    shutil.rmtree(compact, ignore_errors=True)
    compact.mkdir()
    for t in TABLES:
        df = read_table(a, f"SELECT * FROM {t}")
        if len(df):
            pq.write_table(pa.Table.from_pandas(df, preserve_index=False), compact / f"{t}.parquet")
    compact_b = _folder_bytes(compact) / len(paths)
    per_log_s = serial_s / len(paths)
    per_flight_b = ds_bytes / len(paths)
    workers = args.per_day * per_log_s / 86400.0
    print(f"per-log cost (serial): {per_log_s * 1e3:.0f} ms; dataset: {ds_bytes / 1e6:.2f} MB, "
          f"{per_flight_b / 1e3:.1f} kB per flight ({len(list(a.rglob('*.parquet')))} Parquet files); "
          f"compacted to one file per table: {compact_b / 1e3:.2f} kB per flight")
    print(f"paper estimate for {args.per_day:.0e} flights/day: {workers:.1f} worker processes busy around the clock "
          f"(flights/day x {per_log_s:.3f} s / 86400 s), {math.ceil(workers * 2)} with 2x margin for peaks; "
          f"dataset {args.per_day * per_flight_b / 1e9:.2f} GB/day as ingested "
          f"({args.per_day * compact_b / 1e9:.3f} GB/day compacted, {args.per_day * compact_b * 365 / 1e12:.2f} TB/year)")


if __name__ == "__main__":
    main()
