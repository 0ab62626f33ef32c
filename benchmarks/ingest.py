"""Ingest benchmark: logtool's columnar reader against pymavlink's message loop.

The log shapes are the project's own, so the benchmark runs the same way with or
without ``../shared`` (``--log PATH`` adds a shape made from any other log):

* ``sample-repeated``: the largest bundled sample flight (364 kB, its FMT/FMTU
  definitions at the start) repeated to at least ``--mb`` MB, so the definitions
  recur every 364 kB;
* ``hour-repeated``: one simulated 3600-s flight (13 MB, cached in
  ``benchmarks/_work/``) repeated to at least ``--mb`` MB: long runs of data
  between the definitions.

Each log is built in a temporary folder (deleted afterwards).  BARO, CTUN, RCIN
and RCOU are extracted into pandas DataFrames

* with logtool: ``read_log(path, types=[...])`` and ``log[name]`` (logtool's own
  walker over the FMT records and numpy gathers, :mod:`logtool.io._index`);
* with pymavlink: ``DFReader_binary(path)``, then the ``recv_match(type=[...])``
  + ``to_dict()`` loop, rows collected per type into DataFrames;

each in its own fresh subprocess, timing only the work after imports.  Peak
memory of the logtool run is measured two ways, both above the baseline of
that process after its imports: the resident high-water mark (``VmHWM``, reset
after the imports through ``/proc/self/clear_refs``) less the resident set
then (``VmRSS``), which includes the pages of the memory-mapped log that were
read; and, in a separate run, ``tracemalloc``'s peak (Python and numpy heap
allocations, whether their pages were touched or not).  Each shape prints PASS/FAIL against the targets:
speed-up >= 200x, resident peak <= 2x the file.

    python benchmarks/ingest.py [--mb 100] [--log PATH] [--shapes sample-repeated,hour-repeated] [--memory-only]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TYPES = ["BARO", "CTUN", "RCIN", "RCOU"]
WORK = ROOT / "benchmarks" / "_work"
SPEEDUP_TARGET = 200.0
MEMORY_TARGET = 2.0  # resident peak above baseline, in file sizes

_LOGTOOL = r"""
import json, resource, sys, time, tracemalloc, warnings
sys.path.insert(0, {root!r})
import numpy, pandas, pymavlink.DFReader
from logtool.io import read_log
trace = {trace!r}
if trace:
    tracemalloc.start()
def status(key):  # kB, from /proc/self/status (Linux)
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return None
try:  # reset the high-water mark, so that the peak is this read's, not the imports'
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
except OSError:
    pass
base = status("VmRSS") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    log = read_log({path!r}, types={types!r})
    frames = {{name: log[name] for name in {types!r}}}
dt = time.perf_counter() - t0
peak = status("VmHWM") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
out = {{"seconds": dt, "maxrss_delta_bytes": (peak - base) * 1024,
        "rows": {{k: len(v) for k, v in frames.items()}}}}
if trace:
    out["tracemalloc_peak_bytes"] = tracemalloc.get_traced_memory()[1]
print(json.dumps(out))
"""

_PYMAVLINK = r"""
import json, sys, time
from collections import defaultdict
import pandas
from pymavlink import DFReader
t0 = time.perf_counter()
reader = DFReader.DFReader_binary({path!r})
rows = defaultdict(list)
while True:
    m = reader.recv_match(type={types!r})
    if m is None:
        break
    rows[m.get_type()].append(m.to_dict())
