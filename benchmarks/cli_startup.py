"""Start-up time of the ``logtool`` command against a bare interpreter, for every command.

Run: ``.venv/bin/python benchmarks/cli_startup.py [--runs 7]``.  Times, as the median
wall-clock of N runs, ``python -c pass`` (the floor), ``logtool --help``,
``logtool --version``, then for every command of ``logtool.cli.app.COMMANDS`` (and
each ``fleet`` subcommand) its ``--help`` and a usage error (an unknown option), and
``evaluate``'s refusal of a bad ``--controllers`` value.  Each line gives the wall-clock
and CPU time (user + system) and says PASS or FAIL (wall-clock) against the target, 0.3 s: the command line is parsed before any numerics are imported
(``tests/test_cli_lazy.py`` checks the cause).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
#: the commands timed are this tree's (not another checkout an editable install points to)
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}

from logtool.cli.app import COMMANDS  # noqa: E402  (imports no numerics)

TARGET_S = 0.3
FLEET_SUBCOMMANDS = ("ingest", "query", "report", "compact", "check")


def _median_s(cmd: list[str], runs: int) -> tuple[float, float]:
    """Median wall-clock and median CPU time (user + system) of ``cmd`` over ``runs`` runs."""
    wall, cpu = [], []
    for _ in range(runs):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
        wall.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return statistics.median(wall), statistics.median(cpu)


def cases() -> dict[str, list[str]]:
    """``{label: logtool's arguments}``: every command's --help and a usage error."""
    out = {"logtool --help": ["--help"], "logtool --version": ["--version"],
           "logtool bogus (usage error)": ["bogus"]}
    words = [[n] for n in COMMANDS] + [["fleet", s] for s in FLEET_SUBCOMMANDS]
    for w in words:
        out[f"logtool {' '.join(w)} --help"] = [*w, "--help"]
        out[f"logtool {' '.join(w)} --bogus (usage error)"] = [*w, "--bogus"]
    out["logtool evaluate --controllers pid,lqr (usage error)"] = ["evaluate", "--controllers", "pid,lqr",
                                                                   "--out", "x"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    runs = ap.parse_args().runs
    py = sys.executable
    floor, floor_cpu = _median_s([py, "-c", "pass"], runs)
    print(f"python -c pass: {floor * 1e3:.0f} ms, CPU {floor_cpu * 1e3:.0f} ms (medians of {runs} runs; "
          "on a loaded machine the CPU time is the steadier figure)")
    failed = 0
    for name, args in cases().items():
        t, c = _median_s([py, "-m", "logtool", *args], runs)
        ok = t < TARGET_S
        failed += not ok
        print(f"{name}: {t * 1e3:.0f} ms, CPU {c * 1e3:.0f} ms ({t / floor:.1f}x python -c pass)  "
              f"target < {TARGET_S:.1f} s: {'PASS' if ok else 'FAIL'}")
    print(f"{len(cases()) - failed} of {len(cases())} under {TARGET_S:.1f} s")


if __name__ == "__main__":
    main()
