"""The vertical loops of ``logtool identify`` (logtool.sysid.loops): the JSON contract, fits rebuilt from the
model file with numpy alone, intervals that cover the truth, gain and phase against the truth, verdict rules."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from typer.testing import CliRunner

from conftest import one_fast
from logtool.cli import app
from logtool.sysid import loops as L

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "logs"
SHARED_LOGS = sorted(SHARED.glob("copter-*.bin")) if SHARED.is_dir() else []
SAMPLES = [ROOT / "sample_logs" / n for n in ("pid_300g_s1.bin", "admc-smooth_300g_s1.bin", "mrac_400g_s2.bin")]
LOOP_KEYS = ("loop", "input", "output", "ts_s", "verdict", "verdict_reasons", "dc_gain", "dc_gain_ci95", "t63_s",
             "delay_s", "fit_validation_pct", "fit_static_baseline_pct", "coherent_band_hz")


def _identify(log: Path, tmp_path: Path) -> dict:
    out = tmp_path / (log.stem + ".model.json")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = CliRunner().invoke(app, ["identify", str(log), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.stderr
    return json.loads(r.stdout)


def _fit(y, yhat) -> float:
    return 100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - np.mean(y)))


def _rebuild(lp: dict, data: str = "validation") -> dict:
    """The loop's fits on ``data`` (``validation`` or ``estimation``) from its section alone, numpy only:
    the free-run model (the refined one: ``a``, ``b``, ``nk``), static, pure delay; the estimation data
    cut into its segments (``estimation_lengths``), each simulated from its own first samples."""
    u_all, y_all = np.array(lp[f"{data}_u"]), np.array(lp[f"{data}_y"])
    lengths = lp["estimation_lengths"] if data == "estimation" else [u_all.size]
    a, b, nk, skip, d = lp["a"], lp["b"], lp["nk"], lp[f"{data}_skip"], lp["delay_baseline_nk"]
    m = max(len(a), nk + len(b) - 1, 1)
    cols = []
    for u, y in zip(np.split(u_all, np.cumsum(lengths)[:-1]), np.split(y_all, np.cumsum(lengths)[:-1])):
        du = u - lp["u_offset"]
        ys = np.zeros(u.size)
        ys[:m] = y[:m] - lp["y_offset"]
        for t in range(m, u.size):
            ys[t] = -sum(a[i] * ys[t - 1 - i] for i in range(len(a))) + sum(
                b[j] * (du[t - nk - j] if t - nk - j >= 0 else 0.0) for j in range(len(b)))
        ud = np.concatenate((np.full(d, u[0]), u[: u.size - d])) if d else u
        cols.append([x[skip:] for x in (y, ys + lp["y_offset"], lp["static_gain"] * u + lp["static_offset"],
                                        lp["delay_baseline_gain"] * ud + lp["delay_baseline_offset"])])
    y, ys, yst, yd = (np.concatenate([c[i] for c in cols]) for i in range(4))
    keys = {"validation": ("fit_validation_pct", "fit_static_baseline_pct", "fit_delay_baseline_pct"),
            "estimation": ("fit_estimation_pct", "fit_static_estimation_pct", "fit_delay_estimation_pct")}[data]
    return dict(zip(keys, (_fit(y, ys), _fit(y, yst), _fit(y, yd))))


@pytest.mark.parametrize("log", SAMPLES[:1], ids=lambda p: p.stem)
def test_json_contract(log, tmp_path):
    doc = _identify(log, tmp_path)
    assert doc["schema_version"] == 3
    assert [lp["loop"] for lp in doc["loops"]] == ["position", "velocity", "thrust"]
    for lp in doc["loops"]:
        assert set(LOOP_KEYS) <= set(lp)
        assert lp["verdict"] in ("accepted", "caution", "rejected", "tracks", "refused")
        assert lp["verdict_reasons"]
    assert doc["preferred_loop"] in (None, "position", "velocity", "thrust")


# every shared log but one in make test-long (a real-log sweep's fast form, conftest.one_fast): make test
# identifies each of them in tests/test_identify_shared.py, and rebuilds the fits of the samples and of one here
@pytest.mark.parametrize("log", [*(pytest.param(p, id=p.stem) for p in SAMPLES), *one_fast(SHARED_LOGS)])
def test_every_fit_rebuilds_from_the_file(log, tmp_path):
    doc = _identify(log, tmp_path) if log.name != "copter-4.6.2-short.bin" else None
    if doc is None:
        pytest.skip("0.4 s log: no airborne stretch, identify refuses it")
    checked = 0
    for lp in doc["loops"]:
        if lp["a"] is None:
            assert lp["verdict"] == "refused" and lp["verdict_reasons"]
            continue
        for key, v in {**_rebuild(lp), **_rebuild(lp, "estimation")}.items():
            assert v == pytest.approx(lp[key], abs=0.01), (lp["loop"], key)
            checked += 1
        # the output-error refinement starts from (and falls back to) the static model: never worse on the
        # estimation data
        assert lp["criterion"] == "free-run simulation"
        assert lp["fit_estimation_pct"] >= lp["fit_static_estimation_pct"] - 1e-9, (lp["loop"], lp["refined_from"])
        # the rules no accepted model breaks, among them white innovations by both tests
        if lp["verdict"] == "accepted":
            assert lp["dc_gain"] > 0 and lp["margin_static"] > 0 and lp["margin_delay"] > 0
            assert not any(im == 0 and re < -0.5 for re, im in lp["poles"])
            assert lp["whiteness_max_abs"] <= lp["whiteness_bound"] and lp["ljung_box_p"] >= L.LJUNG_BOX_MIN_P
            assert lp["cross_correlation_pass"]
    # the sample flights' position loops (identify --each sample_logs/*.bin, 2026-12-22): pid_300g_s1 accepted
    # (innovations |r| <= 0.105 against 0.144, Ljung-Box p 0.18, validation fit 92.3 %), mrac_400g_s2 accepted
    # (0.108 / 0.143, p 0.11, 87.1 %); admc-smooth_300g_s1 not: |r| 0.152 > 0.141, p 8.5e-5 (the flight)
    want = {"pid_300g_s1": "accepted", "mrac_400g_s2": "accepted", "admc-smooth_300g_s1": "caution"}.get(log.stem)
    if want is not None:
        pos = doc["loops"][0]
        assert pos["verdict"] == want, (pos["verdict_reasons"], pos["whiteness_max_abs"], pos["ljung_box_p"])
    assert checked > 0


def _first_order(seed: int, n: int = 1500, a1: float = -0.9, b1: float = 0.1, sigma: float = 0.05):
    """ARX(1,1,1) truth ``y(t) = 0.9 y(t-1) + 0.1 u(t-1) + e``: DC gain 1, t63 from its step."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.normal(size=n // 20 + 1), 20)[:n]
    e = sigma * rng.normal(size=n)
    y = signal.lfilter([0.0, b1], [1.0, a1], u) + signal.lfilter([1.0], [1.0, a1], e)
    return u, y


