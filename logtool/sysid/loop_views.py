"""What the identification page draws of one loop, recomputed from the loop's section of the model file.

A loop's section (:class:`logtool.formats.model.LoopSection`, written by
:mod:`logtool.sysid.loops`) stores the model ``A(q) (y - y0) = B(q) (u(t - nk) - u0)``,
its coefficients' 95 % intervals, its poles, the coherent band and the validation
data (``validation_u``, ``validation_y``).  Everything the page needs beyond that is
rebuilt here from those fields alone, nothing re-estimated:

* the frequency response ``B(e^-jw) e^-jw nk / A(e^-jw)`` on a logarithmic grid up
  to the Nyquist frequency (:func:`frequency_response`);
* the empirical transfer function and coherence (Welch, :func:`logtool.sysid.loops.coherent_band`)
  on the stored validation data; the file's ``coherent_band_hz``, which the verdict
  used, was computed on the whole flight (estimation and validation), so the
  recomputed coherence is the validation part's;
* poles and zeros (``numpy.roots`` of ``A`` and ``B``);
* the unit-step response with its 95 % band, by **propagation** (the delta method,
  as :func:`logtool.sysid.loops.intervals` does for the DC gain and t63):
  ``sd(t)^2 = J(t) C J(t)'`` with ``J`` the step response's derivative in the
  coefficients (central differences).  The file stores each coefficient's interval
  but not their correlation, so ``C`` is rebuilt (:func:`coefficient_covariance`):
  the correlation matrix of ``(Phi' Phi)^-1`` on the validation data's regressors
  (the same input and output processes as the estimation data) scaled to the
  file's standard deviations (``(high - low) / (2 * 1.96)``), so each
  coefficient's marginal interval is exactly the file's;
* the one-step residuals on the validation data, their autocorrelation (lags
  1..L) and their cross-correlation with the delayed input ``u(t - nk)`` (lags
  0..L), with the bounds of :func:`logtool.sysid.residual_tests.whiteness` and
  :func:`~logtool.sysid.residual_tests.independence`: the residuals and
  ``whiteness_bound`` are the ones ``logtool identify`` tested and wrote.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .loops import LAGS, coherent_band, model_response, t63
from .residual_tests import independence, whiteness

Z95 = 1.959963984540054  #: two-sided 95 % quantile of the standard normal distribution
FREQUENCY_POINTS = 200  #: points of the model's frequency response


@dataclass(frozen=True)
class LoopModel:
    """A loop's ARX model on deviations, as stored: ``a``, ``b``, ``nk``, ``ts_s`` and the offsets."""

    a: np.ndarray
    b: np.ndarray
    nk: int
    ts_s: float
    u_offset: float
    y_offset: float

    @property
    def theta(self) -> np.ndarray:
        return np.concatenate((self.a, self.b))

    @property
    def lag(self) -> int:
        """The first sample a one-step prediction can use: ``max(na, nk + nb - 1, 1)``."""
        return max(self.a.size, self.nk + self.b.size - 1, 1)


def loop_model(section) -> LoopModel | None:
    """The model of a loop section (a :class:`~logtool.formats.model.LoopSection` or its dict);
    None when the loop has none (refused) or a coefficient is missing."""
    get = section.get if isinstance(section, dict) else lambda k: getattr(section, k, None)
    a, b, nk, ts = get("a"), get("b"), get("nk"), get("ts_s")
    if a is None or b is None or nk is None or ts is None or any(x is None for x in (*a, *b)):
        return None
    return LoopModel(np.asarray(a, float), np.asarray(b, float), int(nk), float(ts),
                     float(get("u_offset") or 0.0), float(get("y_offset") or 0.0))


def frequency_grid(ts_s: float, n_samples: int | None = None, points: int = FREQUENCY_POINTS) -> np.ndarray:
    """Log-spaced frequencies (Hz) from ``1 / (n ts)`` (or 1e-3 of Nyquist) to the Nyquist frequency."""
    nyq = 0.5 / ts_s
    lo = max(1.0 / (n_samples * ts_s), 1e-3 * nyq) if n_samples else 1e-3 * nyq
    return np.logspace(math.log10(lo), math.log10(nyq), points)


