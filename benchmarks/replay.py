"""Controller step cost (the seed's Table 4.4 case study) and the 24-flight evaluation time.

Run: ``.venv/bin/python benchmarks/replay.py``.  Prints, for each controller,
the median time of one ``step`` (microseconds, over a closed-loop run with
noise) and its ratio to PID, on the seed's ARX221 plant and on the
simulator's inner-loop model; then times ``logtool evaluate sample_logs/*.bin
--jobs 2``.  Targets: ADMC step < 50 us, 24-flight evaluation < 20 s.
The RLS update inside ADMC is compiled by numba when the ``fast`` extra is
installed (the line before the figures says which); ``--pure`` times the
pure-Python update instead.
"""

from __future__ import annotations

import glob
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from logtool.control.registry import make_controller  # noqa: E402
from logtool.replay.loop import run_loop  # noqa: E402
from logtool.sysid import SEED_PLANT  # noqa: E402

NAMES = ("pid", "mrac", "dmc", "admc", "admc-smooth")


def step_times(model, n=5000, repeats=3):
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.02, n)
    r = np.full(n, 2.0)
    r[n // 2:] += 0.5
    out = {}
    for name in NAMES:
        best = []
        for _ in range(repeats):
            c = make_controller(name, model.ts_s, model=model)
            res = run_loop(c, model, r, model.ts_s, 2.0, noise=noise)
            best.append(res.step_time_us)
        out[name] = float(np.median(best))
    return out


def model_horizon_step_us(model, n=5000, repeats=3):
    """ADMC's median step time with the model's own horizons (``--horizons model``, eq. 3.106)."""
    from logtool.replay.run import ReplayModels, resolve_horizons

    params = resolve_horizons("admc", {}, "model", ReplayModels("bench", None, model)).params
    rng = np.random.default_rng(0)
    r = np.full(n, 2.0)
    r[n // 2:] += 0.5
    times = []
    for _ in range(repeats):
        c = make_controller("admc", model.ts_s, model=model, **params)
        times.append(run_loop(c, model, r, model.ts_s, 2.0, noise=rng.normal(0, 0.02, n)).step_time_us)
    return f"{float(np.median(times)):.2f} us (p {c.p}, c {c.c}, n {c.n}; target < 50 us)"


def show(title, times):
    print(title)
    pid = times["pid"]
    for name in NAMES:
        print(f"  {name:12s} {times[name]:8.2f} us   x{times[name] / pid:6.1f} PID")


def main() -> None:
    from logtool.sysid import rls

    if "--pure" in sys.argv[1:]:
        rls.HAVE_COMPILED = False
    print(f"RLS update: {'compiled (numba)' if rls.HAVE_COMPILED else 'pure Python'}")
    seed = SEED_PLANT  # at its true sample time, 0.01 s
    show(f"median step time, seed ARX221 plant (ts {seed.ts_s:g} s):", step_times(seed))
    try:
        from logtool.sim.flight import FlightConfig, truth_model

        tm = truth_model(FlightConfig(), loaded=True)
        c = make_controller("dmc", tm.ts_s, model=tm)
        show(f"median step time, simulator inner-loop model (ARX{tm.na}{tm.nb}{tm.nk}, ts {tm.ts_s} s, "
             f"step response n={c.n}):", step_times(tm))
        print(f"  admc, --horizons model: {model_horizon_step_us(tm)}")
    except ImportError as exc:
        print(f"simulator model not available: {exc}")
    logs = sorted(glob.glob(str(ROOT / "sample_logs" / "*.bin")))
    print(f"logtool evaluate over {len(logs)} sample flights, --jobs 2:")
    if not logs:
        print("  no sample logs (run scripts/make_sample_logs.py)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        exe = ROOT / ".venv" / "bin" / "logtool"
        cmd = [str(exe) if exe.exists() else "logtool", "evaluate", *logs, "--jobs", "2", "--out", tmp]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if proc.returncode == 0:
            print(f"  {dt:.2f} s wall (exit 0)")
        else:
            print(f"  the command failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
            from logtool.workflows.evaluate import Settings, run_batch
            from logtool.replay.scenarios import ReplayConfig

            s = Settings(controllers=NAMES, scenario="dropoff", loads=(), params={}, rcfg=ReplayConfig())
            t0 = time.perf_counter()
            run_batch(logs, s, jobs=2)
            print(f"  in-process run_batch(jobs=2) instead: {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