def test_intervals_cover_the_truth():
    # the truth: DC gain 1; t63 of the sampled first order from its own step response
    true_t63 = L.t63([-0.9], [0.1], 1, 0.1)
    cover_g = cover_t = 0
    for seed in range(200):
        u, y = _first_order(seed)
        f = L.fit_arx(u, y, 1, 1, 1)
        ci = L.intervals(f, 0.1)
        cover_g += ci["dc_gain_ci95"][0] <= 1.0 <= ci["dc_gain_ci95"][1]
        cover_t += ci["t63_ci95_s"][0] <= true_t63 <= ci["t63_ci95_s"][1]
    assert 0.90 <= cover_g / 200 <= 0.98
    assert 0.90 <= cover_t / 200 <= 0.98


def test_gain_and_phase_inside_the_coherent_band():
    u, y = _first_order(7, n=6000, sigma=0.01)
    f = L.fit_arx(u, y, 1, 1, 1)
    band, fr, coh, _ = L.coherent_band(u - u.mean(), y - y.mean(), 0.1)
    assert band is not None
    inside = (fr >= band[0]) & (fr <= band[1])
    model = L.model_response(f.a, f.b, f.nk, fr[inside], 0.1)
    truth = L.model_response([-0.9], [0.1], 1, fr[inside], 0.1)
    assert np.max(np.abs(20 * np.log10(np.abs(model / truth)))) < 1.0
    assert np.max(np.abs(np.degrees(np.angle(model / truth)))) < 10.0


def test_delay_found_by_the_scan():
    rng = np.random.default_rng(3)
    u = np.repeat(rng.normal(size=200), 15)[:3000]
    y = signal.lfilter([0, 0, 0, 0.2], [1.0, -0.8], u) + 0.01 * rng.normal(size=u.size)
    best, (lo, hi) = L.select(u, y, 0.1)
    assert best.nk == 3 and lo <= 3 <= hi


