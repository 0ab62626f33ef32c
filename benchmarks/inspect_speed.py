"""Inspect benchmark: ``logtool inspect --json`` on big logs made by repeating a shared log.

(Not ``benchmarks/inspect.py``: run as a script, a file of that name in ``benchmarks/``
would stand in for the standard library's ``inspect`` in every other benchmark.)

Shapes (each built in a temporary folder, deleted afterwards):

* ``repeated``: one log (default ``../shared/logs/copter-4.5.7-althold-poshold-a.bin``,
  3.3 MB; else the largest bundled sample flight) repeated to at least each of
  ``--sizes`` MB: one boot per copy (a file appended to after every reboot), so
  the 1 GB file holds about 300 boots;
* ``spliced``: two logs with different FMT tables (default the 4.5.7 log and
  ``copter-3.6.4-auto-mission.bin``) joined, the pair repeated to the same
  sizes: what a tool that concatenates logs makes.

Each run is the whole command, ``python -m logtool inspect --json FILE``, in a
fresh subprocess (imports included), timed by the wall clock; its stdout is
parsed to count the boots and flights found.  Targets (issue 19): 100 MB under
5 s, 1 GB under 60 s, and linear: the seconds per MB of the largest size at
most :data:`LINEAR_RATIO` times those of the smallest.  Each line says PASS or
FAIL; the exit code is 1 when any target fails.

    python benchmarks/inspect_speed.py [--sizes 100,1000] [--shapes repeated,spliced] [--log PATH] [--other PATH]

Check it works on a small size first (``--sizes 5,20``): a 1 GB run needs
about 1 GB of free disk in the temporary folder and a minute of a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "logs"
#: size (MB) -> the most seconds inspect may take on it
TARGETS_S = {100: 5.0, 1000: 60.0}
#: the largest size's seconds per MB may be at most this many times the smallest's (linear time)
LINEAR_RATIO = 1.5


def _default_log() -> Path:
    p = SHARED / "copter-4.5.7-althold-poshold-a.bin"
    if p.is_file():
        return p
    return max((ROOT / "sample_logs").glob("*.bin"), key=lambda q: q.stat().st_size)


def _default_other() -> Path:
    p = SHARED / "copter-3.6.4-auto-mission.bin"
    if p.is_file():
        return p
    raise SystemExit("the spliced shape needs a second log with another FMT table: give --other PATH")


def build(path: Path, pieces: list[Path], mb: float) -> int:
    """``pieces`` concatenated, over and over, into ``path`` until it holds at least ``mb`` MB; its size."""
    chunk = b"".join(p.read_bytes() for p in pieces)
    copies = max(1, -(-int(mb * 1e6) // len(chunk)))
    with open(path, "wb") as f:
        for _ in range(copies):
            f.write(chunk)
    return path.stat().st_size


def run_inspect(path: Path) -> tuple[float, dict]:
    """Wall-clock seconds of ``python -m logtool inspect --json path``, and its report."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "logtool", "inspect", "--json", str(path)], env=env,
                          capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"inspect failed on {path} (exit {done.returncode}): {done.stderr.strip()[-400:]}")
    return seconds, json.loads(done.stdout)


def bench_shape(name: str, pieces: list[Path], sizes: list[float]) -> bool:
    """Time inspect on ``name`` at every size; print one line each and the linearity; True when all pass."""
    ok = True
    per_mb = []
    with tempfile.TemporaryDirectory(prefix="logtool-inspect-") as d:
        for mb in sizes:
            path = Path(d) / f"{name}-{mb:g}MB.bin"
            size = build(path, pieces, mb)
            seconds, doc = run_inspect(path)
            path.unlink()
            real_mb = size / 1e6
            per_mb.append(seconds / real_mb)
            limit = next((s for m, s in sorted(TARGETS_S.items()) if abs(m - mb) < 1e-9), None)
            verdict = "" if limit is None else (" PASS" if seconds <= limit else " FAIL") + f" (target {limit:g} s)"
            ok &= limit is None or seconds <= limit
            print(f"{name:9s} {real_mb:8.1f} MB  inspect {seconds:7.2f} s  {seconds / real_mb * 1e3:6.1f} ms/MB  "
                  f"boots {len(doc['boots']):4d}  flights {len(doc['flights']):4d}{verdict}", flush=True)
            if name == "spliced":
                print("          notes: " + " | ".join(n[:100] for n in doc["notes"]), flush=True)
    if len(per_mb) > 1:
        ratio = per_mb[-1] / per_mb[0]
        linear = ratio <= LINEAR_RATIO
        ok &= linear
        print(f"{name:9s} linear: {ratio:.2f} x the seconds per MB of the smallest size "
              f"({'PASS' if linear else 'FAIL'}, at most {LINEAR_RATIO:g} x)", flush=True)
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,1000", help="Comma-separated sizes in MB (default 100,1000).")
    ap.add_argument("--shapes", default="repeated,spliced", help="repeated, spliced or both.")
    ap.add_argument("--log", type=Path, default=None, help="The log repeated (default: a shared 4.5.7 log).")
    ap.add_argument("--other", type=Path, default=None, help="The second log of the spliced shape.")
    a = ap.parse_args(argv)
    sizes = sorted(float(s) for s in a.sizes.split(",") if s.strip())
    log = a.log or _default_log()
    shapes = [s.strip() for s in a.shapes.split(",") if s.strip()]
    print(f"logtool inspect --json; repeated {log.name}; load average {os.getloadavg()[0]:.2f}", flush=True)
    ok = True
    for shape in shapes:
        if shape == "repeated":
            ok &= bench_shape("repeated", [log], sizes)
        elif shape == "spliced":
            ok &= bench_shape("spliced", [log, a.other or _default_other()], sizes)
        else:
            raise SystemExit(f"--shapes {shape!r}: expected repeated or spliced")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
