"""Seed plants at their true sample time, ZOH re-discretisation, the PID baselines and their gains."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from logtool._jsonio import read_json, write_json
from logtool.cli import app
from logtool.control.registry import make_controller, pid_gains
from logtool.control.tuning import closed_loop_spectral_radius, simc, tune_pid, ultimate_gain
from logtool.errors import ConfigError
from logtool.replay import ReplayConfig, ReplayModels, replay
from logtool.workflows.models import load_replay_models
from logtool.replay.plants import parameter_change, seed_plant
from logtool.sysid import SEED_PLANT, ArxModel
from logtool.sysid.zoh import continuous_equivalent, foptd_to_arx, resample_arx

runner = CliRunner()


def _zoh_fine(sys, dead_s, u, ts, h):
    """Output at the samples of ``u`` (held for ``ts``) of ``sys`` after a dead time, on a fine ZOH grid
    ``h`` (exact: the input is constant on every fine step when ts and dead_s are multiples of h)."""
    k, nd = int(round(ts / h)), int(round(dead_s / h))
    uf = np.concatenate((np.zeros(nd), np.repeat(u, k)))[: u.size * k]
    ad, bd, cd, dd, _ = signal.cont2discrete((sys.A, sys.B, sys.C, sys.D), h, method="zoh")
    _, y, _ = signal.dlsim((ad, bd, cd, dd, h), uf)
    return y[::k, 0]


def test_seed_arx_is_at_its_true_sample_time():
    # section 2.2.2 / Table 3.1: the ARX221 was identified at 0.01 s
    assert SEED_PLANT.ts_s == 0.01
    m = seed_plant("seed-arx")
    assert m == SEED_PLANT
    sys, dead = continuous_equivalent(m)
    # double pole at z = 0.9 -> s = ln(0.9)/0.01 = -10.536 rad/s; one sample of dead time
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(sys.A).real), [math.log(0.9) / 0.01] * 2, rtol=1e-5,
                               err_msg="continuous poles of the seed ARX")
    assert dead == pytest.approx(0.01)


@pytest.mark.parametrize("ts", [0.025, 0.04, 0.1])
def test_resampled_seed_arx_is_the_zoh_of_its_continuous_equivalent(ts):
    m = resample_arx(SEED_PLANT, ts)
    assert m.ts_s == ts and m.dc_gain == pytest.approx(1.0, abs=1e-9)
    # poles map by z = e^(sT): 0.9^(T/0.01)
    np.testing.assert_allclose(np.abs(m.poles), [0.9 ** (ts / 0.01)] * 2, rtol=1e-6, err_msg="poles")
    sys, dead = continuous_equivalent(SEED_PLANT)
    u = np.random.default_rng(2).normal(size=int(round(2.0 / ts)))
    u[:3] = 0.0
    y_ref = _zoh_fine(sys, dead, u, ts, 0.0005)
    np.testing.assert_allclose(m.simulate(u), y_ref, atol=1e-9, err_msg="re-discretised model vs exact ZOH")
    # and back: the original coefficients' response
    back = resample_arx(m, 0.01)
    np.testing.assert_allclose(back.step_response(100), SEED_PLANT.step_response(100), atol=1e-9)


def test_relabelling_is_not_resampling():
    # the old 0.1-s label is a vehicle ten times slower: a 63 % rise at 2.1 s instead of 0.21 s
    relabelled = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1)
    m = resample_arx(SEED_PLANT, 0.1)

    def t63(model):
        s = model.step_response(400)
        return np.flatnonzero(s >= 0.632)[0] * model.ts_s

    assert t63(SEED_PLANT) == pytest.approx(0.21) and t63(m) == pytest.approx(0.21, abs=0.1)  # one 0.1-s sample
    assert t63(relabelled) == pytest.approx(10 * t63(SEED_PLANT))


@pytest.mark.parametrize("ts", [0.01, 0.03, 0.1])
def test_seed_foptd_zoh_with_fractional_delay(ts):
    # eq. 3.107: 1.002 e^(-0.0484 s) / (0.14436 s + 1)
    K, tau, d = 1.002, 0.14436, 0.0484
    m = seed_plant("seed-foptd", ts)
    n = math.floor(d / ts)
    theta = d - n * ts
    assert m.nk == n + 1 and m.a[0] == pytest.approx(-math.exp(-ts / tau), rel=1e-12)
    # modified z-transform coefficients (module docstring of logtool.sysid.zoh)
    np.testing.assert_allclose(m.b, [K * (1 - math.exp(-(ts - theta) / tau)),
                                     K * (math.exp(-(ts - theta) / tau) - math.exp(-ts / tau))], rtol=1e-9)
    # a step through a ZOH is exact at the samples: y(kT) = K (1 - e^-(kT - d)/tau) for kT > d
    k = np.arange(60)
    y = np.where(k * ts > d, K * (1 - np.exp(-(k * ts - d) / tau)), 0.0)
    np.testing.assert_allclose(m.step_response(60), y, atol=1e-12, err_msg="FOPTD step at the samples")
    assert seed_plant("seed-foptd").ts_s == 0.01 and seed_plant("seed-foptd").nk == 5
    with pytest.raises(ConfigError, match="plant"):
        seed_plant("seed-lqr")
    fo2 = foptd_to_arx(K, tau, 0.05, 0.01)  # a whole number of samples: one b coefficient
    assert fo2.nb == 1 and fo2.nk == 6


def test_table_2_1_pid_is_unstable_on_the_seed_foptd():
    # Table 2.1's PID as the outer loop on eq. 3.107 at 0.01 s: spectral radius 1.17;
    # on the seed ARX221 it is (barely) stable
    fo, arx = seed_plant("seed-foptd"), seed_plant("seed-arx")
    assert closed_loop_spectral_radius(fo, 8.15, 3.4, 0.28, 0.01) == pytest.approx(1.17, abs=0.005)
    assert 0.99 < closed_loop_spectral_radius(arx, 8.15, 3.4, 0.28, 0.01) < 1.0
    # the plant alone (the autopilot): its own pole 0.9331 = e^(-0.01/0.14436)
    assert closed_loop_spectral_radius(fo, 0, 0, 0, 0.01) == pytest.approx(math.exp(-0.01 / 0.14436), rel=1e-9)
    # cross-check against a time-domain run of logtool's own PID (no saturation): it grows by rho per sample
    c = make_controller("pid-table-2.1", 0.01, max_correction_m=1e9)
    c.reset(0.0, 0.0)
    y = np.zeros(200)
    u = np.zeros(200)
    for k in range(200):
        y[k] = -fo.a[0] * y[k - 1] + fo.b[0] * u[k - 5] + fo.b[1] * u[k - 6] if k >= 6 else 0.0
        u[k] = c.step(1e-6 if k < 1 else 0.0, y[k])
    env = np.abs(y[150:]).max() / np.abs(y[100:150]).max()
    assert env ** (1 / 50) == pytest.approx(1.1656, rel=1e-2)  # an oscillating mode: peaks, not samples


def test_comparison_pid_is_tuned_for_the_plant():
    fo = seed_plant("seed-foptd")
    g = tune_pid(fo)  # SIMC, tau_c = theta, theta + T/2
    th = 0.04849 + 0.005
    assert g.kp == pytest.approx(0.14434 / (1.002 * 2 * th), rel=2e-3) and g.kd == 0.0
    assert g.ki == pytest.approx(g.kp / 0.14434, rel=2e-3) and "SIMC" in g.source
    # closed forms: theta = 0.1 + 0.02/2, kp = tau / (K 2 theta), Ti = min(tau, 8 theta) = 0.88 s
    g2 = simc(1.0, 1.0, 0.1, 0.02)
    assert (g2.kp, g2.ki) == pytest.approx((1 / 0.22, 1 / 0.22 / 0.88))
    assert closed_loop_spectral_radius(fo, g.kp, g.ki, g.kd, 0.01) < 0.95
    # Ziegler-Nichols on the ARX221: phase -180 deg where cos(wT) = 0.9, |G| = 0.01 / sin^2(wT)
    ku, tu = ultimate_gain(SEED_PLANT)
    assert ku == pytest.approx(0.19 / 0.01, rel=1e-4)
    assert tu == pytest.approx(2 * math.pi / math.acos(0.9) * 0.01, rel=1e-4)
    zn = tune_pid(SEED_PLANT, "ziegler-nichols")
    assert (zn.kp, zn.ki, zn.kd) == pytest.approx((0.6 * ku, 0.6 * ku / (tu / 2), 0.6 * ku * tu / 8), rel=1e-9)
    # gains given win; the rule is named in the source
    assert pid_gains("pid", fo, {"kp": 2.0}).kp == 2.0 and "kp from the parameters" in pid_gains("pid", fo, {"kp": 2.0}).source
    with pytest.raises(ConfigError, match="tuning"):
        make_controller("pid", 0.01, model=fo, tuning="cohen-coon")
    with pytest.raises(ConfigError, match="needs an identified model"):
        make_controller("pid", 0.01)
    with pytest.raises(ConfigError, match="pid-flown"):
        make_controller("pid-flown", 0.01)


def test_autopilot_commands_the_reference():
    c = make_controller("autopilot", 0.01)
    c.reset(2.0, 2.0)
    assert c.step(2.5, 1.0) == 2.5 and c.name == "autopilot"


def test_replay_records_say_plant_ts_and_gains():
    models = ReplayModels("seed-foptd", None, seed_plant("seed-foptd"), plant="seed-foptd")
    recs, _ = replay(models, ["autopilot", "pid", "pid-table-2.1", "mrac", "dmc"], "dropoff", 0.4,
                     rcfg=ReplayConfig(noise_m=0.0, altitude_m=2.0))
    by = {r["controller"]: r for r in recs}
    assert all(r["plant"] == "seed-foptd" and r["ts_s"] == 0.01 for r in recs)
    assert "SIMC" in by["pid"]["gains"] and by["mrac"]["kp"] == by["pid"]["kp"]
    assert (by["pid-table-2.1"]["kp"], by["pid-table-2.1"]["ki"], by["pid-table-2.1"]["kd"]) == (8.15, 3.4, 0.28)
    assert by["pid-table-2.1"]["closed_loop_spectral_radius"] == pytest.approx(1.17, abs=0.005)
    assert by["dmc"]["kp"] is None and by["autopilot"]["gains"] is None
    assert by["autopilot"]["closed_loop_spectral_radius"] < 1


def test_pid_flown_takes_the_sidecar_gains(tmp_path):
    log = tmp_path / "flight.bin"
    (tmp_path / "flight.truth.json").write_text(json.dumps(
        {"controller": {"name": "pid", "params": {"kp": 0.5, "ki": 0.25, "kd": 0.0}, "ts_s": 0.04}}))
    m = resample_arx(SEED_PLANT, 0.04)
    write_json(tmp_path / "m.json", {"arx": m.to_dict(), "source": {"logs": [{"path": str(log)}]}}, "logtool.model", 1)
    models = load_replay_models(tmp_path / "m.json")
    assert models.flown_gains == {"kp": 0.5, "ki": 0.25, "kd": 0.0}
    recs, _ = replay(models, ["pid-flown", "pid"], "dropoff", 0.4, rcfg=ReplayConfig(noise_m=0.0, altitude_m=2.0))
    assert (recs[0]["kp"], recs[0]["ki"], recs[0]["kd"]) == (0.5, 0.25, 0.0)
    assert "flown gains" in recs[0]["gains"] and "sidecar" in recs[0]["gains"]
    # no sidecar: pid-flown is skipped with a warning, the others run
    write_json(tmp_path / "n.json", {"arx": m.to_dict()}, "logtool.model", 1)
    with pytest.warns(Warning, match="pid-flown skipped"):
        recs, _ = replay(load_replay_models(tmp_path / "n.json"), ["pid-flown", "pid"], "dropoff", 0.4)
    assert [r["controller"] for r in recs] == ["pid"]


def test_parameter_change_keeps_the_seed_plant_stable():
    m = seed_plant("seed-arx")
    drop, pick = parameter_change(m), parameter_change(m, drop=False)
    # poles z -> z^1.2 (drop) / z^(1/1.2) (pick): 0.9 -> 0.8812 / 0.9160, DC gain kept
    np.testing.assert_allclose(np.abs(drop.poles), [0.9 ** 1.2] * 2, rtol=1e-6)
    np.testing.assert_allclose(np.abs(pick.poles), [0.9 ** (1 / 1.2)] * 2, rtol=1e-6)
    assert drop.a == pytest.approx((-1.76247, 0.77657), abs=1e-5) and drop.is_stable and pick.is_stable
    assert drop.dc_gain == pytest.approx(1.0) and pick.dc_gain == pytest.approx(1.0)


def test_evaluate_seed_plants_from_the_cli(tmp_path):
    out = tmp_path / "o"
    r = runner.invoke(app, ["evaluate", "--plant", "seed-arx,seed-foptd", "--controllers", "autopilot,pid",
                            "--load", "0.4", "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    recs = read_json(out / "results.json", "logtool.results", 1)["records"]
    assert {(x["plant"], x["controller"]) for x in recs} == {
        (p, c) for p in ("seed-arx", "seed-foptd") for c in ("autopilot", "pid")}
    assert all(x["ts_s"] == 0.01 for x in recs)
    assert "Replay on seed-foptd" in r.stdout
    r = runner.invoke(app, ["evaluate", "--plant", "seed-arx", "--plant-ts", "0.04", "--controllers", "pid",
                            "--load", "0.4", "--out", str(tmp_path / "p")])
    assert r.exit_code == 0, r.stderr
    assert read_json(tmp_path / "p" / "results.json", "logtool.results", 1)["records"][0]["ts_s"] == 0.04
    # an unknown plant is a usage error (a choice of --plant), a bad sample time a user's error
    for args, msg, code in ((["--plant", "seed-lqr"], "'seed-lqr': expected names from seed-arx, seed-foptd", 2),
                            (["--plant", "seed-arx", "--plant-ts", "0"], "--plant-ts", 1)):
        r = runner.invoke(app, ["evaluate", *args, "--out", str(tmp_path / "bad")])
        assert r.exit_code == code and msg in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / "bad").exists()


def test_a_rule_that_gives_an_unstable_loop_is_detuned():
    # a model identified from a real log (copter-3.4.4, refined ARX221 at 0.1 s): its two-point FOPTD
    # (tau 0.024 s, shorter than the sample time) makes SIMC's gains unstable on the model itself
    m = ArxModel(2, 2, 1, a=(-0.04238195530096954, -0.9415296308171814),
                 b=(1.6872709852379448, -1.6738220103741226), ts_s=0.100269)
    g = tune_pid(m)
    assert "detuned x0.0312" in g.source and "2.67" in g.source  # 2^-5
    assert closed_loop_spectral_radius(m, g.kp, g.ki, g.kd, m.ts_s) < 1.0
    assert closed_loop_spectral_radius(m, g.kp * 32, g.ki * 32, g.kd * 32, m.ts_s) == pytest.approx(2.666, abs=0.01)
    # the seed plants need no detuning
    assert "detuned" not in tune_pid(seed_plant("seed-foptd")).source


def test_simc_and_ziegler_nichols_on_the_seed_plants():
    """The figures behind the choice of SIMC (logtool.control.tuning): a reference step, noise-free and
    unsaturated, overshoots by ~40 % with SIMC and ~86-92 % with Ziegler-Nichols on both seed plants."""
    from logtool.replay.loop import run_loop

    r = np.concatenate((np.zeros(100), np.ones(400)))
    for name, zn_ov in (("seed-arx", 85.8), ("seed-foptd", 92.4)):
        m = seed_plant(name)
        ov = {}
        for rule in ("simc", "ziegler-nichols"):
            g = tune_pid(m, rule)
            c = make_controller("pid", 0.01, model=m, kp=g.kp, ki=g.ki, kd=g.kd, max_correction_m=100.0)
            ov[rule] = 100 * (run_loop(c, m, r, 0.01, 0.0).output_m.max() - 1.0)
        assert 38 < ov["simc"] < 43 and ov["ziegler-nichols"] == pytest.approx(zn_ov, abs=1.0), (name, ov)
