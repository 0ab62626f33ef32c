"""Adaptive DMC (sections 3.3, 4.1.1) and its tanh-smoothed variant (section 4.4.2).

ADMC is :class:`~logtool.control.dmc.DMC` plus

* **the RLS estimator** of :mod:`logtool.sysid.rls` (``RecursiveLeastSquares``,
  lambda 0.98, rho 1000, eq. 3.32-3.46, with its covariance bound and its reset
  on a non-finite update) running on the loop's own
  command and measured altitude, in deviations from the operating point of
  :meth:`ADMC.reset`, in the identified model's orders (ARX221:
  ``[a1, a2, b1, b2]``), started from ``theta(0) = 0`` and ``P(0) = rho I``
  (eq. 3.52-3.53);
* **the perturbation signal** of Figure 3.4 for persistent excitation: white
  Gaussian noise of standard deviation ``excitation_m`` (m) added to the
  command the controller applies (``numpy.random.default_rng([excitation_seed,
  0x3F4])``: reproducible, and a stream apart from the replay's measurement
  noise, which is ``default_rng(seed)``; the same sequence in both made the RLS
  a1 scatter by 1.85 instead of 0.1).  The DMC's free response sees the perturbed
  command; the next move is added to the unperturbed one, so the perturbation
  does not accumulate;
* **an estimator-based supervisor** (section 4.1.1) that sets a factor ``k``
  from the change of the estimated ``a1``; what ``k`` scales is the
  ``mechanism``:

  - ``"disturbance"`` (the default; section 4.1.1 and Figure 4.3, as the seed
    writes it): ``k`` scales one *disturbance* step response ``s^d`` (eq. 4.1,
    ``Response_step = k [0, s(1), s(2), ...]`` read as the disturbance model),
    "adjusted according to disturbance magnitude and direction": ``k`` has the
    sign of the change (a drop-off and a pick-up give opposite signs) and its
    size the load.  ``k s^d`` is the disturbance-model reading of eq. 3.87: a
    change ``dk`` of ``k`` is fed forward into the free response as a measured
    disturbance step ``dd = dk`` would be, ``f(k+i|k) += dk s^d(i + tau)``
    (eq. 3.87-3.88), so that the prediction (eq. 3.82 / 3.91) carries the part
    of the load's response not yet seen.  ``s^d`` is, by default, the path of
    an input disturbance, i.e. the plant's own step response (the load as a
    force on the command, section 4.1.3; units: metres of equivalent command
    offset), or an identified one (:meth:`ADMC.set_disturbance_model`).
    ``tau`` is the onset: the supervisor sees a change only after the RLS has
    moved, about its memory ``1 / (1 - lambda)`` samples (50 at lambda 0.98)
    after it happened, and by then the DMC's own correction ``y - f(k|k)``
    has seen the response up to then; ``tau`` is that memory (a control
    engineer's choice: with ``tau = 0`` the feed-forward would inject the
    whole step again, on top of what the correction already holds).  ``k``
    starts at 0 (no load change) and is bounded by ``+/- max_correction_m``
    (a disturbance the command cannot counter is not one to predict); with a
    measured disturbance (``disturbance_step``, the release known and fed
    forward by eq. 3.87) ``k`` stays 0, so that the load is not fed twice;
  - ``"plant"`` (the variant logtool had first): ``k`` scales the DMC's plant
    step response, ``s = k s_nominal``, kept in ``[k_min, k_max]`` and
    positive (a negative ``k`` would invert the model); ``G`` and the first row
    of ``(G'G + rI)^-1 G'`` follow ``k`` rounded to 0.005 (cached per value,
    :meth:`DMC.set_scale`), and the free response is rebuilt from the moves
    made since the reset (:meth:`ADMC._rebuild_free_response`), since a
    model replaced without it predicts from a history it did not make.

**The a1 -> k mapping** (``mode="supervisor"``, the default).  Over the last
quarter of the ``warmup_s`` seconds the RLS ``a1`` is averaged into the hover
reference ``a1_ref``, and its standard deviation ``sd_ref`` measured.  After it,
each sample, ``delta = a1_f - a1_ref`` (``a1_f``: the RLS ``a1`` smoothed by a
first-order filter with the estimator's own memory, pole ``lambda``) is shrunk
by a dead band ``max(deadband_a1, deadband_sd * sd_ref)`` (only a change
larger than the estimate's own scatter in hover counts) and

``k = k_0 + g * delta`` (``k_0`` 0 for the disturbance mechanism, 1 for the plant's).

``g`` (``k_gain``) is the secant of the map between two known models when the
replay has them (:func:`calibrated_k_gain`: the flight's own before- and
after-release models, or the seed plant's stated parameter change).  For the
plant mechanism ``k_after`` is the least-squares scale of the after model's step
response on the before model's over the prediction horizon; for the disturbance
mechanism ``k_after`` is the release's size in units of ``s^d`` (the
equivalent command offset ``m_L g / (M K)`` of the load,
:mod:`logtool.replay.scenarios`), and ``g = (k_after - k_0) / (a1_after -
a1_before)``.  So the sign of ``delta`` tells a drop-off (``a1`` moving as it
did at the flight's release, ``k`` towards ``k_after``) from a pick-up (the
opposite way, section 4.2), and its size the load.  Without two models the
plant mechanism takes the model's own local sensitivity (:func:`a1_sensitivity`,
the same quantity as a derivative); the disturbance mechanism has no map
(``g = 0``: without a known load there is nothing to scale ``s^d`` to, and
ADMC runs as DMC with its estimator).

**Full update** (``mode="full"``, the plant model replaced; ``mechanism`` does not apply): every ``update_every`` samples after the
warm-up the step response is recomputed from the RLS model
(``ArxModel(a_hat, b_hat)``); estimates that are unstable, not finite, whose static gain has the wrong sign,
whose step response differs from the nominal one by more than a factor
``k_min .. k_max`` in its least-squares scale, or whose shape is further than
25 % (relative 2-norm, over the whole model and over the prediction horizon)
from the scaled nominal response are ignored (the
previous model is kept).  After a replacement the free response is rebuilt
from the moves made so far (:meth:`ADMC._rebuild_free_response`).  The RLS
regressor carries a constant (``theta = [a, b, c]``) so that an unmeasured
input step (the load) does not bias ``a`` and ``b``.  Without these guards
the full mode broke down under noise (E_SS 0.57 m, E_M 3.3 m on the seed
plant at 0.01 s with 0.02 m noise).

**Smoothed ADMC** (``smooth=True``, the ``admc-smooth`` controller, Table 4.2
defaults p 4, c 2, r 0.5, alpha 0.82, 8-point step response resampled so that
it has settled by its third point, :func:`logtool.control.dmc.resample_factor`):
the command passes the tanh smoothing of eq. 4.4 on the 1000..2000 us scale
(:func:`logtool.control.smoothing.smooth_command`) before it is applied; the
DMC's free response is updated with the smoothed (applied) move, while the
next move is added to the DMC's own unsmoothed command (otherwise the tanh
inside the loop would leave a steady-state error for any offset it must
hold).  The RLS and the supervisor run at the plant's sample rate.

Each step appends ``k`` and the RLS ``a1`` to ``k_trace`` / ``a1_trace``
(Figure 4.2 and the report's k(t), a1(t) figure).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..sysid.arx import ArxModel
from ..sysid.rls import RecursiveLeastSquares
from ..errors import ConfigError
from .config import AdmcConfig, config_for
from .dmc import DMC
from .smoothing import smooth_command


#: second word of the perturbation's seed (module docstring), apart from any plain ``default_rng(seed)``
_EXCITATION_STREAM = 0x3F4

#: full update: largest relative distance of the RLS step response from the (scaled) nominal one
FULL_SHAPE_TOL = 0.25


def _horizon_response(model, p: int, every: int = 1, a1: float | None = None) -> np.ndarray:
    """``s(1..p)`` of ``model`` on the controller's grid (every ``every`` samples), optionally with a1 replaced."""
    if a1 is not None:
        model = dataclasses.replace(model, a=(float(a1), *model.a[1:]))
    return model.step_response(p * every + 1)[every::every]


