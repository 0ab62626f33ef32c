"""Events: modes, armed/airborne intervals, load releases, hover segments."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from logtool import events
from logtool.channels import Channel
from logtool.errors import ConfigError
from logtool.events import LoadEvent, Segment
from logtool.io import read_log
from tests.conftest import real_log
from tests.test_io_reader import mini_log, mini_message

T = lambda i: 1_000_000 + 100_000 * i  # noqa: E731  (TimeUS of round i in mini_log)


@pytest.fixture
def auto_mission():
    return read_log(real_log("copter-3.6.4-auto-mission.bin"))


def test_modes_of_the_auto_mission(auto_mission):
    # MODE.ModeNum of the log: 0, 0, 3, 9, 0, 0, 3 (ArduCopter: 0 STABILIZE, 3 AUTO, 9 LAND)
    modes = events.mode_changes(auto_mission)
    assert [m.mode for m in modes] == ["STABILIZE", "STABILIZE", "AUTO", "LAND", "STABILIZE", "STABILIZE", "AUTO"]
    assert [m.mode_num for m in modes] == [0, 0, 3, 9, 0, 0, 3]
    assert modes[2].t_s == pytest.approx(214.27949, abs=1e-6)


def test_armed_and_airborne(auto_mission):
    # EV ids of the log: 10 at 208.573026, 11 at 251.429357, 10 at 879.332458, 11 at 909.33659;
    # 28 at 214.281666 and 886.919313, 18 at 251.426693 and 909.326727
    armed = events.armed_intervals(auto_mission)
    assert [(round(s.t_start_s, 6), round(s.t_end_s, 6)) for s in armed] == [
        (208.573026, 251.429357), (879.332458, 909.33659)]
    air = events.airborne_intervals(auto_mission)
    assert [(round(s.t_start_s, 6), round(s.t_end_s, 6)) for s in air] == [
        (214.281666, 251.426693), (886.919313, 909.326727)]


def test_open_armed_interval_ends_with_the_log():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(real_log("copter-3.3-althold.bin"))  # armed, never disarmed in the log
    armed = events.armed_intervals(log)
    assert len(armed) == 1 and armed[0].t_end_s == log.t_end_s


def _log(tmp_path, **kw):
    p = tmp_path / "flight.bin"
    p.write_bytes(mini_log(**kw))
    return read_log(p)


def test_pwm_release_with_levels_from_the_log(tmp_path):
    log = _log(tmp_path, n=60, params={"RC7_OPTION": 19.0}, alt=lambda i: 5.0 + 0.1 * i,
               rc7=lambda i: 1900 if i >= 30 else 1100)
    (ev,) = events.load_releases(log)
    assert ev.source == "RCIN.C7"
    assert ev.t_s == pytest.approx(T(30) / 1e6 + 20e-6)
    assert (ev.pwm_before, ev.pwm_after) == (1100.0, 1900.0)
    # BARO.Alt is 5 + 0.1 i at T(i): interpolated at the RCIN stamp, 20 us later
    assert ev.altitude_m == pytest.approx(5.0 + 0.1 * 30, abs=1e-3)


def test_inverted_levels_and_debounce(tmp_path):
    # idle high, release low; a one-sample glitch at round 10 is not a release
    pwm = lambda i: 1100 if i >= 40 or i == 10 else 1900  # noqa: E731
    log = _log(tmp_path, n=60, params={"RC7_OPTION": 19.0}, rc7=pwm)
    evs = events.load_releases(log)
    assert [round(e.t_s, 5) for e in evs] == [round(T(40) / 1e6 + 20e-6, 5)]
    assert evs[0].pwm_before == 1900.0 and evs[0].pwm_after == 1100.0


def test_gripper_event_and_command_merge_with_pwm(tmp_path):
    extra = [(30, mini_message(0x86, T(30) + 50, 47)),              # EV 47 gripper release
             (50, mini_message(0x87, T(50) + 60, 1, 1, 211, 1.0, 0.0, 0.0, 0.0))]  # CMD 211 release
    log = _log(tmp_path, n=60, params={"RC7_OPTION": 19.0}, extra=extra,
               rc7=lambda i: 1900 if i >= 30 else 1100)
    evs = events.load_releases(log)
    assert [e.source for e in evs] == ["RCIN.C7+EV.47", "CMD.211"]
    assert evs[1].t_s == pytest.approx(T(50) / 1e6 + 60e-6)
    assert evs[1].pwm_before == 1900.0  # the load channel already at its release level
    assert LoadEvent.from_dict(evs[0].to_dict()) == evs[0]


def test_no_load_channel_no_events(tmp_path):
    log = _log(tmp_path, params={"RCMAP_THROTTLE": 3.0})
    assert events.load_releases(log) == []


def test_airborne_fallback_on_altitude(tmp_path):
    # no land-detector events: armed (EV 10 at round 0), airborne while > 0.5 m above the arming altitude
    alt = lambda i: 0.0 if i < 20 or i >= 50 else 3.0  # noqa: E731
    log = _log(tmp_path, n=60, alt=alt, extra=[(0, mini_message(0x86, T(0) + 1, 10))])
    (seg,) = events.airborne_intervals(log)
    # the default altitude (CTUN.Alt) is stamped a few microseconds after BARO
    assert seg.t_start_s == pytest.approx(T(20) / 1e6, abs=1e-4)
    assert seg.t_end_s == pytest.approx(T(50) / 1e6, abs=1e-4)


def test_hover_segments():
    rng = np.random.default_rng(7)
    t = np.arange(0, 20, 0.1)
    y = np.interp(t, [0, 5, 12, 14, 15, 17, 20], [0, 5, 5, 8, 8, 10, 10])
    y = y + np.where((t >= 5) & (t <= 12), rng.uniform(-0.1, 0.1, t.size), 0.0)
    ch = Channel("altitude", "X.Alt", "m", t, y)
    segs = events.hover_segments(ch)
    # hold 5..12 s (noise +/-0.1 inside the +/-0.15 band), 14..15 s too short, 17..20 s
    assert len(segs) == 2, segs
    # on the 1 m/s ramps the 0.3 m band reaches up to 0.3 s beyond the hold
    assert segs[0].t_start_s == pytest.approx(5.0, abs=0.31) and segs[0].t_end_s == pytest.approx(12.0, abs=0.31)
    assert segs[1].t_start_s == pytest.approx(17.0, abs=0.31) and segs[1].t_end_s == pytest.approx(19.9)
    for s in segs:
        m = (t >= s.t_start_s) & (t <= s.t_end_s)
        assert np.ptp(y[m]) <= 0.3 + 1e-12 and s.duration_s >= 2.0
    (tight,) = events.hover_segments(ch, band_m=0.01)  # only the noiseless hold is inside +/-1 cm
    assert tight.t_start_s == pytest.approx(17.0, abs=0.02) and isinstance(tight, Segment)
    with pytest.raises(ConfigError):
        events.hover_segments(ch, band_m=0.0)
