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


@pytest.mark.parametrize("guards", [{}, {"p_max": 4.0, "reset_non_finite": True}])
def test_pure_and_compiled_paths_give_the_same_bits(guards):
    # the pure path runs here whether or not numba is installed; the compiled one where it is
    from logtool.sysid import rls as rls_mod

    rng = np.random.default_rng(11)
    phis = rng.normal(size=(400, 5))
    ys = phis @ np.array([0.5, -0.2, 0.1, 0.05, 1.0]) + rng.normal(0.0, 0.01, 400)
    pure = RecursiveLeastSquares(5, lam=0.97, rho=500.0, compiled=False, **guards)
    assert not pure.compiled
    eps_pure = [pure.update(p, float(y)) for p, y in zip(phis, ys)]
    if guards:  # the bound was reached: the guard path ran
        assert np.trace(pure.P) <= 4.0 * (1 + 1e-12)
    if not rls_mod.HAVE_COMPILED:
        pytest.skip("numba not installed (the 'fast' extra): only the pure path ran")
    fast = RecursiveLeastSquares(5, lam=0.97, rho=500.0, compiled=True, **guards)
    assert fast.compiled
    eps_fast = [fast.update(p, float(y)) for p, y in zip(phis, ys)]
    np.testing.assert_array_equal(eps_fast, eps_pure, err_msg="a-priori errors, compiled vs pure")
    np.testing.assert_array_equal(fast.theta, pure.theta, err_msg="theta, compiled vs pure")
    np.testing.assert_array_equal(fast.P, pure.P, err_msg="P, compiled vs pure")


def test_identification_and_adaptive_control_share_one_recursion():
    # rls_arx's trajectory is RecursiveLeastSquares.update row by row, and ADMC's estimator is
    # that class (with its guards, which change nothing while trace P stays under the bound)
    from logtool.control.admc import ADMC

    u = _prbs(600, 5, 8)
    y = SEED_PLANT.simulate(u) + 0.001 * np.random.default_rng(9).normal(size=u.size)
    for compiled in (False, None):
        r = rls_arx(u, y, compiled=compiled)
        c = ADMC(SEED_PLANT.ts_s, SEED_PLANT)
        est = c.rls
        assert type(est) is RecursiveLeastSquares
        est2 = RecursiveLeastSquares(4, lam=est.lam, rho=est.rho, p_max=1e300, reset_non_finite=True,
                                     compiled=compiled)
        phi, tgt = regressors(u, y, 2, 2, 1)
        traj = []
        for p, t in zip(phi, tgt):
            est2.update(p, t)
            traj.append(est2.theta)
        np.testing.assert_array_equal(np.asarray(traj), r.theta, err_msg=f"compiled={compiled}")


def test_identification_run_compiled_whole_equals_pure():
    # with numba, rls_arx runs every sample inside one compiled call: the same bits as the
    # pure path's update per sample
    from logtool.sysid import rls as rls_mod

    if not rls_mod.HAVE_COMPILED:
        pytest.skip("numba not installed (the 'fast' extra): only the pure path runs")
    u = _prbs(3000, 5, 8)
    y = SEED_PLANT.simulate(u) + 0.002 * np.random.default_rng(4).normal(size=u.size)
    pure, fast = rls_arx(u, y, compiled=False), rls_arx(u, y, compiled=True)
    np.testing.assert_array_equal(fast.theta, pure.theta, err_msg="theta trajectory, compiled run vs pure")
    np.testing.assert_array_equal(fast.errors, pure.errors, err_msg="a-priori errors, compiled run vs pure")


def test_identification_rls_covariance_stays_bounded_in_a_quiet_hover():
    # a minute of hover at 10 Hz with no command movement: P grows as lambda^-k unbounded
    # (trace ~ 1e13 after 600 samples at lambda 0.98), the bounded-trace rule keeps it at n rho
    from logtool.sysid.rls import _run
    from logtool.sysid.arx import regressors

    rng = np.random.default_rng(0)
    u = np.full(600, 5.0)
    y = 5.0 + 1e-4 * rng.normal(size=600)
    phi, tgt = regressors(u - 5.0, y - 5.0, 2, 2, 1, constant=False)
    from logtool.sysid.rls import RecursiveLeastSquares

    free = RecursiveLeastSquares(4, lam=0.98, rho=1000.0)
    held = RecursiveLeastSquares(4, lam=0.98, rho=1000.0, p_max=4000.0)
    for row, t in zip(phi, tgt):
        free.update(row, t)
        held.update(row, t)
    assert np.trace(free.P) > 1e8
    assert np.trace(held.P) <= 4000.0 * (1 + 1e-9)
    theta, _ = _run(phi, tgt, 0.98, 1000.0, None, p_max=4000.0)
    assert np.all(np.isfinite(theta))
