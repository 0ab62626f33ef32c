"""MRAC of section 4.1.2 (eq. 4.2) with the normalised MIT rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from logtool.control.mrac import MRAC
from logtool.sysid.stepper import ArxStepper
from logtool.control.pid import PID
from logtool.control.registry import make_controller
from logtool.errors import ConfigError
from logtool.sysid import SEED_PLANT, ArxModel

PLANT = dataclasses.replace(SEED_PLANT, ts_s=0.1)


def loop(ctrl, n=400, dist_at=100, dist=-0.5, r=2.0):
    """Seed plant (eq. 2.54-2.55) with an input step disturbance on the command."""
    y = np.full(n + 2, r)
    u = np.full(n + 2, r)
    ctrl.reset(r, r)
    for k in range(2, n + 2):
        d = dist if k >= dist_at else 0.0
        y[k] = 1.8 * y[k - 1] - 0.81 * y[k - 2] + 0.01 * (u[k - 2] + d)
        u[k] = ctrl.step(r, y[k])
    return y[2:], u[2:]


@pytest.mark.parametrize("model", [PLANT, ArxModel(2, 2, 0, a=(-1.2, 0.35), b=(0.1, 0.05), ts_s=0.1)])
def test_arx_stepper_matches_model_simulation(model):
    rng = np.random.default_rng(1)
    u = np.concatenate(([0.0] * 3, rng.normal(size=50)))
    run = ArxStepper(model)
    out = []
    for uk in u:
        run.output()
        run.push(uk)
        out.append(run.last)
    ref = model.simulate(u, y0=0.0)
    np.testing.assert_allclose(out, ref, atol=1e-12, err_msg="ArxStepper must follow ArxModel.simulate")


def test_zero_adaptation_gain_is_the_pid():
    y1, u1 = loop(MRAC(0.1, PLANT, gamma=0.0))
    y2, u2 = loop(PID(0.1))
    np.testing.assert_allclose(u1, u2, atol=1e-12)


def test_gain_grows_after_dropoff_and_is_projected():
    c = make_controller("mrac", 0.1, model=PLANT)
    assert c.config.gamma == 0.1  # the seed's C (section 4.1.2, Figure 4.10)
    loop(c, dist=-2.0)
    assert c.theta > 1.0  # plant above its reference model, PID pushing down -> more gain
    c2 = MRAC(0.1, PLANT, gamma=1000.0, theta_max=1.5)
    loop(c2, dist=-2.0)
    assert c2.theta <= 1.5


def test_bumpless_reset():
    c = make_controller("mrac", 0.1, model=PLANT)
    c.reset(5.0, 5.0)
    assert [c.step(5.0, 5.0) for _ in range(3)] == [5.0, 5.0, 5.0]
    assert c.theta == 1.0


@pytest.mark.parametrize("params", [{"gamma": -0.1}, {"theta_min": 2.0}, {"norm_m2": 0.0}])
def test_bad_config(params):
    with pytest.raises(ConfigError):
        make_controller("mrac", 0.1, model=PLANT, **params)


def test_theta_moves_after_a_parameter_change_and_mrac_differs_from_pid():
    """Seed ARX221 at its own 0.01 s; at 10 s its double pole moves 0.9 -> 0.91 with b held
    (Figure 4.2: a1, a2 change with the load, b1, b2 hardly), DC gain 1 -> 1.23: the vehicle climbs.

    C = 0.1 per reference-model time constant (tau_m 0.095 s), 0.02 m noise, a PID of moderate
    gains (kP 1, kI 2, kD 0).  Measured: theta 1.000 before the change, 1.269 at 40 s; in hover
    alone it stays at 1.000 (dead zone 0.05 m).
    """
    from logtool.replay.loop import run_loop

    ts, n, k_change = 0.01, 4000, 1000
    before = ArxModel(2, 2, 1, a=(-1.8, 0.81), b=(0.0, 0.01), ts_s=ts)
    after = ArxModel(2, 2, 1, a=(-1.82, 0.91 ** 2), b=(0.0, 0.01), ts_s=ts)
    gains = {"kp": 1.0, "ki": 2.0, "kd": 0.0}
    noise = np.random.default_rng(0).normal(0.0, 0.02, n)
    runs, thetas = {}, []
    for name in ("mrac", "pid"):
        c = make_controller(name, ts, model=before, **gains)
        if name == "mrac":
            assert c.tau_m_s == pytest.approx(before.dominant_time_constant_s)
            step = c.step

            def probe(r, y, step=step, c=c):
                u = step(r, y)
                thetas.append(c.theta)
                return u

            c.step = probe
        runs[name] = run_loop(c, before, np.full(n, 2.0), ts, 2.0, switches=[(k_change, after)], noise=noise)
    th = np.asarray(thetas)
    assert th[k_change - 1] == pytest.approx(1.0, abs=0.01), "no adaptation in hover (dead zone)"
    assert th[-1] - th[k_change - 1] == pytest.approx(0.269, abs=0.05), th[-1]
    dy = np.max(np.abs(runs["mrac"].output_m - runs["pid"].output_m))
    assert dy > 0.01, dy  # MRAC's record is not PID's