def _verdict(**over) -> tuple:
    v = {"margin_static": 0.5, "margin_delay": 0.5, "coherent_band_hz": [0.1, 1.0], "dc_gain": 1.0,
         "poles": [[0.8, 0.0]], "stable": True, "fit_static_baseline_pct": 40.0, "fit_delay_baseline_pct": 45.0,
         "fit_validation_pct": 80.0, "whiteness_pass": True, "whiteness_max_abs": 0.01, "whiteness_bound": 0.1,
         "ljung_box_p": 0.5, "cross_correlation_pass": True, "cross_correlation_max_abs": 0.01,
         "tracking_error_rms": 0.05, "lag_bound_s": 0.1, "delay_baseline_nk": 0, "command_std": 1.0}
    v.update(over)
    return L.loop_verdict("position", v, "m")


def test_verdict_rules():
    assert _verdict()[0] == "accepted"
    assert _verdict(dc_gain=-0.5)[0] == "rejected"
    assert _verdict(poles=[[-0.7, 0.0]])[0] == "rejected"
    assert _verdict(margin_delay=-0.1)[0] == "rejected"
    assert _verdict(coherent_band_hz=None)[0] == "refused"
    v, reasons = _verdict(fit_delay_baseline_pct=96.0, margin_delay=0.05)
    assert v == "tracks" and "error RMS 0.05 m" in reasons[0] and "lag at most 0.1 s" in reasons[0]
    assert _verdict(whiteness_pass=False)[0] == "caution"
    assert _verdict(dc_gain_ci95=[-0.2, 2.0])[0] == "caution"


def test_quiet_command_refused_in_metres():
    t = np.arange(0, 120, 0.1)
    d = L.LoopData("position", "CTUN.DAlt", "CTUN.Alt", 0.1, t, np.full(t.size, 5.0) + 0.01 * np.sin(t),
                   np.full(t.size, 5.0))
    r = L.identify_loop(d)
    assert r.verdict == "refused" and " m < 0.1 m" in r.verdict_reasons[0]


def test_consistency_table():
    flights = [{"position": {"dc_gain": g, "t63_s": 0.5, "delay_s": 0.1, "verdict": "caution"}} for g in (0.9, 1.1)]
    row = L.consistency(flights)[0]
    assert row["n_flights"] == 2 and row["dc_gain_median"] == pytest.approx(1.0)
    assert row["dc_gain_spread"] == pytest.approx(0.2)
    assert math.isclose(row["t63_s_spread"], 0.0)