def frequency_response(m: LoopModel, f_hz: np.ndarray) -> dict:
    """Gain (dB, and as a ratio), unwrapped phase (deg) and the complex response at ``f_hz``."""
    g = model_response(m.a, m.b, m.nk, np.asarray(f_hz, float), m.ts_s)
    return {"f_hz": np.asarray(f_hz, float), "response": g, "gain_db": 20 * np.log10(np.abs(g)),
            "phase_deg": np.degrees(np.unwrap(np.angle(g)))}


def _deviations(m: LoopModel, section) -> tuple[np.ndarray, np.ndarray] | None:
    get = section.get if isinstance(section, dict) else lambda k: getattr(section, k, None)
    u, y = get("validation_u"), get("validation_y")
    if u is None or y is None or len(u) != len(y) or len(u) < 4 * (m.lag + 1):
        return None
    return np.asarray(u, float) - m.u_offset, np.asarray(y, float) - m.y_offset


def empirical_response(m: LoopModel, section) -> dict | None:
    """The empirical transfer function and coherence on the stored validation data (None without it):
    ``f_hz`` (above 0), ``etfe`` (complex), ``gain_db``, ``phase_deg`` (wrapped to the model's branch),
    ``coherence`` and ``band_hz`` (the validation data's own coherent band, or None)."""
    dev = _deviations(m, section)
    if dev is None:
        return None
    band, f, coh, etfe = coherent_band(dev[0], dev[1], m.ts_s)
    keep = (f > 0) & np.isfinite(etfe) & (np.abs(etfe) > 0)
    f, coh, etfe = f[keep], coh[keep], etfe[keep]
    # the ETFE's phase on the model's branch: the model's unwrapped phase plus the wrapped difference
    model = frequency_response(m, f)["phase_deg"]
    diff = np.degrees(np.angle(etfe / model_response(m.a, m.b, m.nk, f, m.ts_s)))
    return {"f_hz": f, "etfe": etfe, "gain_db": 20 * np.log10(np.abs(etfe)), "phase_deg": model + diff,
            "coherence": coh, "band_hz": band}


def pole_zero(m: LoopModel) -> dict:
    """``poles`` (roots of ``1 + a1 z^-1 + ...`` as a polynomial in z) and ``zeros`` (roots of ``B``,
    leading zeros of ``b`` dropped by :func:`numpy.roots`); the delay adds ``nk`` poles at the origin,
    left out."""
    return {"poles": np.roots(np.concatenate(([1.0], m.a))), "zeros": np.roots(m.b) if m.b.size > 1
            else np.zeros(0, complex)}


