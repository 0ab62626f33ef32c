"""The number checks (logtool.numbers), the signal helpers (logtool.signal) and ArxModel's A(1) family."""

from __future__ import annotations

import math

import numpy as np
import pytest

from logtool.errors import ConfigError, SchemaError
from logtool.numbers import (TS_RANGE_S, finite_or_none, integer, is_finite_number, number, positive, refuse,
                             sample_time)
from logtool.signal import lowpass, median_interval_s
from logtool.sysid.arx import SEED_PLANT, ArxModel


# ---------------------------------------------------------------- numbers
def test_number_names_the_value_and_what_was_expected():
    assert number("kp", "0.5") == 0.5
    with pytest.raises(ConfigError, match=r"^kp=True: expected a number$"):
        number("kp", True)
    with pytest.raises(ConfigError, match=r"^kp='x': expected a number$"):
        number("kp", "x")
    with pytest.raises(ConfigError, match=r"^kp=nan: expected a finite number$"):
        number("kp", math.nan)
    assert math.isinf(number("kp", math.inf, finite=False))
    # a file's field: no parsing of strings, its own error class and separator
    with pytest.raises(SchemaError, match=r"^arx\.ts_s = '0\.1': expected a number$"):
        number("arx.ts_s", "0.1", parse=False, error=SchemaError, sep=" = ")
    assert number("x", None, null_ok=True) is None


def test_positive_and_sample_time():
    assert positive("r", 2) == 2.0
    assert positive("r", 0, zero_ok=True) == 0.0
    for bad in (0, -1, math.inf, math.nan, "a", None, False):
        with pytest.raises(ConfigError, match="expected a positive number"):
            positive("r", bad)
    with pytest.raises(ConfigError, match=r"^r=-1: expected a non-negative number$"):
        positive("r", -1, zero_ok=True)
    assert sample_time("0.02") == 0.02
    # one check, one range for every sample time (TS_RANGE_S: a 10 kHz logger to one sample in 10 s)
    assert TS_RANGE_S == (1e-4, 10.0) and sample_time(1e-4) == 1e-4 and sample_time(10) == 10.0
    for bad in (0, -1, 20.0, 1e-5, math.nan, math.inf, "a", None, True):
        with pytest.raises(ConfigError, match=r"expected a sample time of 0\.0001\.\.10 s$"):
            sample_time(bad)
    with pytest.raises(ConfigError, match=r"^sample time ts_s=0: expected a sample time of 0\.0001\.\.10 s$"):
        sample_time(0)
    with pytest.raises(ConfigError, match="expected a sample time"):
        sample_time("0.02", parse=False)


def test_finite_or_none():
    """The one "finite or None" of the package: a number's float, else None (NaN, infinities, bools, text)."""
    import numpy as np

    assert finite_or_none(2) == 2.0 and finite_or_none(np.float32(0.5)) == 0.5 and finite_or_none(np.int64(3)) == 3.0
    for bad in (None, math.nan, math.inf, -math.inf, True, np.bool_(True), "1.5", [1.0]):
        assert finite_or_none(bad) is None, bad
    assert is_finite_number(1.5) and not is_finite_number(math.nan) and not is_finite_number(False)


def test_integer():
    assert integer("p", 3, 1) == 3
    assert integer("p", 3.0, 1, integral_float=True) == 3
    for bad in (3.0, 3.5, True, "3"):
        with pytest.raises(ConfigError, match=r"expected an integer >= 1$"):
            integer("p", bad, 1)
    with pytest.raises(ConfigError, match=r"^p=12: expected an integer between 1 and 10$"):
        integer("p", 12, 1, 10)
    with pytest.raises(SchemaError, match=r"^na = 12: expected 1\.\.9$"):
        integer("na", 12, 1, 9, expected_range="1..9", error=SchemaError, sep=" = ")
    with pytest.raises(ConfigError, match=r"^lam=2: expected 0 < lam <= 1$"):
        refuse("lam", 2, "0 < lam <= 1")


