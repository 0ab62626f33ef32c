"""Start-up time of the ``logtool`` command against a bare interpreter.

Run: ``.venv/bin/python benchmarks/cli_startup.py [--runs 15]``.  Times, as the median
wall-clock of N runs, ``python -c pass`` (the floor), ``logtool --help`` (target
< 0.3 s: no numerics imported), a usage error, and ``logtool inspect --help`` (one
command's module imported), and prints each with its ratio to the floor.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

TARGET_HELP_S = 0.3


def _median_s(cmd: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15)
    runs = ap.parse_args().runs
    py = sys.executable
    floor = _median_s([py, "-c", "pass"], runs)
    cases = {
        "logtool --help": [py, "-m", "logtool", "--help"],
        "logtool --version": [py, "-m", "logtool", "--version"],
        "logtool identify --bogus (usage error)": [py, "-m", "logtool", "identify", "--bogus"],
        "logtool inspect --help": [py, "-m", "logtool", "inspect", "--help"],
    }
    print(f"python -c pass: {floor * 1e3:.0f} ms (median of {runs})")
    for name, cmd in cases.items():
        t = _median_s(cmd, runs)
        verdict = ""
        if name == "logtool --help":
            verdict = f"  target < {TARGET_HELP_S:.1f} s: {'PASS' if t < TARGET_HELP_S else 'FAIL'}"
        print(f"{name}: {t * 1e3:.0f} ms ({t / floor:.1f}x python -c pass){verdict}")


if __name__ == "__main__":
    main()
