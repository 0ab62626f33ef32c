"""Indices of section 4.5.2 on hand-made signals whose values are known by construction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from logtool.errors import ConfigError
from logtool.metrics import Indices, compute_indices


def dropoff_signal():
    """Hover at 2 m, disturbance at t = 1 s: ramp to 3.5 m at t = 2 s, down to 3.0 m by 2.5 s."""
    t = np.round(np.arange(0, 101) * 0.1, 10)
    y = np.full(t.size, 2.0)
    rise = (t >= 1.0) & (t <= 2.0)
    y[rise] = 2.0 + 1.5 * (t[rise] - 1.0)
    fall = (t > 2.0) & (t <= 2.5)
    y[fall] = 3.5 - 1.0 * (t[fall] - 2.0)
    y[t > 2.5] = 3.0
    return t, y


def test_dropoff_indices_by_construction():
    t, y = dropoff_signal()
    u = np.zeros_like(t)
    u[t >= 1.0] = -1.0  # one command move of 1 m
    ix = compute_indices(t, y, 2.0, t0_s=1.0, u=u)
    # y_ss = 3.0 (flat over the last 2 s), E_SS = |2 - 3| = 1.0.
    assert ix.steady_state_m == pytest.approx(3.0)
    assert ix.steady_state_error_m == pytest.approx(1.0)
    # Outside the +/-0.15 m band of 3.0 for the last time at t = 2.3 s (y = 3.2),
    # inside from t = 2.4 s (y = 3.1): T_C = 2.4 - 1.0 = 1.4 s.
    assert ix.compensation_time_s == pytest.approx(1.4)
    assert ix.settled
    # E_M: the peak |r - y| = |2 - 3.5| = 1.5 m before steady state.
    assert ix.max_error_m == pytest.approx(1.5)
    # O_V (seed's definition, beyond the +/-0.15 m band): (3.5 - 3.0 - 0.15) / 3.0 = 11.67 percent.
    assert ix.overshoot_pct == pytest.approx(100 * 0.35 / 3.0)
    assert ix.control_effort == pytest.approx(1.0)


def test_integrals_of_a_constant_error():
    t = np.arange(0, 101) * 0.1
    y = np.full(t.size, 2.5)
    ix = compute_indices(t, y, 2.0)
    # e = -0.5 over 101 samples of 0.1 s (rectangle rule):
    assert ix.iae == pytest.approx(0.5 * 101 * 0.1)
    assert ix.ise == pytest.approx(0.25 * 101 * 0.1)
    # ITAE = sum(k dt * 0.5) dt = 0.5 * dt^2 * sum(k) = 0.5 * 0.01 * 5050
    assert ix.itae == pytest.approx(0.5 * 0.01 * 5050)
    assert ix.compensation_time_s == 0.0 and ix.steady_state_error_m == pytest.approx(0.5)
    assert ix.overshoot_pct == 0.0
    assert math.isnan(ix.control_effort)


def test_reference_step_overshoot():
    # Reference 0 -> 1 m at t = 0; the output jumps to 1.2 m then settles at 1.0 m.
    t = np.arange(0, 51) * 0.1
    y = np.where(t < 0.5, 1.2, 1.0)
    y[0] = 0.0
    ix = compute_indices(t, y, np.where(t >= 0, 1.0, 0.0), t0_s=0.0)
    assert ix.overshoot_pct == pytest.approx(20.0 - 15.0)  # 0.2 m past 1.0 m, 0.15 m of it inside the band
    assert ix.compensation_time_s == pytest.approx(0.5)
    assert ix.max_error_m == pytest.approx(1.0)


def test_never_settles():
    t = np.arange(0, 101) * 0.1
    y = 2.0 + 0.5 * np.sin(2 * np.pi * t / 1.37)
    y[-1] = 2.6
    ix = compute_indices(t, y, 2.0)
    assert not ix.settled and math.isnan(ix.compensation_time_s)
    assert ix.max_error_m == pytest.approx(np.max(np.abs(y - 2.0)))


def test_roundtrip_and_errors():
    t, y = dropoff_signal()
    ix = compute_indices(t, y, 2.0, t0_s=1.0)
    back = Indices.from_dict(json.loads(json.dumps(ix.to_dict())))
    for k, v in ix.to_dict().items():  # NaN (never settled) compares by isnan, not ==
        w = back.to_dict()[k]
        assert (math.isnan(v) and math.isnan(w)) if isinstance(v, float) and math.isnan(v) else w == v, k
    with pytest.raises(ConfigError):
        compute_indices(t, y[:-1], 2.0)
    with pytest.raises(ConfigError):
        compute_indices(t, y, 2.0, t0_s=100.0)
    with pytest.raises(ConfigError):
        compute_indices(t, y, 2.0, band_m=0.0)


def test_bad_shapes_are_config_errors():
    t, y = dropoff_signal()
    with pytest.raises(ConfigError, match="reference has 3 samples"):
        compute_indices(t, y, [2.0, 2.0, 2.0])
    with pytest.raises(ConfigError, match="0 samples"):
        compute_indices([], [], 2.0)
    with pytest.raises(ConfigError, match="0 samples"):
        compute_indices([], [], 2.0, t0_s=0.0)
    # a reference given as a column still counts per sample
    ix = compute_indices(t, y, np.full((t.size, 1), 2.0), t0_s=1.0)
    assert ix.steady_state_error_m == pytest.approx(1.0)


def test_overshoot_does_not_flip_on_noise():
    """The drop-off of dropoff_signal with 0.02 m noise, and the same noise-free: the first sample's noise
    no longer decides the direction; a response that never leaves the band has O_V 0 whatever the noise."""
    t, y = dropoff_signal()
    clean = compute_indices(t, y, 2.0, t0_s=1.0).overshoot_pct
    for seed in range(5):
        noisy = y + np.random.default_rng(seed).normal(0.0, 0.02, y.size)
        assert compute_indices(t, noisy, 2.0, t0_s=1.0).overshoot_pct == pytest.approx(clean, abs=2.5)
        flat = 2.0 + np.random.default_rng(seed).normal(0.0, 0.02, y.size)
        assert compute_indices(t, flat, 2.0, t0_s=1.0).overshoot_pct == 0.0


def test_overshoot_of_a_sample_flight_agrees_measured_and_filtered():
    """``sample_logs/mrac_300g_s1.bin``: the first reading of O_V scored 12.23 % on the measured altitude and
    0.05 % on the filtered one (Table 4.3's row read 11.70 +/- 10.07); now 7.55 % and 7.51 % (measured)."""
    from pathlib import Path

    from logtool.workflows.flight import evaluate_log

    path = Path(__file__).resolve().parents[1] / "sample_logs" / "mrac_300g_s1.bin"
    _, recs, skip = evaluate_log(path)
    assert skip is None
    ov = {r["signal"]: r["overshoot_pct"] for r in recs}
    assert ov["measured"] == pytest.approx(7.55, abs=0.01) and ov["filtered"] == pytest.approx(7.51, abs=0.01)
