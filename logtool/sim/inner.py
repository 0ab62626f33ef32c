"""The vehicle's own altitude hold: an ArduPilot-like z position controller.

The cascade of ArduCopter's ``AC_PosControl`` z axis, run every integration
step (400 Hz, ArduCopter's main loop rate):

* altitude target ``u`` (m, the outer loop's command, ``CTUN.DAlt``) ->
  climb-rate target ``v_t = PSC_POSZ_P (u - h_est)``, limited to
  ``[-speed_dn, speed_up]`` (``CTUN.DCRt``);
* climb-rate error -> vertical acceleration target
  ``a_t = PSC_VELZ_P (v_t - v_est)``, limited to ``+/- accel_max``;
* acceleration error (cm/s/s, measured acceleration low-passed at
  ``PSC_ACCZ_FLTE``) -> PI: ``thr = ThH + 0.001 (P e + I int e)`` where ThH is
  the hover-throttle estimate (``CTUN.ThH``) and ``thr`` (0..1) is thrust
  fraction (``CTUN.ThI``; after limits ``CTUN.ThO``), plus the acceleration
  feed-forward ``0.001 PSC_ACCZ_FF a_t`` (cm/s/s);
* thrust linearisation with ``MOT_THST_EXPO = 1`` (thrust proportional to the
  square of the actuator, which is what eq. 2.9 gives for a rotor speed
  proportional to PWM): ``actuator = sqrt(thr)``, limited to
  ``[MOT_SPIN_MIN, MOT_SPIN_MAX]`` in flight, and ``pwm = 1000 + 1000 actuator``.

The hover throttle is learnt in flight as ArduCopter does
(``MOT_HOVER_LEARN``): a first-order filter of the throttle output with a 10 s
time constant, while the climb rate is below 0.6 m/s.  The flight starts it
at the loaded vehicle's hover throttle (``MOT_HOVER_LEARN`` = 2 saved it on
earlier flights with the same load); after the release it relearns the bare
vehicle's (visible in ``CTUN.ThH``).

Gains (a documented tuning of ArduCopter's cascade for a heavy payload;
``PSC_POSZ_P`` is below ArduPilot's documented 1..3 range, the others are
inside theirs): ``PSC_POSZ_P`` 0.4 (default 1), ``PSC_VELZ_P`` 4
(5), ``PSC_ACCZ_P`` 0.3 and ``PSC_ACCZ_I`` 0.6 (ArduCopter 4.x scales its
defaults with the hover throttle, P = MOT_THST_HOVER, I = 2 P), and the
acceleration feed-forward ``PSC_ACCZ_FF`` (0 by default in ArduCopter) tuned to
the take-off weight, ``FF = 1000 / (100 T_max / m)`` (:func:`matched_accel_ff`).
Why: (1) the soft acceleration PI rejects the payload leaving slowly enough
for the release to show in the altitude (a stiff one hides it); (2) the
feed-forward keeps that PI's slow pole almost cancelled on the command path,
and the slow position gain puts one clearly dominant pole in the command ->
altitude loop, so a second-order model (ARX221) identified from a log recovers
the loop's DC gain and dominant time constant (:mod:`logtool.sim.truth`).

Simplifications (documented choices): the position P is
linear (no square-root controller), no velocity feed-forward, no angle boost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._params import ParamsDict, check_numbers


@dataclass(frozen=True)
class InnerLoopParams(ParamsDict):
    """Gains and limits (ArduCopter parameter names in the comments)."""

    pos_p: float = 0.4            # PSC_POSZ_P (1/s)
    vel_p: float = 4.0            # PSC_VELZ_P (1/s)
    accel_p: float = 0.3          # PSC_ACCZ_P (throttle/1000 per cm/s/s)
    accel_i: float = 0.6          # PSC_ACCZ_I
    accel_ff: float | None = None  # PSC_ACCZ_FF; None: matched to the take-off weight
    accel_imax: float = 800.0     # PSC_ACCZ_IMAX (throttle/1000)
    accel_filt_hz: float = 20.0   # PSC_ACCZ_FLTE
    speed_up_m_s: float = 2.5     # PILOT_SPEED_UP / 100
    speed_dn_m_s: float = 1.5     # PILOT_SPEED_DN / 100
    accel_max_m_s2: float = 5.0
    hover_learn_tc_s: float = 10.0
    hover_learn_max_climb_m_s: float = 0.6
    spin_arm: float = 0.10        # MOT_SPIN_ARM
    spin_min: float = 0.15        # MOT_SPIN_MIN
    spin_max: float = 0.95        # MOT_SPIN_MAX
    spool_time_s: float = 0.5     # MOT_SPOOL_TIME
    loop_hz: float = 400.0

    def __post_init__(self) -> None:
        check_numbers(self, ("pos_p", "vel_p", "accel_p", "loop_hz", "accel_filt_hz"), "inner loop ")



def matched_accel_ff(max_thrust_n: float, mass_kg: float) -> float:
    """``PSC_ACCZ_FF`` (throttle/1000 per cm/s/s) that makes the throttle -> acceleration gain 1."""
    return 10.0 * mass_kg / max_thrust_n


class InnerLoop:
    """State of the z controller; :meth:`update` returns the motor PWM."""

    def __init__(self, params: InnerLoopParams, hover_throttle: float, pwm_min_us: float = 1000.0,
                 pwm_max_us: float = 2000.0, accel_ff: float = 0.0) -> None:
        self.p = params
        self.accel_ff = float(accel_ff)
        self.thr_hover = float(hover_throttle)
        self.pwm_min = pwm_min_us
        self.span = pwm_max_us - pwm_min_us
        self.integ = 0.0          # I term, throttle units (0..1)
        self.accel_f = 0.0        # filtered measured acceleration (m/s/s)
        self.climb_target = 0.0   # m/s
        self.thr_in = 0.0
        self.thr_out = 0.0
        self.spool = 0.0
        dt = 1.0 / params.loop_hz
        rc = 1.0 / (2.0 * math.pi * params.accel_filt_hz)
        self._alpha = dt / (dt + rc)
        self._thr_lo = params.spin_min**2
        self._thr_hi = params.spin_max**2
        self._imax = 0.001 * params.accel_imax

    def reset_landed(self) -> None:
        self.integ = 0.0
        self.climb_target = 0.0
        self.spool = 0.0

    def idle_pwm(self, armed: bool) -> float:
        """Motor output on the ground: MOT_SPIN_ARM when armed, PWM min otherwise."""
        self.thr_in = 0.0
        self.thr_out = 0.0
        return self.pwm_min + (self.span * self.p.spin_arm if armed else 0.0)

    def update(self, dt: float, target_m: float, alt_m: float, climb_m_s: float, accel_m_s2: float,
               learn_hover: bool) -> float:
        p = self.p
        self.accel_f += self._alpha * (accel_m_s2 - self.accel_f)
        v_t = p.pos_p * (target_m - alt_m)
        if v_t > p.speed_up_m_s:
            v_t = p.speed_up_m_s
        elif v_t < -p.speed_dn_m_s:
            v_t = -p.speed_dn_m_s
        self.climb_target = v_t
        a_t = p.vel_p * (v_t - climb_m_s)
        if a_t > p.accel_max_m_s2:
            a_t = p.accel_max_m_s2
        elif a_t < -p.accel_max_m_s2:
            a_t = -p.accel_max_m_s2
        err_cm = 100.0 * (a_t - self.accel_f)
        thr_p = 0.001 * (p.accel_p * err_cm + self.accel_ff * 100.0 * a_t)
        integ_new = self.integ + 0.001 * p.accel_i * err_cm * dt
        imax = self._imax
        integ_new = imax if integ_new > imax else (-imax if integ_new < -imax else integ_new)
        thr = self.thr_hover + thr_p + integ_new
        # integrate only when not pushing further into a throttle limit
        if not ((thr > self._thr_hi and err_cm > 0) or (thr < self._thr_lo and err_cm < 0)):
            self.integ = integ_new
        thr = self.thr_hover + thr_p + self.integ
        self.thr_in = thr
        thr = self._thr_hi if thr > self._thr_hi else (self._thr_lo if thr < self._thr_lo else thr)
        # spool-up from ground idle after take-off starts (MOT_SPOOL_TIME)
        if self.spool < 1.0:
            self.spool = min(1.0, self.spool + dt / p.spool_time_s)
        act = math.sqrt(thr)
        act = p.spin_arm + (act - p.spin_arm) * self.spool
        self.thr_out = act * act
        if learn_hover and abs(climb_m_s) < p.hover_learn_max_climb_m_s:
            self.thr_hover += dt / (dt + p.hover_learn_tc_s) * (self.thr_out - self.thr_hover)
            self.thr_hover = min(max(self.thr_hover, 0.125), 0.6875)
        return self.pwm_min + self.span * act
