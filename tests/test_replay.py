"""The replay loop (docs/replay.md), scenarios, load mapping, divergence and the seed's drop-off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from logtool._jsonio import write_json
from logtool.control.registry import make_controller
from logtool.errors import ConfigError, LogFormatError, SchemaError
from logtool.replay import ReplayConfig, ReplayModels, replay, run_loop
from logtool.workflows.models import load_replay_models
from logtool.replay.loop import equilibrium_input, replay_plant
from logtool.replay.scenarios import plan, release_disturbance_m
from logtool.sysid import SEED_PLANT, ArxModel

# The seed's ARX221 coefficients (eq. 2.54-2.55) relabelled at 0.1 s: a slow test plant for the
# loop's mechanics, NOT the seed's vehicle (that is logtool.replay.plants.seed_plant, at 0.01 s).
PLANT = dataclasses.replace(SEED_PLANT, ts_s=0.1)
ALL = ["pid", "mrac", "dmc", "admc", "admc-smooth"]
# input steps on PLANT sized with K = 5 s^-2 (1.43 m at 0.4 kg), inside the +/-2 m command range; the
# simulator's 1.6 s^-2 (4.46 m) would leave every controller saturated (tests/test_load_scenarios.py)
K5 = {"inner_stiffness_s2": 5.0}


def test_plant_follows_arx_simulation_and_switches():
    m = ArxModel(2, 2, 1, a=(-1.5, 0.6), b=(0.05, 0.05), ts_s=0.1, offset=0.2)
    y0 = 3.0
    u0 = equilibrium_input(m, y0)
    assert m.equilibrium(u0) == pytest.approx(y0)
    rng = np.random.default_rng(3)
    u = u0 + rng.normal(size=60)
    p = replay_plant(m, y0, u0)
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
    # d = m_L g / (M K): 0.4 kg, M = 0.55 kg, K = 0.4 * 4.0 s^-2 (the bundled simulator's PSC_POSZ_P,
    # PSC_VELZ_P; ArduCopter's defaults 1.0 * 5.0 are not the simulator's)
    assert release_disturbance_m(0.4, cfg) == pytest.approx(0.4 * 9.80665 / (0.55 * 1.6))
    assert release_disturbance_m(0.4, ReplayConfig(inner_stiffness_s2=5.0)) == pytest.approx(0.4 * 9.80665 / (0.55 * 5.0))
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


def test_dropoff_on_the_slow_test_plant_as_measured():
    """Drop-off on PLANT (0.4 kg as an input step), every controller stable and offset-free.

    The comparison PID is tuned for the plant (SIMC on its two-point FOPTD), and its record says
    so; the seed's orderings are checked by ``logtool reproduce`` on the seed's own plants.
    """
    models = ReplayModels("seed", None, PLANT)
    recs, traces = replay(models, ALL, "dropoff", 0.4, rcfg=ReplayConfig(noise_m=0.02, altitude_m=2.0, **K5))
    by = {r["controller"]: r for r in recs}
    assert all(r["stable"] for r in recs)
    assert "SIMC" in by["pid"]["gains"] and by["pid"]["kd"] == 0.0
    assert by["mrac"]["kp"] == by["pid"]["kp"]  # MRAC adapts the same tuned PID
    for r in recs:  # the offset is removed (integral action / y - f(k|k)); the smoothed ADMC's 8-point
        # model of this slow plant leaves 0.42 m (its own tests cover it)
        if r["controller"] != "admc-smooth":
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
    p = tmp_path / "v4.json"  # a version this logtool does not know (it reads 3 and migrates 1 and 2)
    write_json(p, {"arx": PLANT.to_dict()}, "logtool.model", 4)
    with pytest.raises(SchemaError, match="version 4"):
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
    base = ReplayConfig(noise_m=0.0, altitude_m=2.0, **K5)
    plain, _ = replay(models, ["dmc", "admc"], "dropoff", 0.4, rcfg=base)
    ff, _ = replay(models, ["dmc", "admc"], "dropoff", 0.4,
                   rcfg=dataclasses.replace(base, measured_disturbance=True))
    for p, f in zip(plain, ff):
        assert "eq. 3.87" in f["note"]
        # measured: DMC 0.65 -> 0.44 m (r = 0.5 still weighs the compensating move)
        assert f["max_error_m"] < 0.8 * p["max_error_m"], (p["max_error_m"], f["max_error_m"])


class _Hold:
    """A 'controller' that commands the reference: the open loop, to see the plant alone."""

    name = "hold"
    ts_s = 0.04

    def reset(self, r, y):
        pass

    def step(self, r, y, disturbance=None):
        return r


# A release response: rise to ~0.3 m at ~1.5 s, back in ~4 s (as the sample flights show)
DIST = ArxModel(2, 3, 1, a=(-1.86, 0.865), b=(0.012, -0.012, 0.0), ts_s=0.04)


def _release_file(tmp_path, after_fit=96.0, with_dist=True, preferred="arx"):
    before = ArxModel(2, 2, 1, a=(-1.9, 0.9025), b=(0.0012, 0.0012), ts_s=0.04)
    after = ArxModel(2, 2, 1, a=(-1.89, 0.893), b=(0.0015, 0.0015), ts_s=0.04)
    refined = dataclasses.replace(before, a=(-1.8, 0.8125), b=(0.006, 0.0065))
    doc = {"arx": before.to_dict(), "refined": refined.to_dict(), "preferred": preferred,
           "before_release": dict(before.to_dict(), validation_fit_percent=95.0, validates=True),
           "after_release": dict(after.to_dict(), validation_fit_percent=after_fit, validates=after_fit >= 70)}
    if with_dist:
        doc["release_disturbance"] = {"model": DIST.to_dict(), "fit_percent": 95.0, "peak_m": 0.3,
                                      "peak_t_s": 1.5, "t_release_s": 40.0, "plant_model": "before_release"}
    p = tmp_path / f"rel_{after_fit}_{with_dist}_{preferred}.json"
    write_json(p, doc, "logtool.model", 1)
    return p, before, after, refined


def test_release_response_is_added_at_the_output(tmp_path):
    """y = G u + d(t - t_release): in open loop (u = r) the altitude above the reference is d
    exactly (both plants retrimmed to the same equilibrium, so the switch adds nothing)."""
    from logtool.replay.run import trimmed_plants

    path, before, after, _ = _release_file(tmp_path)
    models = load_replay_models(path)
    assert models.has_release_response and models.can_switch and models.after_ok is True
    cfg = ReplayConfig(noise_m=0.0, altitude_m=3.0)
    sp = plan("dropoff", 0.04, 3.0, 0.4, cfg, True, release_response=models.release_response)
    assert sp.load_mode == "release-response" and sp.switches == [(250, "after")] and not sp.disturbance_m.any()
    plants = trimmed_plants(models, 3.0, keep_jump=False)
    res = run_loop(_Hold(), plants["before"], sp.reference_m, 0.04, 3.0,
                   switches=[(k, plants[n]) for k, n in sp.switches], output_disturbance_m=sp.output_disturbance_m)
    d = DIST.step_response(sp.reference_m.size - 250)
    np.testing.assert_allclose(res.output_m[250:] - 3.0, d, atol=1e-9, err_msg="open-loop output must be d")
    np.testing.assert_allclose(res.output_m[:250], 3.0, atol=1e-9)
    # pick-and-place: the pick is the mirror image, the placing the release
    pp = plan("pick-and-place", 0.04, 3.0, 0.4, cfg, True, release_response=models.release_response)
    assert pp.output_disturbance_m[250 + 40] == pytest.approx(-d[40])
    assert pp.start_plant == "after" and [n for _, n in pp.switches] == ["before", "after"]


def test_release_replay_records_and_the_switch_rule(tmp_path):
    path, *_ = _release_file(tmp_path)
    recs, _ = replay(load_replay_models(path), ["pid", "dmc"], "dropoff", 0.3)
    for r in recs:
        assert r["load_mode"] == "release-response" and r["plant_switched"] is True
        assert "release disturbance response" in r["note"] and "switched to the after-release model" in r["note"]
        assert r["max_error_m"] > 0.02  # the load shows in the replay
    # an after-release model that does not validate is not used, and the note says why
    bad, *_ = _release_file(tmp_path, after_fit=55.0)
    m = load_replay_models(bad)
    assert m.after_ok is False
    recs, _ = replay(m, ["pid"], "dropoff", 0.3)
    assert recs[0]["plant_switched"] is False
    assert "NOT used" in recs[0]["note"] and "55.0%" in recs[0]["note"] and "< 70%" in recs[0]["note"]
    # asked for the mass-sized input step: no release response, no switch
    recs, _ = replay(load_replay_models(path), ["pid"], "dropoff", 0.3, rcfg=ReplayConfig(disturbance="mass"))
    assert recs[0]["load_mode"] == "input-step" and "input step" in recs[0]["note"]
    assert not recs[0]["plant_switched"]
    # "release" without any release in the file is refused
    with pytest.raises(ConfigError, match="release"):
        replay(ReplayModels("seed", None, PLANT), ["pid"], "dropoff", 0.3, rcfg=ReplayConfig(disturbance="release"))
    with pytest.raises(ConfigError, match="disturbance"):
        ReplayConfig.from_dict({"disturbance": "wind"})


def test_replay_uses_the_preferred_model(tmp_path):
    path, before, _, refined = _release_file(tmp_path, preferred="arx")
    assert load_replay_models(path).nominal == before  # refined present but not preferred
    path2, _, _, refined = _release_file(tmp_path, preferred="refined")
    assert load_replay_models(path2).nominal == refined


# ---------------------------------------------------------------- horizons: seed or the model's tuning rule
def _horizons(recs):
    return {r["controller"]: (r["p"], r["c"], r["n_model"], r["horizons"]) for r in recs}


def test_horizons_seed_and_model_on_the_seed_plant():
    """``seed``: section 3.2.10 (p 5, c 5) and Table 4.2 (p 4, c 2, 8 points); ``model``: eq. 3.106
    on the plant's own FOPTD, the full step response, the smoothed ADMC keeping c = 2."""
    from logtool.control.dmc import step_coefficients
    from logtool.sysid.foptd import dmc_tuning, foptd_from_arx

    models = ReplayModels("seed", None, PLANT)
    rcfg = ReplayConfig(noise_m=0.02, altitude_m=2.0, **K5)
    n_full = step_coefficients(PLANT, None, 1).size
    recs, _ = replay(models, ALL, "dropoff", 0.4, rcfg=rcfg)
    h = _horizons(recs)
    assert h["pid"] == (None, None, None, "seed") and h["mrac"] == (None, None, None, "seed")
    assert h["dmc"] == (5, 5, n_full, "seed") and h["admc"] == (5, 5, n_full, "seed")
    assert h["admc-smooth"] == (4, 2, 8, "seed")
    fo = foptd_from_arx(PLANT)
    t = dmc_tuning(fo.K, fo.tau_s, fo.delay_s, PLANT.ts_s)
    # two-point FOPTD of the seed's ARX221 at 0.1 s: tau 1.51 s, delay 0.567 s -> k 7, p 5*15.1+7 = 82
    assert t.p == 82 and t.p < n_full
    recs, _ = replay(models, ALL, "dropoff", 0.4, rcfg=dataclasses.replace(rcfg, horizons="model"))
    h = _horizons(recs)
    assert h["dmc"] == (82, 5, n_full, "model") and h["admc"] == (82, 5, n_full, "model")
    assert h["admc-smooth"] == (82, 2, n_full, "model")
    assert all(r["stable"] for r in recs)
    assert "p 82 from eq. 3.103-3.106" in [r for r in recs if r["controller"] == "dmc"][0]["note"]
    with pytest.raises(ConfigError, match="horizons"):
        ReplayConfig.from_dict({"horizons": "long"})


