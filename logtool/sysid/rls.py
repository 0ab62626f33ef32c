"""Recursive least squares with a constant forgetting factor (seed sections 3.1.7-3.1.9).

The estimator of eq. 3.32-3.34 with the inverse gain weighted as in eq. 3.45
and the constant forgetting factor of eq. 3.46 (lambda_1 = lambda, lambda_2 = 1),
i.e. ``P(t+1)^-1 = lambda P(t)^-1 + phi phi^T``, which by the matrix inversion
lemma gives::

    eps(t+1)   = y(t+1) - theta(t)^T phi(t)                          (3.33)
    P(t+1)     = [P(t) - P phi phi^T P / (lambda + phi^T P phi)] / lambda
    theta(t+1) = theta(t) + P(t+1) phi(t) eps(t+1)                    (3.32)

(with lambda = 1 this is eq. 3.34).  Defaults as in section 3.1.9 / eq. 3.35:
lambda = 0.98, ``P(0) = rho I`` with rho = 1000, ``theta(0) = 0``.

For ARX the regressor is eq. 3.42, ``phi(t) = [-y(t) .. -y(t-na+1),
u(t-d) .. u(t-d-nb+1)]`` predicting ``y(t+1)``; in the ``nk`` convention of
:mod:`logtool.sysid.arx` (d = nk - 1) that is the same row
:func:`logtool.sysid.arx.regressors` builds.
"""

from __future__ import annotations

import importlib.util
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, IdentificationError, NumericalWarning
from ..numbers import positive, refuse
from .arx import ArxModel, regressors


def _check(lam: float, rho: float) -> None:
    what = "0 < lam <= 1 (eq. 3.46)"
    if not 0.0 < positive("forgetting factor lam", lam, expected=what, sep=" = ") <= 1.0:
        refuse("forgetting factor lam", lam, what, sep=" = ")
    positive("rho", rho, expected="a positive initial gain P(0) = rho I (eq. 3.35)", sep=" = ")


def _update_python(th: list, P: list, phi, y: float, lam: float, inv_lam: float) -> float:
    """One step of eq. 3.32-3.34 with forgetting on lists, in place; returns ``eps``.

    Sums run left to right in explicit loops (``sum`` compensates on Python >= 3.12,
    which would change the last bits); only the upper triangle of ``P`` is
    computed and mirrored, so ``P`` stays exactly symmetric.
    """
    g = []  # P phi
    for row in P:
        acc = 0.0
        for pij, fj in zip(row, phi):
            acc += pij * fj
        g.append(acc)
    e = 0.0
    for t, f in zip(th, phi):
        e += t * f
    e = y - e
    dn = 0.0
    for f, gi in zip(phi, g):
        dn += f * gi
    dn = lam + dn
    n = len(th)
    k = [gi / dn for gi in g]  # = P(t+1) phi(t)
    for i in range(n):
        th[i] += k[i] * e
    for i in range(n):
        ki, row = k[i], P[i]
        for j in range(i, n):
            v = (row[j] - ki * g[j]) * inv_lam
            row[j] = v
            P[j][i] = v
    return e


def _update_arrays(th, P, g, phi, y, lam, inv_lam):
    """:func:`_update_python` on arrays, term by term (compiled by numba when installed).

    Returns ``(eps, trace P)``, the trace NaN when ``theta`` is not finite (the guards' input).
    """
    n = th.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * phi[j]
        g[i] = acc
    e = 0.0
    for j in range(n):
        e += th[j] * phi[j]
    e = y - e
    dn = 0.0
    for j in range(n):
        dn += phi[j] * g[j]
    dn = lam + dn
    for i in range(n):
        th[i] += (g[i] / dn) * e
    for i in range(n):
        ki = g[i] / dn
        for j in range(i, n):
            v = (P[i, j] - ki * g[j]) * inv_lam
            P[i, j] = v
            P[j, i] = v
    trace = 0.0
    for i in range(n):
        trace += P[i, i]
    for i in range(n):
        trace += 0.0 * th[i]  # NaN when theta holds a NaN or an infinity
    return e, trace


def _rows_arrays(th, P, g, rows, ys, lam, inv_lam, out, errs, p_max):
    """:func:`_update_arrays` over every row of ``rows`` (identification's run), inside the
    compiled code: one call per run instead of one per sample, the same arithmetic; ``trace P``
    scaled back to ``p_max`` whenever above it (as :meth:`RecursiveLeastSquares._guard`)."""
    n = th.shape[0]
    for t in range(rows.shape[0]):
        e, trace = _update_arrays_compiled(th, P, g, rows[t], ys[t], lam, inv_lam)
        if trace > p_max:
            s = p_max / trace
            for i in range(n):
                for j in range(n):
                    P[i, j] *= s
        errs[t] = e
        for i in range(th.shape[0]):
            out[t, i] = th[i]


