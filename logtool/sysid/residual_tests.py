"""Residual tests with the rules MATLAB's ``resid`` and Ljung & Box use.

:func:`whiteness` rejects a residual as non-white when the normalised
autocorrelation at ANY lag from 1 to ``lags`` is outside the 99 % band
(MATLAB ``resid``: the model is "not adequate" when a lag leaves the
confidence region).  The band is the simultaneous one over the lags tested,
``+-z / sqrt(N)`` with ``z`` the Sidak quantile ``Phi^-1(1 - (1 - 0.99^(1/m)) / 2)``
(:func:`bound_z`; 3.54 for m = 25 lags): a white residual then leaves every lag
inside with probability 0.99, where the per-lag 2.576 would fail one white
residual in five over 25 lags.  Beside it the Ljung-Box portmanteau
p-value beside it (Ljung & Box 1978, ``Q = N (N + 2) sum r_k^2 / (N - k)``,
chi-square with ``lags`` degrees of freedom).  :func:`independence` applies
the same any-lag rule to the cross-correlation of the input with the
residual at lags 0..``lags`` (input leading the residual).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: two-sided 99 % quantile of the standard normal distribution (one lag)
Z99 = 2.5758293035489


def bound_z(m: int, level: float = 0.99) -> float:
    """The normal quantile of a simultaneous ``level`` band over ``m`` lags (Sidak)."""
    from scipy.stats import norm

    per_lag = level ** (1.0 / max(int(m), 1))
    return float(norm.ppf(0.5 + per_lag / 2.0))


@dataclass(frozen=True)
class CorrelationTest:
    """One test's outcome: the largest normalised correlation, its bound, pass/fail, Ljung-Box p-value."""

    max_abs: float
    bound: float
    passed: bool
    p_value: float | None
    lags: int


def _corr(a: np.ndarray, b: np.ndarray, lags: int) -> np.ndarray:
    """Biased normalised cross-correlation ``r_ab(k) = sum a(t) b(t - k) / (N s_a s_b)``, k = 0..lags."""
    a = np.asarray(a, float) - np.mean(a)
    b = np.asarray(b, float) - np.mean(b)
    n = a.size
    den = np.sqrt(float(a @ a) * float(b @ b))
    if den <= 0:
        return np.zeros(lags + 1)
    return np.array([float(a[k:] @ b[: n - k]) / den for k in range(lags + 1)])


def ljung_box(e, lags: int = 25) -> float:
    """Ljung-Box p-value of ``e`` being white over lags 1..``lags`` (scipy.stats.chi2)."""
    from scipy.stats import chi2

    e = np.asarray(e, float)
    n = e.size
    r = _corr(e, e, lags)[1:]
    q = n * (n + 2) * float(np.sum(r ** 2 / (n - np.arange(1, lags + 1))))
    return float(chi2.sf(q, lags))


def whiteness(e, lags: int = 25) -> CorrelationTest:
    """``e`` white when every autocorrelation at lags 1..``lags`` is inside the simultaneous 99 % band."""
    e = np.asarray(e, float)
    lags = int(min(lags, max(e.size // 4, 1)))
    r = _corr(e, e, lags)[1:]
    bound = bound_z(lags) / np.sqrt(e.size)
    m = float(np.max(np.abs(r))) if r.size else 0.0
    return CorrelationTest(m, float(bound), bool(m <= bound), ljung_box(e, lags), lags)


def independence(u, e, lags: int = 25) -> CorrelationTest:
    """The input ``u`` and the residual ``e`` uncorrelated when every ``r_eu(k)``, k = 0..``lags``,
    is inside the simultaneous 99 % band (no Ljung-Box p-value: ``p_value`` None)."""
    e = np.asarray(e, float)
    lags = int(min(lags, max(e.size // 4, 1)))
    r = _corr(e, u, lags)
    bound = bound_z(lags + 1) / np.sqrt(e.size)
    m = float(np.max(np.abs(r)))
    return CorrelationTest(m, float(bound), bool(m <= bound), None, lags)


__all__ = ["Z99", "bound_z", "CorrelationTest", "ljung_box", "whiteness", "independence"]
