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
