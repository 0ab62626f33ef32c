"""The closed loop of ``docs/replay.md``: a controller under test on the identified model.

One run = one controller, one scenario, one plant description, at the model's
sample time ``ts_s``.  Each sample ``k``:

1. the plant (an ARX command -> altitude model, possibly switched at the
   load release) gives the altitude ``y(k)`` from past commands (``nk >= 1``);
2. the measurement is ``y_m(k) = y(k) + n(k)``, white Gaussian noise of
   standard deviation ``noise_m`` drawn from ``numpy.random.default_rng(seed)``:
   the *same* sequence for every controller of a batch;
3. the controller returns the command ``u(k) = step(r(k), y_m(k))`` (timed
   with ``time.perf_counter_ns``);
4. the plant input is ``u(k) + d(k)``, ``d`` the input disturbance of the
   scenario (the load mapped to an equivalent command offset, see
   :mod:`logtool.replay.scenarios`); an output disturbance ``d_y(k)`` (the
   flight's release response) is added to the altitude:
   ``y(k) = G u (k) + d_y(k)`` (superposition: the stabilised vehicle is
   linear in logtool's architecture).

The plant starts in equilibrium at the operating altitude (past outputs equal
to it, past inputs equal to the command that holds it); the controller is
reset at (reference, altitude).  A run whose output leaves ``r +/-
divergence_m`` or stops being finite is cut there: ``stable = False`` with
``diverged_at_s``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..sysid.stepper import ArxStepper


def replay_plant(model, y0: float, u0: float) -> ArxStepper:
    """The replay's plant: ``model`` at rest at ``(y0, u0)``, stepped one sample at a time.

    At least 8 / 16 samples of history, so that a switch to a higher order
    (``ArxStepper.switch``) finds real history.
    """
    return ArxStepper(model, y0, u0, y_history=8, u_history=16)


def equilibrium_input(model, y0: float) -> float:
    """The constant command that holds ``model`` at ``y0`` (y0 itself if the DC gain is 0/inf)."""
    g = model.dc_gain
    if not math.isfinite(g) or abs(g) < 1e-9:
        return float(y0)
    return (float(y0) - model.static_offset) / g


@dataclass(frozen=True)
class LoopResult:
    """Time series and timing of one closed-loop run."""

    t_s: np.ndarray
    reference_m: np.ndarray
    output_m: np.ndarray
    measured_m: np.ndarray
    command_m: np.ndarray
    step_time_us: float
    stable: bool
    diverged_at_s: float | None


def run_loop(
    controller,
    plant_model,
    reference_m: np.ndarray,
    ts_s: float,
    y0_m: float,
    disturbance_m: np.ndarray | None = None,
    switches: list[tuple[int, object]] | None = None,
    noise: np.ndarray | None = None,
    divergence_m: float = 50.0,
    feed_disturbance: bool = False,
    output_disturbance_m: np.ndarray | None = None,
) -> LoopResult:
    """Run ``controller`` against ``plant_model`` for ``len(reference_m)`` samples.

    ``switches``: ``[(sample index, model), ...]`` plant switches;
    ``disturbance_m``: input disturbance per sample; ``noise``: measurement
    noise per sample (metres); ``feed_disturbance``: pass ``d(k)`` to the
    controller as a measured disturbance (``step(r, y, disturbance=d)``, DMC's
    eq. 3.87 feed-forward); ``output_disturbance_m``: added to the plant's
    output per sample (the model's own output history does not include it).
    """
    r = np.asarray(reference_m, dtype=float)
    n = r.size
    d = np.zeros(n) if disturbance_m is None else np.asarray(disturbance_m, dtype=float)
    nz = np.zeros(n) if noise is None else np.asarray(noise, dtype=float)
    dy = np.zeros(n) if output_disturbance_m is None else np.asarray(output_disturbance_m, dtype=float)
    if plant_model.nk < 1:
        raise ConfigError(f"plant model nk={plant_model.nk}: the replay needs nk >= 1 (a one-sample delay)")
    plant = replay_plant(plant_model, y0_m, equilibrium_input(plant_model, y0_m))
    sw = dict(switches or [])
    controller.reset(float(r[0]), float(y0_m))
    y = np.full(n, np.nan)
    ym = np.full(n, np.nan)
    u = np.full(n, np.nan)
    times = np.empty(n, dtype=np.int64)
    rl, dl, nl, dyl = r.tolist(), d.tolist(), nz.tolist(), dy.tolist()
    step = controller.step
    clock = time.perf_counter_ns
    stable, diverged_at, k_end = True, None, n
    for k in range(n):
        if k in sw:
            plant.switch(sw[k])
        yk = plant.output() + dyl[k]
        if not math.isfinite(yk) or abs(yk - rl[k]) > divergence_m:
            stable, diverged_at, k_end = False, k * ts_s, k
            break
        mk = yk + nl[k]
        if feed_disturbance:
            t0 = clock()
            uk = step(rl[k], mk, disturbance=dl[k])
            times[k] = clock() - t0
        else:
            t0 = clock()
            uk = step(rl[k], mk)
            times[k] = clock() - t0
        if not math.isfinite(uk):
            stable, diverged_at, k_end = False, k * ts_s, k
            break
        plant.push(uk + dl[k])
        y[k], ym[k], u[k] = yk, mk, uk
    t = np.arange(n) * ts_s
    step_us = float(np.median(times[:k_end])) / 1000.0 if k_end else math.nan
    return LoopResult(t_s=t[:k_end], reference_m=r[:k_end], output_m=y[:k_end], measured_m=ym[:k_end],
                      command_m=u[:k_end], step_time_us=step_us, stable=stable, diverged_at_s=diverged_at)