def test_horizons_from_the_model_file_capped_and_explicit_config_wins():
    from logtool.control.dmc import step_coefficients
    from logtool.sysid.foptd import DmcTuning

    n_full = step_coefficients(PLANT, None, 1).size
    rcfg = ReplayConfig(noise_m=0.0, altitude_m=2.0, horizons="model")
    # the file's dmc_tuning is used when its sample time is the model's
    m = ReplayModels("f", None, PLANT, dmc_tuning=DmcTuning(p=20, c=5, k=2, ts_s=0.1))
    assert _horizons(replay(m, ["dmc"], "step", 0.0, rcfg=rcfg)[0])["dmc"] == (20, 5, n_full, "model")
    # ... and capped at the step response's length
    m = ReplayModels("f", None, PLANT, dmc_tuning=DmcTuning(p=5000, c=5, k=2, ts_s=0.1))
    recs, _ = replay(m, ["dmc"], "step", 0.0, rcfg=rcfg)
    assert _horizons(recs)["dmc"] == (n_full, 5, n_full, "model")
    assert f"capped at the {n_full}-point step response" in recs[0]["note"]
    # another sample time: the rule on the model's own FOPTD instead (p 82, see above)
    m = ReplayModels("f", None, PLANT, dmc_tuning=DmcTuning(p=20, c=5, k=2, ts_s=0.04))
    assert _horizons(replay(m, ["dmc"], "step", 0.0, rcfg=rcfg)[0])["dmc"][0] == 82
    # explicit --config values win over both; an explicit n_model caps the model's p
    params = {"dmc": {"p": 30}, "admc": {"c": 3, "n_model": 40}, "admc-smooth": {"p": 6}}
    recs, _ = replay(ReplayModels("seed", None, PLANT), ["dmc", "admc", "admc-smooth"], "step", 0.0,
                     params=params, rcfg=rcfg)
    h = _horizons(recs)
    assert h["dmc"] == (30, 5, n_full, "model")
    assert h["admc"] == (40, 3, 40, "model")
    assert h["admc-smooth"] == (6, 2, n_full, "model")
    recs, _ = replay(ReplayModels("seed", None, PLANT), ["dmc"], "step", 0.0, params={"dmc": {"p": 30}},
                     rcfg=dataclasses.replace(rcfg, horizons="seed"))
    assert _horizons(recs)["dmc"] == (30, 5, n_full, "seed")


