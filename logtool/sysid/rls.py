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

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, IdentificationError
from .arx import ArxModel, regressors


def _check(lam: float, rho: float) -> None:
    if not (0.0 < lam <= 1.0):
        raise ConfigError(f"forgetting factor lam = {lam!r}: expected 0 < lam <= 1 (eq. 3.46)")
    if not (rho > 0.0 and math.isfinite(rho)):
        raise ConfigError(f"rho = {rho!r}: expected a positive initial gain P(0) = rho I (eq. 3.35)")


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

    Notes
    -----
    The update keeps ``P`` symmetric (it is symmetrised each step), which
    guards against the slow loss of symmetry that makes RLS blow up over long
    runs.  ``update`` is the per-sample call of the adaptive controllers.
    """

    def __init__(self, n_params: int, lam: float = 0.98, rho: float = 1000.0, theta0=None) -> None:
        if not isinstance(n_params, (int, np.integer)) or n_params < 1:
            raise ConfigError(f"n_params = {n_params!r}: expected a positive integer")
        _check(lam, rho)
        self.n_params = int(n_params)
        self.lam = float(lam)
        self.rho = float(rho)
        if theta0 is None:
            self.theta = np.zeros(self.n_params)
        else:
            theta0 = np.asarray(theta0, dtype=float).ravel()
            if theta0.size != self.n_params:
                raise ConfigError(f"theta0 has {theta0.size} values, expected n_params = {self.n_params}")
            self.theta = theta0.copy()
        self.P = self.rho * np.eye(self.n_params)

    def reset(self, theta0=None) -> None:
        """Back to ``P = rho I`` and ``theta = theta0`` (default: zeros)."""
        self.theta = np.zeros(self.n_params) if theta0 is None else np.asarray(theta0, dtype=float).copy()
        self.P = self.rho * np.eye(self.n_params)

    def predict(self, phi) -> float:
        """``theta^T phi`` with the current estimate."""
        return float(self.theta @ np.asarray(phi, dtype=float))

    def update(self, phi, y: float) -> float:
        """Take one sample; return the a-priori prediction error ``eps`` (eq. 3.33)."""
        phi = np.asarray(phi, dtype=float)
        P = self.P
        Pphi = P @ phi
        eps = float(y) - float(self.theta @ phi)
        denom = self.lam + float(phi @ Pphi)
        k = Pphi / denom  # = P(t+1) phi(t)
        self.theta = self.theta + k * eps
        P = (P - np.outer(k, Pphi)) / self.lam
        self.P = 0.5 * (P + P.T)
        return eps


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


_KERNELS: dict[int, object] = {}


def _kernel(n: int):
    """The recursion unrolled for ``n`` parameters, as plain-float Python (compiled once).

    The per-step work is O(n^2) on a handful of parameters, where numpy's
    per-call overhead (~1 us a call, ~10 calls a step) would dominate;
    scalar locals are ~4x faster.  P is kept exactly symmetric by updating
    its upper triangle only.
    """
    if n in _KERNELS:
        return _KERNELS[n]
    R = range(n)

    def P(i, j):
        return f"P{min(i, j)}_{max(i, j)}"

    lines = ["def kernel(phil, tgtl, lam, rho, theta0):"]
    lines.append("    inv_lam = 1.0 / lam")
    for i in R:
        lines.append(f"    t{i} = float(theta0[{i}])")
        for j in range(i, n):
            lines.append(f"    {P(i, j)} = {'rho' if i == j else '0.0'}")
    lines.append("    out = []")
    lines.append("    errs = []")
    lines.append("    ap = out.append")
    lines.append("    ae = errs.append")
    lines.append("    for row, yv in zip(phil, tgtl):")
    lines.append("        " + ", ".join(f"f{j}" for j in R) + (", = row" if n == 1 else " = row"))
    for i in R:
        lines.append(f"        g{i} = " + " + ".join(f"{P(i, j)} * f{j}" for j in R))
    lines.append("        e = yv - (" + " + ".join(f"t{j} * f{j}" for j in R) + ")")
    lines.append("        d = 1.0 / (lam + " + " + ".join(f"f{j} * g{j}" for j in R) + ")")
    for i in R:
        lines.append(f"        k{i} = g{i} * d")
        lines.append(f"        t{i} += k{i} * e")
    for i in R:
        for j in range(i, n):
            lines.append(f"        {P(i, j)} = ({P(i, j)} - k{i} * g{j}) * inv_lam")
    lines.append("        ap((" + ", ".join(f"t{j}" for j in R) + ("," if n == 1 else "") + "))")
    lines.append("        ae(e)")
    lines.append("    return out, errs")
    ns: dict = {}
    exec(compile("\n".join(lines), f"<rls kernel n={n}>", "exec"), ns)  # noqa: S102 - generated above
    _KERNELS[n] = ns["kernel"]
    return ns["kernel"]


def _run(phi: np.ndarray, tgt: np.ndarray, lam: float, rho: float, theta0) -> tuple[np.ndarray, np.ndarray]:
    """The recursion of eq. 3.32-3.34 with forgetting over the rows of ``phi``."""
    n_rows, n = phi.shape
    th0 = np.zeros(n) if theta0 is None else np.asarray(theta0, dtype=float).ravel()
    if th0.size != n:
        raise ConfigError(f"theta0 has {th0.size} values, expected {n}")
    out, errs = _kernel(n)(phi.tolist(), tgt.tolist(), float(lam), float(rho), th0.tolist())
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
) -> RlsResult:
    """RLS estimate of an ARX(na, nb, nk) model along the data (eq. 3.32-3.46).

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
    theta, errs = _run(phi, tgt, lam, rho, theta0)
    m = max(na, nk + nb - 1)
    t = t0_s + ts_s * np.arange(m, u.size)
    names = tuple([f"a{i}" for i in range(1, na + 1)] + [f"b{i}" for i in range(1, nb + 1)])
    return RlsResult(
        t_s=t, theta=theta, errors=errs, names=names, na=na, nb=nb, nk=nk,
        lam=float(lam), rho=float(rho), ts_s=float(ts_s), offset=float(offset),
    )
