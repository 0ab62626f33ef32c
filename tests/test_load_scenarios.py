"""Named load scenarios (input step, output step, parameter change), their sizing, and run stability."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool._jsonio import read_json, write_json
from logtool.cli import app
from logtool.errors import ConfigError
from logtool.replay import ReplayConfig, replay
from logtool.workflows.models import load_replay_models
from logtool.replay.batch import table_rows
from logtool.replay.plants import parameter_change, seed_plant
from logtool.replay.run import plant_models
from logtool.replay.scenarios import SIM_MASS_KG, SIM_STIFFNESS_S2, LoadSizing, plan
from logtool.replay.stability import assess
from logtool.sim.inner import InnerLoopParams
from logtool.sim.vehicle import VehicleParams
from logtool.sysid import ArxModel
from test_report import report_text

runner = CliRunner()
G = 9.80665
QUIET = ReplayConfig(noise_m=0.0, altitude_m=2.0)


def test_default_sizing_is_the_bundled_simulators():
    # one set of assumptions, consistent with the simulator: its vehicle mass and PSC_POSZ_P x PSC_VELZ_P
    assert SIM_MASS_KG == VehicleParams().mass_kg
    assert SIM_STIFFNESS_S2 == pytest.approx(InnerLoopParams().pos_p * InnerLoopParams().vel_p)
    assert SIM_STIFFNESS_S2 == pytest.approx(1.6)
    # the seed plants take the seed's vehicle: M 0.55 kg (Appendix B), K = kP / M (eq. 2.46, Table 2.1)
    z = plant_models("seed-arx").load_sizing()
    assert z.mass_kg == 0.55 and z.stiffness_s2 == pytest.approx(8.15 / 0.55)
    # --config values win
    z2 = z.with_config(ReplayConfig(inner_stiffness_s2=5.0))
    assert z2.stiffness_s2 == 5.0 and z2.mass_kg == 0.55 and "replay settings" in z2.source


@pytest.mark.parametrize("direction", ["drop", "pick"])
def test_input_and_output_steps(direction):
    cfg = dataclasses.replace(QUIET, load_direction=direction)
    z = LoadSizing(0.55, 8.15 / 0.55, "seed")
    size = 0.4 * G / 8.15 if direction == "drop" else -0.4 * G / ((0.55 + 0.4) * 8.15 / 0.55)
    sp = plan("input-step", 0.01, 2.0, 0.4, cfg, False, sizing=z)
    k = 1000
    assert sp.disturbance_m[k - 1] == 0.0 and sp.disturbance_m[k] == pytest.approx(size)
    assert sp.load_step_m == pytest.approx(size) and sp.release_t_s == pytest.approx(10.0)
    so = plan("output-step", 0.01, 2.0, 0.4, cfg, False, sizing=z, dc_gain=1.002)
    assert not so.disturbance_m.any() and so.output_disturbance_m[k] == pytest.approx(1.002 * size)
    # the autopilot alone keeps the whole step: E_SS = |step| on the seed FOPTD (DC gain 1.002)
    for scen in ("input-step", "output-step"):
        recs, _ = replay(plant_models("seed-foptd"), ["autopilot", "pid"], scen, 0.4, rcfg=cfg)
        ap, pid = recs
        assert ap["load_mode"] == scen and ap["load_direction"] == direction
        assert ap["steady_state_error_m"] == pytest.approx(abs(1.002 * size), rel=1e-3), (scen, ap)
        assert pid["steady_state_error_m"] < 0.01 and pid["stable"]
        assert "section 4.1.3" in ap["note"] and "the seed's vehicle" in ap["note"]


def test_parameter_change_on_seed_plants_and_model_files(tmp_path):
    recs, _ = replay(plant_models("seed-arx"), ["autopilot", "pid"], "parameter-change", 0.4, rcfg=QUIET)
    assert all(r["plant_switched"] and r["load_mode"] == "parameter-change" for r in recs)
    assert "Figure 4.2" in recs[0]["note"] and "-1.8000 -> -1.7625" in recs[0]["note"]
    # the combined load: the switch (both models at the same equilibrium) and the release's force,
    # the input step m_L g / (M K) = 0.4 x 9.80665 / 8.15 = 0.481 m; the autopilot alone keeps
    # DC gain x 0.481 m as its steady-state error; 0.3 kg and 0.4 kg differ by the force's ratio
    assert recs[0]["load_step_m"] == pytest.approx(0.4 * 9.80665 / 8.15, rel=1e-9)
    assert "with the force, an input step of +0.481 m" in recs[0]["note"]
    assert recs[0]["steady_state_error_m"] == pytest.approx(0.481, abs=0.005)
    light, _ = replay(plant_models("seed-arx"), ["autopilot", "pid"], "parameter-change", 0.3, rcfg=QUIET)
    assert light[0]["steady_state_error_m"] == pytest.approx(0.75 * recs[0]["steady_state_error_m"], rel=0.01)
    assert light[1]["max_error_m"] < recs[1]["max_error_m"]
    pick = dataclasses.replace(QUIET, load_direction="pick")
    recs, _ = replay(plant_models("seed-arx"), ["pid"], "parameter-change", 0.4, rcfg=pick)
    assert "pick-up" in recs[0]["note"] and "-1.8000 -> -1.8319" in recs[0]["note"]
    # a model file: the flight's before -> after-release models
    before = seed_plant("seed-arx")
    after = parameter_change(before, 0.1)
    doc = {"arx": before.to_dict(), "before_release": dict(before.to_dict(), validation_fit_percent=90.0),
           "after_release": dict(after.to_dict(), validation_fit_percent=88.0)}
    write_json(tmp_path / "m.json", doc, "logtool.model", 1)
    recs, _ = replay(load_replay_models(tmp_path / "m.json"), ["pid"], "parameter-change", 0.3, rcfg=QUIET)
    assert "before -> after-release model of the flight" in recs[0]["note"] and recs[0]["plant_switched"]
    # refused: no before/after models; an after-release model that does not validate
    write_json(tmp_path / "n.json", {"arx": before.to_dict()}, "logtool.model", 1)
    with pytest.raises(ConfigError, match="parameter-change"):
        replay(load_replay_models(tmp_path / "n.json"), ["pid"], "parameter-change", 0.3)
    doc["after_release"]["validation_fit_percent"] = 40.0
    write_json(tmp_path / "b.json", doc, "logtool.model", 1)
    with pytest.raises(ConfigError, match="does not validate"):
        replay(load_replay_models(tmp_path / "b.json"), ["pid"], "parameter-change", 0.3)


def test_input_step_sized_from_the_flown_vehicle(tmp_path):
    from pathlib import Path

    log = Path(__file__).resolve().parents[1] / "sample_logs" / "pid_300g_s1.bin"
    if not log.is_file():
        pytest.skip(f"{log} is absent (made by scripts/make_sample_logs.py)")
    m = ArxModel(2, 2, 1, a=(-1.9, 0.9025), b=(0.0012, 0.0012), ts_s=0.04)
    write_json(tmp_path / "m.json", {"arx": m.to_dict(), "source": {"logs": [{"path": str(log)}]}}, "logtool.model", 1)
    z = load_replay_models(tmp_path / "m.json").load_sizing()
    assert z.stiffness_s2 == pytest.approx(0.4 * 4.0, rel=1e-6) and "PSC_POSZ_P" in z.source
    assert z.mass_kg == pytest.approx(0.55) and "sidecar" in z.source


def test_stability_verdicts():
    t = np.arange(3000) * 0.01
    r = np.full(t.size, 2.0)
    lo, hi = r - 2.0, r + 2.0
    # a sustained 0.8 m peak-to-peak oscillation from 3 s, before a change at 10 s
    y = 2.0 + np.where(t >= 3.0, 0.4 * np.sin(2 * np.pi * t / 0.5), 0.0)
    v = assess(t, y, r, r, lo, hi, 10.0)
    assert not v.stable and v.reason == "limit_cycle" and v.at_s == pytest.approx(3.0, abs=0.25)
    # a decaying ringing after the change is stable
    yd = 2.0 + np.where(t >= 10.0, 0.5 * np.exp(-(t - 10.0) / 0.5) * np.sin(2 * np.pi * (t - 10.0)), 0.0)
    assert assess(t, yd, r, r, lo, hi, 10.0).stable
    # noise inside the band is not a limit cycle
    yn = 2.0 + np.random.default_rng(0).normal(0, 0.05, t.size)
    assert assess(t, yn, r, r, lo, hi, 10.0).stable
    # command pinned at its upper bound for 2 s or more
    u = np.where((t >= 12.0) & (t < 15.0), hi, r)
    v = assess(t, r, u, r, lo, hi, 10.0)
    assert not v.stable and v.reason == "saturated" and v.at_s == pytest.approx(12.0)
    assert assess(t, r, np.where((t >= 12.0) & (t < 13.0), hi, r), r, lo, hi, 10.0).stable
    assert assess(t, r, r, r, lo, hi, 10.0, diverged_at_s=4.2).reason == "diverged"


def _limit_cycling_model(tmp_path):
    """A model whose PID loop (Table 2.1's gains) limit-cycles from the start: the seed FOPTD."""
    m = seed_plant("seed-foptd")
    path = tmp_path / "lc.json"
    write_json(path, {"arx": m.to_dict()}, "logtool.model", 1)
    return path


def test_limit_cycle_from_the_start_is_unstable_and_out_of_the_means(tmp_path):
    path = _limit_cycling_model(tmp_path)
    table21 = {"kp": 8.15, "ki": 3.4, "kd": 0.28}
    # the seed vehicle's stiffness: a 0.48 m step (the simulator's 1.6 s^-2 would make it 4.5 m, beyond the
    # +/-2 m command range: every controller 'saturated', see test_oversized_input_step_is_saturated)
    rcfg = ReplayConfig(noise_m=0.02, altitude_m=2.0, inner_stiffness_s2=8.15 / 0.55)
    recs, _ = replay(load_replay_models(path), ["pid-table-2.1", "mrac", "pid"], "input-step", 0.4,
                     params={"mrac": table21}, rcfg=rcfg)
    by = {r["controller"]: r for r in recs}
    for name in ("pid-table-2.1", "mrac"):
        r = by[name]
        assert r["stable"] is False and r["unstable_reason"] == "limit_cycle", r["note"]
        assert r["max_error_m"] is None and r["max_error_noise_free_m"] is None
        assert r["closed_loop_spectral_radius"] == pytest.approx(1.17, abs=0.005)
    # the PID from the start, long before the load change at 10 s (MRAC's adaptation holds it off until
    # the load: it is caught after the change)
    assert by["pid-table-2.1"]["unstable_at_s"] < 1.0 and "before the load change" in by["pid-table-2.1"]["note"]
    assert by["pid"]["stable"] is True
    rows = {r["controller"]: r for r in table_rows(recs)}
    assert rows["pid-table-2.1"]["n"] == 0 and rows["pid-table-2.1"]["unstable"] == 1
    assert rows["pid-table-2.1"]["max_error_m"] is None and rows["pid"]["max_error_m"] is not None


def test_evaluate_seed_foptd_table_2_1_is_unstable(tmp_path):
    out = tmp_path / "o"
    r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--controllers", "pid-table-2.1", "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    recs = read_json(out / "results.json", "logtool.results", 1)["records"]
    assert recs and all(x["stable"] is False and x["unstable_reason"] == "limit_cycle" for x in recs)
    assert all(x["closed_loop_spectral_radius"] == pytest.approx(1.17, abs=0.005) for x in recs)
    assert "unstable" in r.stdout and "Unstable replays (2): not in the means" in r.stdout
    # the report (a replay without flights is reportable) lists them apart and keeps them out of the means
    r = runner.invoke(app, ["report", str(out / "results.json"), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    page = report_text(tmp_path / "rep")  # replay.html holds the replays
    assert "Unstable replays (2)" in page and "limit_cycle" in page
    r = runner.invoke(app, ["evaluate", "--plant", "seed-foptd", "--scenario", "output-step", "--load", "0.4",
                            "--config", str(_cfg(tmp_path, {"replay": {"load_direction": "sideways"}})),
                            "--out", str(tmp_path / "bad")])
    assert r.exit_code == 1 and "load_direction" in r.stderr and not (tmp_path / "bad").exists()


def _cfg(tmp_path, doc):
    p = tmp_path / "cfg.json"
    p.write_text(json.dumps(doc))
    return p


def test_replay_indices_are_scored_on_the_measured_altitude():
    # with noise, E_M on the measured altitude exceeds the noise-free one; both are kept
    recs, _ = replay(plant_models("seed-arx"), ["pid"], "input-step", 0.4,
                     rcfg=ReplayConfig(noise_m=0.05, altitude_m=2.0))
    r = recs[0]
    assert r["signal"] == "measured" and r["noise_m"] == 0.05
    assert r["max_error_m"] > r["max_error_noise_free_m"] + 0.03
    quiet, _ = replay(plant_models("seed-arx"), ["pid"], "input-step", 0.4, rcfg=QUIET)
    assert quiet[0]["max_error_m"] == pytest.approx(quiet[0]["max_error_noise_free_m"])
    assert r["max_error_noise_free_m"] == pytest.approx(quiet[0]["max_error_m"], rel=0.2)


def test_oversized_input_step_is_saturated(tmp_path):
    # the simulator's assumptions on a model file without a log: 0.4 kg -> 0.4 g / (0.55 x 1.6) = 4.46 m,
    # more than the +/-2 m command range can offset: the PID sits at its bound, flagged, not scored
    recs, _ = replay(load_replay_models(_limiting_free_model(tmp_path)), ["pid", "autopilot"], "input-step", 0.4,
                     rcfg=QUIET)
    pid, ap = recs
    assert pid["load_step_m"] == pytest.approx(0.4 * G / (0.55 * 1.6))
    assert pid["stable"] is False and pid["unstable_reason"] == "saturated"
    assert 10.0 <= pid["unstable_at_s"] < 10.5 and "the bundled simulator's" in pid["note"]
    assert ap["stable"] is True  # the autopilot commands the reference: never at a bound


def _limiting_free_model(tmp_path):
    path = tmp_path / "plain.json"
    write_json(path, {"arx": seed_plant("seed-arx").to_dict()}, "logtool.model", 1)
    return path


def test_input_step_sized_from_an_old_arducopter_log(tmp_path):
    # ArduCopter 3.3 names the altitude loop's gains THR_ALT_P (1.0) and THR_RATE_P (5.0): K = 5 s^-2
    from conftest import real_log

    log = real_log("copter-3.3-althold.bin")
    write_json(tmp_path / "m.json", {"arx": seed_plant("seed-arx").to_dict(), "source": {"logs": [{"path": str(log)}]}},
               "logtool.model", 1)
    z = load_replay_models(tmp_path / "m.json").load_sizing()
    assert z.stiffness_s2 == pytest.approx(5.0) and "copter-3.3-althold.bin" in z.source
    assert z.mass_kg == pytest.approx(0.55) and "assumed" in z.source  # a log holds no mass


def test_config_plant_ts_is_honoured(tmp_path):
    """`replay.plant_ts_s` in --config sets the seed plants' sample time (docs/replay.md); the flag wins."""
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"replay": {"plant_ts_s": 0.025, "noise_m": 0.0, "timing": False}}))
    r = runner.invoke(app, ["evaluate", "--plant", "seed-arx", "--controllers", "pid", "--scenario", "input-step",
                            "--load", "0.4", "--config", str(cfg), "-o", str(tmp_path / "a"), "--json"])
    assert r.exit_code == 0, r.output
    recs = read_json(tmp_path / "a" / "results.json", "logtool.results", 1)["records"]
    assert [x["ts_s"] for x in recs] == [0.025]
    r = runner.invoke(app, ["evaluate", "--plant", "seed-arx", "--controllers", "pid", "--scenario", "input-step",
                            "--load", "0.4", "--config", str(cfg), "--plant-ts", "0.05", "-o", str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    assert [x["ts_s"] for x in read_json(tmp_path / "b" / "results.json", "logtool.results", 1)["records"]] == [0.05]


def test_assumed_mass_is_printed_and_reported(tmp_path):
    """A model file identified from an ArduCopter 3.3 log: K = THR_ALT_P 1.0 x THR_RATE_P 5.0 from the log,
    the mass assumed (a DataFlash log holds none): evaluate warns, the report shows it by the replays."""
    from conftest import real_log

    log = real_log("copter-3.3-althold.bin")
    write_json(tmp_path / "m.json", {"arx": seed_plant("seed-arx").to_dict(), "source": {"logs": [{"path": str(log)}]}},
               "logtool.model", 1)
    r = runner.invoke(app, ["evaluate", str(tmp_path / "m.json"), "--controllers", "pid", "--scenario", "input-step",
                            "--load", "0.3", "--no-timing", "-o", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.output
    # 0.3 kg x 9.80665 / (0.55 kg x 5 s^-2) = 1.070 m
    assert "warning: " in r.stderr and "assumed vehicle mass M 0.55 kg" in r.stderr, r.stderr
    assert "the 0.3-kg load as a +1.070-m step" in r.stderr
    assert "assumed inner-loop stiffness" not in r.stderr  # the log holds K
    assert "assumed measurement noise 0.02 m" in r.stderr  # no validation data in this model file
    doc = read_json(tmp_path / "ev" / "results.json", "logtool.results", 1)
    assert any("assumed vehicle mass M 0.55 kg" in a for a in doc["assumptions"])
    r = runner.invoke(app, ["report", str(tmp_path / "ev"), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    html = report_text(tmp_path / "rep")
    assert "Assumed in these replays" in html and "assumed vehicle mass M 0.55 kg" in html
    # given in --config, the mass is no longer assumed
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"replay": {"vehicle_mass_kg": 1.2, "noise_m": 0.01}}))
    r = runner.invoke(app, ["evaluate", str(tmp_path / "m.json"), "--controllers", "pid", "--scenario", "input-step",
                            "--load", "0.3", "--no-timing", "--config", str(cfg), "-o", str(tmp_path / "ev2")])
    assert r.exit_code == 0 and "assumed" not in r.stderr, r.stderr