def test_plant_of_high_order_follows_arx_simulation():
    # ARX(9, 12, 6): more past outputs (9) and inputs (6 + 12 - 1) than the plant's
    # initial history (8 / 16 samples) held; logtool identify --na 9 / --nb 12 --nk 6 makes such files.
    a = tuple(np.poly(np.full(9, 0.5))[1:])  # nine poles at z = 0.5: stable
    m = ArxModel(9, 12, 6, a=a, b=tuple(np.full(12, 0.5 ** 9 / 12)), ts_s=0.1, offset=0.1)  # DC gain 1
    y0 = 2.0
    u0 = equilibrium_input(m, y0)
    u = u0 + np.random.default_rng(4).normal(size=80)
    p = replay_plant(m, y0, u0)
    out = []
    for uk in u:
        out.append(p.output())
        p.push(uk)
    ref = m.simulate(np.concatenate(([u0], u)))[1:]
    np.testing.assert_allclose(out, ref, atol=1e-9, err_msg="high-order replay plant must equal ArxModel.simulate")
    recs, _ = replay(ReplayModels("high", None, m), ["pid", "dmc"], "step", 0.0,
                     rcfg=ReplayConfig(noise_m=0.0, altitude_m=y0))
    assert all(r["stable"] for r in recs), recs


