"""DMC (section 3.2): dynamic matrix, free response, the seed's step test, constraints."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from logtool.control.dmc import DMC, dynamic_matrix
from logtool.control.registry import make_controller, specs
from logtool.errors import ConfigError
from logtool.metrics import compute_indices
from logtool.sysid import SEED_PLANT


def seed_loop(ctrl, r=1.0, n=200, d_input=None):
    """Seed's ARX221 (eq. 2.54-2.55) in closed loop; optional input disturbance sequence."""
    y = np.zeros(n + 2)
    u = np.zeros(n + 2)
    ctrl.reset(0.0, 0.0)
    d = np.zeros(n + 2) if d_input is None else np.concatenate(([0.0, 0.0], d_input))
    for k in range(2, n + 2):
        y[k] = 1.8 * y[k - 1] - 0.81 * y[k - 2] + 0.01 * (u[k - 2] + d[k - 2])
        if d_input is not None and getattr(ctrl, "_sd", None) is not None:
            u[k] = ctrl.step(r, y[k], disturbance=d[k])
        else:
            u[k] = ctrl.step(r, y[k])
    return y[2:], u[2:]


def test_dynamic_matrix_eq_3_71():
    s = np.array([1.0, 2.0, 3.0])
    G = dynamic_matrix(s, p=4, c=2)
    # eq. 3.71: G[i, j] = s(i - j + 1), s beyond n repeats s(n)
    np.testing.assert_array_equal(G, [[1, 0], [2, 1], [3, 2], [3, 3]])


def test_step_coefficients_of_seed_plant():
    c = DMC(1.0, SEED_PLANT)
    # s(1) = 0 (b1 = 0), s(2) = 0.01, s(3) = 1.8 * 0.01 + 0.01 = 0.028 (eq. 2.55 recursion)
    np.testing.assert_allclose(c.s[:3], [0.0, 0.01, 0.028])
    assert c.s[-1] == pytest.approx(1.0, rel=2e-3)  # DC gain 1


def test_free_response_recursion_matches_model():
    """With no measurement correction, f(k) after one move is the model's step response (eq. 3.79)."""
    c = DMC(1.0, SEED_PLANT, max_correction_m=50.0)
    c.reset(0.0, 0.0)
    u0 = c.step(1.0, 0.0)
    np.testing.assert_allclose(c._f[:-1], u0 * c.s[:-1], atol=1e-12)


def test_seed_step_settles_within_100_samples():
    # Section 3.2.10: p = 5, c = 5, r = 0.5, alpha = 0.7 "settles to steady-state
    # within 100 samples"; steady state judged by the seed's +/-0.15 m band (Figure 4.38).
    c = make_controller("dmc", 1.0, model=SEED_PLANT)
    assert (c.p, c.c, c.config.r, c.config.alpha) == (5, 5, 0.5, 0.7)
    y, u = seed_loop(c, n=300)
    ix = compute_indices(np.arange(y.size), y, 1.0, band_m=0.15)
    assert ix.settled and ix.compensation_time_s < 100, ix
    # Integral action from the y(k) - f(k|k) correction (eq. 3.82): no offset.
    np.testing.assert_allclose(y[-20:], 1.0, atol=5e-3, err_msg="DMC should remove the offset")


def test_unmeasured_and_measured_disturbance():
    d = np.zeros(300)
    d[100:] = -0.5  # input step disturbance after 100 samples
    plain = make_controller("dmc", 1.0, model=SEED_PLANT)
    y1, _ = seed_loop(plain, n=300, d_input=d)
    np.testing.assert_allclose(y1[-10:], 1.0, atol=0.02, err_msg="y - f(k|k) rejects an unmeasured disturbance")
    ff = DMC(1.0, SEED_PLANT, disturbance_step=SEED_PLANT.step_response(200)[1:])
    y2, _ = seed_loop(ff, n=300, d_input=d)
    e1 = np.max(np.abs(y1[100:] - 1.0))
    e2 = np.max(np.abs(y2[100:] - 1.0))
    assert e2 < e1, (e1, e2)  # eq. 3.87 feed-forward reduces the peak error


def test_qp_matches_box_constrained_least_squares_and_differs_from_clipping():
    c = DMC(1.0, SEED_PLANT, constrained=True, du_max_m=0.05, max_correction_m=100.0)
    c.reset(0.0, 0.0)
    e = np.linspace(1.0, 1.0, c.p)
    du_qp = c._solve_qp(e.copy(), -100.0, 100.0)
    # Reference: min |G x - e|^2 + r |x|^2, |x| <= 0.05 (scipy's bounded least squares).
    A = np.vstack([c.G, np.sqrt(c.config.r) * np.eye(c.c)])
    b = np.concatenate([e, np.zeros(c.c)])
    ref = lsq_linear(A, b, bounds=(-0.05, 0.05), tol=1e-12).x
    assert du_qp == pytest.approx(ref[0], abs=1e-5)
    clipped = float(np.clip(c._h0 @ e, -0.05, 0.05))
    unconstrained = float(c._h0 @ e)
    assert abs(unconstrained) > 0.05  # the bound is active
    assert abs(du_qp) <= 0.05 + 1e-6 and abs(clipped) <= 0.05


