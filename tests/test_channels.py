"""Channels: sources, SI conversion (exactly one scale per field), load channel, resampling."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from logtool import channels
from logtool.channels import Channel
from logtool.errors import ChannelError, ConfigError
from logtool.io import read_log
from tests.conftest import real_log
from tests.test_io_reader import mini_log


def _read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cut-off ends of the real logs
        return read_log(path)


@pytest.fixture
def mini(tmp_path):
    def make(**kw):
        p = tmp_path / "mini.bin"
        p.write_bytes(mini_log(**kw))
        return read_log(p)
    return make


def test_mult_applied_once_for_plain_fields():
    # copter-3.6.4 FMTU: CTUN.CRt is 'h' with unit m/s and MULT 'B' = 1e-2 -> raw cm/s * 0.01
    log = _read(real_log("copter-3.6.4-auto-mission.bin"))
    ch = channels.get(log, "climb_rate")
    assert ch.source == "CTUN.CRt" and ch.unit == "m/s"
    np.testing.assert_array_equal(ch.values, log["CTUN"]["CRt"].to_numpy() * 0.01)


def test_format_scaled_fields_are_not_scaled_again():
    # GPS.Alt is format 'e' (int32 * 0.01, scaled by pymavlink) and FMTU also gives
    # it a centi multiplier: the channel must equal pymavlink's value in metres.
    log = _read(real_log("copter-3.6.4-auto-mission.bin"))
    mult, _unit, format_scaled = log.field_scale("GPS", "Alt")
    assert format_scaled and mult is None
    ch = channels.field(log, "GPS.Alt")
    np.testing.assert_array_equal(ch.values, log["GPS"]["Alt"].to_numpy())
    # the field site is ~49 m above sea level; scaled twice it would read ~0.49 m
    assert ch.unit == "m" and 10 < np.nanmedian(ch.values) < 10_000


def test_legacy_log_without_fmtu():
    # copter-3.3: CTUN.ThrIn is 0..1000, CRt cm/s; no FMTU, so the documented legacy table applies
    log = _read(real_log("copter-3.3-althold.bin"))
    thr = channels.get(log, "throttle_in")
    assert thr.source == "CTUN.ThrIn" and thr.unit == "1"
    np.testing.assert_array_equal(thr.values, log["CTUN"]["ThrIn"].to_numpy() * 0.001)
    assert channels.get(log, "motor1").source == "RCOU.Ch1"
    assert channels.get(log, "climb_rate").unit == "m/s"
    with pytest.raises(ChannelError, match="channels it has: altitude"):
        channels.get(log, "hover_throttle")  # ThH is not logged by 3.3


def test_altitude_default_and_fallback(mini):
    log = mini()
    # Default order (logtool.channels docstring): CTUN.Alt, then BARO.Alt, ...
    assert channels.get(log, "altitude").source == "CTUN.Alt"
    assert channels.get(log, "altitude", source="CTUN.DAlt").source == "CTUN.DAlt"
    del log.counts["CTUN"]  # as if the log had no CTUN messages
    assert channels.get(log, "altitude").source == "BARO.Alt"


def test_pilot_throttle_follows_rcmap(mini):
    log = mini(params={"RCMAP_THROTTLE": 4.0})
    assert channels.get(log, "pilot_throttle_pwm").source == "RCIN.C4"
    assert channels.available(log)["pilot_throttle_pwm"] == "RCIN.C4"


def test_load_channel_from_rc_option(mini):
    log = mini(params={"RC7_OPTION": 19.0})
    ch = channels.get(log, "load_pwm")
    assert ch.source == "RCIN.C7" and ch.unit == "us"
    assert set(ch.values.tolist()) == {1100.0, 1900.0}


def test_load_channel_from_servo_function_and_old_option():
    log = _read(real_log("copter-3.6.4-auto-mission.bin"))
    assert channels.available(log)["load_pwm"] is None
    log.params["SERVO9_FUNCTION"] = 28.0
    assert channels.get(log, "load_pwm").source == "RCOU.C9"
    old = _read(real_log("copter-3.3-althold.bin"))
    old.params["CH7_OPT"] = 19.0  # ArduCopter 3.3 named the aux switches CHn_OPT
    assert channels.get(old, "load_pwm").source == "RCIN.C7"


def test_load_channel_named_by_user_or_clear_error(mini):
    log = mini(params={"RCMAP_THROTTLE": 3.0})
    with pytest.raises(ChannelError, match="--load-channel"):
        channels.get(log, "load_pwm")
    assert channels.get(log, "load_pwm", load_channel="RCIN.C8").source == "RCIN.C8"
    with pytest.raises(ConfigError, match="MESSAGE.Field"):
        channels.get(log, "load_pwm", load_channel="C8")


def test_unknown_names(mini):
    log = mini()
    with pytest.raises(ChannelError, match="channels are: altitude"):
        channels.get(log, "airspeed")
    with pytest.raises(ChannelError, match="its fields are: TimeUS, Alt"):
        channels.field(log, "BARO.Nope")


def _ch(name, t, v):
    return Channel(name, f"X.{name}", "1", np.asarray(t, float), np.asarray(v, float))


def test_resample_linear_no_extrapolation():
    a = _ch("a", np.arange(0, 10.0001, 0.1), 2 * np.arange(0, 10.0001, 0.1))
    tb = np.arange(1.0, 9.0001, 0.5)
    b = _ch("b", tb, 3 - tb)
    df = channels.resample([a, b])
    assert list(df.columns) == ["t_s", "a", "b"]
    # default: the slowest channel's median interval (0.5 s); grid inside both spans
    np.testing.assert_allclose(np.diff(df["t_s"]), 0.5, atol=1e-12)
    assert df["t_s"].iloc[0] == 1.0 and df["t_s"].iloc[-1] <= 9.0 + 1e-12
    np.testing.assert_allclose(df["a"], 2 * df["t_s"], atol=1e-9, err_msg="linear data interpolates exactly")
    np.testing.assert_allclose(df["b"], 3 - df["t_s"], atol=1e-12)
    fine = channels.resample([a, b], ts_s=0.05)
    assert len(fine) == 161


def test_resample_errors():
    a = _ch("a", [0, 1, 2], [0, 1, 2])
    with pytest.raises(ConfigError):
        channels.resample([])
    with pytest.raises(ChannelError, match="share no time span"):
        channels.resample([a, _ch("b", [5, 6], [0, 0])])
    with pytest.raises(ConfigError, match="ts_s"):
        channels.resample([a], ts_s=-1.0)


def test_channel_round_trip():
    c = _ch("a", [0, 1], [2, 3])
    d = Channel.from_dict(c.to_dict())
    assert d.name == c.name and d.source == c.source
    np.testing.assert_array_equal(d.values, c.values)


def test_available_decodes_no_table():
    # copter-3.3 lacks RCOU.C1 and CTUN.ThH: the format's columns tell, no table needs decoding
    log = _read(real_log("copter-3.3-althold.bin"))
    before = set(log._tables)
    avail = channels.available(log)
    assert avail["motor1"] == "RCOU.Ch1" and avail["hover_throttle"] is None
    assert set(log._tables) == before
