"""PID of eq. 2.46 (gains of Table 2.1): discrete law, saturation, anti-windup, filter."""

from __future__ import annotations

import numpy as np
import pytest

from logtool.control.base import Controller
from logtool.control.pid import PID
from logtool.control.registry import make_controller
from logtool.errors import ConfigError


def seed_plant_loop(ctrl, r, n=400):
    """Seed's ARX221 (eq. 2.54-2.55): y(t) = 1.8 y(t-1) - 0.81 y(t-2) + 0.01 u(t-2)."""
    y = np.zeros(n + 2)
    u = np.zeros(n + 2)
    ctrl.reset(0.0, 0.0)
    for k in range(2, n + 2):
        y[k] = 1.8 * y[k - 1] - 0.81 * y[k - 2] + 0.01 * u[k - 2]
        u[k] = ctrl.step(r, y[k])
    return y[2:], u[2:]


def test_table_2_1_variant_and_class_defaults():
    c = make_controller("pid-table-2.1", 0.1)
    assert isinstance(c, Controller)
    # Table 2.1: kP 8.15, kI 3.4, kD 0.28
    assert (c.config.kp, c.config.ki, c.config.kd) == (8.15, 3.4, 0.28)
    assert c.name == "pid-table-2.1" and c.ts_s == 0.1 and "Table 2.1" in c.gains.source
    assert (PID(0.1).config.kp, PID(0.1).config.ki, PID(0.1).config.kd) == (8.15, 3.4, 0.28)


def test_bumpless_at_operating_point():
    c = PID(0.1)
    c.reset(12.0, 12.0)
    for _ in range(5):
        assert c.step(12.0, 12.0) == 12.0
    assert c.integral == 0.0


def test_discrete_law_by_hand():
    # kD = 0 so the law is u = r + kP e + sum(kI ts e): closed form per sample.
    c = PID(0.1, kp=2.0, ki=1.0, kd=0.0)
    c.reset(0.0, 0.0)
    assert c.step(1.0, 0.5) == pytest.approx(1.0 + 2.0 * 0.5 + 0.1 * 0.5)
    assert c.step(1.0, 0.75) == pytest.approx(1.0 + 2.0 * 0.25 + 0.1 * (0.5 + 0.25))


def test_derivative_on_measurement_no_kick_and_filter():
    c = PID(0.1, kp=0.0, ki=0.0, kd=1.0, tau_d_s=0.1)
    c.reset(0.0, 0.0)
    # A reference step with the measurement still: no derivative kick.
    assert c.step(1.0, 0.0) == 1.0
    # Measurement ramp of slope 1 m/s: backward-Euler first-order filter with
    # tau = ts gives yd = (dy)/(tau+ts) = 0.1/0.2 = 0.5 at the first sample,
    # then yd(k) = 0.5 yd(k-1) + 0.5 -> 1 m/s.
    out = [c.step(0.0, 0.1 * k) for k in range(1, 30)]
    assert out[0] == pytest.approx(-0.5)
    assert out[1] == pytest.approx(-0.75)
    assert out[-1] == pytest.approx(-1.0, abs=1e-6)


def test_saturation_and_conditional_antiwindup():
    c = PID(0.1, max_correction_m=0.5)
    c.reset(0.0, 0.0)
    outs = [c.step(10.0, 0.0) for _ in range(50)]
    assert max(outs) <= 10.5 + 1e-12
    assert outs[-1] == pytest.approx(10.5)
    # Conditional integration: the integrator does not grow while saturated.
    assert c.integral == 0.0
    # As soon as the error reverses, the output leaves the bound at once.
    assert c.step(10.0, 10.2) < 10.5


def test_back_calculation_bounds_integrator():
    c = PID(0.1, max_correction_m=0.5, antiwindup="back-calculation")
    c.reset(0.0, 0.0)
    for _ in range(500):
        c.step(10.0, 0.0)
    # With back-calculation the integrator settles where kI e = (v - u)/tt:
    # finite, not the kI*ts*e*500 = 1700 of an unprotected integrator.
    assert abs(c.integral) < 100.0


def test_closed_loop_on_seed_plant_zero_offset():
    y, u = seed_plant_loop(PID(0.1), 1.0, n=600)
    np.testing.assert_allclose(y[-50:], 1.0, atol=1e-3, err_msg="PID should hold a unit step")
    assert np.all(np.abs(u - 1.0) <= 2.0 + 1e-12)


@pytest.mark.parametrize(
    "params",
    [{"kp": -1.0}, {"antiwindup": "none"}, {"tau_d_s": 0.0}, {"max_correction_m": 0.0}, {"bogus": 1}],
)
def test_bad_parameters(params):
    with pytest.raises(ConfigError):
        make_controller("pid", 0.1, **params)


@pytest.mark.parametrize("ts", [0.0, -0.1, float("nan"), "x"])
def test_bad_sample_time(ts):
    with pytest.raises(ConfigError, match="ts_s"):
        make_controller("pid-table-2.1", ts)


def test_unknown_controller_and_missing_model():
    with pytest.raises(ConfigError, match="unknown controller"):
        make_controller("lqr", 0.1)
    with pytest.raises(ConfigError, match="needs an identified model"):
        make_controller("dmc", 0.1)