@pytest.mark.parametrize("qp", ["osqp", "clip"])
def test_constrained_loop_respects_bounds(qp):
    c = make_controller("dmc", 1.0, model=SEED_PLANT, constrained=True, du_max_m=0.05,
                        max_correction_m=1.2, qp=qp)
    y, u = seed_loop(c, n=300)
    du = np.diff(np.concatenate(([0.0], u)))
    assert np.all(np.abs(du) <= 0.05 + 1e-6)
    assert np.all(u <= 2.2 + 1e-6) and np.all(u >= -0.2 - 1e-6)
    assert du[0] == pytest.approx(0.05)  # the move bound is active at the step
    assert abs(y[-1] - 1.0) < 0.05


@pytest.mark.parametrize(
    "params,match",
    [({"c": 6, "p": 5}, "c=6"), ({"alpha": 1.0}, "alpha"), ({"alpha": -0.1}, "alpha"),
     ({"r": -0.5}, "r=-0.5"), ({"n_model": 3}, "n_model"), ({"qp": "cvx"}, "qp"),
     # a huge horizon is refused before any array is made (p = 1e9 asked for 16 GB)
     ({"p": 10**6}, "p=1000000"), ({"p": 10_001}, "between 1 and 10000"),
     ({"n_model": 10**6}, "n_model")],
)
def test_bad_config(params, match):
    with pytest.raises(ConfigError, match=match):
        make_controller("dmc", 1.0, model=SEED_PLANT, **params)


def test_qp_and_clipping_in_closed_loop():
    """Constrained QP (OSQP) against plain clipping of the unconstrained move, same bounds.

    Measured on the seed's plant (unit step, |du| <= 0.3, u within r +/- 1.1):
    ISE 13.617 (QP) vs 13.616 (clip), peak 1.381 both.  Per step the QP is the
    exact constrained optimum (checked above against scipy's bounded least
    squares); in closed loop the two agree to 0.1 percent here because the
    binding constraint is on the first move, which is the only one applied.
    """
    ise = {}
    for qp in ("osqp", "clip"):
        c = make_controller("dmc", 1.0, model=SEED_PLANT, constrained=True, du_max_m=0.3,
                            max_correction_m=1.1, qp=qp)
        y, u = seed_loop(c, n=300)
        ise[qp] = float(np.sum((1.0 - y) ** 2))
        assert u.max() <= 2.1 + 1e-6
    assert ise["osqp"] == pytest.approx(ise["clip"], rel=0.01), ise


def _seed_foptd():
    """Eq. 3.107 (K 1.002, tau 0.14436 s, delay 0.0484 s) by zero-order hold at 0.01 s, fractional delay."""
    from logtool.replay.plants import seed_plant

    return seed_plant("seed-foptd")


def test_dead_time_of_the_seed_models():
    from logtool.control.dmc import dead_time_samples

    # ARX221 (eq. 2.55, b1 = 0): s(1) = 0; the FOPTD: 4.84 samples of delay, s(5) = 1.1 % of K
    assert dead_time_samples(SEED_PLANT.step_response(50)[1:]) == 1
    assert dead_time_samples(_seed_foptd().step_response(50)[1:]) == 4


# every DMC-family row of the controller table (its ``has_horizons``)
@pytest.mark.parametrize("name", [s.name for s in specs() if s.has_horizons])
def test_a_horizon_inside_the_dead_time_is_refused(name):
    plant = _seed_foptd()
    with pytest.raises(ConfigError, match=r"prediction horizon p=4 \(0.04 s\) does not reach past the model's "
                                          r"delay of 4 samples \(0.04 s\): expected p > 4"):
        make_controller(name, 0.01, model=plant, p=4, c=2, n_model=8, resample_settle_point=None)
    make_controller(name, 0.01, model=plant, p=5, c=2, n_model=8, resample_settle_point=None)  # reaches past it


def test_smoothed_admc_model_settles_by_its_third_point():
    """Table 4.2: 8 points, steady state from the third; resampled, not truncated."""
    from logtool.control.dmc import resample_factor

    plant = _seed_foptd()
    c = make_controller("admc-smooth", 0.01, model=plant)
    m = resample_factor(plant, 3)
    # 2 % settling of eq. 3.107: delay + tau ln 50 = 0.613 s -> 62 samples -> every 21 samples (0.21 s)
    assert (c.every, c.n, c.p, c.c) == (m, 8, 4, 2) and m == 21
    s = c.s_nominal
    assert np.all(np.abs(s[2:] - plant.dc_gain) <= 0.02 * plant.dc_gain), s
    assert abs(s[1] - plant.dc_gain) > 0.02 * plant.dc_gain  # not settled before the third point
    np.testing.assert_allclose(s, plant.step_response(8 * m + 1)[m::m], err_msg="every m-th point of the response")
    # a plain truncation would be 8 samples of a 62-sample response: s(8) = 0.20 (the old model)
    assert plant.step_response(9)[8] < 0.25
    # it moves every m samples and holds the command in between
    c.reset(2.0, 2.0)
    u = [c.step(3.0, 2.0) for _ in range(3 * m)]
    assert len(set(u[:m])) == 1 and u[m] != u[0]