def test_existing_messages_keep_their_wording():
    from logtool.control.config import check_ts
    from logtool.sysid.rls import RecursiveLeastSquares

    with pytest.raises(ConfigError, match=r"^sample time ts_s=-1: expected a sample time of 0\.0001\.\.10 s$"):
        check_ts(-1)
    with pytest.raises(ConfigError, match=r"^forgetting factor lam = 1\.5: expected 0 < lam <= 1 \(eq\. 3\.46\)$"):
        RecursiveLeastSquares(4, lam=1.5)
    with pytest.raises(ConfigError, match=r"^ts_s = 0\.0: expected a sample time of 0\.0001\.\.10 s$"):
        ArxModel(1, 1, 1, a=(0.5,), b=(1.0,), ts_s=0.0)
    with pytest.raises(ConfigError, match=r"^nb = 0: expected an integer >= 1$"):
        ArxModel(1, 0, 1, a=(0.5,), b=(), ts_s=0.1)


# ---------------------------------------------------------------- signal
def test_median_interval_ignores_a_gap():
    t = np.concatenate((np.arange(0.0, 1.0, 0.1), 5.0 + np.arange(0.0, 1.0, 0.1)))
    assert median_interval_s(t) == pytest.approx(0.1, rel=1e-12)
    assert math.isnan(median_interval_s([1.0]))


def test_lowpass_keeps_a_slow_sine_and_removes_a_fast_one():
    t = np.arange(0.0, 60.0, 0.1)
    slow = np.sin(2 * np.pi * 0.05 * t)
    fast = 0.5 * np.sin(2 * np.pi * 4.0 * t)
    tf, yf = lowpass(t, slow + fast, cutoff_hz=1.0)
    np.testing.assert_allclose(tf, t, atol=1e-9, err_msg="uniform grid at the median interval")
    inner = slice(50, -50)  # away from filtfilt's edges
    # 2nd-order Butterworth at 1 Hz, |H|^2 = 1 / (1 + (f / 1 Hz)^4) through filtfilt: 0.05 Hz passes
    # (1 - 6e-6), 4 Hz falls to 1/257 (0.5 -> 0.002 m)
    np.testing.assert_allclose(yf[inner], slow[inner], atol=0.01, err_msg="slow sine kept, fast one removed")


# ---------------------------------------------------------------- ArxModel: A(1), B(1), offsets
FIRST = ArxModel(1, 1, 1, a=(-0.8,), b=(0.5,), ts_s=0.1, offset=0.3)


def test_first_order_closed_forms():
    # y(k) = 0.8 y(k-1) + 0.5 u(k-1) + 0.3: A(1) = 0.2, B(1) = 0.5, DC gain b / (1 + a) = 2.5,
    # static offset c / (1 + a) = 1.5
    assert FIRST.a_at_one == pytest.approx(0.2, rel=1e-12)
    assert FIRST.b_at_one == 0.5
    assert FIRST.dc_gain == pytest.approx(2.5, rel=1e-12)
    assert FIRST.static_offset == pytest.approx(1.5, rel=1e-12)
    # the seed plant: A(1) = 1 - 1.8 + 0.81 = 0.01, B(1) = 0.01, DC gain 1 (eq. 2.54-2.55)
    assert SEED_PLANT.a_at_one == pytest.approx(0.01, rel=1e-12)
    assert SEED_PLANT.dc_gain == pytest.approx(1.0, rel=1e-12)


def test_offset_methods_keep_the_dynamics():
    s = FIRST.with_static_offset(4.0)
    assert (s.a, s.b, s.ts_s) == (FIRST.a, FIRST.b, FIRST.ts_s)
    assert s.static_offset == pytest.approx(4.0, rel=1e-12) and s.offset == pytest.approx(0.8, rel=1e-12)
    assert FIRST.with_offset(0.0).offset == 0.0
    # trimmed: (u0, y0) = (1, 7) an equilibrium, static gain kept
    t = FIRST.trimmed(7.0, 1.0)
    assert t.equilibrium(1.0) == pytest.approx(7.0, rel=1e-12) and t.dc_gain == FIRST.dc_gain
    # shifted: a model of u - 2, y - 5 on raw values has the same free run, shifted by 5
    u = np.random.default_rng(0).normal(size=50)
    raw = FIRST.shifted(2.0, 5.0).simulate(u + 2.0, y0=10.0)
    dev = FIRST.simulate(u, y0=5.0)
    np.testing.assert_allclose(raw, dev + 5.0, rtol=1e-12, err_msg="A(q)(y - 5) = B(q)(u - 2) + c")