def test_seed_horizon_replaced_when_it_sees_only_the_dead_time():
    """Eq. 3.107 at 0.01 s (delay 4.84 samples): the seed's p = 5 sees 1.1 % of the step response.

    DMC and ADMC warn and run eq. 3.106's horizon instead (p 78, Table 3.1); the
    smoothed ADMC's resampled 8-point model (every 21 samples) keeps p = 4.
    """
    from logtool.errors import NumericalWarning
    from logtool.replay.run import plant_models

    models = plant_models("seed-foptd")
    with pytest.warns(NumericalWarning, match=r"dmc: seed horizon replaced: p 5 \(0.05 s\) sees 1.1% of the step"):
        recs, _ = replay(models, ["dmc", "admc", "admc-smooth"], "dropoff", 0.4,
                         rcfg=ReplayConfig(noise_m=0.02, altitude_m=2.0, **K5))
    by = {r["controller"]: r for r in recs}
    assert (by["dmc"]["p"], by["admc"]["p"], by["admc-smooth"]["p"]) == (78, 78, 4)
    assert by["dmc"]["seed_horizon_replaced"] and not by["admc-smooth"]["seed_horizon_replaced"]
    assert "p 78 from eq. 3.103-3.106" in by["dmc"]["note"]
    for r in recs:  # none of them inert: each removes the 1.43-m input step
        assert r["stable"] and r["steady_state_error_m"] < 0.05, r
    # an explicit p inside the dead time is refused, not replaced
    with pytest.raises(ConfigError, match="does not reach past the model's delay"):
        replay(models, ["dmc"], "dropoff", 0.4, params={"dmc": {"p": 4, "c": 2}},
               rcfg=ReplayConfig(noise_m=0.02, altitude_m=2.0))


def test_admc_record_has_the_perturbation_and_the_calibrated_map():
    before = dataclasses.replace(SEED_PLANT, ts_s=0.01)
    after = ArxModel(2, 2, 1, a=(-1.76, 0.88 ** 2), b=(0.0, 1 - 1.76 + 0.88 ** 2), ts_s=0.01)
    models = ReplayModels("sw", None, before, before, after)
    recs, traces = replay(models, ["admc", "dmc"], "dropoff", None, params={"admc": {"mechanism": "plant"}},
                          rcfg=ReplayConfig(noise_m=0.0, altitude_m=2.0))
    admc = recs[0]
    assert admc["excitation_m"] == 0.02 and recs[1]["excitation_m"] is None
    from logtool.control.admc import calibrated_k_gain

    assert admc["k_gain"] == pytest.approx(calibrated_k_gain(before, after, 5)["k_gain"])
    assert "plant mechanism, supervisor calibrated on the before/after models: a1 -1.8000 -> -1.7600" in admc["note"]
    assert len(traces[0]["k"]) == len(traces[0]["t_s"]) and "k" not in traces[1]
