"""Model reference adaptive control: the PID with an adapted gain (section 4.1.2, eq. 4.2).

The seed's law is ``U = e * U_PID`` (eq. 4.2): a gain on the PID output adapted
from the plant-model error, with adaptation gain C = 0.1 (Figure 4.10), and
the identified ARX model as reference model; it leaves the adaptation law
open.  logtool uses the normalised MIT rule (Astrom & Wittenmark, *Adaptive
Control*, section 5.2):

* **control law.**  ``u(k) = r(k) + theta(k) v(k)``, ``v`` the PID correction
  of :class:`~logtool.control.pid.PID` (eq. 2.46 with the gains of Table 2.1:
  ``kP e + I - kD yd``).  The reference feed-forward is not adapted, so the
  start is bumpless like the PID's.
* **reference model.**  ``y_m = G_m(q) r``: the identified command -> altitude
  model driven by the reference, run in deviations from the operating point
  of :meth:`MRAC.reset` (so the model's offset cancels).  It is the response
  the vehicle's own stabilised loop would give to the reference alone.
* **plant-model error.**  ``e_m(k) = y(k) - y_m(k)``.
* **MIT rule.**  ``dtheta/d(t/tau_m) = -C e_m sigma / (norm + sigma^2)`` with
  the sensitivity ``sigma = dy/dtheta ~= G_m(q) v`` (the model driven by the PID
  correction) and ``norm = norm_m2`` (m^2), discretised by forward Euler
  ``theta(k+1) = theta(k) - (ts / tau_m) C e_m sigma / (norm + sigma^2)`` and
  projected onto ``[theta_min, theta_max]``.  ``gamma`` is the seed's C.
* **The units of C.**  Time is counted in time constants ``tau_m`` of the
  reference model (its dominant time constant,
  :attr:`~logtool.sysid.arx.ArxModel.dominant_time_constant_s`): the seed tunes
  C on step responses of its own plant (Figure 4.10), so C = 0.1 is a rate per
  plant time constant, and the same C adapts at the same pace relative to the
  response on a 0.1-s plant and on a 2-s one.  Counted per second instead (the
  earlier choice), C = 0.1 on the seed's plant (tau 0.095 s) is ten times
  slower than the response it adapts and theta hardly moved (0.986 -> 1.033).
* **Dead zone.**  ``e_m`` inside ``+/- dead_zone_m`` (0.05 m, 2.5 standard
  deviations of the replay's default 0.02 m noise) adapts nothing: under
  white measurement noise ``e_m sigma`` has the positive mean ``theta
  sigma^2`` (the PID's reaction to the noise is in both), which otherwise
  walks theta down in a still hover (the classical dead-zone modification of
  robust adaptive control).

With a drop-off the vehicle climbs (``e_m > 0``) while the PID pushes down
(``v < 0``, so ``sigma < 0``): ``theta`` grows and the correction becomes more
aggressive, the behaviour the seed reports (shorter compensation, more
overshoot, section 4.5.3).
"""

from __future__ import annotations

from ..sysid.stepper import ArxStepper
from .config import MracConfig, config_for
from .pid import PID


class MRAC(PID):
    """Adaptive-gain PID (eq. 4.2) with the normalised MIT rule; see the module docstring."""

    name = "mrac"

    def __init__(self, ts_s: float, model, config: MracConfig | None = None, **params) -> None:
        config = config_for(MracConfig, config, params, owner=self.name)
        self.model = model
        # deviation variables from the operating point of reset: the offset cancels
        deviation = model.with_offset(0.0)
        self._ref_model = ArxStepper(deviation)
        self._sens_model = ArxStepper(deviation)
        super().__init__(ts_s, config=config)
        c = self.config
        tau = float(model.dominant_time_constant_s)
        #: the reference model's time constant, the time unit of C (module docstring)
        self.tau_m_s = tau if tau > 0.0 and tau == tau and tau != float("inf") else self.ts_s
        self._gts = float(c.gamma) * self.ts_s / self.tau_m_s
        self._norm = float(c.norm_m2)
        self._dz = float(c.dead_zone_m)
        self._tmin, self._tmax = float(c.theta_min), float(c.theta_max)

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        super().reset(reference_m, measurement_m)
        self.theta = float(self.config.theta0)
        self._r0 = float(reference_m)
        self._y0 = float(measurement_m)
        self._ref_model.reset()
        self._sens_model.reset()

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """One sample: adapt theta from the plant-model error, then the PID with gain theta (``disturbance`` unused)."""
        ym = self._ref_model.output()
        s = self._sens_model.output()
        e_m = (measurement_m - self._y0) - ym
        dz = self._dz
        if e_m > dz or e_m < -dz:
            e_m = e_m - dz if e_m > 0.0 else e_m + dz
            th = self.theta - self._gts * e_m * s / (self._norm + s * s)
            self.theta = self._tmin if th < self._tmin else (self._tmax if th > self._tmax else th)
        pd, e = self.correction(reference_m, measurement_m)
        u = self._finish(reference_m, pd, e, self.theta)
        self._ref_model.push(reference_m - self._r0)
        self._sens_model.push(pd + self.integral)
        return u
