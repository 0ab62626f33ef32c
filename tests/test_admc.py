"""ADMC (sections 3.3, 4.1.1: RLS + eq. 4.1 supervisor) and smoothed ADMC (eq. 4.4, Table 4.2)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from logtool.control import smoothing
from logtool.control.admc import ADMC, FloatRls, a1_sensitivity
from logtool.sysid.rls import RecursiveLeastSquares
from logtool.control.dmc import dynamic_matrix
from logtool.control.registry import make_controller
from logtool.errors import ConfigError
from logtool.sysid import SEED_PLANT

PLANT = dataclasses.replace(SEED_PLANT, ts_s=0.1)


def square_wave_loop(ctrl, n=600, switch_at=None, a_after=(-1.7, 0.72)):
    """Seed plant (eq. 2.54-2.55) tracking a 0/1 m square wave; optional plant switch."""
    y = np.zeros(n + 2)
    u = np.zeros(n + 2)
    ctrl.reset(0.0, 0.0)
    for k in range(2, n + 2):
        a = (-1.8, 0.81) if switch_at is None or k < switch_at else a_after
        r = 1.0 if (k // 40) % 2 else 0.0
        y[k] = -a[0] * y[k - 1] - a[1] * y[k - 2] + 0.01 * u[k - 2]
        u[k] = ctrl.step(r, y[k])
    return y[2:], u[2:]


def test_rls_on_the_loops_own_data_recovers_the_plant():
    c = make_controller("admc", 0.1, model=PLANT)
    assert (c.rls.lam, c.rls.rho) == (0.98, 1000.0)  # section 3.1.9
    np.testing.assert_array_equal(c.rls.theta, np.zeros(4))  # theta(0) = 0, eq. 3.52
    square_wave_loop(c)
    # Noise-free seed plant, excited by the square wave and the Figure 3.4 perturbation:
    # RLS converges from theta(0) = 0 to eq. 2.54-2.55.
    np.testing.assert_allclose(c.rls.theta, [-1.8, 0.81, 0.0, 0.01], atol=1e-5,
                               err_msg="RLS on the loop's own data should recover the seed plant")
    assert c.k == 1.0


def test_supervisor_maps_a1_change_to_k():
    c = ADMC(0.1, PLANT)
    g = a1_sensitivity(PLANT, c.p)
    assert g < 0  # a1 rising (less negative) shrinks the response over the horizon
    c.reset(0.0, 0.0)
    c._seen = c._warmup + 1
    c.a1_ref = -1.8
    c.rls.theta = [-1.85, 0.81, 0.0, 0.01]
    c._supervise()
    k = 1.0 + g * (-0.05 + c.config.deadband_a1)
    assert c.k == pytest.approx(min(max(k, c.config.k_min), c.config.k_max))
    # eq. 4.1: the whole step-response model (G and the free-response update) is scaled.
    np.testing.assert_allclose(c.G, dynamic_matrix(round(c.k / 0.005) * 0.005 * c.s_nominal, c.p, c.c))
    c.rls.theta = [-1.8 + 0.001, 0.81, 0.0, 0.01]  # inside the dead band: back to k = 1
    c._supervise()
    assert c.k == 1.0


@pytest.mark.parametrize("mode,k_expected", [("supervisor", (0.8, 0.99)), ("full", (0.45, 0.55))])
def test_plant_change_moves_k(mode, k_expected):
    # After the switch a1 = -1.7, a2 = 0.72: DC gain 0.01 / 0.02 = 0.5 (half the response).
    c = make_controller("admc", 0.1, model=PLANT, mode=mode)
    square_wave_loop(c, n=700, switch_at=300)
    lo, hi = k_expected
    assert lo <= c.k <= hi, c.k


def test_smoothed_admc_defaults_and_soft_bounds():
    c = make_controller("admc-smooth", 0.1, model=PLANT)
    # Table 4.2: p 4, c 2, r 0.5, alpha 0.82; 8-point step-response model.
    assert (c.p, c.c, c.config.r, c.config.alpha, c.n) == (4, 2, 0.5, 0.82, 8)
    c.reset(2.0, 2.0)
    outs = [c.step(2.0, 2.0 + 5.0 * math.sin(0.3 * k)) for k in range(200)]
    span = c.config.max_correction_m
    assert np.all(np.abs(np.array(outs) - 2.0) < span)  # tanh never reaches the bound


def test_tanh_mapping_eq_4_4():
    assert smoothing.func(0.0) == 1.0  # 2 (0.5 + 0.5 tanh 0)
    assert smoothing.func(10.0) == pytest.approx(2.0)
    assert smoothing.command_to_pwm(3.0, 1.0, 2.0) == 2000.0
    assert smoothing.command_to_pwm(1.0, 1.0, 2.0) == 1500.0
    assert smoothing.pwm_to_command(1000.0, 1.0, 2.0) == -1.0
    assert smoothing.smooth_pwm(1500.0) == 1500.0
    # smooth_command = PWM map, eq. 4.4, inverse map:
    u = 2.3
    pwm = smoothing.smooth_pwm(smoothing.command_to_pwm(u, 1.0, 2.0), k=1.3)
    assert smoothing.smooth_command(u, 1.0, 2.0, k=1.3) == pytest.approx(smoothing.pwm_to_command(pwm, 1.0, 2.0))
    # unit slope at the reference
    assert (smoothing.smooth_command(1.0 + 1e-6, 1.0, 2.0) - 1.0) == pytest.approx(1e-6, rel=1e-6)


@pytest.mark.parametrize(
    "params,match",
    [({"lam": 0.0}, "lambda"), ({"lam": 1.5}, "lambda"), ({"mode": "x"}, "mode"),
     ({"c": 9}, "c=9"), ({"rho": -1}, "rho")],
)
def test_bad_config(params, match):
    with pytest.raises(ConfigError, match=match):
        make_controller("admc", 0.1, model=PLANT, **params)


def test_float_rls_is_the_sysid_recursion():
    rng = np.random.default_rng(5)
    ref = RecursiveLeastSquares(4, lam=0.98, rho=1000.0, theta0=[-1.8, 0.81, 0.0, 0.01])
    fast = FloatRls(4, lam=0.98, rho=1000.0, theta0=[-1.8, 0.81, 0.0, 0.01], p_max=1e30)
    for _ in range(300):
        phi = rng.normal(size=4)
        y = float(rng.normal())
        assert fast.update(phi.tolist(), y) == pytest.approx(ref.update(phi, y), rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(fast.theta, ref.theta, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(fast.P, ref.P, rtol=1e-8, atol=1e-10)


def test_rls_covariance_bounded_without_excitation():
    c = make_controller("admc", 0.1, model=PLANT)
    c.reset(2.0, 2.0)
    for _ in range(5000):  # 500 s of perfectly still hover: lambda^-5000 would overflow
        c.step(2.0, 2.0)
    assert np.all(np.isfinite(c.rls.P)) and np.trace(c.rls.P) <= c.rls.p_max * (1 + 1e-9)


def test_float_rls_resets_on_a_non_finite_update():
    from logtool.errors import NumericalWarning

    rls = FloatRls(4, theta0=[-1.8, 0.81, 0.0, 0.01])
    rls.update([0.1, 0.2, 0.3, 0.4], 1.0)
    with pytest.warns(NumericalWarning, match="non-finite"):
        assert rls.update([0.1, 0.2, 0.3, 0.4], math.inf) == 0.0
    np.testing.assert_array_equal(rls.theta, [-1.8, 0.81, 0.0, 0.01])
    np.testing.assert_array_equal(rls.P, 1000.0 * np.eye(4))  # P(0) = rho I (eq. 3.53)


def test_reset_restores_the_nominal_step_response():
    c = make_controller("admc", 0.1, model=PLANT)
    square_wave_loop(c, n=700, switch_at=300)
    assert c.k != 1.0
    c.reset(0.0, 0.0)
    assert c.k == 1.0
    np.testing.assert_array_equal(c.s, c.s_nominal)
    np.testing.assert_allclose(c.G, dynamic_matrix(c.s_nominal, c.p, c.c))
