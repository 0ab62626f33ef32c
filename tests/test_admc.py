"""ADMC (sections 3.3, 4.1.1: RLS + eq. 4.1 supervisor) and smoothed ADMC (eq. 4.4, Table 4.2)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from logtool.control import smoothing
from logtool.control.admc import ADMC, a1_sensitivity, calibrated_k_gain
from logtool.sysid.arx import ArxModel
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
    c = make_controller("admc", 0.1, model=PLANT, mechanism="plant")
    assert (c.rls.lam, c.rls.rho) == (0.98, 1000.0)  # section 3.1.9
    np.testing.assert_array_equal(c.rls.theta, np.zeros(5))  # theta(0) = 0, eq. 3.52
    square_wave_loop(c)
    # Noise-free seed plant, excited by the square wave and the Figure 3.4 perturbation:
    # RLS converges from theta(0) = 0 to eq. 2.54-2.55.
    # (the last entry is the RLS constant, zero without an input disturbance)
    np.testing.assert_allclose(c.rls.theta, [-1.8, 0.81, 0.0, 0.01, 0.0], atol=1e-5,
                               err_msg="RLS on the loop's own data should recover the seed plant")
    assert c.k == 1.0


def test_supervisor_maps_a1_change_to_k():
    c = ADMC(0.1, PLANT, mechanism="plant")
    g = a1_sensitivity(PLANT, c.p)
    assert g < 0  # a1 rising (less negative) shrinks the response over the horizon
    c.reset(0.0, 0.0)
    c._seen = c._warmup + 1
    c.a1_ref = -1.8
    c.rls.theta = [-1.85, 0.81, 0.0, 0.01, 0.0]
    c._supervise()
    k = 1.0 + g * (-0.05 + c.config.deadband_a1)
    assert c.k == pytest.approx(min(max(k, c.config.k_min), c.config.k_max))
    # eq. 4.1: the whole step-response model (G and the free-response update) is scaled.
    np.testing.assert_allclose(c.G, dynamic_matrix(round(c.k / 0.005) * 0.005 * c.s_nominal, c.p, c.c))
    c.rls.theta = [-1.8 + 0.001, 0.81, 0.0, 0.01, 0.0]  # inside the dead band: back to k = 1
    c._supervise()
    assert c.k == 1.0


@pytest.mark.parametrize("mode,a_after,k_expected", [("supervisor", (-1.7, 0.72), (0.8, 0.99)),
                                                     ("full", (-1.78, 0.7921), (0.78, 0.9))])
def test_plant_change_moves_k(mode, a_after, k_expected):
    # supervisor: a1 = -1.7, a2 = 0.72 after the switch, DC gain 0.01 / 0.02 = 0.5 (half the response);
    # full: double pole 0.9 -> 0.89, DC gain 0.826, inside the full mode's k_min..k_max plausibility range.
    # 20 s of warm-up (200 samples at 0.1 s): the RLS from theta(0) = 0 has converged
    c = make_controller("admc", 0.1, model=PLANT, mode=mode, warmup_s=20.0, mechanism="plant")
    square_wave_loop(c, n=700, switch_at=300, a_after=a_after)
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


def test_admc_estimator_is_the_sysid_recursion():
    # ADMC's estimator is logtool.sysid.rls.RecursiveLeastSquares with its guards on: while
    # the bound is not reached the guards change nothing, to the last bit
    rng = np.random.default_rng(5)
    ref = RecursiveLeastSquares(4, lam=0.98, rho=1000.0, theta0=[-1.8, 0.81, 0.0, 0.01])
    c = ADMC(PLANT.ts_s, ArxModel(2, 1, 1, a=PLANT.a, b=PLANT.b[1:], ts_s=PLANT.ts_s))
    guarded = c.rls
    assert isinstance(guarded, RecursiveLeastSquares) and guarded.reset_non_finite
    guarded.p_max = 1e30
    guarded.reset([-1.8, 0.81, 0.0, 0.01])
    for _ in range(300):
        phi = rng.normal(size=4)
        y = float(rng.normal())
        assert guarded.update(phi.tolist(), y) == ref.update(phi, y)
    np.testing.assert_array_equal(guarded.theta, ref.theta)
    np.testing.assert_array_equal(guarded.P, ref.P)


def test_rls_covariance_bounded_without_excitation():
    c = make_controller("admc", 0.1, model=PLANT)
    c.reset(2.0, 2.0)
    for _ in range(5000):  # 500 s of perfectly still hover: lambda^-5000 would overflow
        c.step(2.0, 2.0)
    assert np.all(np.isfinite(c.rls.P)) and np.trace(c.rls.P) <= c.rls.p_max * (1 + 1e-9)


def test_rls_resets_on_a_non_finite_update():
    from logtool.errors import NumericalWarning

    rls = RecursiveLeastSquares(4, theta0=[-1.8, 0.81, 0.0, 0.01], p_max=4e6, reset_non_finite=True)
    rls.update([0.1, 0.2, 0.3, 0.4], 1.0)
    with pytest.warns(NumericalWarning, match="non-finite"):
        assert rls.update([0.1, 0.2, 0.3, 0.4], math.inf) == 0.0
    np.testing.assert_array_equal(rls.theta, [-1.8, 0.81, 0.0, 0.01])
    np.testing.assert_array_equal(rls.P, 1000.0 * np.eye(4))  # P(0) = rho I (eq. 3.53)


def test_reset_restores_the_nominal_step_response():
    c = make_controller("admc", 0.1, model=PLANT, warmup_s=20.0, mechanism="plant")
    square_wave_loop(c, n=700, switch_at=300)
    assert c.k != 1.0
    c.reset(0.0, 0.0)
    assert c.k == 1.0
    np.testing.assert_array_equal(c.s, c.s_nominal)
    np.testing.assert_allclose(c.G, dynamic_matrix(c.s_nominal, c.p, c.c))


# ---- the supervisor on a parameter change (section 4.2, Figure 4.2) -----------------------------
TS_SEED = 0.01  # the seed ARX221's own sample time (section 2.2.2)


def _seed_pair():
    """The seed ARX221 at 0.01 s (loaded) and its parameter-change plant after a drop-off (poles z^1.2)."""
    from logtool.replay.plants import SEED_A_CHANGE, parameter_change, seed_plant

    heavy = seed_plant("seed-arx")
    return heavy, parameter_change(heavy, SEED_A_CHANGE, drop=True)


def test_calibrated_map_from_two_models():
    heavy, light = _seed_pair()
    info = calibrated_k_gain(heavy, light, p=5)
    # least-squares scale of the light model's s(1..5) on the heavy one's, and the secant slope
    sb, sa = heavy.step_response(6)[1:], light.step_response(6)[1:]
    assert info["k_after"] == pytest.approx(float(sb @ sa / (sb @ sb)), rel=1e-9)
    assert info["k_gain"] == pytest.approx((info["k_after"] - 1.0) / (light.a[0] - heavy.a[0]), rel=1e-9)
    assert info["k_after"] == pytest.approx(1.364, abs=1e-3)  # faster plant: more response inside the horizon
    with pytest.raises(ConfigError, match="a1"):
        calibrated_k_gain(heavy, heavy, p=5)


def _k_after_change(mechanism, direction):
    """k(t) of ADMC on seed-arx in the (combined-load) parameter-change scenario, noise-free."""
    from logtool.replay.run import plant_models, replay
    from logtool.replay.scenarios import ReplayConfig

    rcfg = ReplayConfig(noise_m=0.0, trace_points=100_000, load_direction=direction, timing=False)
    recs, traces = replay(plant_models("seed-arx"), ["admc"], "parameter-change", 0.4,
                          params={"admc": {"mechanism": mechanism}}, rcfg=rcfg)
    return np.asarray(traces[0]["k"]), int(round(rcfg.pre_s / TS_SEED)), recs[0]


@pytest.mark.parametrize("mechanism,k0", [("plant", 1.0), ("disturbance", 0.0)])
@pytest.mark.parametrize("direction,sign", [("drop", +1), ("pick", -1)])
def test_k_moves_the_right_way_after_the_change(mechanism, k0, direction, sign):
    """The parameter-change scenario (the combined load: dynamics and force) on seed-arx, noise-free.

    Drop-off: a1 -1.8 -> -1.7625 and the release's force +0.481 m; pick-up: a1 -1.8 -> -1.8319 and
    -0.279 m.  Measured: after a pick-up k leaves k0 the right way 5 samples after the change; after
    a drop-off the force first drives the RLS a1 the wrong way (to -2.22 within 0.1 s), and k is on
    the side of the change from 437 (disturbance) / 460 (plant) samples on.  After 600 samples it
    stays there.
    """
    k, k_change, rec = _k_after_change(mechanism, direction)
    assert np.all(k[:k_change] == k0), "no change, no move in noise-free hover"
    assert np.all(np.sign(k[k_change + 600:] - k0) == sign), "k stays on the side of the change"
    assert f"{mechanism} mechanism, supervisor calibrated on the before/after models" in rec["note"]


def test_disturbance_k_has_opposite_signs_after_drop_off_and_pick_up():
    """Section 4.1.1: "changing the sign of k allows for the consideration of opposite disturbance
    effects (quadrotor load drop-off or pick up)".  Seed ARX, no noise, 0.4 kg: the map is calibrated
    on the loaded -> unloaded pair of the run (k_after = the release's +0.481 m over the a1 change:
    +0.0375 for the drop-off's pair, slope 12.8 m per unit a1; +0.0319 for the pick-up's, slope 15.1),
    so 20 s after the change k = 12.8 x (0.0375 - 0.01 dead band) = +0.353 after the drop-off
    (measured +0.346) and 15.1 x (-0.0319 + 0.01) = -0.330 after the pick-up (measured -0.338)."""
    k_drop, _, rec = _k_after_change("disturbance", "drop")
    k_pick, _, _ = _k_after_change("disturbance", "pick")
    assert k_drop[-1] > 0 > k_pick[-1], (k_drop[-1], k_pick[-1])
    assert k_drop[-1] == pytest.approx(0.481 / 0.0375 * (0.0375 - 0.01), rel=0.03)
    assert k_pick[-1] == pytest.approx(0.481 / 0.0319 * (-0.0319 + 0.01), rel=0.03)
    assert "k_after +0.481" in rec["note"]


def test_disturbance_feed_forward_is_eq_3_87_with_the_onset():
    """A change dk of k adds dk s^d(i + tau) to f(k+i|k) (tau = 1 / (1 - lambda) = 50 samples)."""
    heavy, _ = _seed_pair()
    c = make_controller("admc", TS_SEED, model=heavy)
    c.reset(2.0, 2.0)
    f0 = c._f.copy()
    c._feed_disturbance(0.3)
    s = np.concatenate(([0.0], c.s_nominal))  # s^d(0..n) with s^d = the plant's step response
    tau = 50
    expect = f0 + 0.3 * s[np.minimum(np.arange(c.n) + tau, c.n)]
    np.testing.assert_allclose(c._f, expect, atol=1e-12)
    with pytest.raises(ConfigError, match="release"):
        c.calibrate(*_seed_pair())


def test_set_scale_rebuilds_the_free_response():
    """Plant mechanism: after the supervisor rescales s to k s_nominal, f(k|k) is the free response of
    the rescaled model over the moves made (eq. 3.79's recursion run again, not the old model's f)."""
    heavy, light = _seed_pair()
    c = make_controller("admc", TS_SEED, model=heavy, mechanism="plant", warmup_s=0.5)
    c.calibrate(heavy, light)
    rng = np.random.default_rng(5)
    y = 2.0
    c.reset(2.0, y)
    moves = []
    for _ in range(30):
        u_before = c.u_prev
        c.step(2.0 + float(rng.normal(0.0, 0.1)), y)
        moves.append(c.u_prev - u_before)
    c.a1_ref = c.a1_filtered + 0.05  # a1 seen 0.05 below the reference: k off 1
    c._supervise(c.a1_filtered)
    assert c.k != 1.0
    ks = round(c.k / 0.005) * 0.005
    s = ks * c.s_nominal
    f = np.full(c.n, y)
    for du in moves:  # f(k+1) = M f(k) + s du (eq. 3.79)
        f = np.r_[f[1:], f[-1]] + s * du
    np.testing.assert_allclose(c._f, f, atol=1e-9)


@pytest.mark.parametrize("noise_m,seed", [(0.0, 0), (0.02, 0), (0.02, 1), (0.02, 3)])
def test_k_off_its_bounds_in_hover(noise_m, seed):
    """Hover without change: k strictly inside (k_min, k_max) >= 95 % of the time after the warm-up.

    Measured (40 s after the warm-up, seed-arx at 0.01 s, map calibrated on the drop-off):
    100 % noise-free and with 0.02 m noise for each of the three seeds.
    """
    from logtool.replay.loop import run_loop

    heavy, light = _seed_pair()
    n = 4000
    c = make_controller("admc", TS_SEED, model=heavy, excitation_seed=seed, mechanism="plant")
    c.calibrate(heavy, light)
    nz = np.random.default_rng(seed + 10).normal(0.0, noise_m, n) if noise_m else None
    run_loop(c, heavy, np.full(n, 2.0), TS_SEED, 2.0, noise=nz)
    k = np.asarray(c.k_trace)[c._warmup:]
    inside = np.mean((k > c.config.k_min) & (k < c.config.k_max))
    assert inside >= 0.95, inside


def test_perturbation_signal_is_applied_and_reproducible():
    from logtool.replay.loop import run_loop

    heavy, _ = _seed_pair()
    outs = []
    for exc in (0.0, 0.02, 0.02):
        c = make_controller("admc", TS_SEED, model=heavy, excitation_m=exc)
        outs.append(run_loop(c, heavy, np.full(600, 2.0), TS_SEED, 2.0).command_m)
    assert np.all(outs[0] == 2.0)  # no noise, no perturbation: the command holds the reference
    # Figure 3.4's white perturbation, 0.02 m standard deviation (seeded: the same twice)
    assert np.std(np.diff(outs[1])) > 0.02
    np.testing.assert_array_equal(outs[1], outs[2])


@pytest.mark.parametrize("noise_m", [0.02, 0.05])
def test_full_update_holds_in_noise(noise_m):
    """Full update (step response from the RLS model) under measurement noise.

    Seed ARX221 at 0.01 s, the 0.4-kg input step (1.43 m) at 10 s.  Before the
    guards (RLS constant for the unmeasured step, plausibility of the RLS step
    response over the model and over the horizon, free response rebuilt), this ran
    to E_M 3.4 m and stuck at the command bound, 0.57 m off (0.05 m noise).
    Measured now: E_M 0.658 / 0.660 m, mean offset over the last 2 s <= 0.002 m; in this noise no
    RLS model passes the plausibility gates, so the full mode runs as the supervisor mode with k = 1.
    """
    from logtool.replay.loop import run_loop

    n = 3001
    d = np.r_[np.zeros(1000), np.full(n - 1000, 1.426)]
    noise = np.random.default_rng(0).normal(0.0, noise_m, n)
    res = {}
    for mode in ("full", "supervisor"):
        c = make_controller("admc", TS_SEED, model=dataclasses.replace(SEED_PLANT, ts_s=TS_SEED), mode=mode)
        res[mode] = run_loop(c, c.model, np.full(n, 2.0), TS_SEED, 2.0, disturbance_m=d, noise=noise)
    e = res["full"].output_m - 2.0
    assert np.max(np.abs(e[1000:])) == pytest.approx(np.max(np.abs(res["supervisor"].output_m[1000:] - 2.0)), abs=0.05)
    assert abs(np.mean(e[-200:])) < 0.01, np.mean(e[-200:])


def test_measured_disturbance_is_not_fed_twice():
    """With the release fed forward as a measured disturbance (eq. 3.87), the supervisor's k stays 0."""
    heavy, light = _seed_pair()
    free = make_controller("admc", TS_SEED, model=heavy)
    fed = make_controller("admc", TS_SEED, model=heavy, disturbance_step=heavy.step_response(60)[1:])
    for c in (free, fed):
        c.calibrate(heavy, light, 0.481)
        c.reset(2.0, 2.0)
        c.a1_ref = -1.8
        c._supervise(-1.75)  # a1 0.05 above the reference: beyond the 0.01 dead band
    assert free.k == pytest.approx(free.k_gain * (0.05 - 0.01), rel=1e-9) and free.k_gain == pytest.approx(12.8, abs=0.05)
    assert fed.k == 0.0


