"""logtool.sysid.loop_views, what the identification page draws of a loop, against independent references.

The references: the closed-form step response of a first-order ARX model and its
derivatives in the coefficients (the delta method by hand), a Monte Carlo of the
coefficients drawn from their covariance, ordinary least squares on regressors
built sample by sample, scipy.signal (lfilter, csd, welch, coherence, freqz),
python-control's poles and zeros, and correlations summed lag by lag.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import signal

from logtool.sysid import loop_views as LV
from logtool.sysid.residual_tests import bound_z

TS = 0.1


def _data(a, b, nk: int, n: int = 2000, noise: float = 0.02, seed: int = 3):
    """Input (a random staircase) and output of ``A(q) y = B(q) u(t - nk) + e`` with white ``e``, on deviations."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.normal(size=n // 10 + 1), 10)[:n]
    y = signal.lfilter(np.concatenate((np.zeros(nk), b)), np.concatenate(([1.0], a)), u)
    y += signal.lfilter([1.0], np.concatenate(([1.0], a)), noise * rng.normal(size=n))
    return u, y


def _section(a, b, nk: int, u, y, ci=None, u0: float = 0.0, y0: float = 0.0) -> dict:
    """A loop section as ``logtool identify`` writes it (the fields loop_views reads)."""
    return {"a": list(a), "b": list(b), "nk": nk, "ts_s": TS, "u_offset": u0, "y_offset": y0,
            "validation_u": list(np.asarray(u) + u0), "validation_y": list(np.asarray(y) + y0),
            "coefficient_ci95": ci}


def _ols(u, y, na: int, nb: int, nk: int):
    """Least squares of ``y(t) = -a_1 y(t-1) - ... + b_0 u(t-nk) + ...`` with its covariance
    ``s^2 (Phi' Phi)^-1``, the regressors built one sample at a time."""
    lag = max(na, nk + nb - 1, 1)
    rows = [[-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)] for t in range(lag, y.size)]
    phi, target = np.array(rows), y[lag:]
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    e = target - phi @ theta
    s2 = float(e @ e) / (target.size - theta.size)
    return theta, s2 * np.linalg.inv(phi.T @ phi)


# ---------------------------------------------------------------------- the model and its response
def test_a_loop_without_coefficients_has_no_model():
    assert LV.loop_model({"a": None, "b": None, "nk": None, "ts_s": 0.1}) is None  # a refused loop
    assert LV.loop_model({"a": [-0.9], "b": [None], "nk": 1, "ts_s": 0.1}) is None
    m = LV.loop_model({"a": [-0.9], "b": [0.1], "nk": 2, "ts_s": 0.1, "u_offset": 5.0, "y_offset": None})
    assert (m.nk, m.u_offset, m.y_offset, m.lag) == (2, 5.0, 0.0, 2)


def test_frequency_response_equals_scipy_freqz_and_python_control():
    a, b, nk = [-1.5, 0.7], [0.1, 0.05], 3
    m = LV.loop_model(_section(a, b, nk, np.zeros(100), np.zeros(100)))
    f = LV.frequency_grid(TS, 500)
    # from 1 / (N ts) to Nyquist, log-spaced
    assert f[0] == pytest.approx(1 / (500 * TS)) and f[-1] == pytest.approx(0.5 / TS)
    np.testing.assert_allclose(np.diff(np.log10(f)), np.log10(f[1] / f[0]), rtol=1e-9)
    r = LV.frequency_response(m, f)
    _, h = signal.freqz(np.concatenate((np.zeros(nk), b)), np.concatenate(([1.0], a)), worN=f, fs=1 / TS)
    np.testing.assert_allclose(r["response"], h, rtol=1e-12)
    np.testing.assert_allclose(r["gain_db"], 20 * np.log10(np.abs(h)), atol=1e-10)
    # python-control: z^-3 (0.1 + 0.05 z^-1) / (1 - 1.5 z^-1 + 0.7 z^-2) = (0.1 z + 0.05) / (z^4 - 1.5 z^3 + 0.7 z^2)
    g = control.tf([0.1, 0.05], [1, -1.5, 0.7, 0, 0], TS)
    np.testing.assert_allclose(r["response"], g(np.exp(2j * np.pi * f * TS)), rtol=1e-10)
    # the phase is unwrapped: no jump of more than 180 degrees between neighbours
    assert np.max(np.abs(np.diff(r["phase_deg"]))) < 180


