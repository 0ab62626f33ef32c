"""MRAC of section 4.1.2 (eq. 4.2) with the normalised MIT rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from logtool.control.mrac import MRAC, ArxRunner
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
def test_arx_runner_matches_model_simulation(model):
    rng = np.random.default_rng(1)
    u = np.concatenate(([0.0] * 3, rng.normal(size=50)))
    run = ArxRunner(model)
    out = []
    for uk in u:
        run.output()
        run.push(uk)
        out.append(run.last)
    ref = model.simulate(u, y0=0.0)
    np.testing.assert_allclose(out, ref, atol=1e-12, err_msg="ArxRunner must follow ArxModel.simulate")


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
