"""Ingest benchmark: logtool's columnar reader against pymavlink's message loop.

Builds a DataFlash log of at least 100 MB in a temporary folder (a real log's
bytes repeated; deleted afterwards), then extracts BARO, CTUN, RCIN and RCOU
into pandas DataFrames

* with logtool: ``read_log(path, types=[...])`` and ``log[name]``;
* with pymavlink: ``DFReader_binary(path)``, then the ``recv_match(type=[...])``
  + ``to_dict()`` loop, rows collected per type into DataFrames;

each in its own fresh subprocess, timing only the work after imports.  Peak
memory of the logtool run is measured two ways, both above the baseline of
that process after its imports: the ``resource.getrusage`` ``ru_maxrss``
delta (resident set, which includes the pages of the memory-mapped log that
were read), and, in a separate run, ``tracemalloc``'s peak (Python and numpy
heap allocations only).

    python benchmarks/ingest.py [--mb 100] [--log PATH]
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
DEFAULT_SOURCE = ROOT.parent / "shared" / "logs" / "copter-3.6.4-auto-mission.bin"

_LOGTOOL = r"""
import json, resource, sys, time, tracemalloc, warnings
sys.path.insert(0, {root!r})
import numpy, pandas, pymavlink.DFReader
from logtool.io import read_log
trace = {trace!r}
if trace:
    tracemalloc.start()
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    log = read_log({path!r}, types={types!r})
    frames = {{name: log[name] for name in {types!r}}}
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=100.0, help="minimum size of the built log (MB, 1e6 bytes)")
    ap.add_argument("--log", type=Path, default=None, help="the real log whose bytes are repeated")
    args = ap.parse_args(argv)
    source = args.log
    if source is None:
        if DEFAULT_SOURCE.exists():
            source = DEFAULT_SOURCE
        else:
            samples = sorted((ROOT / "sample_logs").glob("*.bin"), key=lambda p: -p.stat().st_size)
            if not samples:
                raise SystemExit("no source log: pass --log PATH (../shared/logs and sample_logs/ are empty)")
            source = samples[0]
    chunk = source.read_bytes()
    repeats = math.ceil(args.mb * 1e6 / len(chunk))
    with tempfile.TemporaryDirectory(prefix="logtool-bench-") as tmp:
        path = os.path.join(tmp, "big.bin")
        with open(path, "wb") as f:
            for _ in range(repeats):
                f.write(chunk)
        size = os.path.getsize(path)
        print(f"log: {source.name} x {repeats} = {size / 1e6:.1f} MB ({path}, deleted afterwards)")
        fmt = dict(root=str(ROOT), path=path, types=TYPES)
        lt = _run(_LOGTOOL.format(trace=False, **fmt))
        lt_trace = _run(_LOGTOOL.format(trace=True, **fmt))
        pm = _run(_PYMAVLINK.format(**fmt))
    if lt["rows"] != pm["rows"]:
        print(f"WARNING: row counts differ: logtool {lt['rows']}, pymavlink {pm['rows']}")
    print(f"rows: {lt['rows']}")
    print(f"logtool read_log + DataFrames:               {lt['seconds']:8.2f} s")
    print(f"pymavlink recv_match(type=...) + to_dict():  {pm['seconds']:8.2f} s")
    print(f"speed-up: {pm['seconds'] / lt['seconds']:.1f}x (target >= 10x)")
    rss = lt["maxrss_delta_bytes"]
    heap = lt_trace["tracemalloc_peak_bytes"]
    print(f"logtool peak memory above baseline after imports, file {size / 1e6:.1f} MB:")
    print(f"  ru_maxrss delta (resident, includes the mapped log's pages): "
          f"{rss / 1e6:.1f} MB = {rss / size:.2f}x file (target <= 2x)")
    print(f"  tracemalloc peak (heap only, separate run):                  "
          f"{heap / 1e6:.1f} MB = {heap / size:.2f}x file")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