def _seed_like_log(path: Path, serial: float, seed: int) -> Path:
    """A log with CTUN.DAlt/Alt of the seed plant and a BRD_SERIAL_NUM (tests.oddlogs.minimal_writer)."""
    from logtool.sysid import SEED_PLANT, ArxModel
    from tests.oddlogs import minimal_writer

    n = 3000
    t = 1.0 + 0.1 * np.arange(n)
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([2.0, 3.0], n // 25 + 1), 25)[:n]
    y = ArxModel(2, 2, 1, a=SEED_PLANT.a, b=SEED_PLANT.b, ts_s=0.1).simulate(u) + 0.002 * rng.normal(size=n)
    w = minimal_writer()
    w.write("PARM", 1000, "BRD_SERIAL_NUM", float(serial), 0.0)
    w.define(130, "CTUN", "Qff", "TimeUS,DAlt,Alt", "smm", "F00")
    for ti, ui, yi in zip(t, u, y):
        w.write("CTUN", int(round(ti * 1e6)), float(ui), float(yi))
    return w.save(path)


def _cli(*args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return CliRunner().invoke(app, ["identify", *map(str, args)])


def test_validate_on_another_flight_and_each_consistency(tmp_path):
    a, b = _seed_like_log(tmp_path / "a.bin", 7, 1), _seed_like_log(tmp_path / "b.bin", 7, 2)
    r = _cli(a, "--validate-on", b, "--from", 2, "--to", 290, "--out", tmp_path / "ab.json", "--json")
    assert r.exit_code == 0, r.stderr
    pos = json.loads(r.stdout)["loops"][0]
    assert pos["loop"] == "position" and pos["validation_on"] == "the other flight"
    assert len(pos["validation_u"]) > 1000 and pos["fit_validation_pct"] > 90
    # the seed plant's DC gain is 1: inside the interval
    assert pos["dc_gain_ci95"][0] <= 1.0 <= pos["dc_gain_ci95"][1]
    r = _cli("--each", a, b, "--from", 2, "--to", 290, "--out", tmp_path / "each")
    assert r.exit_code == 0, r.stderr
    assert "consistency across flights" in r.stdout and "position" in r.stdout


def test_logs_of_two_vehicles_are_not_merged(tmp_path):
    a, b = _seed_like_log(tmp_path / "a.bin", 7, 1), _seed_like_log(tmp_path / "b.bin", 8, 2)
    r = _cli(a, b, "--from", 2, "--to", 290, "--out", tmp_path / "m.json")
    assert r.exit_code == 1
    assert "different vehicles" in r.stderr and "BRD_SERIAL_NUM" in r.stderr and "--merge" in r.stderr
    r = _cli(a, b, "--merge", "--from", 2, "--to", 290, "--out", tmp_path / "m.json")
    assert r.exit_code == 0, r.stderr


def test_whiteness_needs_every_lag_inside_and_ljung_box():
    # the test (AR(1) phi = 0.3, n = 500): rejected in >= 95 of 100 seeds, white noise accepted in >= 95
    # (two 99 % tests: about 98 %)
    ar1 = sum(not L.residuals_white(signal.lfilter([1.0], [1.0, -0.3], np.random.default_rng(s).normal(size=500)))[1]
              for s in range(100))
    white = sum(L.residuals_white(np.random.default_rng(s).normal(size=500))[1] for s in range(100))
    assert ar1 >= 95 and white >= 95, (ar1, white)
    # a slow drift (AR(1) phi = 0.99, a sixth of the noise's sd) spreads r_k ~ 0.03-0.06 over every lag: each
    # inside the +-0.079 band at N = 2000 (seed 1, checked), the Ljung-Box portmanteau rejects it
    rng = np.random.default_rng(1)
    z = signal.lfilter([1.0], [1.0, -0.99], rng.normal(size=2000))
    test, white_ok = L.residuals_white(rng.normal(size=2000) + 0.15 * z / z.std())
    assert test.passed and test.p_value < L.LJUNG_BOX_MIN_P and not white_ok


def _overlap(a, b) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


@pytest.mark.skipif(not (SHARED / "copter-4.5.7-althold-poshold-a.bin").exists(),
                    reason="../shared/logs is absent (the real logs are not part of a user's clone)")
def test_two_flights_of_one_airframe_agree(tmp_path):
    # ../shared/logs/README.md: -a and -b are the same airframe and day (Arrow-air project-quiver, PT1 00000087 and
    # 00000088). The velocity loop CTUN.DCRt -> CTUN.CRt carries the dynamics (the position loop tracks its shaped
    # target); measured 2026-12-22: a DC gain 0.949 [0.921, 0.977], t63 0.190 s [0.162, 0.219];
    # b DC gain 0.995 [0.969, 1.020], t63 0.162 s [0.135, 0.190]
    got = {}
    for x in "ab":
        doc = _identify(SHARED / f"copter-4.5.7-althold-poshold-{x}.bin", tmp_path)
        got[x] = {lp["loop"]: lp for lp in doc["loops"]}
    va, vb = got["a"]["velocity"], got["b"]["velocity"]
    for lp in (va, vb):
        assert lp["criterion"] == "free-run simulation" and lp["verdict"] != "refused"
        assert lp["dc_gain_ci95"][0] <= lp["dc_gain"] <= lp["dc_gain_ci95"][1]
        assert 0.8 < lp["dc_gain"] < 1.2 and 0.05 < lp["t63_s"] < 0.5, (lp["dc_gain"], lp["t63_s"])
    # the two flights' 95 % intervals of the DC gain and of t63 overlap
    assert _overlap(va["dc_gain_ci95"], vb["dc_gain_ci95"]), (va["dc_gain_ci95"], vb["dc_gain_ci95"])
    assert _overlap(va["t63_ci95_s"], vb["t63_ci95_s"]), (va["t63_ci95_s"], vb["t63_ci95_s"])
    # the position loop follows its target on both (no dynamics to compare)
    assert got["a"]["position"]["verdict"] == got["b"]["position"]["verdict"] == "tracks"
