"""Validation as MATLAB's compare/resid (seed Table 2.4, Figure 2.24)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from logtool.sysid import SEED_PLANT, ArxModel, fit_arx, fit_percent, residual_analysis, score, static_baseline
from logtool.sysid.validation import identity_fit, static_fit


def _prbs(n, hold, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.choice([-1.0, 1.0], n // hold + 1), hold)[:n]


def test_fit_percent_definition():
    # compare: 100 (1 - ||y - yhat|| / ||y - mean(y)||)
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    yhat = y + np.array([0.5, -0.5, 0.5, -0.5])
    assert fit_percent(y, yhat) == pytest.approx(100 * (1 - 1.0 / np.sqrt(5.0)))
    assert fit_percent(y, -y) < 0


def test_score_and_resid_on_correct_model():
    u = _prbs(4000, 10, 1)
    rng = np.random.default_rng(2)
    clean = SEED_PLANT.simulate(u)
    e = 0.002 * rng.normal(size=u.size)
    y = clean + signal.lfilter([1.0], SEED_PLANT.a_poly, e)  # ARX noise: prediction errors white
    s = score(SEED_PLANT, u, y)
    assert s["simulation"] > 80 and s["one_step_prediction"] > s["simulation"]
    r = residual_analysis(SEED_PLANT, u, y)
    assert r.n == u.size - 2
    from logtool.sysid.residual_tests import bound_z

    # the simultaneous 99 % band over lags 1..24 (Sidak), any lag outside rejects
    assert r.auto_bound == pytest.approx(bound_z(24) / np.sqrt(r.n)) == pytest.approx(3.53 / np.sqrt(r.n), rel=0.01)
    assert r.autocorrelation[0] == pytest.approx(1.0)
    assert r.lags_cross[0] == -24 and r.lags_cross[-1] == 24
    assert r.independent, r.independence_verdict
    assert r.auto_outside <= 1, r.whiteness_verdict  # 24 lags at 99%: rarely more than one outside
    assert "no sign of feedback" in r.feedback_note


def test_resid_flags_a_wrong_model():
    u = _prbs(4000, 10, 3)
    y = SEED_PLANT.simulate(u) + 0.001 * np.random.default_rng(4).normal(size=u.size)
    wrong = ArxModel(1, 1, 1, a=(-0.5,), b=(0.5,))
    r = residual_analysis(wrong, u, y)
    assert not r.white and "not white" in r.whiteness_verdict
    assert not r.independent


def test_resid_sees_feedback_at_negative_lags():
    # u(t) = r(t) - 0.8 y(t-1): the input depends on past output noise
    rng = np.random.default_rng(5)
    n = 4000
    ref = _prbs(n, 20, 6)
    m = ArxModel(1, 1, 1, a=(-0.7,), b=(0.3,))
    y = np.zeros(n)
    u = np.zeros(n)
    e = 0.3 * rng.normal(size=n)
    for t in range(1, n):
        y[t] = 0.7 * y[t - 1] + 0.3 * u[t - 1] + e[t]
        u[t] = ref[t] - 0.8 * y[t]
    r = residual_analysis(m, u, y)
    assert r.cross_outside_negative > 0
    assert "closed-loop" in r.feedback_note
    assert r.independent


def test_static_baseline_and_identity():
    u = _prbs(1000, 50, 7) + 10.0
    y = 2.0 * u + 1.0
    sb = static_baseline(u, y)
    assert sb.gain == pytest.approx(2.0) and sb.offset == pytest.approx(1.0)
    assert static_fit(sb, u, y) == pytest.approx(100.0)
    assert identity_fit(u, u) == pytest.approx(100.0)


def test_dynamic_beats_static_on_dynamic_data():
    u = _prbs(3000, 15, 8)
    y = SEED_PLANT.simulate(u) + 0.005 * np.random.default_rng(9).normal(size=u.size)
    est, val = slice(0, 2000), slice(2000, None)
    m = fit_arx(u[est], y[est]).model
    sb = static_baseline(u[est], y[est])
    assert score(m, u[val], y[val])["simulation"] > static_fit(sb, u[val], y[val]) + 10


def _rejection_rate(phi: float, n: int = 500, seeds: int = 100) -> float:
    from logtool.sysid.residual_tests import whiteness

    out = 0
    for seed in range(seeds):
        e = signal.lfilter([1.0], [1.0, -phi], np.random.default_rng(seed).normal(size=n))
        out += not whiteness(e, 25).passed
    return out / seeds


def test_ar1_residuals_rejected_white_accepted():
    # MATLAB resid's rule (any lag from 1 outside the 99 % band), the band simultaneous over the 25
    # lags (Sidak, +-3.54 / sqrt(N) = +-0.158 at N = 500): AR(1) phi = 0.3 has r1 ~ 0.3, rejected;
    # white noise leaves every lag inside in 99 % of draws (a per-lag +-2.576 would fail 22 %)
    assert _rejection_rate(0.3) >= 0.95
    assert _rejection_rate(0.0) <= 0.05


def test_white_noise_accepted_by_ljung_box():
    from logtool.sysid.residual_tests import ljung_box

    accepted = sum(ljung_box(np.random.default_rng(s).normal(size=500), 25) > 0.01 for s in range(100))
    assert accepted >= 95


def test_resid_any_lag_rule_and_ljung_box_beside_it():
    u = _prbs(2000, 10, 5)
    rng = np.random.default_rng(6)
    y = SEED_PLANT.simulate(u) + signal.lfilter([1.0], [1.0, -0.5], 0.01 * rng.normal(size=u.size))
    r = residual_analysis(SEED_PLANT, u, y)
    assert r.auto_outside >= 1 and not r.white
    assert r.ljung_box_p < 1e-6
    assert r.to_dict()["autocorrelation"]["ljung_box_p"] == r.ljung_box_p
