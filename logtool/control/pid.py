"""Discrete PID altitude controller (eq. 2.46, gains of Table 2.1).

Eq. 2.46 writes the altitude law as
``U1 = kP (Z - Z_D) + kD (dZ - dZ_D) + kI int (Z - Z_D) dt``.  logtool's PID is
the outer loop of ``docs/replay.md``: it returns the *absolute* altitude
command (metres) followed by the vehicle's stabilised inner loop, so

``u(k) = r(k) + kP e(k) + I(k) - kD yd(k)``, with ``e = r - y``,

* **reference feed-forward.**  ``r(k)`` is added to the PID correction.  The
  inner loop (the identified command -> altitude model) has a DC gain near 1,
  so in steady hover ``u = r`` holds the reference with a zero integrator:
  :meth:`PID.reset` at the operating point is bumpless.  The integrator only
  takes up the difference between the plant's DC gain (or offset) and 1 and
  the load's disturbance.
* **discretisation.**  Integral by forward accumulation
  ``I(k) = I(k-1) + kI ts e(k)``; derivative on the *measurement* (no kick on
  reference steps, the seed's ``dZ_D`` term of eq. 2.46 is then dropped),
  filtered by a first-order low-pass of time constant ``tau_d_s`` (default: one
  sample time) discretised by backward Euler:
  ``yd(k) = tau/(tau+ts) yd(k-1) + (y(k) - y(k-1))/(tau+ts)``.
* **output saturation.**  ``u`` is clipped to
  ``[max(u_min, r - max_correction_m), min(u_max, r + max_correction_m)]``
  (the seed's saturation block, Figure 2.4).
* **anti-windup.**  Default ``"conditional"`` integration (clamping): when the
  unsaturated output is beyond a bound and the error would push it further,
  the integrator keeps its previous value.  ``"back-calculation"`` instead
  feeds ``(u_sat - u) / tt_s`` back into the integrator.
"""

from __future__ import annotations

import math

from .base import CommandLimits
from .config import PidConfig, check_ts, config_for


class PID:
    """Outer-loop PID: ``step(reference_m, measurement_m) -> command_m``.

    Parameters
    ----------
    ts_s : float
        Sample time (s).
    config : PidConfig, optional
        Gains and limits; defaults of Table 2.1.
    **params
        Overrides of :class:`~logtool.control.config.PidConfig` fields.
    """

    name = "pid"

    def __init__(self, ts_s: float, config: PidConfig | None = None, **params) -> None:
        self.ts_s = check_ts(ts_s)
        self.config = config_for(PidConfig, config, params, owner=self.name)
        c = self.config
        self._kp, self._ki, self._kd = float(c.kp), float(c.ki), float(c.kd)
        tau = float(c.tau_d_s) if c.tau_d_s is not None else self.ts_s
        self._fa = tau / (tau + self.ts_s)
        self._fb = 1.0 / (tau + self.ts_s)
        self._kits = self._ki * self.ts_s
        self._back = c.antiwindup == "back-calculation"
        if c.tt_s is not None:
            tt = float(c.tt_s)
        elif self._ki > 0.0 and self._kd > 0.0:
            tt = max(math.sqrt(self._kd / self._ki), self.ts_s)
        else:
            tt = max(1.0 / self._ki if self._ki > 0 else 1.0, self.ts_s)
        self._kt = self.ts_s / tt
        self._limits = CommandLimits(c.max_correction_m, c.u_min_m, c.u_max_m)
        self.reset()

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        """Zero the integrator and derivative; the first step has no derivative kick."""
        self.integral = 0.0
        self._yd = 0.0
        self._y_prev = float(measurement_m)

    def correction(self, reference_m: float, measurement_m: float) -> tuple[float, float]:
        """The unsaturated PID correction and the error, updating the derivative state."""
        e = reference_m - measurement_m
        self._yd = self._fa * self._yd + self._fb * (measurement_m - self._y_prev)
        self._y_prev = measurement_m
        return self._kp * e - self._kd * self._yd, e

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """One sample: return the saturated altitude command (m); ``disturbance`` is not used."""
        pd, e = self.correction(reference_m, measurement_m)
        return self._finish(reference_m, pd, e, 1.0)

    def _finish(self, r: float, pd: float, e: float, gain: float) -> float:
        """Add integral and feed-forward to ``gain * (pd + I)``, saturate, anti-windup."""
        lo, hi = self._limits.bounds(r)
        i_new = self.integral + self._kits * e
        v = r + gain * (pd + i_new)
        u = hi if v > hi else (lo if v < lo else v)
        if self._back:
            self.integral = i_new + self._kt * (u - v) / (gain if gain != 0.0 else 1.0)
        elif not ((v > hi and gain * e > 0.0) or (v < lo and gain * e < 0.0)):
            self.integral = i_new
        return u