frames = {{k: pandas.DataFrame.from_records(v) for k, v in rows.items()}}
dt = time.perf_counter() - t0
print(json.dumps({{"seconds": dt, "rows": {{k: len(v) for k, v in frames.items()}}}}))
"""


def _run(code: str) -> dict:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise SystemExit(f"benchmark subprocess failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _sample_source() -> Path:
    samples = sorted((ROOT / "sample_logs").glob("*.bin"), key=lambda p: (-p.stat().st_size, p.name))
    if not samples:
        raise SystemExit("no bundled sample logs in sample_logs/ (python scripts/make_sample_logs.py)")
    return samples[0]


def _hour_source() -> Path:
    p = WORK / "ingest_hour.bin"
    if not p.exists():
        sys.path.insert(0, str(ROOT))
        import warnings

        from logtool import sim

        WORK.mkdir(parents=True, exist_ok=True)
        cfg = sim.FlightConfig(duration_s=3600.0, release_t_s=1800.0, seed=100, load_kg=0.4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim.write_flight(sim.simulate(cfg), p)
    return p


SHAPES = {"sample-repeated": _sample_source, "hour-repeated": _hour_source}


def bench_shape(name: str, source: Path, mb: float, competitor: bool = True) -> bool:
    chunk = source.read_bytes()
    repeats = math.ceil(mb * 1e6 / len(chunk))
    with tempfile.TemporaryDirectory(prefix="logtool-bench-") as tmp:
        path = os.path.join(tmp, "big.bin")
        with open(path, "wb") as f:
            for _ in range(repeats):
                f.write(chunk)
        size = os.path.getsize(path)
        print(f"\n[{name}] {source.name} x {repeats} = {size / 1e6:.1f} MB")
        fmt = dict(root=str(ROOT), path=path, types=TYPES)
        lt = _run(_LOGTOOL.format(trace=False, **fmt))
        lt_trace = _run(_LOGTOOL.format(trace=True, **fmt))
        pm = _run(_PYMAVLINK.format(**fmt)) if competitor else None
    if pm is None:  # --memory-only
        pm = {"rows": lt["rows"], "seconds": float("nan")}
    same = lt["rows"] == pm["rows"]
    if not same:
        print(f"  FAIL: row counts differ: logtool {lt['rows']}, pymavlink {pm['rows']}")
    print(f"  rows: {lt['rows']}")
    speedup = pm["seconds"] / lt["seconds"]
    rss = lt["maxrss_delta_bytes"] / size
    heap = lt_trace["tracemalloc_peak_bytes"] / size
    ok_speed, ok_mem = (speedup >= SPEEDUP_TARGET) or not competitor, rss <= MEMORY_TARGET
    print(f"  logtool read_log + DataFrames:               {lt['seconds']:8.2f} s")
    if competitor:
        print(f"  pymavlink recv_match(type=...) + to_dict():  {pm['seconds']:8.2f} s")
        print(f"  speed-up {speedup:.1f}x (target >= {SPEEDUP_TARGET:.0f}x): {'PASS' if ok_speed else 'FAIL'}")
    else:
        print(f"  speed-up not measured (--memory-only; target >= {SPEEDUP_TARGET:.0f}x)")
    print(f"  resident peak above baseline {lt['maxrss_delta_bytes'] / 1e6:.1f} MB = {rss:.2f}x file "
          f"(target <= {MEMORY_TARGET:.0f}x): {'PASS' if ok_mem else 'FAIL'}")
    print(f"  tracemalloc heap peak {lt_trace['tracemalloc_peak_bytes'] / 1e6:.1f} MB = {heap:.2f}x file")
    return same and ok_speed and ok_mem


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=100.0, help="minimum size of each built log (MB, 1e6 bytes)")
    ap.add_argument("--log", type=Path, action="append", default=[],
                    help="another log whose bytes are repeated, as one more shape (repeatable)")
    ap.add_argument("--shapes", default=",".join(SHAPES), help="comma-separated built-in shapes")
    ap.add_argument("--memory-only", action="store_true", help="leave pymavlink's run (and the speed target) out")
    args = ap.parse_args(argv)
    sources = [(n, SHAPES[n]()) for n in args.shapes.split(",") if n]
    sources += [(f"{p.stem}-repeated", p) for p in args.log]
    results = [bench_shape(n, src, args.mb, competitor=not args.memory_only) for n, src in sources]
    print(f"\noverall: {'PASS' if all(results) else 'FAIL'} ({sum(results)} of {len(results)} shapes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
