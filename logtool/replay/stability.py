"""Whether a replay was stable: divergence, sustained oscillation (limit cycle), persistent saturation.

A run is scored (Table 4.3 means, box plots) only when it is stable.  Three
ways it is not, checked in this order:

``diverged``
    The output left ``r +/- divergence_m`` or stopped being finite (the loop
    stops the run there, :func:`logtool.replay.loop.run_loop`).
``limit_cycle``
    A sustained oscillation of the noise-free altitude, in the hover before the
    load change (from the start of the run) or over the second half of the
    window after it: peak-to-peak amplitude above :data:`LIMIT_CYCLE_P2P_M`
    (0.3 m, twice the seed's +/-0.15 m steady-state band of Figure 4.38: an
    oscillation inside the band counts as settled by the seed's own criterion),
    at least :data:`MIN_CYCLES` full cycles counted with a hysteresis of a
    quarter of that amplitude (so that noise and slow drift count none), and
    not decaying (the second half of the window keeps at least
    :data:`MIN_AMPLITUDE_RATIO` of the first half's amplitude).  It is looked
    for only where the reference is constant (a sine reference is a forced
    oscillation).  The start time is the first crossing of the unbroken train
    of crossings that reaches the window.
``saturated``
    The command held at one bound of its allowed range (``r +/-
    max_correction_m`` inside ``u_min_m``/``u_max_m``) for at least
    :data:`SATURATION_S` seconds without a break: the controller has no
    authority left (a load larger than the command range can offset, or a
    wound-up loop).  "At" a bound is within 1 % of the range's half-width
    (the smoothed ADMC's tanh approaches its bound without reaching it).  A
    short touch of the bound after the release is not.

The verdict is made on the noise-free output and the command of the run; the
indices themselves are scored on the measured altitude (section 4.5.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..signal import median_interval_s

#: peak-to-peak amplitude (m) above which an oscillation can be a limit cycle: 2 x 0.15 m
LIMIT_CYCLE_P2P_M = 0.3
#: full cycles an oscillation must show inside its window
MIN_CYCLES = 3
#: amplitude of the window's second half / first half below which the oscillation is decaying
MIN_AMPLITUDE_RATIO = 0.5
#: seconds of command held at one bound that make a run "saturated"
SATURATION_S = 2.0
#: shortest window (s) looked at for a limit cycle
MIN_WINDOW_S = 2.0


@dataclass(frozen=True)
class Verdict:
    """``stable``; when not: ``reason`` (diverged, limit_cycle, saturated), ``at_s`` and a ``detail``."""

    stable: bool
    reason: str | None = None
    at_s: float | None = None
    detail: str = ""

    def to_dict(self) -> dict:
        return {"stable": self.stable, "unstable_reason": self.reason, "unstable_at_s": self.at_s,
                "detail": self.detail}


def _flips(x: np.ndarray, h: float) -> np.ndarray:
    """Indices where ``x`` crosses from below ``-h`` to above ``+h`` or back (hysteresis)."""
    state = 0
    out = []
    for i, v in enumerate(x):
        if v > h and state <= 0:
            if state < 0:
                out.append(i)
            state = 1
        elif v < -h and state >= 0:
            if state > 0:
                out.append(i)
            state = -1
    return np.asarray(out, dtype=int)


def _p2p(x: np.ndarray) -> float:
    return float(np.percentile(x, 99) - np.percentile(x, 1)) if x.size else 0.0


def limit_cycle(t: np.ndarray, y: np.ndarray, r: np.ndarray, seg_start: int, win_start: int,
                win_end: int) -> tuple[float, str] | None:
    """``(start time, detail)`` of a sustained oscillation of ``y`` in ``[win_start, win_end)``, else None.

    ``seg_start``: where the search for the oscillation's start may go back to.
    """
    if win_end - win_start < 8 or t[win_end - 1] - t[win_start] < MIN_WINDOW_S:
        return None
    rw = r[win_start:win_end]
    if np.ptp(rw) > 1e-9:
        return None  # a varying reference forces its own oscillation
    yw = y[win_start:win_end]
    if not np.all(np.isfinite(yw)):
        return None
    centre = float(np.median(yw))
    x = yw - centre
    a = _p2p(x)
    if a < LIMIT_CYCLE_P2P_M:
        return None
    h = a / 4.0
    fl = _flips(x, h)
    cycles = fl.size / 2.0
    if cycles < MIN_CYCLES:
        return None
    half = x.size // 2
    a1, a2 = _p2p(x[:half]), _p2p(x[half:])
    if a1 > 0 and a2 < MIN_AMPLITUDE_RATIO * a1:
        return None
    # back to where the oscillation began: the unbroken train of crossings reaching the window
    xs = y[seg_start:win_end] - centre
    fs = _flips(xs, h) + seg_start
    gaps = np.diff(fl) if fl.size > 1 else np.array([win_end - win_start])
    max_gap = 2.0 * float(np.max(gaps))
    first = fs[-1] if fs.size else win_start
    quiet_from = seg_start
    for i in range(fs.size - 1, 0, -1):
        if fs[i] - fs[i - 1] > max_gap:
            quiet_from = fs[i - 1] + 1
            break
        first = fs[i - 1]
    # the oscillation starts with the excursion that the first crossing of the train ends
    out = np.flatnonzero(np.abs(y[quiet_from:first + 1] - centre) > h)
    k0 = quiet_from + int(out[0]) if out.size else first
    period = 2.0 * float(np.median(gaps)) * median_interval_s(t) if fl.size > 1 else math.nan
    start = float(t[k0])
    return start, f"peak-to-peak {a:.3g} m, period {period:.3g} s, {cycles:.0f} cycles in {t[win_end - 1] - t[win_start]:.1f} s"


def saturation(t: np.ndarray, u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, str] | None:
    """``(start time, detail)`` of the first stretch of at least SATURATION_S at one bound, else None."""
    if u.size < 2:
        return None
    dt = median_interval_s(t)
    # within 1 % of the range of a bound: a soft (tanh) saturation never reaches it exactly
    tol = np.maximum(0.01 * (hi - lo) / 2.0, 1e-9 * np.maximum(1.0, np.abs(u)))
    for side, at in (("upper", u >= hi - tol), ("lower", u <= lo + tol)):
        if not at.any():
            continue
        # runs of consecutive True
        edges = np.diff(np.concatenate(([0], at.astype(int), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        long = (ends - starts) * dt >= SATURATION_S - 1e-9
        if long.any():
            k = int(starts[long][0])
            return float(t[k]), f"command at its {side} bound for {(ends[long][0] - k) * dt:.1f} s"
    return None


def assess(t_s, output_m, command_m, reference_m, lower_m, upper_m, t_event_s: float | None,
           diverged_at_s: float | None = None) -> Verdict:
    """The stability verdict of one run (see the module docstring).

    ``lower_m`` / ``upper_m``: the command's allowed range per sample;
    ``t_event_s``: the load change (or reference change), None when there is none.
    """
    if diverged_at_s is not None:
        return Verdict(False, "diverged", float(diverged_at_s), "output left the divergence bound or was not finite")
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(output_m, dtype=float)
    r = np.broadcast_to(np.asarray(reference_m, dtype=float), y.shape)
    n = t.size
    if n < 8:
        return Verdict(True)
    k_ev = n if t_event_s is None else int(np.searchsorted(t, t_event_s - 1e-9))
    found = []
    if k_ev > 0:  # the hover before the change, from the start
        lc = limit_cycle(t, y, r, 0, 0, min(k_ev, n))
        if lc:
            found.append(("limit_cycle", lc[0], "before the load change: " + lc[1]))
    if k_ev < n:
        k_half = k_ev + (n - k_ev) // 2
        lc = limit_cycle(t, y, r, k_ev, k_half, n)
        if lc:
            found.append(("limit_cycle", lc[0], "after the load change: " + lc[1]))
    if found:
        reason, at, detail = found[0]
        return Verdict(False, reason, at, detail)
    sat = saturation(t, np.asarray(command_m, dtype=float), np.broadcast_to(lower_m, y.shape),
                     np.broadcast_to(upper_m, y.shape))
    if sat:
        return Verdict(False, "saturated", sat[0], sat[1])
    return Verdict(True)
