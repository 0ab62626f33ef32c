"""Recursive least squares with forgetting (seed eq. 3.32-3.34, 3.45-3.46)."""

from __future__ import annotations

import numpy as np
import pytest

from logtool.errors import ConfigError
from logtool.sysid import SEED_PLANT, RecursiveLeastSquares, rls_arx
from logtool.sysid.arx import regressors


def _prbs(n, hold, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.choice([-1.0, 1.0], n // hold + 1), hold)[:n]


def test_defaults_section_3_1_9():
    est = RecursiveLeastSquares(4)
    assert est.lam == 0.98 and est.rho == 1000.0
    np.testing.assert_array_equal(est.theta, np.zeros(4))
    np.testing.assert_array_equal(est.P, 1000.0 * np.eye(4))


def test_lambda_one_matches_batch_least_squares():
    # With lam = 1 and large rho, RLS equals batch LS (eq. 3.29-3.30) up to the prior.
    u = _prbs(2000, 5, 1)
    y = SEED_PLANT.simulate(u) + 0.001 * np.random.default_rng(2).normal(size=u.size)
    phi, tgt = regressors(u, y, 2, 2, 1)
    batch = np.linalg.lstsq(phi, tgt, rcond=None)[0]
    r = rls_arx(u, y, lam=1.0, rho=1e8)
    np.testing.assert_allclose(r.theta[-1], batch, rtol=1e-4, atol=1e-6)


def test_class_and_fast_loop_agree():
    u = _prbs(500, 5, 3)
    y = SEED_PLANT.simulate(u) + 0.001 * np.random.default_rng(4).normal(size=u.size)
    r = rls_arx(u, y)
    est = RecursiveLeastSquares(4)
    phi, tgt = regressors(u, y, 2, 2, 1)
    errs = [est.update(p, t) for p, t in zip(phi, tgt)]
    np.testing.assert_allclose(est.theta, r.theta[-1], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(errs, r.errors, rtol=1e-8, atol=1e-10)


def test_tracks_a_parameter_jump():
    # Plant switches at sample 3000 (a1 -1.8 -> -1.6); with lam = 0.98 the memory
    # is ~1/(1-lam) = 50 samples, so a1 must settle within 300 samples.
    before = SEED_PLANT
    u = _prbs(6000, 10, 5)
    y = np.zeros(u.size)
    y[:3000] = before.simulate(u[:3000], y0=[0.0, 0.0])
    # continue the recursion across the switch from the true state
    for t in range(3000, u.size):
        y[t] = 1.6 * y[t - 1] - 0.65 * y[t - 2] + 0.05 * u[t - 2]
    y = y + 1e-4 * np.random.default_rng(6).normal(size=u.size)
    r = rls_arx(u, y, ts_s=0.1)
    a1 = r.param("a1")
    i_sw = int(np.searchsorted(r.t_s, 300.0))
    assert abs(a1[i_sw - 1] - (-1.8)) < 0.02, "a1 converged before the switch"
    assert np.all(np.abs(a1[i_sw + 300 :] - (-1.6)) < 0.02), "a1 settled within 300 samples after the switch"
    m = r.model_at(len(r.t_s) - 1)
    assert m.a[0] == pytest.approx(-1.6, abs=0.02)


def test_bad_parameters():
    with pytest.raises(ConfigError, match="0 < lam <= 1"):
        RecursiveLeastSquares(4, lam=1.5)
    with pytest.raises(ConfigError, match="rho"):
        RecursiveLeastSquares(4, rho=-1)
    with pytest.raises(ConfigError, match="n_params"):
        RecursiveLeastSquares(4, theta0=[1, 2])