def calibrated_k_gain(before, after, p: int, every: int = 1, release_m: float | None = None) -> dict:
    """The supervisor's slope ``g`` from two known models (the map's secant; module docstring).

    Returns ``{"k_gain", "k_after", "a1_before", "a1_after"}``.  Without
    ``release_m`` (the plant mechanism) ``k_after`` is the least-squares scale
    of ``after``'s step response on ``before``'s over the ``p`` points the DMC
    predicts and ``g = (k_after - 1) / (a1_after - a1_before)``.  With
    ``release_m`` (the disturbance mechanism) ``k_after`` is ``release_m``, the
    release's size in units of the disturbance model, and ``g = k_after /
    (a1_after - a1_before)``.  Raises ``ConfigError`` when ``a1`` does not
    change (no map can be calibrated) or the responses are zero.
    """
    sb = _horizon_response(before, p, every)
    sa = _horizon_response(after, p, every)
    den = float(sb @ sb)
    a1b, a1a = float(before.a[0]), float(after.a[0])
    if den == 0.0 or not np.isfinite(den):
        raise ConfigError("supervisor calibration: the before model's response over the horizon is zero")
    if abs(a1a - a1b) < 1e-9:
        raise ConfigError(f"supervisor calibration: a1 is {a1b:.6g} in both models; expected a change of a1")
    if release_m is not None:
        k_after = float(release_m)
        if not math.isfinite(k_after) or k_after == 0.0:
            raise ConfigError(f"supervisor calibration: release size {release_m!r}: expected a finite, non-zero "
                              "equivalent command offset (m)")
        return {"k_gain": k_after / (a1a - a1b), "k_after": k_after, "a1_before": a1b, "a1_after": a1a}
    k_after = float(sb @ sa) / den
    return {"k_gain": (k_after - 1.0) / (a1a - a1b), "k_after": k_after, "a1_before": a1b, "a1_after": a1a}


