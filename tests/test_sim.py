"""Simulator: vehicle physics, pilot, inner loop, truth model, flight configuration."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from logtool.errors import ConfigError
from logtool.sim import FlightConfig, simulate, truth_model
from logtool.sim.pilot import climb_rate_from_stick
from logtool.sim.vehicle import Vehicle, VehicleParams
from logtool.sim.write import build_log

PID = {"kp": 0.5, "ki": 0.25, "kd": 0.0}


@pytest.fixture(scope="module")
def flight04():
    return simulate(FlightConfig(load_kg=0.4, seed=7, controller_params=PID))


def test_unloaded_vehicle_hovers_at_1500us():
    # section 4.5.1: about 1500 us holds the unloaded vehicle; thrust eq. 2.20 with Appendix B values
    p = VehicleParams()
    v = Vehicle(p, load_kg=0.0)
    v.omega = p.omega_max * 0.5
    v.on_ground = False
    v.h = 2.0
    for _ in range(400):
        v.step(0.0025, 1500.0)
    assert v.thrust_n == pytest.approx(p.mass_kg * p.g_m_s2, rel=1e-9)
    assert abs(v.v) < 1e-9 and v.h == pytest.approx(2.0, abs=1e-9)
    assert p.hover_pwm(0.0) == pytest.approx(1500.0)
    assert 1600.0 < p.hover_pwm(0.4) < 1700.0  # sqrt(0.95 / 0.55) * 500 + 1000 = 1657 us


def test_pwm_saturates_and_motor_lag_is_first_order():
    p = VehicleParams()
    a = Vehicle(p, 0.0)
    b = Vehicle(p, 0.0)
    for _ in range(2000):
        a.step(0.0025, 2000.0)
        b.step(0.0025, 2600.0)
    assert a.omega == pytest.approx(b.omega) == pytest.approx(p.omega_max, rel=1e-9)
    c = Vehicle(p, 0.0)
    n = int(round(p.motor_tau_s / 0.0025))
    for _ in range(n):
        c.step(0.0025, 2000.0)
    # after one time constant a first-order lag has covered 1 - 1/e of the step
    assert c.omega / p.omega_max == pytest.approx(1 - math.exp(-1), rel=1e-9)


def test_ground_carries_the_vehicle_until_thrust_exceeds_weight():
    p = VehicleParams()
    v = Vehicle(p, load_kg=0.4)
    for _ in range(800):
        v.step(0.0025, 1600.0)  # below the loaded hover PWM (1657 us)
    assert v.h == 0.0 and v.v == 0.0 and v.on_ground
    for _ in range(800):
        v.step(0.0025, 1750.0)
    assert v.h > 0.1 and not v.on_ground


def test_alt_hold_stick_dead_zone():
    # ArduCopter get_pilot_desired_climb_rate with THR_DZ = 100: mid +/- 100 us holds
    assert climb_rate_from_stick(1500, 2.5, 1.5) == 0.0
    assert climb_rate_from_stick(1599, 2.5, 1.5) == 0.0
    assert climb_rate_from_stick(2000, 2.5, 1.5) == pytest.approx(2.5)
    assert climb_rate_from_stick(1000, 2.5, 1.5) == pytest.approx(-1.5)
    assert climb_rate_from_stick(1800, 2.5, 1.5) == pytest.approx(2.5 * 200 / 400)


def test_truth_model_has_unit_dc_gain_and_is_stable():
    for load in (0.3, 0.4):
        for loaded in (True, False):
            m = truth_model(FlightConfig(load_kg=load), loaded=loaded)
            assert m.nk == 1 and m.ts_s == pytest.approx(0.04)
            assert m.dc_gain == pytest.approx(1.0, abs=1e-6), f"load {load}, loaded {loaded}"
            assert m.is_stable
            assert 0.5 < m.dominant_time_constant_s < 5.0


def test_flight_sequence_and_release(flight04):
    s = flight04.summary
    assert s["armed_t_s"] < s["takeoff_t_s"] < s["liftoff_t_s"] < s["hover_t_s"] < s["release_t_s"]
    assert s["release_t_s"] == pytest.approx(40.0, abs=0.0025)
    assert s["release_t_s"] < s["touchdown_t_s"] < s["disarmed_t_s"] < 100.0
    # the default timeline: >= 25 s of hover after the release before the landing starts,
    # with the pilot's nudges there too (what the after-release model is identified from)
    cfg = flight04.config
    assert cfg.land_t_s - s["release_t_s"] >= 25.0
    after = [n for n in s["nudges"] if s["release_t_s"] + 10.0 < n["t_s"] < cfg.land_t_s]
    assert len(after) >= 6, f"nudges after the release: {after}"
    ev = [r[1] for r in flight04.rows["EV"]]
    assert ev == [10, 28, 47, 18, 11], f"events {ev}"
    # the vehicle rises when the load leaves, then the controllers bring it back
    assert 0.1 < s["rise_m"] < 1.5, f"rise {s['rise_m']}"
    assert abs(s["altitude_after_release_m"] - s["altitude_before_release_m"]) < 0.15
    assert s["settle_time_s"] is not None and s["settle_time_s"] < 10.0
    # the hover-throttle estimate learns the lighter vehicle after the release
    t = flight04.t_s("CTUN")
    thh = flight04.column("CTUN", "ThH")
    p = flight04.config.vehicle
    before = thh[np.searchsorted(t, 39.9)]
    after = thh[np.searchsorted(t, 60.0)]
    assert before == pytest.approx(p.hover_throttle(0.4), abs=0.03)
    assert after < before - 0.08
    # the servo output drops from grab to release at the release
    c9 = flight04.column("RCOU", "C9")
    tr = flight04.t_s("RCOU")
    assert set(c9[tr < 40.0]) == {1900.0} and set(c9[tr > 40.1]) == {1100.0}


def test_command_to_altitude_identifies_as_the_truth_model(flight04):
    """ARX221 (+ output-error refinement) on CTUN.DAlt -> CTUN.Alt recovers the sidecar's model.

    Tolerances (the sysid acceptance): DC gain and dominant time constant within 10 %,
    validation fit on the last third at least 80 %.
    """
    from logtool.sysid.arx import fit_arx, refine_output_error
    from logtool.sysid.validation import fit_percent

    f = flight04
    t, u, y = f.t_s("CTUN"), f.column("CTUN", "DAlt"), f.column("CTUN", "Alt")
    keep = (t > f.summary["hover_t_s"] + 1.0) & (t < f.config.release_t_s)
    u, y = u[keep], y[keep]
    k = 2 * len(u) // 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = refine_output_error(fit_arx(u[:k], y[:k], ts_s=0.04).model, u[:k], y[:k]).model
    truth = truth_model(f.config)
    assert m.dc_gain == pytest.approx(truth.dc_gain, rel=0.10), f"DC gain {m.dc_gain} vs {truth.dc_gain}"
    assert m.dominant_time_constant_s == pytest.approx(truth.dominant_time_constant_s, rel=0.10), (
        f"tau {m.dominant_time_constant_s} vs {truth.dominant_time_constant_s}")
    y_sim = m.simulate(u[k:], y0=y[k:k + 2])
    assert fit_percent(y[k:], y_sim) >= 80.0


def test_same_seed_same_bytes_other_seed_other_bytes():
    cfg = FlightConfig(load_kg=0.3, seed=4, duration_s=60.0, release_t_s=30.0, controller_params=PID)
    a = build_log(simulate(cfg)).getvalue()
    b = build_log(simulate(cfg)).getvalue()
    c = build_log(simulate(cfg.replace(seed=5))).getvalue()
    assert a == b
    assert a != c


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"load_kg": -0.1}, "load_kg"),
        ({"load_kg": 2.0}, "too heavy"),
        ({"release_t_s": 90.0}, "after the landing"),
        ({"release_t_s": 110.0}, "after the end of the flight"),
        ({"release_t_s": 8.0}, "before the vehicle has settled"),
        ({"duration_s": 20.0}, "duration_s"),
        ({"duration_s": 3601.0}, "at most 3600 s"),
        ({"seed": -1}, "seed"),
        ({"hover_alt_m": 5.5}, "rangefinder"),
        ({"ctun_hz": 0.0}, "ctun_hz"),
        ({"rc_hz": float("nan")}, "rc_hz"),
        ({"gust_tc_s": 0.0}, "gust_tc_s"),
    ],
)
def test_bad_configurations_are_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        FlightConfig(**kw)


def test_integration_step_is_the_inner_loop_s_period():
    # the acceleration filter (PSC_ACCZ_FLTE, inner.py) is discretised at inner.loop_hz:
    # a step of another length would filter at another cutoff than the log's parameter says
    from logtool.sim.inner import InnerLoopParams

    with pytest.raises(ConfigError, match="loop_hz"):
        FlightConfig(dt_s=0.005)
    FlightConfig(dt_s=0.005, inner=InnerLoopParams(loop_hz=200.0))


def test_zero_motor_lag_down_is_refused():
    with pytest.raises(ConfigError, match="motor_tau_down_s"):
        VehicleParams(motor_tau_down_s=0.0)


def test_config_round_trips_through_dict():
    cfg = FlightConfig(load_kg=0.3, seed=9, controller_params=PID)
    assert FlightConfig.from_dict(cfg.to_dict()) == cfg


def test_simulated_flight_round_trips_through_dict(flight04):
    from logtool.sim import SimulatedFlight

    back = SimulatedFlight.from_dict(flight04.to_dict())
    assert back.config == flight04.config
    assert build_log(back).getvalue() == build_log(flight04).getvalue()


def test_pilot_finds_the_active_nudge_as_a_scan_would():
    from logtool.sim.pilot import Nudge, Pilot, plan_nudges

    def scan(nudges, t):
        return next((n for n in nudges if n.t_s <= t < n.t_s + n.duration_s), None)

    rng = np.random.default_rng(3)
    planned = plan_nudges(rng, 10.0, 200.0, 2.5, 1.5)
    overlapping = [Nudge(5.0, 2.0, 220.0), Nudge(6.0, 0.5, -220.0), Nudge(1.0, 1.0, 220.0)]
    for nudges in (planned, overlapping, []):
        pilot = Pilot(5.0, 3.0, 300.0, nudges)
        for t in np.concatenate([np.arange(0.0, 210.0, 0.0025), [n.t_s for n in nudges],
                                 [n.t_s + n.duration_s for n in nudges]]):
            assert pilot._active_nudge(float(t)) is scan(nudges, float(t)), t


def test_rangefinder_noise_of_the_config_is_the_flight_s():
    # logtool simulate --rfnd-noise sets FlightConfig.rfnd_noise_m; the rangefinder must use it
    # (sensors.py: noise rfnd_noise_m * (1 + d / 3 m)), and nothing else may change.
    cfg = FlightConfig(duration_s=40.0, release_t_s=20.0, seed=2, controller_params=PID)
    quiet = simulate(cfg.replace(rfnd_noise_m=0.0))
    noisy = simulate(cfg.replace(rfnd_noise_m=0.2))
    d_quiet, d_noisy = quiet.column("RFND", "Dist"), noisy.column("RFND", "Dist")
    hover = (quiet.t_s("RFND") > 12.0) & (quiet.t_s("RFND") < 19.0)
    # hover at ~3.1 m: the noisy one scatters by 0.2 * (1 + 3.1 / 3) ~ 0.4 m around the quiet one
    spread = np.std(d_noisy[hover] - d_quiet[hover])
    assert 0.25 < spread < 0.6, spread
    np.testing.assert_array_equal(quiet.column("CTUN", "Alt"), noisy.column("CTUN", "Alt"),
                                  err_msg="the rangefinder's noise must not change the flight")