def test_poles_and_zeros_equal_python_controls():
    a, b, nk = [-1.5, 0.7], [0.1, 0.05], 3
    pz = LV.pole_zero(LV.loop_model(_section(a, b, nk, np.zeros(10), np.zeros(10))))
    g = control.tf([0.1, 0.05], [1, -1.5, 0.7], TS)  # the delay's poles at the origin left out, as on the page
    np.testing.assert_allclose(np.sort_complex(pz["poles"]), np.sort_complex(g.poles()), atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(pz["zeros"]), np.sort_complex(g.zeros()), atol=1e-12)
    # |p| = sqrt(0.7): the poles of 1 - 1.5 z^-1 + 0.7 z^-2 are complex conjugates of modulus sqrt(a2)
    np.testing.assert_allclose(np.abs(pz["poles"]), np.sqrt(0.7), rtol=1e-12)
    assert LV.pole_zero(LV.loop_model(_section([-0.9], [0.1], 1, [0], [0])))["zeros"].size == 0


# ---------------------------------------------------------------------- the step and its band
def _first_order_step(a: float, b: float, k: np.ndarray):
    """``y = b q^-1 / (1 + a q^-1)`` after a unit step at 0: ``y_k = b (1 - p^k) / (1 - p)``, ``p = -a``,
    and its derivatives in ``a`` and ``b`` (closed form)."""
    p = -a
    y = b * (1 - p**k) / (1 - p)
    dy_db = (1 - p**k) / (1 - p)
    dy_dp = b * (-k * p ** np.maximum(k - 1, 0) * (1 - p) + (1 - p**k)) / (1 - p) ** 2
    return y, np.column_stack((-dy_dp, dy_db))