def test_disturbance_model_is_the_flights_release_response(tmp_path):
    """A model file with the flight's release response: that response (per unit, k = 1 for the flight's own
    release) is the disturbance model k scales, and the map is calibrated on the before/after models.

    Measured, not asserted as a virtue: on this 0.04-s plant the RLS has not converged by the end of the
    8-s warm-up (a1 -0.27 at 9.9 s), so a1_ref is wrong and k goes to its bound -2 after the release
    (E_M 0.049 m against DMC's 0.053 m); with a 30-s warm-up k stays 0 (a1 still settling)."""
    from logtool._jsonio import write_json
    from logtool.replay.run import replay
    from logtool.replay.scenarios import ReplayConfig
    from logtool.workflows.models import load_replay_models

    before = ArxModel(2, 2, 1, a=(-1.9, 0.9025), b=(0.0012, 0.0012), ts_s=0.04)
    after = ArxModel(2, 2, 1, a=(-1.87, 0.8745), b=(0.0015, 0.0015), ts_s=0.04)
    dist = ArxModel(2, 3, 1, a=(-1.86, 0.865), b=(0.012, -0.012, 0.0), ts_s=0.04)
    doc = {"arx": before.to_dict(), "before_release": dict(before.to_dict(), validation_fit_percent=95.0),
           "after_release": dict(after.to_dict(), validation_fit_percent=96.0),
           "release_disturbance": {"model": dist.to_dict(), "fit_percent": 95.0, "peak_m": 0.3, "peak_t_s": 1.5,
                                   "t_release_s": 40.0, "plant_model": "before_release"}}
    write_json(tmp_path / "m.json", doc, "logtool.model", 1)
    recs, traces = replay(load_replay_models(tmp_path / "m.json"), ["admc"], "dropoff", None,
                          rcfg=ReplayConfig(noise_m=0.0, altitude_m=2.0, trace_points=100_000, post_s=40.0))
    assert "disturbance mechanism, supervisor calibrated on the before/after models: a1 -1.9000 -> -1.8700, " \
           "k_after +1.000" in recs[0]["note"]
    k = np.asarray(traces[0]["k"])
    assert recs[0]["stable"] and np.all(np.isfinite(k)) and np.all(np.abs(k) <= 2.0)  # |k| <= max_correction_m
