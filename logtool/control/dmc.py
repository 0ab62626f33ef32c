"""Dynamic matrix control (section 3.2) on the identified command -> altitude model.

The pieces, with the seed's equations:

* **step-response model** ``s(1..n)``: the identified ARX model's response to a
  unit step of the command (``ArxModel.step_response``), ``s(i)`` the output
  ``i`` samples after the move; ``n = n_model`` or, by default, until it has
  settled (within 0.1 percent of its final value, at most 400 points).  The
  transient is assumed over after ``n`` samples (eq. 3.77).
* **dynamic matrix** ``G`` (eq. 3.71), ``p x c``, ``G[i, j] = s(i - j + 1)``
  (``s(i) = s(n)`` for ``i > n``).
* **free response** ``f(k) = [f(k|k) .. f(k+n-1|k)]`` (eq. 3.76), updated by the
  shift-and-repeat recursion ``f(k+1) = M f(k) + s^u du(k) + s^d dd(k)``
  (eq. 3.79 / 3.87-3.88) with the move actually *applied* (after saturation
  or smoothing), so the model never winds up.
* **prediction** ``y_p(k+i) = f(k+i|k) + s^d(i) dd(k) + (y(k) - f(k|k))``
  (eq. 3.82 / 3.91): the unmeasured-disturbance correction ``y(k) - f(k|k)``
  held constant over the horizon gives DMC its integral action; the
  measured-disturbance feed-forward term is used when a disturbance step
  response and a disturbance signal are given.
* **reference trajectory** (eq. 3.55) from the measured output to the set
  point, ``y_ref(k+i) = alpha y_ref(k+i-1) + (1 - alpha) y_sp``, ``y_ref(k) = y(k)``.
* **move law** (eq. 3.100) ``du = (G'G + r I)^-1 G' (y_ref - y_p)``; only the
  first move is applied.  ``H``'s first row is precomputed, so a step is a
  handful of length-p vector operations.

**Dead time.**  The model's delay (:func:`dead_time_samples`: the leading
step-response points below 1 % of the final value, where the response has not
visibly started) must lie inside the prediction horizon: ``p > delay``.  A
horizon that sees only the dead time gives ``G = 0`` (or a ``G`` of one tiny
entry) and an inert controller, so it is refused with a
:class:`~logtool.errors.ConfigError`, not run.

**Resampled step model** (``resample_settle_point``, the smoothed ADMC of
Table 4.2: "step response model of size 8, with steady state from the third
point").  The step response is sampled every ``m`` plant samples, ``m`` the
smallest integer for which the response has settled (2 % band, the usual
settling criterion) by point ``resample_settle_point``; the controller then
moves every ``m`` samples and holds its command in between (zero-order hold at
``m ts``), so that its ``n_model`` points, its horizons and its free response
all live on that coarser grid.  :func:`resample_factor` gives ``m``.

Constrained mode (``constrained=True``): bounds on the command
``[max(u_min, r - max_correction_m), min(u_max, r + max_correction_m)]`` and on
each move ``|du| <= du_max_m`` over the whole control horizon, solved each step
as the quadratic program ``min 1/2 du' (G'G + rI) du - (G'e)' du`` by OSQP
(``qp="osqp"``, warm-started; the seed names qpOASES, section 4.2), or by
plain clipping of the unconstrained first move (``qp="clip"``).  Unconstrained
mode still saturates the applied command to the allowed range (as every
controller does).

The command is absolute (metres); :meth:`DMC.reset` starts with ``u = r`` and
a flat free response at the measured altitude (bumpless for a DC-gain-1 inner
loop).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import ConfigError, NumericalWarning
from .base import CommandLimits
from .config import DmcConfig, check_ts, config_for

N_MAX = 400


def settled_length(s_full: np.ndarray, rel_tol: float = 1e-3) -> int:
    """Smallest n with ``|s(j) - s(end)| <= rel_tol |s(end)|`` for all j >= n (1-based)."""
    final = s_full[-1]
    tol = rel_tol * max(abs(final), 1e-12)
    outside = np.flatnonzero(np.abs(s_full - final) > tol)
    return int(outside[-1] + 2) if outside.size else 1


#: fraction of the final value below which a step-response point counts as dead time
DEAD_TIME_FRACTION = 0.01
#: settling band of the resampled step model (2 %, the usual settling-time criterion)
SETTLE_BAND = 0.02


def dead_time_samples(s: np.ndarray, fraction: float = DEAD_TIME_FRACTION) -> int:
    """Number of leading points of ``s(1..n)`` below ``fraction`` of its final value (the model's delay)."""
    s = np.asarray(s, dtype=float)
    final = abs(float(s[-1])) if s.size else 0.0
    if final == 0.0:
        final = float(np.max(np.abs(s))) if s.size else 0.0
    started = np.flatnonzero(np.abs(s) >= fraction * final) if final > 0 else np.zeros(0, dtype=int)
    return int(started[0]) if started.size else int(s.size)


def resample_factor(model, settle_point: int = 3, band: float = SETTLE_BAND, cap: int = 100_000) -> int:
    """Smallest ``m`` such that the step response of ``model``, sampled every ``m`` samples,
    stays within ``band`` of its final value from point ``settle_point`` on."""
    if not model.is_stable:
        raise ConfigError(
            f"identified model with poles {np.round(model.poles, 4).tolist()} is not stable: "
            "expected a stable model to resample its step response"
        )
    from ..sysid.foptd import settle_samples

    n = max(settle_samples(model, cap=cap), 10)
    full = np.asarray(model.step_response(n + 1), dtype=float)[1:]  # full[i] = s(i + 1)
    final = float(model.dc_gain)
    outside = np.flatnonzero(np.abs(full - final) > band * abs(final))
    n_settle = int(outside[-1] + 2) if outside.size else 1  # first settled 1-based sample
    return max(1, int(math.ceil(n_settle / settle_point)))


def step_coefficients(model, n_model: int | None, p: int, every: int = 1) -> np.ndarray:
    """``s(1..n)`` of ``model`` (see the module docstring); ``every``: sample the response every
    ``every`` plant samples (the resampled model)."""
    if every > 1:
        if n_model is None:
            raise ConfigError("a resampled step-response model needs n_model (the number of points)")
        s = np.asarray(model.step_response(int(n_model) * every + 1), dtype=float)[every::every]
        if not np.all(np.isfinite(s)) or not np.any(np.abs(s) > 1e-12):
            raise ConfigError("the model's step response is zero or not finite: expected a model whose "
                              "command moves the altitude")
        return s
    if n_model is None:
        full = np.asarray(model.step_response(N_MAX + 1), dtype=float)[1:]
        if not (model.is_stable and np.all(np.isfinite(full))):
            raise ConfigError(
                f"identified model with poles {np.round(model.poles, 4).tolist()} is not stable: "
                "expected a stable command -> altitude model for DMC (or give n_model)"
            )
        n = settled_length(full)
        if n >= N_MAX:
            warnings.warn(
                f"step response of the model has not settled in {N_MAX} samples; truncated",
                NumericalWarning,
                stacklevel=3,
            )
        s = full[: max(n, p, 3)]
    else:
        s = np.asarray(model.step_response(int(n_model) + 1), dtype=float)[1:]
    if not np.all(np.isfinite(s)) or not np.any(np.abs(s) > 1e-12):
        raise ConfigError("the model's step response is zero or not finite: expected a model whose command moves the altitude")
    return s


def dynamic_matrix(s: np.ndarray, p: int, c: int) -> np.ndarray:
    """``G`` of eq. 3.71 (``p x c``) from ``s(1..n)``, repeating ``s(n)`` beyond n."""
    # built on every model change (the supervisor's rescaling, the full RLS update)
    s = np.asarray(s, dtype=float)
    lag = np.arange(p)[:, None] - np.arange(c)[None, :]  # i - j: s(i - j + 1) is s[i - j]
    return np.where(lag >= 0, s[np.clip(lag, 0, s.size - 1)], 0.0)


class DMC:
    """Dynamic matrix controller; ``step(reference_m, measurement_m, disturbance=None) -> command_m``.

    Parameters
    ----------
    ts_s : float
        Sample time (s); should be the model's.
    model : ArxModel
        Identified command -> altitude model.
    config : DmcConfig, optional
    disturbance_step : array_like, optional
        Step response ``s^d(1..)`` of the output to a unit step of a measured
        disturbance (eq. 3.87); with it, ``step(..., disturbance=d)`` feeds the
        disturbance forward.
    """

    name = "dmc"

    def __init__(self, ts_s: float, model, config: DmcConfig | None = None, disturbance_step=None, **params):
        self.ts_s = check_ts(ts_s)
        self.config = config_for(DmcConfig, config, params, owner=self.name)
        c = self.config
        self.model = model
        self.p, self.c = int(c.p), int(c.c)
        self._r = float(c.r)
        self._span = float(c.max_correction_m)
        self._limits = CommandLimits(c.max_correction_m, c.u_min_m, c.u_max_m)
        self._dumax = float(c.du_max_m)
        self._apow = float(c.alpha) ** np.arange(1, self.p + 1)
        self._constrained = bool(c.constrained)
        self._use_qp = self._constrained and c.qp == "osqp"
        sp = getattr(c, "resample_settle_point", None)
        #: the controller moves every ``every`` samples (1 unless the step model is resampled)
        self.every = resample_factor(model, int(sp)) if sp else 1
        self.s_nominal = step_coefficients(model, c.n_model, self.p, self.every)
        self.n = self.s_nominal.size
        self.delay_samples = dead_time_samples(self.s_nominal)
        if self.p <= self.delay_samples:
            tm = self.ts_s * self.every
            raise ConfigError(
                f"prediction horizon p={self.p} ({self.p * tm:.3g} s) does not reach past the model's delay of "
                f"{self.delay_samples} samples ({self.delay_samples * tm:.3g} s): expected p > {self.delay_samples}"
                " (a horizon that sees only the dead time gives an inert controller)"
            )
        self._idx = np.minimum(np.arange(1, self.p + 1), self.n - 1)
        self._sd = None
        if disturbance_step is not None:
            sd = np.asarray(disturbance_step, dtype=float).ravel()
            if sd.size < 1 or not np.all(np.isfinite(sd)):
                raise ConfigError("disturbance_step: expected a finite step response")
            full = np.full(self.n, sd[-1])
            full[: min(sd.size, self.n)] = sd[: self.n]
            self._sd = full
            self._sd_pred = full[np.minimum(np.arange(self.p), self.n - 1)]
        self._qp = None
        self._scale_cache: dict = {}  # k -> (s, G, H, H[0], G'G + rI), see set_scale
        self.set_step_response(self.s_nominal)
        # preallocated work arrays
        self._f = np.empty(self.n)
        self._f2 = np.empty(self.n)
        self._e = np.empty(self.p)
        self.reset()

    # ------------------------------------------------------------------ model
    def set_step_response(self, s: np.ndarray) -> None:
        """Use step response ``s(1..n)`` from now on (eq. 4.1 scaling, full RLS update)."""
        s = np.asarray(s, dtype=float)
        if s.size != self.n:
            raise ConfigError(f"step response has {s.size} points, expected n = {self.n}")
        self.s = s
        self._k_scale = None
        G = dynamic_matrix(s, self.p, self.c)
        self.G = G
        Hm = G.T @ G + self._r * np.eye(self.c)
        try:
            self.H = np.linalg.solve(Hm, G.T)  # (G'G + rI)^-1 G', eq. 3.100
        except np.linalg.LinAlgError:
            raise ConfigError("G'G + rI is singular: expected r > 0 or a non-zero step response") from None
        self._h0 = self.H[0].copy()
        if self._use_qp:
            self._setup_qp(Hm)

    def set_scale(self, k: float) -> None:
        """Eq. 4.1: use ``k * s_nominal`` as the step response (cached per 0.005 step of k).

        ``k`` is rounded to the nearest multiple of 0.005; the first row of
        ``(k^2 G0'G0 + rI)^-1 k G0'`` is kept per value, so the supervisor's
        rescaling costs one cache look-up after the first visit.
        """
        kq = round(k / 0.005) * 0.005
        if kq == self._k_scale:
            return
        cache = self._scale_cache
        if kq not in cache:
            s = kq * self.s_nominal
            G = dynamic_matrix(s, self.p, self.c)
            Hm = G.T @ G + self._r * np.eye(self.c)
            H = np.linalg.solve(Hm, G.T)
            cache[kq] = (s, G, H, H[0].copy(), Hm)
        self.s, self.G, self.H, self._h0, Hm = cache[kq]
        self._k_scale = kq
        if self._use_qp:
            self._setup_qp(Hm)

    def _setup_qp(self, Hm: np.ndarray) -> None:
        import osqp
        from scipy import sparse

        cc = self.c
        L = np.tril(np.ones((cc, cc)))
        A = sparse.csc_matrix(np.vstack([L, np.eye(cc)]))
        P = sparse.csc_matrix(np.triu(Hm))
        big = 1e20
        lo = np.full(2 * cc, -big)
        hi = np.full(2 * cc, big)
        if self._qp is None:
            self._qp = osqp.OSQP()
            self._qp.setup(P, np.zeros(cc), A, lo, hi, verbose=False, warm_starting=True,
                           polishing=False, eps_abs=1e-8, eps_rel=1e-8, max_iter=4000)
        else:
            self._qp.update(Px=sparse.triu(P).tocsc().data)
        self._qp_l = lo
        self._qp_u = hi
        self._steps = np.arange(1, cc + 1, dtype=float)

    # ------------------------------------------------------------------ loop
    @property
    def n_model(self) -> int:
        """The number of step-response coefficients used (``n``; :class:`~logtool.control.base.HorizonController`)."""
        return self.n

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        """Flat free response at the measurement, ``u = r``, no disturbance history.

        ``u = r`` is bumpless where the command before the controller took over
        was the reference (the simulator engages it so; the replay starts at the
        equilibrium ``y = r`` of a retrimmed plant).  It is also a move of ``r -
        u_before`` that the free response does not hold, so a step "from rest"
        must reset at the rest reference and step afterwards: reset at ``r = 1``
        with ``y = 0`` is a hidden +1 m move (``logtool reproduce``'s section
        3.2.10 row resets at 0 and steps at sample 1).
        """
        self._f.fill(float(measurement_m))
        self.u_prev = float(reference_m)
        self._base = self.u_prev
        self._d_prev = None
        self._tick = 0

    def _shape(self, u: float, r: float, lo: float, hi: float) -> float:
        """The command actually applied (saturation; ADMC-smooth adds eq. 4.4)."""
        return hi if u > hi else (lo if u < lo else u)

    def _next_base(self, u_cmd: float, u_applied: float, r: float) -> float:
        """What the next move is added to: the applied command (ADMC-smooth keeps its own)."""
        return u_applied

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """One sample: measure, predict, optimise, apply the first move (metres).

        With a resampled model (``every > 1``) a move is made every ``every``
        samples and the command is held in between.
        """
        if self.every > 1:
            tick = self._tick
            self._tick = tick + 1
            if tick % self.every:
                return self.u_prev
        f = self._f
        y = measurement_m
        r = reference_m
        e = self._e
        # e = y_ref - y_p,  y_ref(k+i) = r + alpha^i (y - r),  y_p = f(k+i|k) + (y - f(k|k))
        np.take(f, self._idx, out=e)
        corr = y - f[0]
        np.subtract(self._apow * (y - r) + (r - corr), e, out=e)
        dd = 0.0
        if self._sd is not None and disturbance is not None:
            dd = 0.0 if self._d_prev is None else float(disturbance) - self._d_prev
            self._d_prev = float(disturbance)
            if dd:
                e -= self._sd_pred * dd
        lo, hi = self._limits.bounds(r)
        if self._use_qp:
            du = self._solve_qp(e, lo, hi)
        else:
            du = float(self._h0 @ e)
            if self._constrained:
                du = min(max(du, -self._dumax), self._dumax)
        u_cmd = self._base + du
        u = self._shape(u_cmd, r, lo, hi)
        self._base = self._next_base(u_cmd, u, r)
        du = u - self.u_prev
        self.u_prev = u
        # f(k+1) = M f(k) + s du + s^d dd   (eq. 3.79, 3.88)
        f2 = self._f2
        f2[:-1] = f[1:]
        f2[-1] = f[-1]
        if du:
            f2 += self.s * du
        if dd:
            f2 += self._sd * dd
        self._f, self._f2 = f2, f
        return u

    def _solve_qp(self, e: np.ndarray, lo: float, hi: float) -> float:
        cc = self.c
        q = -(self.G.T @ e)
        big = 1e20
        l = self._qp_l
        h = self._qp_u
        dm = self._dumax if math.isfinite(self._dumax) else big
        # Cumulative command bounds, relaxed to what the move bound can reach so
        # the QP stays feasible when u(k-1) is outside the range (a reference jump).
        reach = dm * self._steps
        l[:cc] = np.minimum(lo - self.u_prev, reach) if math.isfinite(lo) else -big
        h[:cc] = np.maximum(hi - self.u_prev, -reach) if math.isfinite(hi) else big
        l[cc:] = -dm
        h[cc:] = dm
        self._qp.update(q=q, l=l, u=h)
        res = self._qp.solve(raise_error=False)
        x = res.x
        if x is None or not np.all(np.isfinite(x)) or "solved" not in str(res.info.status).lower():
            warnings.warn(f"OSQP did not solve the DMC step ({res.info.status}); clipped move used",
                          NumericalWarning, stacklevel=3)
            du = float(self._h0 @ e)
            return min(max(du, -self._dumax), self._dumax)
        return float(x[0])