def _regressors(m: LoopModel, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    n, k = y.size, m.lag
    cols = [-y[k - i: n - i] for i in range(1, m.a.size + 1)]
    cols += [u[k - m.nk - j: n - m.nk - j] for j in range(m.b.size)]
    return np.column_stack(cols)


def coefficient_covariance(m: LoopModel, section) -> np.ndarray | None:
    """The coefficients' covariance (module docstring): the validation regressors' correlation structure
    scaled to the file's 95 % intervals; None without intervals or validation data."""
    get = section.get if isinstance(section, dict) else lambda k: getattr(section, k, None)
    ci = get("coefficient_ci95")
    dev = _deviations(m, section)
    if ci is None or dev is None or len(ci) != m.theta.size:
        return None
    sd = np.array([(hi - lo) / (2 * Z95) for lo, hi in ci], float)
    inv = np.linalg.pinv(_regressors(m, *dev).T @ _regressors(m, *dev))
    d = np.sqrt(np.maximum(np.diag(inv), 1e-300))
    corr = np.clip(inv / np.outer(d, d), -1.0, 1.0)
    return corr * np.outer(sd, sd)


def step_samples(m: LoopModel) -> int:
    """How many samples the step figure shows: six t63 (at least 20, at most 3000)."""
    t = t63(m.a, m.b, m.nk, m.ts_s)
    span = 6 * t if math.isfinite(t) and t > 0 else 50 * m.ts_s
    return int(min(max(math.ceil(span / m.ts_s) + m.nk + 1, 20), 3000))


def step(theta: np.ndarray, na: int, nk: int, n: int) -> np.ndarray:
    """Unit-step response (on deviations) of ``A y = B u(t - nk)`` over ``n`` samples, ``scipy.signal.lfilter``."""
    from scipy.signal import lfilter

    return lfilter(np.concatenate((np.zeros(nk), theta[na:])), np.concatenate(([1.0], theta[:na])), np.ones(n))


def step_band(m: LoopModel, cov: np.ndarray | None, n: int | None = None) -> dict:
    """The unit-step response ``y`` at ``t_s`` and its 95 % band ``low``/``high`` (delta method; the band is
    None without a covariance).  ``t_s[k] = k ts``: the step is applied at sample 0."""
    n = n or step_samples(m)
    th, na = m.theta, m.a.size
    y = step(th, na, m.nk, n)
    out = {"t_s": np.arange(n) * m.ts_s, "y": y, "low": None, "high": None}
    if cov is None:
        return out
    jac = np.zeros((n, th.size))
    for i in range(th.size):
        h = 1e-6 * max(1.0, abs(th[i]))
        tp, tm = th.copy(), th.copy()
        tp[i] += h
        tm[i] -= h
        jac[:, i] = (step(tp, na, m.nk, n) - step(tm, na, m.nk, n)) / (2 * h)
    sd = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", jac, cov, jac), 0.0))
    out.update(low=y - Z95 * sd, high=y + Z95 * sd)
    return out


def _xcorr(a: np.ndarray, b: np.ndarray, lags: int) -> np.ndarray:
    """``r_ab(k) = sum a(t) b(t - k) / sqrt(sum a^2 sum b^2)`` (means removed), k = 0..lags."""
    a, b = a - np.mean(a), b - np.mean(b)
    den = math.sqrt(float(a @ a) * float(b @ b))
    if den <= 0:
        return np.zeros(lags + 1)
    return np.correlate(a, b, "full")[a.size - 1: a.size + lags] / den


def residual_correlations(m: LoopModel, section) -> dict | None:
    """The residual tests ``logtool identify`` ran on the validation data (None without it), rebuilt from
    the file: the innovations ``e = D (y - G u)`` of the model's free-run output error from
    ``validation_skip`` on (``D`` the file's ``noise_d``; a file without it: the one-step ARX residuals),
    :func:`logtool.sysid.loops._residual_tests`' arithmetic.  ``auto_lags`` (1..L), ``auto`` and
    ``auto_bound``; ``cross_lags`` (0..L), ``cross`` (with ``u(t - nk - k)``) and ``cross_bound``;
    ``whiteness`` and ``independence`` (:class:`~logtool.sysid.residual_tests.CorrelationTest`)."""
    from . import oe as _oe

    dev = _deviations(m, section)
    if dev is None:
        return None
    u, y = dev
    get = section.get if isinstance(section, dict) else lambda k: getattr(section, k, None)
    d, skip = get("noise_d"), get("validation_skip")
    if d is None or skip is None or any(x is None for x in d):
        phi = _regressors(m, u, y)
        e = y[m.lag:] - phi @ m.theta
        uk = phi[:, m.a.size]  # u(t - nk), the input regressor the tests correlate with
    else:
        d = np.asarray(d, float)
        lag = _oe.max_lag(m.a.size, m.b.size, m.nk)
        v = (y - _oe.simulate_free(m.a, m.b, m.nk, u, y[:lag]))[int(skip):]
        e = _oe.innovations(d, v)
        lead = int(skip) + d.size - m.nk
        uk = u[lead: lead + e.size]
    w, ind = whiteness(e, LAGS), independence(uk, e, LAGS)
    return {"auto_lags": np.arange(1, w.lags + 1), "auto": _xcorr(e, e, w.lags)[1:], "auto_bound": w.bound,
            "cross_lags": np.arange(0, ind.lags + 1), "cross": _xcorr(e, uk, ind.lags), "cross_bound": ind.bound,
            "whiteness": w, "independence": ind, "n": int(e.size)}


__all__ = ["LoopModel", "loop_model", "frequency_grid", "frequency_response", "empirical_response", "pole_zero",
           "coefficient_covariance", "step_samples", "step", "step_band", "residual_correlations", "Z95"]
