"""Segment choice helpers of logtool.sysid.data (quiet stretches, split, offsets)."""

from __future__ import annotations

import numpy as np
import pytest

from logtool.errors import ConfigError
from logtool.sysid import SEED_PLANT, fit_arx
from logtool.sysid import data as D


def test_quiet_stretches_and_trim():
    t = np.arange(0, 100, 0.1)
    u = np.where(t < 10, 1.0, 2.0)  # one step at 10 s, then 90 s constant
    u = u + np.where((t > 70) & (t < 75), 1.0, 0.0)  # a pulse at 70-75 s
    q = D.quiet_stretches(t, u)
    assert q[0][0] == pytest.approx(10.0) and q[0][1] == pytest.approx(69.9, abs=0.11)
    keep = D.trim_quiet(0.0, 99.9, t, u)
    # the quiet 10..70 s stretch is cut, keeping SETTLE_S after the step and LEAD_S before the pulse
    assert keep[0] == pytest.approx((0.0, 10.0 + D.SETTLE_S), abs=0.11)
    assert keep[1][0] == pytest.approx(69.9 - D.LEAD_S, abs=0.11)


def test_split_two_thirds():
    pieces = [D.Piece(np.arange(30.0), np.zeros(30), np.zeros(30)), D.Piece(np.arange(40, 70.0), np.zeros(30), np.zeros(30))]
    d = D.IdData(tuple(pieces), 1.0, "u", "y", (), "test")
    est, val = D.split(d)
    assert est.n == 40 and val.n == 20
    assert est.segments == [[0.0, 29.0], [40.0, 49.0]] and val.segments == [[50.0, 69.0]]
    with pytest.raises(ConfigError):
        D.split(d, 1.5)


def test_separate_means_break_the_static_relation():
    # A climb: u steps 0 -> 10 m, y = G u with DC gain 1 (seed plant) lags it, so
    # mean(y) < mean(u).  Removing separate means leaves a constant the model
    # cannot absorb, biasing it; one common offset or an estimated constant keeps y = u.
    u = np.concatenate((np.zeros(100), np.full(300, 10.0)))
    y = SEED_PLANT.simulate(u)
    pairs = [(u, y)]
    for mode in ("segment", "constant", "common"):
        shifted, shift, const = D.apply_offset(pairs, mode)
        m = D.restore_offset(fit_arx(shifted, None, constant=const).model, shift)
        assert m.equilibrium(10.0) == pytest.approx(10.0, abs=1e-3), mode
        assert m.dc_gain == pytest.approx(1.0, abs=1e-3), mode
    shifted, shift, const = D.apply_offset(pairs, "means")
    m = D.restore_offset(fit_arx(shifted, None, constant=const).model, shift)
    assert abs(m.equilibrium(10.0) - 10.0) > 0.1, "separate means: static relation off by > 0.1 m"


def test_landing_start_found_and_nudges_ignored():
    from logtool.sysid.data import landing_start_s

    # hover at 3 m with a 0.4 m down-and-up nudge at 20 s, landing descent at 0.5 m/s from 40 s,
    # on the ground (target leashed, flat) from 46 s, land detector at 48 s
    t = np.arange(0.0, 48.0, 0.04)
    u = np.full(t.size, 3.0)
    u[(t >= 20) & (t < 24)] = 2.6
    d = (t >= 40) & (t < 46)
    u[d] = 3.0 - 0.5 * (t[d] - 40)
    u[t >= 46] = 0.0
    u += np.random.default_rng(0).normal(0, 0.01, t.size)
    t_land = landing_start_s(t, u, 48.0)
    assert t_land is not None and 38.5 <= t_land <= 40.5, t_land
    # no landing at the end (the log stops in hover): None; a lone nudge is not a landing
    assert landing_start_s(t[t < 30], u[t < 30], 30.0) is None


