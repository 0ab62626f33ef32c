"""Fleet ingest benchmark: the same simulated logs ingested synchronously, on 1 and on 2 local workers.

Generates once (cached in ``benchmarks/_work/``) a simulated fleet of 10
vehicles flying 2 flights a day (60-s delivery flights, :mod:`logtool.sim.fleet`)
with enough days for ``--logs`` logs (default 500), then ingests the same logs
three times, one after the other in this process, each into a fresh dataset:

* ``--scheduler synchronous``: every batch reviewed in the ingest's process;
* a ``distributed.LocalCluster`` of 1 worker process, then of 2 (one thread
  each; each cluster started once, its start-up included in the wall time).

Each is ``logtool fleet ingest ... --json`` in a process of its own, as a user
runs it: every run pays its imports (the workers' in parallel), none is
warmed by another.  It prints each run's wall time (the process's), logs/s and ratio to the synchronous run; the
per-log figures (the review, the client's commit, the cluster's overhead over
the synchronous run with and without its start-up); checks that the three
datasets hold the same rows; compacts one (``fleet compact``) and prints its
sizes; and the paper estimate for a cluster of ``--paper-workers`` workers
(default 16): ``min(W / review per log, 1 / client per log)`` logs/s, the
client being the limit from ``review per log / client per log`` workers on
(client per log: the ingest process's CPU time per log once its cluster is
up, commits, Dask client and the local scheduler together).

    nice python benchmarks/fleet.py                 # 500 logs: the figures for the README (a quiet machine)
    nice python benchmarks/fleet.py --logs 24       # a quick check that it runs
    nice python benchmarks/fleet.py --generate-only # make the cached fleet now, time later
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "benchmarks" / "_work"
sys.path.insert(0, str(ROOT))
# as the CLI does: one BLAS thread per process, the parallelism is in the processes
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
VEHICLES, PER_DAY = 10, 2


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _logs(n: int) -> list[str]:
    from logtool.fleet.ingest import find_logs
    from logtool.sim.fleet import FleetConfig, write_fleet

    days = max(1, math.ceil(n / (VEHICLES * PER_DAY)))
    folder = WORK / f"fleet-logs-{VEHICLES}x{days}x{PER_DAY}"
    total = VEHICLES * days * PER_DAY
    if not (folder / "fleet.json").is_file() or len(find_logs([folder])) != total:
        shutil.rmtree(folder, ignore_errors=True)
        t0 = time.perf_counter()
        write_fleet(FleetConfig(vehicles=VEHICLES, days=days, flights_per_day=PER_DAY, seed=11), folder, jobs=2)
        print(f"generated {total} logs in {time.perf_counter() - t0:.0f} s into {folder}")
    return find_logs([folder])[:n]


def _run(name: str, paths: list[str], args: list[str]):
    """``logtool fleet ingest`` in a process of its own, as a user runs it (every run pays its imports)."""
    from logtool.fleet.ingest import IngestResult

    ds = WORK / f"ds-{name.split()[0]}"
    shutil.rmtree(ds, ignore_errors=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "logtool", "fleet", "ingest", *paths, "--out", str(ds), *args,
                           "--json"], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode:
        sys.exit(f"benchmark: {name}: {proc.stderr.strip().splitlines()[-1:]}")
    doc = json.loads(proc.stdout)
    r = IngestResult(**{k: doc[k] for k in IngestResult.__dataclass_fields__})
    assert r.committed == len(paths) and r.failed == 0, r
    r = dataclasses.replace(r, wall_s=wall)
    print(f"{name:<24} {r.wall_s:7.1f} s  {len(paths) / r.wall_s:6.2f} logs/s  {r.batches:3d} batches  "
          f"start-up {r.startup_s:4.1f} s  review {r.review_s:6.1f} s  commit {r.commit_s:5.2f} s  "
          f"(load after: {_load()})")
    return r, ds


def _same_rows(datasets) -> bool:
    from logtool.fleet.dataset import TABLES
    from logtool.fleet.query import read_table

    first, *rest = datasets
    return all(read_table(first, f"SELECT * FROM {t} ORDER BY ALL").astype(str).equals(
        read_table(d, f"SELECT * FROM {t} ORDER BY ALL").astype(str)) for d in rest for t in TABLES)


def _report(n: int, runs: dict, paper_workers: int) -> None:
    (sync, _), (one, _), (two, _) = runs.values()
    print(f"ratio 1 worker / synchronous: {sync.wall_s / one.wall_s:.2f}x; "
          f"2 workers / synchronous: {sync.wall_s / two.wall_s:.2f}x; 2 workers / 1 worker: "
          f"{one.wall_s / two.wall_s:.2f}x")
    review = sync.review_s / n
    commit = two.commit_s / n
    client = two.client_cpu_s / n
    over = (one.wall_s - sync.wall_s) / n
    over_run = (one.wall_s - one.startup_s - sync.wall_s) / n
    print(f"per log: review {review * 1e3:.0f} ms (synchronous); the client's commits {commit * 1e3:.2f} ms, all "
          f"its CPU {client * 1e3:.2f} ms (2 workers: commits, Dask client and the local scheduler, whose "
          f"heartbeats are paid per second, not per log; {two.client_cpu_s / max(two.batches, 1) * 1e3:.1f} ms per "
          f"batch of {n / max(two.batches, 1):.1f}); the cluster's overhead over synchronous {over * 1e3:+.1f} ms "
          f"with its start-up ({one.startup_s:.1f} s), {over_run * 1e3:+.1f} ms without")
    for what, cost in (("commits only", commit), ("all the client's CPU", client)):
        rate = min(paper_workers / review, 1 / cost if cost > 0 else math.inf)
        limit = review / cost if cost > 0 else math.inf
        print(f"on paper, {paper_workers} workers ({what}): min({paper_workers} / {review:.3f} s, 1 / "
              f"{cost * 1e3:.2f} ms) = {rate:.1f} logs/s ({rate * 86400:.3g} a day); the client is the limit from "
              f"{limit:.0f} workers on")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=500, help="Logs ingested in each run (default 500).")
    ap.add_argument("--paper-workers", type=int, default=16)
    ap.add_argument("--generate-only", action="store_true", help="Make the cached fleet and stop (no timing).")
    args = ap.parse_args()
    if args.logs < 4:
        sys.exit(f"benchmark: --logs {args.logs}: expected at least 4")
    paths = _logs(args.logs)
    if args.generate_only:
        return
    from logtool.fleet.compact import compact

    size = sum(os.path.getsize(p) for p in paths)
    print(f"{len(paths)} logs, {size / len(paths) / 1e3:.0f} kB each on average; load average before: {_load()}")
    runs = {}
    for name, extra in (("synchronous", ["--scheduler", "synchronous"]), ("1 worker (LocalCluster)", ["--workers", "1"]),
                        ("2 workers (LocalCluster)", ["--workers", "2"])):
        runs[name] = _run(name, paths, extra)
    print(f"rows of the three datasets identical: {_same_rows([d for _, d in runs.values()])}")
    _report(len(paths), runs, args.paper_workers)
    c = compact(runs["synchronous"][1])
    print(f"fleet compact: {c.files_before} files, {c.bytes_before / len(paths) / 1e3:.2f} kB per log -> "
          f"{c.files_after} files, {c.bytes_after / len(paths) / 1e3:.2f} kB per log")


if __name__ == "__main__":
    main()