_COMPILED: list = []
_update_arrays_compiled = None  # the compiled update once numba has made it (:func:`_rows_arrays` calls it)


def _compiled_kernel():
    """:func:`_update_arrays` compiled by numba (the ``fast`` extra), or None without numba.

    Imported and compiled on first use (cached on disk by numba), so that importing
    logtool does not pay numba's import time.
    """
    return _compiled_kernels()[0]


def _compiled_kernels():
    """``(update, rows)``: :func:`_update_arrays` and :func:`_rows_arrays` compiled, or ``(None, None)``."""
    global _update_arrays_compiled
    if not _COMPILED:
        try:
            import numba
        except ImportError:
            _COMPILED.extend((None, None))
        else:
            _update_arrays_compiled = numba.njit(cache=True)(_update_arrays)
            _COMPILED.extend((_update_arrays_compiled, numba.njit(cache=True)(_rows_arrays)))
    return _COMPILED


#: whether the compiled kernel can be used: numba is installed
HAVE_COMPILED = importlib.util.find_spec("numba") is not None


class RecursiveLeastSquares:
    """One RLS estimator with constant forgetting factor (eq. 3.32-3.34, 3.45-3.46).

    Parameters
    ----------
    n_params : int
        Length of ``theta`` and ``phi``.
    lam : float
        Forgetting factor lambda, 0 < lam <= 1 (1 = no forgetting).
    rho : float
        ``P(0) = rho I``.
    theta0 : array_like, optional
        Initial estimate (default zeros).
    p_max : float, optional
        Bound on ``trace P`` (default none).  A controller needs it: without
        excitation ``P`` grows as ``lambda^-k`` and overflows within a long hover.
    reset_non_finite : bool
        A non-finite update resets the estimator to ``theta0`` and ``P(0)`` with a
        :class:`~logtool.errors.NumericalWarning` (and returns 0.0) instead of
        carrying NaN on.
    compiled : bool, optional
        Run the update compiled by numba (the ``fast`` extra); default: when
        numba is installed.  Both paths give the same numbers, bit for bit.

    Notes
    -----
    The pure path runs on plain Python floats: for the handful of parameters of
    an ARX model, numpy's per-call overhead (~1 us a call, ~10 calls a step)
    would be most of the cost.  ``P`` is kept exactly symmetric (its upper
    triangle is updated and mirrored), which guards against the slow loss of
    symmetry that makes RLS blow up over long runs.  Identification
    (:func:`rls_arx`) and ADMC's estimator are this class.
    """

    def __init__(self, n_params: int, lam: float = 0.98, rho: float = 1000.0, theta0=None,
                 p_max: float | None = None, reset_non_finite: bool = False,
                 compiled: bool | None = None) -> None:
        if not isinstance(n_params, (int, np.integer)) or isinstance(n_params, bool) or n_params < 1:
            raise ConfigError(f"n_params = {n_params!r}: expected a positive integer")
        _check(lam, rho)
        want = HAVE_COMPILED if compiled is None else bool(compiled)
        self._kernel = _compiled_kernel() if want else None
        if compiled and self._kernel is None:
            raise ConfigError("`compiled` True: expected numba installed (the 'fast' extra of logtool)")
        self.compiled = self._kernel is not None
        self.n_params = int(n_params)
        self.lam = float(lam)
        self.rho = float(rho)
        self._inv_lam = 1.0 / self.lam
        self.p_max = None if p_max is None else float(p_max)
        self.reset_non_finite = bool(reset_non_finite)
        self._theta0 = self._as_theta(theta0)
        self._g = np.empty(self.n_params)
        self.reset(theta0)

    def _as_theta(self, theta0):
        if theta0 is None:
            th = [0.0] * self.n_params
        else:
            arr = np.asarray(theta0, dtype=float).ravel()
            if arr.size != self.n_params:
                raise ConfigError(f"theta0 has {arr.size} values, expected n_params = {self.n_params}")
            th = [float(x) for x in arr]
        return np.array(th) if self.compiled else th

    def _as_p(self, value):
        return np.array(value, dtype=float) if self.compiled else [[float(x) for x in row] for row in value]

    def reset(self, theta0=None) -> None:
        """Back to ``P = rho I`` and ``theta = theta0`` (default: zeros)."""
        self._th = self._as_theta(theta0)
        self._P = self._as_p(self.rho * np.eye(self.n_params))

    @property
    def theta(self) -> np.ndarray:
        """The current estimate (a copy)."""
        return np.array(self._th, dtype=float)

    @theta.setter
    def theta(self, value) -> None:
        self._th = self._as_theta(value)

    @property
    def P(self) -> np.ndarray:
        """The current ``P`` (a copy)."""
        return np.array(self._P, dtype=float)

    @P.setter
    def P(self, value) -> None:
        value = np.asarray(value, dtype=float)
        if value.shape != (self.n_params, self.n_params):
            raise ConfigError(f"P of shape {value.shape}: expected ({self.n_params}, {self.n_params})")
        self._P = self._as_p(0.5 * (value + value.T))

    def value(self, i: int) -> float:
        """``theta[i]`` as a float, without the copy of :attr:`theta` (the per-sample read)."""
        return float(self._th[i])

    def predict(self, phi) -> float:
        """``theta^T phi`` with the current estimate."""
        out = 0.0
        for t, f in zip(self._th, phi):
            out += float(t) * float(f)
        return out

    def update(self, phi, y: float) -> float:
        """Take one sample; return the a-priori prediction error ``eps`` (eq. 3.33)."""
        if self.compiled:
            e, trace = self._kernel(self._th, self._P, self._g, np.asarray(phi, dtype=float), float(y),
                                        self.lam, self._inv_lam)
            if self.p_max is None and not self.reset_non_finite:
                return e
        else:
            if isinstance(phi, np.ndarray):
                phi = phi.tolist()
            e = _update_python(self._th, self._P, phi, float(y), self.lam, self._inv_lam)
            if self.p_max is None and not self.reset_non_finite:
                return e
            P = self._P
            trace = 0.0
            for i in range(self.n_params):
                trace += P[i][i]
            if not all(map(math.isfinite, self._th)):
                trace = math.nan
        return self._guard(e, trace)

    def _guard(self, e: float, trace: float) -> float:
        P = self._P
        if self.reset_non_finite and not math.isfinite(trace):
            warnings.warn("RLS estimate went non-finite; estimator reset", NumericalWarning, stacklevel=4)
            self.reset(self._theta0)
            return 0.0
        if self.p_max is not None and trace > self.p_max:
            s = self.p_max / trace
            if self.compiled:
                P *= s
            else:
                for row in P:
                    row[:] = [x * s for x in row]
        return float(e)


