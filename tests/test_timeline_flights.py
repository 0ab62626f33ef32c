"""The flight as it happened (issue 19): records at logging stops placed by file order, flights split
at landings, events in their own boot, boots found once, altitude sources, MSG failsafes, a cut-off
tail, a spliced file and header types; on logs made with the project's writer.

The synthetic logs here write CTUN and BARO at 10 Hz over given spans and put each event record
in the file where its "file time" says, whatever its own time stamp: that is how a firmware that
stamps the re-arm's records stale, or a logger that writes a boot's last records after its last
data, lays out its file.
"""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool import channels, events, summary
from logtool.cli import app
from logtool.errors import ConfigError
from logtool.io import read_log, timeline
from logtool.sim.write import build_log
from tests import oddlogs

EV_ARMED, EV_DISARMED, EV_MAYBE, EV_LANDED, EV_AIRBORNE = 10, 11, 17, 18, 28
ALT_HOLD, STABILIZE = 2, 0
FORMATS = [
    (0, "CTUN", "Qfff", "TimeUS,ThO,DAlt,Alt", "s-mm", "F000"),
    (64, "BARO", "Qf", "TimeUS,Alt", "sm", "F0"),
    (181, "EV", "QB", "TimeUS,Id", "s-", "F-"),
    (122, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn", "s---", "F---"),
    (13, "ERR", "QBB", "TimeUS,Subsys,ECode", "s--", "F--"),
    (130, "GPS", "QBf", "TimeUS,Status,Alt", "s-m", "F-0"),
]


def _us(t: float) -> int:
    return int(round(t * 1e6))


def _writer(records, spans, airborne=(), firmware="ArduCopter V4.5.0 (test)", gps=None):
    """A writer holding 10-Hz CTUN/BARO over ``spans`` (altitude 5 m and throttle 0.5 inside ``airborne``
    spans, else 0) and ``records`` ``(file time, name, values)`` placed in the file by their file time."""
    w = oddlogs.minimal_writer(firmware)
    for f in FORMATS:
        w.define(*f)
    rows = []
    for a, b in spans:
        for t in np.round(np.arange(a, b + 1e-9, 0.1), 3):
            up = any(x <= t <= y for x, y in airborne)
            alt, thr = (5.0, 0.5) if up else (0.0, 0.0)
            rows.append((t, 0, "CTUN", (_us(t), thr, alt, alt)))
            rows.append((t, 0, "BARO", (_us(t), alt)))
            if gps is not None and round(t * 10) % 2 == 0:
                rows.append((t, 0, "GPS", (_us(t),) + gps(t, alt)))
    rows += [(t, 1, name, values) for t, name, values in records]
    rows.sort(key=lambda r: (r[0], r[1]))
    for _, _, name, values in rows:
        w.write(name, *values)
    return w


def _ev(t_file, ev_id, t_stamp=None):
    return (t_file, "EV", (_us(t_file if t_stamp is None else t_stamp), ev_id))


def _mode(t_file, num, t_stamp=None, reason=1):
    return (t_file, "MODE", (_us(t_file if t_stamp is None else t_stamp), num, num, reason))


def _read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_log(path)


# --------------------------------------------------------------- a stop while disarmed
@pytest.fixture(scope="module")
def stop_while_disarmed(tmp_path_factory):
    """Flight 1 (armed 2 s, crash check 50.5 s, disarmed 51 s), logging stopped 52-120 s while disarmed;
    the re-arm writes MODE ALT_HOLD, EV ARMED and ERR radio-failsafe-resolved stamped 52.0 s (stale)
    after the stop; flight 2 from 125 to 190 s."""
    recs = [_mode(2.0, ALT_HOLD), _ev(2.0, EV_ARMED), _ev(5.0, EV_AIRBORNE), _ev(50.0, EV_LANDED),
            (50.5, "ERR", (_us(50.5), 12, 1)), _ev(51.0, EV_DISARMED),
            _mode(119.9, ALT_HOLD, t_stamp=52.0), _ev(119.92, EV_ARMED, t_stamp=52.0),
            (119.94, "ERR", (_us(52.0), 5, 0)),
            _ev(125.0, EV_AIRBORNE), _ev(190.0, EV_LANDED), _ev(191.0, EV_DISARMED)]
    w = _writer(recs, [(0.0, 52.0), (120.0, 200.0)], airborne=[(5.0, 50.0), (125.0, 190.0)])
    return _read(w.save(tmp_path_factory.mktemp("stop") / "stop.bin"))


def test_records_of_the_re_arm_are_placed_where_logging_resumed(stop_while_disarmed):
    log = stop_while_disarmed
    ev = [(e.t_s, e.name, e.placed_after_gap) for e in events.log_events(log)]
    # the re-arm's ARMED was stamped 52.0 s; it sits in the file after the stop, which ends at 120.0 s
    assert (120.0, "ARMED", True) in ev
    assert (51.0, "DISARMED", False) in ev  # written as logging stopped: its own time
    modes = [(m.t_s, m.mode, m.placed_after_gap) for m in events.mode_changes(log)]
    assert modes == [(2.0, "ALT_HOLD", False), (120.0, "ALT_HOLD", True)]
    err = [(e.t_s, e.subsystem, e.placed_after_gap) for e in events.log_errors(log)]
    assert err == [(50.5, "CRASH_CHECK", False), (120.0, "FAILSAFE_RADIO", True)]


def test_two_flights_not_one_armed_interval(stop_while_disarmed):
    log = stop_while_disarmed
    armed = [(s.t_start_s, s.t_end_s) for s in events.armed_intervals(log)]
    assert armed == [(2.0, 51.0), (120.0, 191.0)]
    fl = [(f.t_takeoff_s, f.t_landing_s, f.takeoff, f.landing) for f in events.flights(log)]
    assert fl == [(5.0, 50.0, "EV NOT_LANDED", "EV LAND_COMPLETE"), (125.0, 190.0, "EV NOT_LANDED", "EV LAND_COMPLETE")]
    crash = [f for f in events.failsafes(log) if f.kind == "crash"]
    # the ALT_HOLD of the re-arm is 69.5 s later, not the crash's action (it was 1.5 s later when stamped 52.0)
    assert len(crash) == 1 and crash[0].action_mode is None, crash
    radio = [f for f in events.failsafes(log) if f.kind == "radio"]
    assert radio and radio[0].placed_after_gap and radio[0].t_s == 120.0


def test_inspect_json_says_placed_after_gap(stop_while_disarmed):
    doc = summary.summarize(stop_while_disarmed)
    placed = [e["name"] for e in doc["events"] if e["placed_after_gap"]]
    assert placed == ["ARMED"]
    assert [f["flight"] for f in doc["flights"]] == [1, 2]
    assert {"t_takeoff_s", "t_landing_s", "boot", "takeoff", "landing"} <= set(doc["flights"][0])
    text = CliRunner().invoke(app, ["inspect", str(stop_while_disarmed.path)]).stdout
    assert "flights (2;" in text and "120.00 *" in text and "placed, by file order, where logging resumed" in text


# --------------------------------------------------------------- landings inside one armed interval
def test_landings_split_an_armed_interval(tmp_path):
    recs = [_mode(2.0, ALT_HOLD), _ev(2.0, EV_ARMED), _ev(5.0, EV_AIRBORNE), _ev(30.0, EV_MAYBE),
            _ev(35.0, EV_AIRBORNE), _ev(60.0, EV_AIRBORNE), _ev(90.0, EV_LANDED), _ev(92.0, EV_DISARMED)]
    log = _read(_writer(recs, [(0.0, 95.0)], airborne=[(5.0, 90.0)]).save(tmp_path / "landings.bin"))
    assert [(s.t_start_s, s.t_end_s) for s in events.armed_intervals(log)] == [(2.0, 92.0)]
    fl = [(f.t_takeoff_s, f.t_landing_s, f.landing) for f in events.flights(log)]
    assert fl == [(5.0, 30.0, "EV LAND_COMPLETE_MAYBE (then NOT_LANDED again)"),
                  (35.0, 60.0, "a second NOT_LANDED (the landing between was not logged)"),
                  (60.0, 90.0, "EV LAND_COMPLETE")]
    assert [(s.t_start_s, s.t_end_s) for s in events.airborne_intervals(log)] == [(a, b) for a, b, _ in fl]


def test_a_logging_stop_at_minimum_throttle_is_a_landing(tmp_path):
    """Throttle out 0 from 38 s, nothing logged 40-80 s, airborne again at 80 s (its take-off not logged)."""
    recs = [_mode(2.0, ALT_HOLD), _ev(2.0, EV_ARMED), _ev(5.0, EV_AIRBORNE), _ev(110.0, EV_LANDED),
            _ev(112.0, EV_DISARMED)]
    log = _read(_writer(recs, [(0.0, 40.0), (80.0, 115.0)], airborne=[(5.0, 38.0), (80.0, 110.0)])
                .save(tmp_path / "stop_min.bin"))
    fl = [(f.t_takeoff_s, f.t_landing_s, f.takeoff, f.landing) for f in events.flights(log)]
    assert fl == [(5.0, 40.0, "EV NOT_LANDED", "logging stopped at minimum throttle"),
                  (80.0, 110.0, "logging resumed (the take-off was not logged)", "EV LAND_COMPLETE")]


# --------------------------------------------------------------- several boots
def _boot_bytes(t_end: float) -> bytes:
    """One boot: armed at 2 s, airborne 5 s to t_end - 10 s; its LAND_COMPLETE and DISARMED written
    after its last CTUN/BARO (stamped 0.05 s and 0.1 s after them), as a logger flushing at power-off does."""
    land = t_end - 10.0
    recs = [_mode(2.0, ALT_HOLD), _ev(2.0, EV_ARMED), _ev(5.0, EV_AIRBORNE),
            _ev(t_end + 1.0, EV_LANDED, t_stamp=t_end + 0.05), _ev(t_end + 1.0, EV_DISARMED, t_stamp=t_end + 0.1)]
    return _writer(recs, [(0.0, t_end)], airborne=[(5.0, land)]).getvalue()


def test_events_belong_to_the_boot_of_their_time_base(tmp_path, monkeypatch):
    first, second = _boot_bytes(60.0), _boot_bytes(40.0)
    path = tmp_path / "boots.bin"
    path.write_bytes(first + first + second)
    log = _read(path)
    calls = []
    find = timeline._find_boots
    monkeypatch.setattr(timeline, "_find_boots", lambda lg: calls.append(1) or find(lg))
    doc = summary.summarize(log)
    assert len(calls) == 1  # once per file, whatever the number of boots asked about
    assert [b["offset_start"] for b in doc["boots"]] == [0, len(first), 2 * len(first)]
    for boot in (1, 2, 3):
        names = [e["name"] for e in doc["events"] if e["boot"] == boot]
        # each boot's own LAND_COMPLETE and DISARMED (written after its last data) are in it, not in the next
        assert names == ["ARMED", "NOT_LANDED", "LAND_COMPLETE", "DISARMED"], (boot, names)
    assert [(f["boot"], f["flight"]) for f in doc["flights"]] == [(1, 1), (2, 2), (3, 3)]
    assert doc["flights"][2]["t_landing_s"] == pytest.approx(40.05)


# --------------------------------------------------------------- a log that starts in the air
def _sim_rows_from(t0: float) -> dict:
    """The simulated ALT_HOLD flight (take-off 5 s) with nothing logged before ``t0``: logging enabled in the air
    (the mode logged at the start, as ArduPilot's start-up messages do)."""
    rows = oddlogs._rows()
    us0 = _us(t0)
    for name in oddlogs.DATA + ("EV",):
        rows[name] = [r for r in rows[name] if r[0] >= us0]
    before = [r for r in rows["MODE"] if r[0] < us0]
    rows["MODE"] = [(us0,) + tuple(before[-1][1:])] + [r for r in rows["MODE"] if r[0] >= us0]
    return rows


def test_a_log_that_starts_airborne_is_identified(tmp_path):
    from logtool.workflows.identify import identify_logs

    rows = _sim_rows_from(20.0)
    path = tmp_path / "airborne.bin"
    build_log(dataclasses.replace(oddlogs.base_flight(), rows=rows)).save(path)
    log = _read(path)
    fl = events.flights(log)
    assert len(fl) == 1 and fl[0].takeoff == events.TAKEOFF_AT_START and fl[0].airborne_at_start
    assert fl[0].t_takeoff_s == pytest.approx(20.0, abs=0.01) and fl[0].landing == "EV LAND_COMPLETE"
    src = identify_logs([log]).to_dict()["source"]
    a, b = src["hold_interval"]
    # the hold starts TAKEOFF_MARGIN_S (5 s) after the log's first data, which is in the air
    assert a == pytest.approx(25.0, abs=0.2) and b < fl[0].t_landing_s, src["segment_choice"]
    assert "while airborne 20.0-" in src["segment_choice"]


def test_a_log_in_the_air_from_start_to_end_is_one_flight(tmp_path):
    """No EV, no ARM: logging enabled in the air and stopped in the air (throttle out 0.5 throughout)."""
    log = _read(_writer([], [(30.0, 90.0)], airborne=[(0.0, 100.0)]).save(tmp_path / "air.bin"))
    fl = [(f.t_takeoff_s, f.t_landing_s, f.takeoff, f.landing) for f in events.flights(log)]
    assert fl == [(30.0, 90.0, events.TAKEOFF_AT_START, events.LANDING_AT_END)]
    landed = _read(_writer([], [(30.0, 90.0)], airborne=[(0.0, 70.0)]).save(tmp_path / "air_down.bin"))
    assert [(f.t_takeoff_s, f.t_landing_s) for f in events.flights(landed)] == [(30.0, 70.1)]


# --------------------------------------------------------------- altitude sources
def test_gps_check_uses_only_3d_fix_samples(tmp_path):
    """GPS without a fix (Status 1) reads altitude 0 for the first 20 s; at a 3D fix, 100 m above the barometer."""
    def gps(t, alt):
        return (1, 0.0) if t < 20.0 else (3, 100.0 + alt)

    log = _read(_writer([_ev(2.0, EV_ARMED)], [(0.0, 60.0)], airborne=[(5.0, 50.0)], gps=gps)
                .save(tmp_path / "gps.bin"))
    g = next(a for a in channels.altitude_cross_check(log) if a["source"] == "GPS.Alt")
    assert g["n_without_3d_fix"] == 100 and g["n"] == 201  # 5 Hz: t = 0, 0.2, ..., 19.8 s without a fix
    assert g["agrees"] and g["max_abs_difference_m"] == pytest.approx(0.0, abs=1e-4)
    assert g["offset_removed_m"] == pytest.approx(100.0, abs=1e-4)
    assert "at most 5 m" in channels.agree_rule()


def _offset_ctun(rfnd: bool) -> dict:
    """The simulated flight with CTUN.Alt 20 m above the truth (an inertial altitude gone off), BARO as it was."""
    rows = oddlogs._rows()
    rows["CTUN"] = [r[:6] + (r[6] + 20.0,) + r[7:] for r in rows["CTUN"]]
    if not rfnd:
        rows["RFND"] = []
    return rows


def test_identification_takes_the_altitude_the_rangefinder_confirms(tmp_path):
    from logtool.sysid import data

    path = tmp_path / "ctun_off.bin"
    build_log(dataclasses.replace(oddlogs.base_flight(), rows=_offset_ctun(rfnd=True))).save(path)
    log = _read(path)
    source, note = channels.identification_altitude(log)
    assert source == "BARO.Alt" and "RFND.Dist agrees with BARO.Alt" in note
    built = data.build([log])
    assert built.output == "BARO.Alt" and any("BARO.Alt used" in n for n in built.notes)


def test_identification_refuses_two_disagreeing_altitudes_naming_both(tmp_path):
    path = tmp_path / "ctun_off_norfnd.bin"
    flight = dataclasses.replace(oddlogs.base_flight(), rows=_offset_ctun(rfnd=False))
    build_log(flight).save(path)
    r = CliRunner().invoke(app, ["identify", str(path), "--out", str(tmp_path / "m.json")])
    assert r.exit_code == 1
    assert "CTUN.Alt and BARO.Alt differ by 20" in r.stderr and "--output CTUN.Alt or --output BARO.Alt" in r.stderr


# --------------------------------------------------------------- failsafes from MSG texts
PLANE_TEXTS = [(10.0, "Failsafe - Short event on", "short event", "occurred"),
               (12.0, "Failsafe - Short event off", "short event", "resolved"),
               (20.0, "Low Battery 10.50V Used 1234 mAh", "battery", "occurred"),
               (25.0, "EKF3 IMU0 initialised", None, None)]
COPTER_TEXTS = [(10.0, "Radio Failsafe", "radio", "occurred"), (11.0, "Radio Failsafe Cleared", "radio", "resolved"),
                (30.0, "Battery 1 is critical 9.90V used 2000 mAh", "battery", "occurred"),
                (40.0, "GCS Failsafe - Disarming", "gcs", "occurred")]


@pytest.mark.parametrize("firmware,texts", [("ArduPlane V3.9.8 (test)", PLANE_TEXTS),
                                             ("ArduCopter V4.5.0 (test)", COPTER_TEXTS)])
def test_msg_texts_of_failsafes_are_failsafes(tmp_path, firmware, texts):
    recs = [(t, "MSG", (_us(t), text)) for t, text, _, _ in texts]
    log = _read(_writer(recs, [(0.0, 50.0)], firmware=firmware).save(tmp_path / "msg.bin"))
    got = [(f.t_s, f.kind, f.state, f.source) for f in events.failsafes(log)]
    assert got == [(t, kind, state, f"MSG '{text}'") for t, text, kind, state in texts if kind], got


# --------------------------------------------------------------- a cut-off tail, header types
def test_a_cut_off_tail_is_one_sized_note(tmp_path):
    data = _writer([_ev(2.0, EV_ARMED)], [(0.0, 30.0)]).getvalue()
    path = tmp_path / "cut.bin"
    path.write_bytes(data[:-5])  # the last message, a BARO of 15 bytes, loses 5
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_log(path)
    said = [str(w.message) for w in caught]
    note = "cut off: the last message is 5 bytes short (10 of its 15 bytes written)"
    assert said == [f"{path}: {note}"], said  # not "damaged log": the inside of the file is whole
    r = CliRunner().invoke(app, ["inspect", str(path), "--json"])
    assert r.exit_code == 0
    assert json.loads(r.stdout)["notes"].count(note) == 1 and note not in r.stderr
    assert log.counts["BARO"] == 300  # the cut one is not read


def test_header_types_get_a_count_not_a_rate(tmp_path):
    log = _read(_writer([_ev(2.0, EV_ARMED)], [(0.0, 30.0)]).save(tmp_path / "head.bin"))
    msgs = summary.summarize(log)["messages"]
    for name in ("FMT", "FMTU", "UNIT", "MULT"):
        assert msgs[name]["rate_hz"] is None and msgs[name]["count"] > 0, (name, msgs[name])
    assert msgs["CTUN"]["rate_hz"] == pytest.approx(10.0, rel=1e-3)


# --------------------------------------------------------------- a spliced file
def test_a_spliced_file_says_what_it_looks_like(tmp_path):
    first = _writer([_ev(2.0, EV_ARMED)], [(0.0, 30.0)]).getvalue()
    w = oddlogs.minimal_writer()
    w.define(64, "POS", "Qff", "TimeUS,Lat,Lng", "s--", "F--")  # id 64 is BARO in the first log
    w.define(0, "CTUN", "Qfff", "TimeUS,ThO,DAlt,Alt", "s-mm", "F000")
    for t in np.arange(0.0, 20.0, 0.1):
        w.write("POS", _us(t), 1.0, 2.0)
        w.write("CTUN", _us(t), 0.0, 0.0, 0.0)
    path = tmp_path / "spliced.bin"
    path.write_bytes(first + w.getvalue())
    r = CliRunner().invoke(app, ["inspect", str(path), "--json"])
    assert r.exit_code == 0, r.output
    notes = json.loads(r.stdout)["notes"]
    assert any(n.startswith("looks like two or more logs spliced into one file") and "(POS)" in n for n in notes), notes


# --------------------------------------------------------------- --flight
@pytest.fixture(scope="module")
def two_flights(tmp_path_factory):
    """The simulated flight twice in one boot: the second 150 s after the first."""
    rows = oddlogs._rows()
    shift = _us(150.0)
    for name in oddlogs.DATA + ("EV", "MODE"):
        rows[name] = rows[name] + [(r[0] + shift,) + tuple(r[1:]) for r in rows[name]]
    path = tmp_path_factory.mktemp("two") / "two.bin"
    build_log(dataclasses.replace(oddlogs.base_flight(), rows=rows)).save(path)
    return path


def test_identify_and_evaluate_take_a_flight(two_flights, tmp_path):
    from logtool.workflows.flight import evaluate_log

    log = _read(two_flights)
    fl = events.file_flights(log)
    assert [f.flight for _, f in fl] == [1, 2]
    sub = events.select_flight(log, 2)
    assert sub.flight == 2 and sub.t_start_s > fl[0][1].t_landing_s
    assert [(s.t_start_s, s.t_end_s) for s in events.airborne_intervals(sub)] == [
        (fl[1][1].t_takeoff_s, fl[1][1].t_landing_s)]
    out = tmp_path / "m2.json"
    r = CliRunner().invoke(app, ["identify", str(two_flights), "--flight", "2", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["source"]["options"]["flight"] == 2 and doc["source"]["logs"][0]["flight"] == 2
    a, b = doc["source"]["hold_interval"]
    assert fl[1][1].t_takeoff_s < a < b < fl[1][1].t_landing_s  # inside flight 2, 150 s after flight 1
    # evaluate scores the release of the flight asked for: 60 s into flight 1, 210 s into flight 2
    # (not the load PWM's return to idle at 150 s, on the ground between them)
    for n, t_release in ((1, 60), (2, 210)):
        _, records, skip = evaluate_log(two_flights, flight=n)
        assert skip is None, skip
        releases = {round(r["release_t_s"]) for r in records if r.get("release_t_s") is not None}
        assert releases == {t_release}, (n, releases)
    with pytest.raises(ConfigError, match=r"--flight 1 is in boot 1 of two.bin, not in --boot 2"):
        events.select_flight(log, 1, boot=2)
    with pytest.raises(ConfigError, match=r"--flight 3: two.bin holds 2 flight\(s\)"):
        events.select_flight(log, 3)


def test_flight_out_of_range_is_one_line(two_flights, tmp_path):
    r = CliRunner().invoke(app, ["identify", str(two_flights), "--flight", "5", "--out", str(tmp_path / "m.json")])
    assert r.exit_code == 1
    assert r.stderr.strip().splitlines()[-1].startswith("logtool: error: --flight 5: two.bin holds 2 flight(s)")
    r = CliRunner().invoke(app, ["evaluate", str(two_flights), "--flight", "9", "--out", str(tmp_path / "ev")])
    assert r.exit_code == 1 and "--flight 9: two.bin holds 2 flight(s)" in r.stderr, r.stderr
    r = CliRunner().invoke(app, ["evaluate", str(two_flights), "--flight", "2", "--out", str(tmp_path / "ev2"),
                                 "--json"])
    assert r.exit_code == 0, r.output
    records = json.loads((tmp_path / "ev2" / "results.json").read_text())["records"]
    assert {round(x["release_t_s"]) for x in records if x.get("source") == "flight"} == {210}


# --------------------------------------------------------------- the shared real logs
#: flights per shared log, from their EV records (NOT_LANDED to LAND_COMPLETE or DISARMED, read with pymavlink)
REAL_FLIGHTS = {
    "copter-3.3-althold.bin": [(10.49, 242.95), (244.95, 246.29)],
    "copter-3.4.4-rc1.bin": [(228.08, 375.27)],
    "copter-3.6.4-auto-mission.bin": [(214.28, 251.43), (886.92, 909.33)],
    "copter-4.1.3-althold-loiter-auto.bin": [(374.66, 468.33)],
    "copter-4.3.6-loiter-rtl.bin": [(1052.09, 1124.96)],
    "copter-4.5.7-althold-poshold-a.bin": [(212.72, 305.25)],
    "copter-4.5.7-althold-poshold-b.bin": [(320.29, 388.50)],
    "copter-4.6.2-short.bin": [],
}


@pytest.mark.parametrize("name", sorted(REAL_FLIGHTS))
def test_inspect_lists_the_flights_of_every_shared_log(name):
    from tests.conftest import real_log

    r = CliRunner().invoke(app, ["inspect", str(real_log(name)), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    got = [(round(f["t_takeoff_s"], 2), round(f["t_landing_s"], 2)) for f in doc["flights"]]
    assert got == REAL_FLIGHTS[name], got
    for f in doc["flights"]:
        assert f["boot"] == 1 and f["takeoff"] == "EV NOT_LANDED" and f["landing"].startswith("EV ")
    for header in ("FMT", "FMTU", "UNIT", "MULT", "PARM"):
        if header in doc["messages"]:
            assert doc["messages"][header]["rate_hz"] is None, (header, doc["messages"][header])
    assert all("damaged" not in n for n in doc["notes"])