def test_step_band_equals_the_delta_method_by_hand():
    a, b = -0.9, 0.1
    m = LV.loop_model(_section([a], [b], 1, np.zeros(10), np.zeros(10)))
    cov = np.array([[4e-5, -3e-5], [-3e-5, 5e-5]])
    st = LV.step_band(m, cov, n=80)
    k = np.arange(80)
    y, jac = _first_order_step(a, b, k)
    np.testing.assert_allclose(st["t_s"], k * TS)
    np.testing.assert_allclose(st["y"], y, atol=1e-12)
    sd = np.sqrt(np.einsum("ij,jk,ik->i", jac, cov, jac))
    np.testing.assert_allclose(st["high"] - st["y"], LV.Z95 * sd, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(st["y"] - st["low"], LV.Z95 * sd, rtol=1e-6, atol=1e-12)
    assert st["low"][0] == st["high"][0] == 0.0  # nothing moves before the delay
    # the DC gain's delta-method sd, b / (1 + a): d/da = -b / (1 + a)^2, d/db = 1 / (1 + a)
    g = np.array([-b / (1 + a) ** 2, 1 / (1 + a)])
    sd_dc = np.sqrt(g @ cov @ g)
    assert st["high"][-1] - st["y"][-1] == pytest.approx(LV.Z95 * sd_dc, rel=2e-2)  # 80 samples: 0.9^80 = 2e-4 left


def test_step_band_covers_95_percent_of_sampled_models():
    """For a small covariance the delta method is the band a Monte Carlo of the coefficients gives."""
    a, b = -0.8, 0.2
    m = LV.loop_model(_section([a], [b], 1, np.zeros(10), np.zeros(10)))
    cov = np.array([[1e-6, -0.5e-6], [-0.5e-6, 2e-6]])
    st = LV.step_band(m, cov, n=40)
    rng = np.random.default_rng(7)
    draws = rng.multivariate_normal([a, b], cov, size=40000)
    k = np.arange(40)
    ys = np.array([_first_order_step(da, db, k)[0] for da, db in draws])
    lo, hi = np.percentile(ys, [2.5, 97.5], axis=0)
    width = st["high"][1:] - st["low"][1:]
    np.testing.assert_allclose(st["low"][1:], lo[1:], atol=0.03 * width.max(), err_msg="low edge")
    np.testing.assert_allclose(st["high"][1:], hi[1:], atol=0.03 * width.max(), err_msg="high edge")


def test_without_a_covariance_the_step_has_no_band():
    m = LV.loop_model(_section([-0.5], [1.0], 2, np.zeros(10), np.zeros(10)))
    st = LV.step_band(m, None)
    assert st["low"] is None and st["high"] is None
    # y(k) = 2 (1 - 0.5^(k-1)) from k = 2 (delay 2); DC gain 1 / (1 - 0.5) = 2
    assert st["y"][:2].tolist() == [0.0, 0.0] and st["y"][2] == pytest.approx(1.0)
    assert st["y"][-1] == pytest.approx(2.0, rel=1e-3)


def test_covariance_is_least_squares_when_the_intervals_are():
    """Intervals written as theta +- 1.96 sd of OLS on the validation data: the rebuilt covariance is OLS's."""
    a, b, nk = [-1.2, 0.35], [0.08, 0.04], 2
    u, y = _data(a, b, nk)
    theta, cov_ols = _ols(u, y, 2, 2, nk)
    sd = np.sqrt(np.diag(cov_ols))
    ci = [[t - LV.Z95 * s, t + LV.Z95 * s] for t, s in zip(theta, sd)]
    sec = _section(theta[:2], theta[2:], nk, u, y, ci, u0=5.0, y0=3.0)  # stored with offsets, as identify does
    m = LV.loop_model(sec)
    np.testing.assert_allclose(LV.coefficient_covariance(m, sec), cov_ols, rtol=1e-8, atol=1e-14)
    # and the estimate is near the truth (2000 samples, noise 0.02): the data are what the test says
    np.testing.assert_allclose(theta, a + b, atol=0.05)
    assert LV.coefficient_covariance(m, {**sec, "coefficient_ci95": None}) is None
    assert LV.coefficient_covariance(m, {**sec, "validation_u": None}) is None


# ---------------------------------------------------------------------- the data's views
def test_empirical_response_is_welchs_on_the_deviations():
    a, b, nk = [-0.9], [0.1], 1
    u, y = _data(a, b, nk, n=1200)
    sec = _section(a, b, nk, u, y, u0=5.0, y0=3.0)
    e = LV.empirical_response(LV.loop_model(sec), sec)
    nper = min(256, max(16, u.size // 8))  # logtool.sysid.loops.coherent_band's segments
    f, puy = signal.csd(u, y, fs=1 / TS, nperseg=nper)
    _, puu = signal.welch(u, fs=1 / TS, nperseg=nper)
    _, coh = signal.coherence(u, y, fs=1 / TS, nperseg=nper)
    keep = f > 0
    np.testing.assert_allclose(e["f_hz"], f[keep], rtol=1e-12)
    np.testing.assert_allclose(e["etfe"], (puy / puu)[keep], rtol=1e-10)
    np.testing.assert_allclose(e["coherence"], coh[keep], atol=1e-10)
    # the phase drawn is the ETFE's own angle, on the model's branch (differs from it by whole turns)
    turns = (e["phase_deg"] - np.degrees(np.angle(e["etfe"]))) / 360
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    # where coherent, the ETFE is the model's response within 1.5 dB
    h = LV.frequency_response(LV.loop_model(sec), e["f_hz"])
    good = e["coherence"] > 0.9
    assert good.sum() >= 5 and np.max(np.abs(e["gain_db"][good] - h["gain_db"][good])) < 1.5
    assert LV.empirical_response(LV.loop_model(sec), {**sec, "validation_y": [1.0] * 5}) is None


def _corr_by_hand(x: np.ndarray, z: np.ndarray, lags: range) -> np.ndarray:
    """``sum_t x(t) z(t - k) / sqrt(sum x^2 sum z^2)``, means removed, one lag at a time."""
    x, z = x - x.mean(), z - z.mean()
    den = np.sqrt(np.sum(x * x) * np.sum(z * z))
    return np.array([sum(x[t] * z[t - k] for t in range(k, x.size)) / den for k in lags])


def test_residual_correlations_equal_the_sums_by_hand():
    a, b, nk = [-0.9], [0.1, 0.05], 2
    u, y = _data(a, b, nk, n=400, noise=0.05)
    sec = _section(a, b, nk, u, y, u0=1.0, y0=-2.0)
    r = LV.residual_correlations(LV.loop_model(sec), sec)
    # one-step residuals: e = A(q) y - B(q) u(t - nk), from the first sample every regressor exists
    lag = max(1, nk + 2 - 1)
    e = (signal.lfilter([1.0, *a], [1.0], y) - signal.lfilter([0.0] * nk + b, [1.0], u))[lag:]
    assert r["n"] == e.size == 400 - lag
    np.testing.assert_allclose(r["auto"], _corr_by_hand(e, e, range(1, 26)), atol=1e-12)
    uk = u[lag - nk: u.size - nk]  # u(t - nk) over the same samples
    np.testing.assert_allclose(r["cross"], _corr_by_hand(e, uk, range(0, 26)), atol=1e-12)
    assert r["auto_lags"].tolist() == list(range(1, 26)) and r["cross_lags"].tolist() == list(range(0, 26))
    # the simultaneous 99 % bounds (Sidak over 25 and 26 lags) over sqrt(N)
    assert r["auto_bound"] == pytest.approx(bound_z(25) / np.sqrt(e.size), rel=1e-12)
    assert r["cross_bound"] == pytest.approx(bound_z(26) / np.sqrt(e.size), rel=1e-12)
    # A y = B u + e: the true model's residuals are the white noise e, inside both bounds
    assert r["whiteness"].passed and np.max(np.abs(r["auto"])) <= r["auto_bound"]
    assert r["independence"].passed and np.max(np.abs(r["cross"])) <= r["cross_bound"]