@dataclass(frozen=True)
class RlsResult:
    """Parameter trajectories of :func:`rls_arx`.

    ``theta[i]`` is the estimate after the sample at ``t_s[i]``; columns in
    the order ``names`` (``a1 .. a_na, b1 .. b_nb``).  ``errors`` are the
    a-priori prediction errors.
    """

    t_s: np.ndarray
    theta: np.ndarray
    errors: np.ndarray
    names: tuple
    na: int
    nb: int
    nk: int
    lam: float
    rho: float
    ts_s: float
    offset: float = 0.0

    def param(self, name: str) -> np.ndarray:
        """Trajectory of one parameter, e.g. ``result.param("a1")``."""
        try:
            return self.theta[:, self.names.index(name)]
        except ValueError:
            raise ConfigError(f"parameter {name!r}: expected one of {', '.join(self.names)}") from None

    def model_at(self, i: int) -> ArxModel:
        """The ARX model of the estimate after sample ``i``."""
        th = self.theta[i]
        fitted = ArxModel(self.na, self.nb, self.nk, a=tuple(th[: self.na]), b=tuple(th[self.na :]), ts_s=self.ts_s)
        # the fit was on values minus a common offset m: back to raw values
        return fitted.shifted(self.offset, self.offset)

    def to_dict(self) -> dict:
        d = {
            "lam": self.lam,
            "rho": self.rho,
            "na": self.na,
            "nb": self.nb,
            "nk": self.nk,
            "ts_s": self.ts_s,
            "offset": self.offset,
            "t_s": self.t_s.tolist(),
            "errors": self.errors.tolist(),
        }
        for k, name in enumerate(self.names):
            d[name] = self.theta[:, k].tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "RlsResult":
        na, nb = int(d["na"]), int(d["nb"])
        names = tuple([f"a{i}" for i in range(1, na + 1)] + [f"b{i}" for i in range(1, nb + 1)])
        theta = np.column_stack([np.asarray(d[n], dtype=float) for n in names])
        return cls(
            t_s=np.asarray(d["t_s"], dtype=float),
            theta=theta,
            errors=np.asarray(d.get("errors", np.zeros(theta.shape[0])), dtype=float),
            names=names,
            na=na,
            nb=nb,
            nk=int(d["nk"]),
            lam=float(d["lam"]),
            rho=float(d["rho"]),
            ts_s=float(d["ts_s"]),
            offset=float(d.get("offset", 0.0)),
        )