def test_release_disturbance_recovered_from_synthetic_flight():
    """y = G u + d + noise, d a known step-driven response (rise 0.3 m at ~1.5 s, back in ~4 s),
    u a command the outer loop moves through the release: the free-run residual of G,
    fitted by the step-driven model, gives d back (peak within 10 %, fit >= 90 %)."""
    from scipy.signal import lfilter

    from logtool.sysid import ArxModel
    from logtool.sysid.data import IdData, Piece
    from logtool.sysid.release import release_disturbance

    ts = 0.04
    g = ArxModel(2, 2, 1, a=(-1.9, 0.9025), b=(0.0012, 0.0012), ts_s=ts)  # DC gain 1, double pole 0.95
    t = 10.0 + ts * np.arange(1000)
    tr = 30.0
    rng = np.random.default_rng(4)
    u = 3.0 + np.repeat(rng.choice([-0.3, 0.3], 60), 17)[: t.size] * (t < 25)
    u = u - 0.2 * (t >= tr + 0.5)  # the controller reacts
    s = (t >= tr).astype(float)
    d = lfilter([0.0, 0.012, -0.012], [1.0, -1.86, 0.865], s)  # a pulse-like output disturbance
    d = d * (0.3 / d.max())
    y = g.simulate(u) + d + rng.normal(0, 0.003, t.size)
    data = IdData((Piece(t, u, y),), ts, "u", "y", (), "test")
    rd = release_disturbance(g, data, tr)
    resp = np.asarray(rd["response_m"])
    assert rd["fit_percent"] >= 90.0, rd["fit_percent"]
    np.testing.assert_allclose(rd["peak_m"], 0.3, rtol=0.10, err_msg="peak of the release response")
    k = int(np.argmax(d))
    np.testing.assert_allclose(rd["peak_t_s"], t[k] - tr, atol=0.3, err_msg="time of the peak")
    assert abs(resp[-1]) < 0.1 and rd["stable"]


def test_identify_reads_each_log_once():
    """identify builds one log three ways (trimmed, untrimmed, with the releases for RLS):
    given the log as a LogSource, it searches the holding interval and the releases and
    resamples each interval once for all of them (a second source of the log would
    leave these counts short: the work done there)."""
    import warnings

    from logtool.io import read_log
    from logtool.sysid.pipeline import one_log
    from logtool.workflows.identify import identify_logs

    from tests.conftest import SAMPLE_LOGS

    log = SAMPLE_LOGS / "pid_400g_s1.bin"
    if not log.exists():
        pytest.skip(f"{log} not made yet (make sample logs)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        src = D.LogSource(one_log(read_log(log), None), D.DEFAULT_INPUT, "CTUN.Alt", None)
        m = identify_logs([src], output="CTUN.Alt")
    assert m.doc["rls"] is not None and m.doc["release_disturbance"] is not None
    assert m.doc["source"]["logs"][0]["sha256"] == src.info["sha256"]
    # resampled once per distinct interval: the two pieces either side of the release
    # (nothing quiet to trim, so the untrimmed data are the same two) and the RLS piece
    assert len(m.doc["source"]["segments"]) == 2 and m.doc["whole_interval"] is None
    assert dict(src.computed) == {"candidates": 1, "holding": 1, "releases": 1, "piece": 3}, src.computed


def test_release_disturbance_refuses_an_unstable_plant():
    """The free-run residual of an unstable model grows without bound: refused with the
    reason (identify turns it into a warning), not a meaningless fit, nor, when the run
    overflows, a LAPACK least squares that never returns."""
    from logtool.errors import IdentificationError
    from logtool.sysid import ArxModel
    from logtool.sysid.data import IdData, Piece
    from logtool.sysid.release import release_disturbance

    ts = 0.04
    t = 10.0 + ts * np.arange(1000)
    u = 3.0 + 0.3 * np.sin(t)
    data = IdData((Piece(t, u, u.copy()),), ts, "u", "y", (), "test")
    for a1 in (-1.02, -3.0):  # pole 1.02 (a finite but growing residual), pole 3 (overflows)
        plant = ArxModel(1, 1, 1, a=(a1,), b=(0.1,), ts_s=ts)
        with pytest.raises(IdentificationError, match="unstable"):
            release_disturbance(plant, data, 30.0)
