"""The remedy of a loop refused for too little command movement (issue 18, item 8): when the command does
move in a stretch of the flight, the remedy is to identify over that stretch (``excited_window``,
``t_from``/``t_to``), and followed it is no longer refused for that; when it moves nowhere, a new flight."""

from __future__ import annotations

import numpy as np
from scipy import signal

from logtool.sysid import loops as L
from logtool.sysid.pipeline import loop_remedy

TS = 0.1


def _hold_then_steps(quiet_s: float = 150.0, steps_s: float = 60.0, seed: int = 0) -> L.LoopData:
    """A 0.1-s altitude hold: the command still for ``quiet_s``, then +-1 m steps every 10 s for ``steps_s``;
    the altitude a first-order lag of it (tau 0.5 s) plus 2 cm of noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, quiet_s + steps_s, TS)
    u = np.where(t < quiet_s, 5.0, 5.0 + np.where(((t - quiet_s) // 10) % 2 == 0, 1.0, -1.0))
    a = np.exp(-TS / 0.5)
    y = signal.lfilter([1 - a], [1, -a], u - 5.0, zi=[0.0])[0] + 5.0 + 0.02 * rng.standard_normal(t.size)
    return L.LoopData(L.POSITION, "CTUN.DAlt", "CTUN.Alt", TS, t, u, y)


def _part(d: L.LoopData, t_from: float, t_to: float) -> L.LoopData:
    """``d`` over ``t_from``..``t_to``, as identify's ``--from``/``--to`` give it (``loop_data``'s grid)."""
    keep = (d.t >= t_from) & (d.t < t_to)
    return L.LoopData(d.loop, d.input, d.output, d.ts, d.t[keep], d.u[keep], d.y[keep])


def test_a_hold_with_steps_at_its_end_is_refused_with_the_stretch_that_moves():
    d = _hold_then_steps()
    r = L.identify_loop(d)
    # the estimation part (the first two thirds, 140 s) holds the command still: refused
    assert r.verdict == "refused" and "moves too little" in r.verdict_reasons[0], r.verdict_reasons
    lo, hi = r.values["excited_window_s"]
    assert hi - lo >= L.EXCITED_MIN_S - TS and hi > 150.0, (lo, hi)
    assert r.values["excited_command_std"] >= 1.2 * L.MIN_COMMAND_STD[L.POSITION]
    rem = loop_remedy(r.to_dict())
    assert rem["args"] == ["`t_from`", f"{lo:.2f}", "`t_to`", f"{hi:.2f}"], rem
    assert "`t_from`" in r.verdict_reasons[0], r.verdict_reasons  # the text names the same remedy
    # followed, the loop is identified: no longer refused, and no further remedy
    again = L.identify_loop(_part(d, float(rem["args"][1]), float(rem["args"][3])))
    assert again.verdict != "refused", again.verdict_reasons
    assert loop_remedy(again.to_dict()) is None


def test_a_command_that_moves_nowhere_needs_a_new_flight():
    d = _hold_then_steps(quiet_s=200.0, steps_s=0.0)
    r = L.identify_loop(d)
    assert r.verdict == "refused" and r.values["excited_window_s"] is None
    rem = loop_remedy(r.to_dict())
    assert rem["args"] is None and "a new flight" in rem["why"], rem
    assert "fly steps" in r.verdict_reasons[0], r.verdict_reasons


def test_steps_too_short_for_a_stretch_are_no_window():
    # 20 s of steps: no stretch of 60 s has them on both its estimation and validation parts
    d = _hold_then_steps(quiet_s=180.0, steps_s=20.0)
    assert L.excited_window(d) is None