def _run(phi: np.ndarray, tgt: np.ndarray, lam: float, rho: float, theta0,
         compiled: bool | None = None, p_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The recursion of eq. 3.32-3.34 with forgetting over the rows of ``phi`` (``trace P <= p_max``)."""
    n_rows, n = phi.shape
    est = RecursiveLeastSquares(n, lam=lam, rho=rho, theta0=theta0, compiled=compiled, p_max=p_max)
    if est.compiled:  # the whole run in compiled code: the same updates, without a call per sample
        out, errs = np.empty((n_rows, n)), np.empty(n_rows)
        _compiled_kernels()[1](est._th, est._P, est._g, np.ascontiguousarray(phi, dtype=float),
                               np.ascontiguousarray(tgt, dtype=float), est.lam, est._inv_lam, out, errs,
                               math.inf if p_max is None else float(p_max))
        return out, errs
    update = est.update
    out, errs = [], []
    for row, yv in zip(phi.tolist(), tgt.tolist()):
        errs.append(update(row, yv))
        out.append(tuple(est._th))
    return np.asarray(out, dtype=float).reshape(n_rows, n), np.asarray(errs, dtype=float)


def rls_arx(
    u,
    y,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    lam: float = 0.98,
    rho: float = 1000.0,
    ts_s: float = 1.0,
    t0_s: float = 0.0,
    offset: float = 0.0,
    theta0=None,
    compiled: bool | None = None,
    bounded: bool = True,
) -> RlsResult:
    """RLS estimate of an ARX(na, nb, nk) model along the data (eq. 3.32-3.46).

    The covariance is bounded (``bounded``, the default): whenever ``trace P``
    exceeds its initial value ``n rho`` it is scaled back to it (the
    bounded-trace regularisation, Astrom & Wittenmark, *Adaptive Control*,
    sec. 11.2: ``P <- P n rho / trace P``).  Without it, forgetting with no
    excitation (a quiet hover) grows ``P`` as ``lambda^-k``, to ``trace P ~ 2e10``
    in a minute at lambda 0.98, and the estimate becomes round-off.

    Parameters
    ----------
    u, y : array_like
        Input and output, one contiguous segment at sample time ``ts_s``.
    offset : float
        One common offset ``m`` subtracted from both ``u`` and ``y`` before the
        recursion (keeps the static relation of a command-to-altitude model;
        removing separate means would not).  :meth:`RlsResult.model_at`
        restores it.
    t0_s : float
        Time of ``u[0]``; ``RlsResult.t_s`` are the times of the predicted samples.
    compiled : bool, optional
        The update compiled by numba, or the pure one (:class:`RecursiveLeastSquares`).
    bounded : bool
        Bound ``trace P`` by ``n rho`` (above); False: the recursion of eq. 3.32-3.34 as it is.
    """
    _check(lam, rho)
    u = np.asarray(u, dtype=float).ravel() - offset
    y = np.asarray(y, dtype=float).ravel() - offset
    if u.shape != y.shape:
        raise IdentificationError(f"u has {u.size} samples and y {y.size}; expected the same length")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise IdentificationError("RLS data contain NaN/inf samples; expected finite data")
    phi, tgt = regressors(u, y, na, nb, nk, constant=False)
    n = na + nb
    if tgt.size < n:
        raise IdentificationError(
            f"{u.size} samples give {tgt.size} RLS steps: need at least {max(na, nk + nb - 1) + n} samples"
        )
    theta, errs = _run(phi, tgt, lam, rho, theta0, compiled, n * rho if bounded else None)
    m = max(na, nk + nb - 1)
    t = t0_s + ts_s * np.arange(m, u.size)
    names = tuple([f"a{i}" for i in range(1, na + 1)] + [f"b{i}" for i in range(1, nb + 1)])
    return RlsResult(
        t_s=t, theta=theta, errors=errs, names=names, na=na, nb=nb, nk=nk,
        lam=float(lam), rho=float(rho), ts_s=float(ts_s), offset=float(offset),
    )
