"""The pilot: throttle stick (``RCIN.C3``) and load-release switch, as in section 4.5.1.

Section 4.5.1 describes the sequence: the pilot raises the throttle gradually,
the vehicle takes off once thrust has built up, the pilot cuts the throttle
back to mid-stick (50 % lever) where the vehicle holds altitude, the load is
released with a button, the vehicle is left to hover, and the pilot lands it.

The vehicle flies ArduCopter's ALT_HOLD: the stick sets a climb rate
(``get_pilot_desired_climb_rate``): mid-stick +/- ``THR_DZ`` (100 us) holds,
above it the rate rises linearly to ``PILOT_SPEED_UP`` at full stick, below it
to ``-PILOT_SPEED_DN`` at zero stick.  The pilot target altitude integrates
that rate.

Excitation: a pilot never holds a perfect hover; during the hover before the
release, and again during the hover after it (from 12 s after the release,
once the release response has died out, to 3 s before the landing), this
pilot gives a few small altitude nudges (stick out of the dead
zone for under a second, alternately up and down, each moving the target by
0.3-0.5 m, every 3.5 +/- 0.5 s).  They are what makes the command -> altitude loop identifiable
from a log (``nudges=False`` turns them off).  The stick also trembles by a few
microseconds inside the dead zone.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

STICK_MIN_US = 1000.0
STICK_MID_US = 1500.0
THR_DZ_US = 100.0


def climb_rate_from_stick(pwm_us: float, speed_up_m_s: float, speed_dn_m_s: float) -> float:
    """ALT_HOLD's pilot climb rate (m/s) for a throttle stick position."""
    thr = pwm_us - STICK_MIN_US
    top = 500.0 + THR_DZ_US
    bottom = 500.0 - THR_DZ_US
    if thr > top:
        return speed_up_m_s * (thr - top) / (1000.0 - top)
    if thr < bottom:
        return speed_dn_m_s * (thr - bottom) / bottom
    return 0.0


@dataclass(frozen=True)
class Nudge:
    """One stick nudge: start time, duration and stick offset from mid (us)."""

    t_s: float
    duration_s: float
    offset_us: float

    def to_dict(self) -> dict:
        return {"t_s": self.t_s, "duration_s": self.duration_s, "offset_us": self.offset_us}


def plan_nudges(rng: np.random.Generator, t_first_s: float, t_last_s: float, speed_up_m_s: float,
                speed_dn_m_s: float, spacing_s: float = 3.5) -> list[Nudge]:
    """Nudges every ``spacing_s`` (with jitter) in ``[t_first_s, t_last_s]``: up, down, down, up, ..."""
    nudges = []
    signs = [1, -1, -1, 1]
    t = t_first_s
    k = 0
    offset = 220.0
    while t + 1.0 <= t_last_s:
        sign = signs[k % 4]
        dh = float(rng.uniform(0.3, 0.5))
        rate = climb_rate_from_stick(STICK_MID_US + sign * offset, speed_up_m_s, speed_dn_m_s)
        nudges.append(Nudge(round(t, 3), round(dh / abs(rate), 3), sign * offset))
        k += 1
        t += spacing_s + float(rng.uniform(-0.5, 0.5))
    return nudges


class Pilot:
    """The stick as a state machine reacting to what the pilot sees (the vehicle's height).

    States: ``idle`` (stick low) -> ``raise`` (ramp to the climb stick) ->
    ``climb`` (hold until the vehicle is near the goal height) -> ``ease``
    (back to mid) -> ``hover`` (mid, nudges) -> ``descend`` (from the landing
    time) -> ``down`` (stick low after touchdown).
    """

    def __init__(self, takeoff_t_s: float, hover_goal_m: float, land_t_s: float,
                 nudges: list[Nudge], climb_stick_us: float = 1700.0,
                 descend_stick_us: float = 1250.0, anticipation_m: float = 1.0) -> None:
        self.takeoff_t = takeoff_t_s
        self.goal = hover_goal_m
        self.land_t = land_t_s
        self.nudges = list(nudges)
        # The hover is most of a flight and an hour holds about 1000 nudges: when they
        # are in time order without overlap (as plan_nudges makes them) the one active
        # at t is found by bisection on their end times instead of a scan every step.
        ends = [n.t_s + n.duration_s for n in self.nudges]
        ordered = all(n.duration_s >= 0 for n in self.nudges) and all(
            end <= n.t_s for end, n in zip(ends, self.nudges[1:]))
        self._ends = ends if ordered else None
        self.climb_stick = climb_stick_us
        self.descend_stick = descend_stick_us
        self.state = "idle"
        self._t0 = 0.0
        self._from = STICK_MIN_US
        self.stick = STICK_MIN_US
        self.hover_t_s: float | None = None
        #: the pilot eases off this far below the goal (a pilot who knows the
        #: vehicle lags its target while climbing)
        self.anticipation_m = anticipation_m

    def _ramp(self, t: float, start: float, end: float, length: float) -> float:
        x = min(1.0, (t - self._t0) / length)
        return start + (end - start) * x

    def _active_nudge(self, t: float) -> Nudge | None:
        """The first nudge (in list order) with ``t_s <= t < t_s + duration_s``, else None."""
        if self._ends is not None:
            k = bisect_right(self._ends, t)  # every nudge before k has ended by t
            if k < len(self.nudges) and self.nudges[k].t_s <= t:
                return self.nudges[k]
            return None
        for n in self.nudges:
            if n.t_s <= t < n.t_s + n.duration_s:
                return n
        return None

    def update(self, t: float, height_m: float, landed: bool) -> float:
        s = self.state
        if s == "idle":
            self.stick = STICK_MIN_US
            if t >= self.takeoff_t:
                self.state, self._t0 = "raise", t
        elif s == "raise":
            self.stick = self._ramp(t, STICK_MIN_US, self.climb_stick, 1.5)
            if self.stick >= self.climb_stick:
                self.state = "climb"
        elif s == "climb":
            self.stick = self.climb_stick
            if height_m >= self.goal - self.anticipation_m:
                self.state, self._t0 = "ease", t
        elif s == "ease":
            self.stick = self._ramp(t, self.climb_stick, STICK_MID_US, 0.4)
            if self.stick <= STICK_MID_US:
                self.state = "hover"
                self.hover_t_s = t
        elif s == "hover":
            self.stick = STICK_MID_US
            n = self._active_nudge(t)
            if n is not None:
                self.stick = STICK_MID_US + n.offset_us
            if t >= self.land_t:
                self.state, self._t0 = "descend", t
        elif s == "descend":
            self.stick = self._ramp(t, STICK_MID_US, self.descend_stick, 0.5)
            if landed:
                self.state, self._t0 = "down", t
        elif s == "down":
            self.stick = self._ramp(t, self.descend_stick, STICK_MIN_US, 0.5)
        return self.stick
