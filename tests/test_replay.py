"""The replay loop (docs/replay.md), scenarios, load mapping, divergence and the seed's drop-off."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from logtool._jsonio import write_json
from logtool.control.registry import make_controller
from logtool.errors import ConfigError, LogFormatError, SchemaError
from logtool.replay import ReplayConfig, ReplayModels, load_replay_models, replay, run_loop
from logtool.replay.loop import SwitchedArxPlant, equilibrium_input
from logtool.replay.scenarios import plan, release_disturbance_m
from logtool.sysid import SEED_PLANT, ArxModel

# The seed's plant (eq. 2.54-2.55) at 0.1 s, the largest sampling time of section 4.1.5.
PLANT = dataclasses.replace(SEED_PLANT, ts_s=0.1)
ALL = ["pid", "mrac", "dmc", "admc", "admc-smooth"]


def test_plant_follows_arx_simulation_and_switches():
    m = ArxModel(2, 2, 1, a=(-1.5, 0.6), b=(0.05, 0.05), ts_s=0.1, offset=0.2)
    y0 = 3.0
    u0 = equilibrium_input(m, y0)
    assert m.equilibrium(u0) == pytest.approx(y0)
    rng = np.random.default_rng(3)
    u = u0 + rng.normal(size=60)
    p = SwitchedArxPlant(m, y0, u0)
    out = []
    for uk in u:
        out.append(p.output())
        p.push(uk)
    # ArxModel.simulate from rest at the equilibrium of its first input (u0, giving y0).
    ref = m.simulate(np.concatenate(([u0], u)))[1:]
    np.testing.assert_allclose(out, ref, atol=1e-9, err_msg="replay plant must equal ArxModel.simulate")
    m2 = dataclasses.replace(m, a=(-1.4, 0.5))
    p.switch(m2)
    assert p.model is m2 and len(p.y_hist) >= 2


def test_same_noise_for_every_controller():
    n = 200
    noise = np.random.default_rng(0).normal(0, 0.05, n)
    r = np.full(n, 2.0)
    outs = []
    for name in ("pid", "dmc"):
        res = run_loop(make_controller(name, 0.1, model=PLANT), PLANT, r, 0.1, 2.0, noise=noise)
        np.testing.assert_allclose(res.measured_m - res.output_m, noise, atol=1e-12)
        outs.append(res.output_m)
    assert not np.allclose(outs[0], outs[1])  # different controllers, different responses


def test_load_mapping_and_scenarios():
    cfg = ReplayConfig()
    # d = m_L g / (M K): 0.4 kg, M = 0.55 kg, K = 1.0 * 5.0 s^-2 (ArduCopter's PSC_POSZ_P, PSC_VELZ_P)
    assert release_disturbance_m(0.4, cfg) == pytest.approx(0.4 * 9.80665 / (0.55 * 5.0))
    sp = plan("dropoff", 0.1, 2.0, 0.4, cfg, switch_models=False)
    k = int(round(cfg.pre_s / 0.1))
    assert sp.disturbance_m[k - 1] == 0.0 and sp.disturbance_m[k] > 0.0 and sp.release_t_s == pytest.approx(10.0)
    pp = plan("pick-and-place", 0.1, 2.0, 0.4, cfg, switch_models=False)
    assert pp.disturbance_m[k] < 0.0 and pp.disturbance_m[-1] == 0.0
    sw = plan("dropoff", 0.1, 2.0, 0.4, cfg, switch_models=True)
    assert sw.start_plant == "before" and sw.switches == [(k, "after")] and not sw.disturbance_m.any()
    st = plan("step", 0.1, 2.0, 0.0, cfg, False)
    assert st.reference_m[k] - st.reference_m[k - 1] == pytest.approx(1.0)
    rp = plan("ramp", 0.1, 2.0, 0.0, cfg, False)
    assert rp.reference_m.max() == pytest.approx(2.0 + 0.2 * 10.0)
    sn = plan("sine", 0.1, 2.0, 0.0, cfg, False)
    assert sn.reference_m.max() == pytest.approx(2.5, abs=1e-3)
    with pytest.raises(ConfigError, match="scenario"):
        plan("hover", 0.1, 2.0, 0.0, cfg, False)


def test_seed_dropoff_ordering_as_measured():
    """Drop-off on the seed's plant (eq. 2.54-2.55, 0.4 kg as an input step).

    The seed (section 4.1.4, Figure 4.17) reports max error ADMC < MRAC < PID and
    compensation time ADMC <= MRAC < PID.  In logtool's architecture (every
    controller in the outer loop of a DC-gain-1 inner loop, docs/replay.md) this
    is NOT reproduced: measured (seed 0, noise 0.02 m), E_M PID 0.23, MRAC 0.23,
    DMC 0.66, ADMC 0.67, ADMC-smooth 0.83 m; T_C PID 1.5, MRAC 1.5, DMC 5.4,
    ADMC 3.6, ADMC-smooth 10.4 s.  The PID of Table 2.1 (kP 8.15) acts hard on
    the altitude error while DMC with r = 0.5 against G'G ~ 0.01 moves gently.
    The test asserts what is measured.
    """
    models = ReplayModels("seed", None, PLANT)
    recs, traces = replay(models, ALL, "dropoff", 0.4, rcfg=ReplayConfig(noise_m=0.02, altitude_m=2.0))
    by = {r["controller"]: r for r in recs}
    assert all(r["stable"] for r in recs)
    em = {k: v["max_error_m"] for k, v in by.items()}
    tc = {k: v["compensation_time_s"] for k, v in by.items()}
    seed_em = em["admc"] < em["mrac"] < em["pid"]
    seed_tc = tc["admc"] <= tc["mrac"] < tc["pid"]
    assert not seed_em and not seed_tc, (em, tc)
    assert em["pid"] < em["admc"] and tc["pid"] < tc["admc"]
    assert tc["admc"] <= tc["dmc"]  # the supervisor does help DMC here
    for r in recs:  # every controller removes the offset (integral action / y - f(k|k))
        assert r["steady_state_error_m"] < 0.05, r
    assert len(traces) == len(ALL) and len(traces[0]["t_s"]) <= ReplayConfig().trace_points


def test_plant_switch_from_model_file(tmp_path):
    after = dataclasses.replace(PLANT, a=(-1.75, 0.77))
    path = tmp_path / "m.json"
    rng = np.random.default_rng(1)
    ys = np.full(100, 3.0)
    write_json(path, {"arx": PLANT.to_dict(), "before_release": PLANT.to_dict(), "after_release": after.to_dict(),
                      "validation_data": {"t_s": list(range(100)), "y_measured": (ys + rng.normal(0, 0.05, 100)).tolist(),
                                          "y_simulated": ys.tolist()}}, "logtool.model", 1)
    models = load_replay_models(path)
    assert models.can_switch
    # Noise from first differences of the validation residual: close to the 0.05 m drawn.
    assert models.noise_m == pytest.approx(0.05, rel=0.25)
    assert models.altitude_m == pytest.approx(3.0, abs=0.05)
    recs, _ = replay(models, ["pid", "admc"], "dropoff", None)
    assert all("switch" in r["note"] for r in recs)
    assert all(r["load_kg"] is None for r in recs)


def test_divergence_is_reported_and_batch_goes_on():
    models = ReplayModels("seed", None, PLANT)
    recs, _ = replay(models, ["pid", "dmc"], "step", 0.0, params={"pid": {"kp": 400.0, "max_correction_m": 1e6}},
                     rcfg=ReplayConfig(noise_m=0.0, altitude_m=2.0))
    pid, dmc = recs
    assert not pid["stable"] and pid["diverged_at_s"] is not None and pid["max_error_m"] is None
    assert "diverged" in pid["note"]
    assert dmc["stable"] and dmc["max_error_m"] is not None


def test_model_file_errors(tmp_path):
    with pytest.raises(LogFormatError):
        load_replay_models(tmp_path / "missing.json")
    p = tmp_path / "v2.json"
    write_json(p, {"arx": PLANT.to_dict()}, "logtool.model", 2)
    with pytest.raises(SchemaError, match="version"):
        load_replay_models(p)
    q = tmp_path / "other.json"
    write_json(q, {"records": []}, "logtool.results", 1)
    with pytest.raises(SchemaError):
        load_replay_models(q)


def test_plants_are_retrimmed_to_the_operating_point():
    from logtool.replay.run import trimmed_plants

    before = ArxModel(2, 2, 1, a=(-1.5, 0.6), b=(0.05, 0.05), ts_s=0.1, offset=0.3)
    after = ArxModel(2, 2, 1, a=(-1.4, 0.5), b=(0.05, 0.04), ts_s=0.1, offset=0.5)
    m = ReplayModels("x", None, before, before, after)
    p = trimmed_plants(m, 2.0)
    # u = r = 2.0 holds 2.0 m on the retrimmed plants; gains and dynamics unchanged.
    assert p["nominal"].equilibrium(2.0) == pytest.approx(2.0)
    assert p["before"].equilibrium(2.0) == pytest.approx(2.0)
    assert p["before"].a == before.a and p["before"].dc_gain == pytest.approx(before.dc_gain)
    # The after model keeps the flight's change across the release at the same command.
    jump_flight = after.equilibrium(2.0) - before.equilibrium(2.0)
    assert p["after"].equilibrium(2.0) - 2.0 == pytest.approx(jump_flight)


def test_measured_disturbance_feedforward_reduces_dmc_error():
    models = ReplayModels("seed", None, PLANT)
    base = ReplayConfig(noise_m=0.0, altitude_m=2.0)
    plain, _ = replay(models, ["dmc", "admc"], "dropoff", 0.4, rcfg=base)
    ff, _ = replay(models, ["dmc", "admc"], "dropoff", 0.4,
                   rcfg=dataclasses.replace(base, measured_disturbance=True))
    for p, f in zip(plain, ff):
        assert "eq. 3.87" in f["note"]
        # measured: DMC 0.65 -> 0.44 m (r = 0.5 still weighs the compensating move)
        assert f["max_error_m"] < 0.8 * p["max_error_m"], (p["max_error_m"], f["max_error_m"])
