"""``logtool inspect`` for a flight-test engineer: ERR/EV names, failsafes, gaps, boots, chatter,
hovers, altitude cross-check, vehicle type; on logs built with the project's own writer."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool import channels, events
from logtool.cli import app
from logtool.io import read_log, timeline
from tests import oddlogs
from tests.conftest import real_log

JSON_KEYS = {"errors", "events", "gaps", "boots", "altitude_sources", "vehicle_type", "failsafes"}


def _inspect_json(path):
    r = CliRunner().invoke(app, ["inspect", str(path), "--json"])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout), r


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("odd")
    return {name: getattr(oddlogs, name)(d) for name in
            ("normal", "with_gap", "two_boots", "chatter", "plane", "with_errors")}


def test_err_names_and_failsafes(logs):
    doc, r = _inspect_json(logs["with_errors"])
    assert JSON_KEYS <= set(doc)
    got = [(e["t_s"], e["subsystem"], e["code"], e["name"]) for e in doc["errors"]]
    # names: ArduPilot AP_Logger.h LogErrorSubsystem / LogErrorCode
    assert got == [(70.0, "FAILSAFE_BATT", 1, "FAILSAFE_OCCURRED"), (75.0, "EKFCHECK", 2, "EKFCHECK_BAD_VARIANCE"),
                   (76.0, "EKFCHECK", 0, "EKFCHECK_VARIANCE_CLEARED"), (90.0, "CRASH_CHECK", 1, "CRASH_CHECK_CRASH")]
    fs = {(f["kind"], f["state"]): f for f in doc["failsafes"]}
    batt = fs[("battery", "occurred")]
    # the ERR and the LAND's mode reason BATTERY_FAILSAFE are one failsafe, listed once
    assert [f["kind"] for f in doc["failsafes"]].count("battery") == 1, doc["failsafes"]
    assert batt["action_mode"] == "LAND" and batt["action_t_s"] == pytest.approx(70.0, abs=1e-3)
    assert ("ekf variance", "occurred") in fs and ("ekf variance", "resolved") in fs and ("crash", "occurred") in fs
    land = [m for m in doc["modes"] if m["mode"] == "LAND"][0]
    assert land["reason_name"] == "BATTERY_FAILSAFE"
    text = CliRunner().invoke(app, ["inspect", str(logs["with_errors"])]).stdout
    assert "FAILSAFE_BATT (6)" in text and "CRASH_CHECK_CRASH" in text and "-> LAND" in text


def test_error_names_of_mode_and_unknown_codes():
    assert events.error_name("FLIGHT_MODE", 9) == "MODE_CHANGE_REFUSED (mode LAND)"
    assert events.error_name("RADIO", 2) == "RADIO_LATE_FRAME"
    assert events.error_name("GPS", 4) == "UNHEALTHY"
    assert events.error_name("GPS", 77) == "CODE_77"


def test_ev_names_on_the_simulated_flight(logs):
    doc, _ = _inspect_json(logs["normal"])
    assert [e["name"] for e in doc["events"]] == ["ARMED", "NOT_LANDED", "GRIPPER_RELEASE", "LAND_COMPLETE",
                                                  "DISARMED"]
    assert doc["errors"] == [] and doc["gaps"] == [] and len(doc["boots"]) == 1
    assert doc["vehicle_type"] == "copter"


def test_auto_mission_lists_its_16_events_by_name():
    doc, _ = _inspect_json(real_log("copter-3.6.4-auto-mission.bin"))
    names = [e["name"] for e in doc["events"]]
    # ../shared/logs/README.md: EV 16; ids 10, 57, 15, 28, 62, 17, 18, 11 twice (two flights)
    assert len(names) == 16
    assert names[:8] == ["ARMED", "MOTORS_INTERLOCK_ENABLED", "AUTO_ARMED", "NOT_LANDED", "EKF_YAW_RESET",
                         "LAND_COMPLETE_MAYBE", "LAND_COMPLETE", "DISARMED"]
    assert names[8:] == names[:8]
    # the AUTO hover is one segment, not two split by a 0.1-s dip out of the band
    assert any(h["t_start_s"] < 219 and h["t_end_s"] > 244 for h in doc["hover_segments"]), doc["hover_segments"]
    # between its two flights (disarmed at 251.4 s, armed at 879.3 s) nothing periodic was logged for ~628 s
    star = [g for g in doc["gaps"] if g["message"] == "*"]
    assert len(star) == 1 and 620 < star[0]["duration_s"] < 640, star


def test_gap_found_and_rates_over_logged_time(logs):
    doc, r = _inspect_json(logs["with_gap"])
    ctun = [g for g in doc["gaps"] if g["message"] == "CTUN"]
    assert len(ctun) == 1, doc["gaps"]
    # CTUN at 25 Hz: the last sample before 50 s is at 49.96 s and the first after 80 s at 80.04 s
    assert ctun[0]["t_s"] == pytest.approx(50.0, abs=0.05) and ctun[0]["duration_s"] == pytest.approx(30.0, abs=0.1)
    assert any(g["message"] == "*" for g in doc["gaps"])
    # 25 Hz over the time logged, not count / span (which would say 18.75 Hz)
    assert doc["messages"]["CTUN"]["rate_hz"] == pytest.approx(25.0, rel=0.01)
    text = CliRunner().invoke(app, ["inspect", str(logs["with_gap"])]).stdout
    assert "logging gaps" in text and "nothing logged" in text


def test_gap_rule_is_a_multiple_of_the_median_interval():
    t = np.concatenate([np.arange(0, 10, 0.1), np.arange(10.5, 20, 0.1)])  # 0.6 s step: > 5 x 0.1 s? no: < 1 s
    gaps, periodic = timeline._gaps_of(t)
    assert periodic and gaps == []
    t = np.concatenate([np.arange(0, 10, 0.1), np.arange(12.0, 20, 0.1)])  # 2.1 s > max(5 x 0.1, 1 s)
    gaps, _ = timeline._gaps_of(t)
    assert len(gaps) == 1 and gaps[0][1] - gaps[0][0] == pytest.approx(2.1, abs=1e-9)


def test_two_boots_are_two_flights(logs, tmp_path):
    doc, _ = _inspect_json(logs["two_boots"])
    assert [b["boot"] for b in doc["boots"]] == [1, 2]
    for b in doc["boots"]:
        assert b["t_start_s"] == pytest.approx(0.05, abs=0.1) and b["t_end_s"] == pytest.approx(120.0, abs=0.1)
        assert b["n_armed"] == 1 and b["n_airborne"] == 1
    assert [a["boot"] for a in doc["armed_intervals"]] == [1, 2]
    assert doc["duration_s"] == pytest.approx(2 * 120.0, abs=0.5)
    log = read_log(logs["two_boots"])
    one = timeline.select_boot(log, 2)
    assert one.counts["CTUN"] == read_log(logs["normal"]).counts["CTUN"]
    t = one["CTUN"]["t"].to_numpy()
    assert np.all(np.diff(t) > 0)  # one boot's times only
    with pytest.raises(Exception, match="holds 2 boot"):
        timeline.select_boot(log, 3)


def test_chatter_is_merged(logs):
    log = read_log(logs["chatter"])
    t, ids = events._events(log)
    sel = np.isin(ids, (events.EV_NOT_LANDED, events.EV_LAND_COMPLETE, events.EV_DISARMED))
    raw = events._intervals(t[sel], ids[sel] == events.EV_NOT_LANDED, log.t_end_s)
    assert len(raw) > 50  # the land detector's 10-ms flickers
    air = events.airborne_intervals(log)
    assert len(air) == 1, air
    normal = events.airborne_intervals(read_log(logs["normal"]))
    assert air[0].t_start_s == pytest.approx(normal[0].t_start_s) and air[0].t_end_s == pytest.approx(normal[0].t_end_s)


def test_hover_segments_merged_across_short_dips():
    t = np.arange(0, 20, 0.1)
    v = np.full(t.size, 3.0)
    v[100] = 3.5  # one sample out of the band
    segs = events.hover_segments(channels.Channel("altitude", "CTUN.Alt", "m", t, v))
    assert len(segs) == 1 and segs[0].t_start_s == 0.0 and segs[0].t_end_s == pytest.approx(19.9)
    v2 = np.where(t < 10, 3.0, 5.0)  # two levels 2 m apart: two hovers
    assert len(events.hover_segments(channels.Channel("altitude", "CTUN.Alt", "m", t, v2))) == 2


def test_plane_is_inspected_without_hovers(logs):
    doc, _ = _inspect_json(logs["plane"])
    assert doc["vehicle_type"] == "plane" and doc["hover_segments"] == []
    assert any("need a multicopter" in n for n in doc["notes"])


def test_altitude_sources_disagree_warning(tmp_path):
    w = oddlogs.minimal_writer()
    w.define(130, "CTUN", "Qff", "TimeUS,DAlt,Alt", "smm", "F00")
    w.define(64, "BARO", "Qf", "TimeUS,Alt", "sm", "F0")
    for k in range(300):
        t = 1.0 + 0.1 * k
        w.write("CTUN", int(t * 1e6), 3.0, -19.6)  # the EKF altitude far below ...
        w.write("BARO", int(t * 1e6) + 10, 28.0)  # ... what the barometer reads
    p = w.save(tmp_path / "alt.bin")
    doc, r = _inspect_json(p)
    baro = [a for a in doc["altitude_sources"] if a["source"] == "BARO.Alt"][0]
    assert baro["agrees"] is False and baro["p95_abs_difference_m"] == pytest.approx(47.6, abs=0.01)
    assert "altitude sources disagree" in r.stderr and "BARO.Alt" in r.stderr