def a1_sensitivity(model, p: int, h: float = 1e-4, every: int = 1) -> float:
    """``(dS_p/da1) / S_p`` of ``model`` (``S_p`` the sum of the first p step-response points
    on the controller's grid)."""

    def mass(a1: float) -> float:
        return float(np.sum(_horizon_response(model, p, every, a1)))

    a1 = float(model.a[0])
    s0 = mass(a1)
    if s0 == 0.0:
        # Horizon shorter than the delay: G is zero, so is the DMC's move; the supervisor keeps k = 1.
        return 0.0
    return (mass(a1 + h) - mass(a1 - h)) / (2.0 * h) / s0


class ADMC(DMC):
    """DMC + RLS + supervisor (eq. 4.1), optionally tanh-smoothed (eq. 4.4)."""

    name = "admc"

    def __init__(self, ts_s: float, model, config: AdmcConfig | None = None, name: str = "admc",
                 disturbance_step=None, **params):
        config = config_for(AdmcConfig, config, params, owner=name)
        super().__init__(ts_s, model, config=config, disturbance_step=disturbance_step)
        self.name = name
        c = self.config
        self._na, self._nb, self._nk = int(model.na), int(model.nb), int(model.nk)
        if self._na < 1:
            raise ConfigError(f"ADMC needs a model with na >= 1 (a1 drives the supervisor), got na={model.na}")
        # eq. 3.52: theta(0) = 0
        # [a1..a_na, b1..b_nb, c]: the constant c takes up an unmeasured step (the load's
        # input disturbance) that would otherwise bias a and b
        self._theta0 = np.zeros(self._na + self._nb + 1)
        self._theta_model = np.array(list(model.a) + list(model.b) + [0.0], dtype=float)
        n_par = self._na + self._nb + 1
        # a controller's estimator: trace P bounded, a non-finite update starts it again
        self.rls = RecursiveLeastSquares(n_par, lam=float(c.lam), rho=float(c.rho), theta0=self._theta0,
                                         p_max=1e3 * float(c.rho) * n_par, reset_non_finite=True)
        self._full = c.mode == "full"
        #: what k scales (module docstring): the disturbance model or, as a variant, the plant's
        self.mechanism = "plant" if self._full else str(c.mechanism)
        self._dist = self.mechanism == "disturbance"
        self._k0 = 0.0 if self._dist else 1.0
        if c.k_gain is not None:
            self._gain = float(c.k_gain)
        else:
            self._gain = 0.0 if self._dist else a1_sensitivity(model, self.p, every=self.every)
        self._k_abs = float(c.max_correction_m)
        # the onset of a change the supervisor sees: the RLS's memory, on the controller's grid
        self._onset = int(round(1.0 / (1.0 - float(c.lam)) / self.every)) if float(c.lam) < 1.0 else 0
        self.set_disturbance_model(self.s_nominal)
        self.excitation_m = float(c.excitation_m)
        self._exc_seed = int(c.excitation_seed)
        self._lam_f = float(c.lam)
        self._db_sd = float(c.deadband_sd)
        self._kmin, self._kmax = float(c.k_min), float(c.k_max)
        self._db = float(c.deadband_a1)
        self._warmup = int(round(float(c.warmup_s) / self.ts_s))
        self._every = int(c.update_every)
        self._smooth = bool(c.smooth)
        self._tanh_k = float(c.tanh_k)
        self._dc_sign = math.copysign(1.0, float(self.s_nominal[-1]))
        self._phi = [0.0] * (self._na + self._nb) + [1.0]
        self._reset_adaptive()

    def _reset_adaptive(self) -> None:
        self.rls.reset(self._theta0)
        self.k = self._k0
        self.a1_ref = float(self._theta_model[0])
        self.a1_ref_sd = 0.0
        self.a1_filtered = self.a1_ref
        self._ref_sum = self._ref_sq = 0.0
        self._ref_n = 0
        # a stream of its own: default_rng(seed) is also how the replay draws its measurement
        # noise, and a perturbation equal to the noise would correlate what RLS must separate
        self._rng = np.random.default_rng([self._exc_seed, _EXCITATION_STREAM])
        self._v = 0.0
        self.k_trace: list = []
        self.a1_trace: list = []
        self._du_hist: list = []  # applied moves since reset, one per controller move, most recent first
        self._dd_hist: list = []  # the measured disturbance's steps, aligned with _du_hist
        self._du_old = 0.0  # the moves' sum beyond n moves back
        self._dd_old = 0.0
        self._d_last = None
        self._seen = 0
        self._yh = [0.0] * self._na  # y(k-1) .. y(k-na) (deviations)
        self._uh = [0.0] * (self._nk + self._nb)  # u(k-1), u(k-2), ...
        if self.s is not self.s_nominal:  # rescaled (set_scale) or re-estimated (full mode)
            self.set_step_response(self.s_nominal)

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        super().reset(reference_m, measurement_m)
        self._f_base = float(measurement_m)
        self._y0 = float(measurement_m)
        self._u0 = float(reference_m)
        if hasattr(self, "rls"):
            self._reset_adaptive()

    @property
    def a1_hat(self) -> float:
        return self.rls.value(0)

    def _shape(self, u: float, r: float, lo: float, hi: float) -> float:
        if self._smooth:
            u = smooth_command(u, r, self._span, self._tanh_k)
        # Figure 3.4: the perturbation is applied with the command (and seen by the free response)
        self._v = v = float(self._rng.normal(0.0, self.excitation_m)) if self.excitation_m > 0.0 else 0.0
        u += v
        return hi if u > hi else (lo if u < lo else u)

    def _next_base(self, u_cmd: float, u_applied: float, r: float) -> float:
        # Smoothed: the DMC integrates its own (unsmoothed) command, so the tanh
        # bends the output without leaving a steady-state error; kept within
        # r +/- 3 span against wind-up.  The free response still uses the
        # applied (smoothed) moves.  The perturbation is never accumulated.
        if not self._smooth:
            return u_applied - self._v
        lim = 3.0 * self._span
        return r + lim if u_cmd > r + lim else (r - lim if u_cmd < r - lim else u_cmd)

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """RLS update on (u, y), supervisor or full model update, then the DMC move."""
        yd = measurement_m - self._y0
        phi = self._phi
        na, nb, nk = self._na, self._nb, self._nk
        yh, uh = self._yh, self._uh
        for i in range(na):
            phi[i] = -yh[i]
        for j in range(nb):
            phi[na + j] = uh[nk + j - 1] if nk + j >= 1 else 0.0
        self.rls.update(phi, yd)
        yh.insert(0, yd)
        yh.pop()
        self._seen += 1
        a1 = self.rls.value(0)
        lf = self._lam_f
        self.a1_filtered = a1f = lf * self.a1_filtered + (1.0 - lf) * a1 if self._seen > 1 else a1
        if self._seen <= self._warmup:
            if 4 * self._seen > 3 * self._warmup:
                self._ref_sum += a1
                self._ref_sq += a1 * a1
                self._ref_n += 1
            if self._seen == self._warmup and self._ref_n:
                m = self._ref_sum / self._ref_n
                self.a1_ref = m
                self.a1_ref_sd = math.sqrt(max(self._ref_sq / self._ref_n - m * m, 0.0))
                self.a1_filtered = m
        else:
            if self._full:
                if (self._seen - self._warmup) % self._every == 0:
                    self._full_update()
            else:
                self._supervise(a1f)
        moving = self.every == 1 or self._tick % self.every == 0
        u_before = self.u_prev
        u = super().step(reference_m, measurement_m, disturbance)
        uh.insert(0, u - self._u0)
        uh.pop()
        if moving and not self._dist:
            self._remember(u - u_before, disturbance)
        self.k_trace.append(self.k)
        self.a1_trace.append(a1)
        return u

    def _remember(self, du: float, disturbance: float | None) -> None:
        """Keep one controller move (zero moves too: the history is indexed by moves) and the measured
        disturbance's step, for :meth:`_rebuild_free_response`."""
        dd = 0.0
        if self._sd is not None and disturbance is not None:
            dd = 0.0 if self._d_last is None else float(disturbance) - self._d_last
            self._d_last = float(disturbance)
        self._du_hist.insert(0, du)
        self._dd_hist.insert(0, dd)
        if len(self._du_hist) > self.n:
            self._du_old += self._du_hist.pop()
            self._dd_old += self._dd_hist.pop()

    def set_disturbance_model(self, sd) -> None:
        """Use ``sd`` = ``s^d(1..)`` (on the controller's grid) as the disturbance step response that ``k``
        scales (the disturbance mechanism; eq. 3.87).  Default: the plant's own step response (an input
        disturbance); an identified one (e.g. a flight's release response per unit) may replace it."""
        sd = np.asarray(sd, dtype=float).ravel()
        if sd.size < 1 or not np.all(np.isfinite(sd)):
            raise ConfigError("disturbance model: expected a finite step response")
        full = np.full(self.n + self._onset + 1, sd[-1])
        full[1:min(sd.size, full.size - 1) + 1] = sd[:full.size - 1]
        full[0] = 0.0  # s^d(0): a step moves the output from the next sample on
        self._sdk = full

    def calibrate(self, before, after, release_m: float | None = None) -> dict:
        """Set the supervisor's slope from two known models (:func:`calibrated_k_gain`); return its numbers.

        ``release_m``: the release's size in units of the disturbance model (the disturbance mechanism:
        the load's equivalent command offset, m); the plant mechanism ignores it.
        """
        if self._dist and release_m is None:
            raise ConfigError("supervisor calibration: the disturbance mechanism needs the release's size "
                              "(`release_m`); expected the load's equivalent command offset")
        info = calibrated_k_gain(before, after, self.p, self.every, release_m if self._dist else None)
        self._gain = float(info["k_gain"])
        return info

    @property
    def k_gain(self) -> float:
        """The slope ``g`` of the a1 -> k map in use."""
        return self._gain

    @property
    def deadband(self) -> float:
        """The supervisor's dead band on ``a1``: ``max(deadband_a1, deadband_sd * sd_ref)``."""
        return max(self._db, self._db_sd * self.a1_ref_sd)

    def _supervise(self, a1: float | None = None) -> None:
        """``k = k_0 + g * delta`` (dead band), then the mechanism's use of it (module docstring)."""
        db = self.deadband
        delta = (self.a1_hat if a1 is None else a1) - self.a1_ref
        if delta > db:
            delta -= db
        elif delta < -db:
            delta += db
        else:
            delta = 0.0
        k = self._k0 + self._gain * delta
        if self._dist:
            if self._sd is not None:
                return  # the load is a measured disturbance, fed forward already (eq. 3.87): not twice
            lim = self._k_abs
            k = -lim if k < -lim else (lim if k > lim else k)
            if abs(k - self.k) > 1e-3:
                self._feed_disturbance(k - self.k)
                self.k = k
            return
        k = self._kmin if k < self._kmin else (self._kmax if k > self._kmax else k)
        if abs(k - self.k) > 1e-3:
            self.k = k
            before = self._k_scale
            self.set_scale(k)
            if self._k_scale != before:
                self._rebuild_free_response()

    def _feed_disturbance(self, dk: float) -> None:
        """Eq. 3.87 with ``dd = dk``: ``f(k+i|k) += dk s^d(i + tau)``, i = 0..n-1 (module docstring)."""
        sd = self._sdk
        tau = self._onset
        self._f += dk * sd[tau:tau + self.n]

    def _full_update(self) -> None:
        """Step response from the RLS model, at the nominal static gain, if plausible; free response rebuilt."""
        th = self.rls.theta
        na = self._na
        if not np.all(np.isfinite(th)):
            return
        est = ArxModel(na, self._nb, self._nk, a=th[:na], b=th[na:na + self._nb], ts_s=self.ts_s)
        if not est.is_stable:
            return
        dc = est.dc_gain
        if not math.isfinite(dc) or dc * self._dc_sign <= 0.0:
            return
        m = self.every
        s = est.step_response(self.n * m + 1)[m::m]
        sn = self.s_nominal
        scale = float(sn @ s) / float(sn @ sn)
        if not (np.all(np.isfinite(s)) and self._kmin <= scale <= self._kmax):
            return
        # a shape far from the nominal one, over the model or over the horizon that G
        # sees, is the estimator's noise, not the vehicle
        for hi in (self.n, self.p):
            ref = scale * sn[:hi]
            if float(np.linalg.norm(s[:hi] - ref)) > FULL_SHAPE_TOL * float(np.linalg.norm(ref)):
                return
        self.k = scale
        self.set_step_response(s)
        self._rebuild_free_response()

    def _rebuild_free_response(self) -> None:
        """``f(k+i|k)`` of the current step response from the moves made since :meth:`reset`.

        Replacing the model without this leaves the free response of the old
        model, and the new one predicts from a history it did not make
        (eq. 3.76-3.79 summed over the moves, eq. 3.87 over the measured
        disturbance's steps).
        """
        n = self.n
        s = self.s
        f = np.full(n, self._f_base + s[-1] * self._du_old)
        du = self._du_hist
        if du:
            d = np.asarray(du)
            idx = np.minimum(np.arange(n)[:, None] + np.arange(d.size)[None, :], n - 1)
            f += s[idx] @ d
            if self._sd is not None:
                f += self._sd[idx] @ np.asarray(self._dd_hist)
        if self._sd is not None:
            f += self._sd[-1] * self._dd_old
        self._f[:] = f
