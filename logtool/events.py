"""What happened in a flight: modes, events, errors, failsafes, armed and airborne intervals,
load releases, hovers.

All times are seconds since boot (the log's ``t``).  ArduCopter event ids
(``EV.Id``, from ArduPilot's ``LogEvent``): 10 armed, 11 disarmed, 18 land
complete, 28 not landed (the land detector says airborne), 46 gripper grab,
47 gripper release; every id is named from :data:`EV_NAMES`.  ``ERR``
messages (``Subsys``, ``ECode``) are named from ArduPilot's
``LogErrorSubsystem`` and ``LogErrorCode`` (:data:`ERR_SUBSYSTEMS`,
:func:`error_name`), ``MODE.Rsn`` from ``ModeReason`` (:data:`MODE_REASONS`).
Mission gripper commands are ``CMD`` with ``CId`` 211
(``MAV_CMD_DO_GRIPPER``; ``Prm2`` 0 is release, 1 grab).

Chatter: the land detector of some firmware toggles for a few milliseconds
around touch-down and take-off.  Armed and airborne intervals separated by
less than :data:`CHATTER_S` are merged, and shorter ones dropped; 1 s is
ArduCopter's own land-detector trigger time (``LAND_DETECTOR_TRIGGER_SEC``),
the shortest "landed" a real landing can produce.
"""

from __future__ import annotations

import re
from collections import deque
from dataclasses import asdict, dataclass, replace

import numpy as np
from pymavlink import mavutil

from . import channels as _channels
from ._jsonio import dataclass_from_json
from .io import timeline as _timeline
from .errors import ChannelError, ConfigError

EV_ARMED, EV_DISARMED = 10, 11
EV_LAND_COMPLETE_MAYBE, EV_LAND_COMPLETE, EV_NOT_LANDED = 17, 18, 28
EV_GRIPPER_RELEASE = 47
CMD_DO_GRIPPER = 211
#: a PWM move smaller than this (us) is not a switch between two levels
MIN_PWM_STEP_US = 100.0
#: a PWM level must hold this long (s) to count (debounce)
DEBOUNCE_S = 0.3
#: events from different sources closer than this (s) are one release
MERGE_S = 1.0
#: airborne fallback (no land-detector events): this far (m) above the altitude at arming
AIRBORNE_MARGIN_M = 0.5
#: armed/airborne intervals (and the breaks between them) shorter than this (s) are chatter
CHATTER_S = 1.0
#: a mode change within this long (s) after a failsafe is the failsafe's action
FAILSAFE_ACTION_S = 2.0

#: ArduPilot's ``LogEvent`` ids (AP_Logger.h; ArduCopter/defines.h ``DATA_*`` before 4.0).
EV_NAMES = {
    7: "AP_STATE", 8: "SYSTEM_TIME_SET", 9: "INIT_SIMPLE_BEARING", 10: "ARMED", 11: "DISARMED",
    15: "AUTO_ARMED", 16: "TAKEOFF", 17: "LAND_COMPLETE_MAYBE", 18: "LAND_COMPLETE", 19: "LOST_GPS",
    21: "FLIP_START", 22: "FLIP_END", 25: "SET_HOME", 26: "SET_SIMPLE_ON", 27: "SET_SIMPLE_OFF",
    28: "NOT_LANDED", 29: "SET_SUPERSIMPLE_ON", 30: "AUTOTUNE_INITIALISED", 31: "AUTOTUNE_OFF",
    32: "AUTOTUNE_RESTART", 33: "AUTOTUNE_SUCCESS", 34: "AUTOTUNE_FAILED", 35: "AUTOTUNE_REACHED_LIMIT",
    36: "AUTOTUNE_PILOT_TESTING", 37: "AUTOTUNE_SAVEDGAINS", 38: "SAVE_TRIM", 39: "SAVEWP_ADD_WP",
    40: "SAVEWP_CLEAR_MISSION_RTL", 41: "FENCE_ENABLE", 42: "FENCE_DISABLE", 43: "ACRO_TRAINER_OFF",
    44: "ACRO_TRAINER_LEVELING", 45: "ACRO_TRAINER_LIMITED", 46: "GRIPPER_GRAB", 47: "GRIPPER_RELEASE",
    49: "PARACHUTE_DISABLED", 50: "PARACHUTE_ENABLED", 51: "PARACHUTE_RELEASED",
    52: "LANDING_GEAR_DEPLOYED", 53: "LANDING_GEAR_RETRACTED", 54: "MOTORS_EMERGENCY_STOPPED",
    55: "MOTORS_EMERGENCY_STOP_CLEARED", 56: "MOTORS_INTERLOCK_DISABLED", 57: "MOTORS_INTERLOCK_ENABLED",
    58: "ROTOR_RUNUP_COMPLETE", 59: "ROTOR_SPEED_BELOW_CRITICAL", 60: "EKF_ALT_RESET",
    61: "LAND_CANCELLED_BY_PILOT", 62: "EKF_YAW_RESET", 63: "AVOIDANCE_ADSB_ENABLE",
    64: "AVOIDANCE_ADSB_DISABLE", 65: "AVOIDANCE_PROXIMITY_ENABLE", 66: "AVOIDANCE_PROXIMITY_DISABLE",
    67: "GPS_PRIMARY_CHANGED", 68: "WINCH_RELAXED", 69: "WINCH_LENGTH_CONTROL", 70: "WINCH_RATE_CONTROL",
    71: "ZIGZAG_STORE_A", 72: "ZIGZAG_STORE_B", 73: "LAND_REPO_ACTIVE", 74: "STANDBY_ENABLE",
    75: "STANDBY_DISABLE", 80: "FENCE_FLOOR_ENABLE", 81: "FENCE_FLOOR_DISABLE",
    163: "SURFACED", 164: "NOT_SURFACED", 165: "BOTTOMED", 166: "NOT_BOTTOMED",
}

#: ArduPilot's ``LogErrorSubsystem`` (AP_Logger.h).
ERR_SUBSYSTEMS = {
    1: "MAIN", 2: "RADIO", 3: "COMPASS", 4: "OPTFLOW", 5: "FAILSAFE_RADIO", 6: "FAILSAFE_BATT",
    7: "FAILSAFE_GPS", 8: "FAILSAFE_GCS", 9: "FAILSAFE_FENCE", 10: "FLIGHT_MODE", 11: "GPS",
    12: "CRASH_CHECK", 13: "FLIP", 14: "AUTOTUNE", 15: "PARACHUTES", 16: "EKFCHECK",
    17: "FAILSAFE_EKFINAV", 18: "BARO", 19: "CPU", 20: "FAILSAFE_ADSB", 21: "TERRAIN", 22: "NAVIGATION",
    23: "FAILSAFE_TERRAIN", 24: "EKF_PRIMARY", 25: "THRUST_LOSS_CHECK", 26: "FAILSAFE_SENSORS",
    27: "FAILSAFE_LEAK", 28: "PILOT_INPUT", 29: "FAILSAFE_VIBE", 30: "INTERNAL_ERROR",
    31: "FAILSAFE_DEADRECKON",
}

# ``LogErrorCode``: the general codes, and those a subsystem gives its own meaning
_ERR_GENERAL = {0: "ERROR_RESOLVED", 1: "FAILED_TO_INITIALISE", 4: "UNHEALTHY"}
_ERR_SPECIFIC = {
    "RADIO": {2: "RADIO_LATE_FRAME"},
    "MAIN": {1: "MAIN_INS_DELAY"},
    "CRASH_CHECK": {1: "CRASH_CHECK_CRASH", 2: "CRASH_CHECK_LOSS_OF_CONTROL"},
    "FLIP": {2: "FLIP_ABANDONED"},
    "TERRAIN": {2: "MISSING_TERRAIN_DATA"},
    "NAVIGATION": {2: "FAILED_TO_SET_DESTINATION", 3: "RESTARTED_RTL", 4: "FAILED_CIRCLE_INIT",
                   5: "DEST_OUTSIDE_FENCE", 6: "RTL_MISSING_RNGFND"},
    "INTERNAL_ERROR": {1: "INTERNAL_ERRORS_DETECTED"},
    "PARACHUTES": {2: "PARACHUTE_TOO_LOW", 3: "PARACHUTE_LANDED"},
    "EKFCHECK": {0: "EKFCHECK_VARIANCE_CLEARED", 2: "EKFCHECK_BAD_VARIANCE"},
    "BARO": {2: "BARO_GLITCH"},
    "GPS": {2: "GPS_GLITCH"},
}

#: ArduPilot's ``ModeReason`` (AP_Vehicle/ModeReason.h; ArduCopter's ``mode_reason_t`` before 4.0).
MODE_REASONS = {
    0: "UNKNOWN", 1: "RC_COMMAND", 2: "GCS_COMMAND", 3: "RADIO_FAILSAFE", 4: "BATTERY_FAILSAFE",
    5: "GCS_FAILSAFE", 6: "EKF_FAILSAFE", 7: "GPS_GLITCH", 8: "MISSION_END", 9: "THROTTLE_LAND_ESCAPE",
    10: "FENCE_BREACHED", 11: "TERRAIN_FAILSAFE", 12: "BRAKE_TIMEOUT", 13: "FLIP_COMPLETE",
    14: "AVOIDANCE", 15: "AVOIDANCE_RECOVERY", 16: "THROW_COMPLETE", 17: "TERMINATE", 18: "TOY_MODE",
    19: "CRASH_FAILSAFE", 25: "FAILSAFE", 26: "INITIALISED", 29: "LEAK_FAILSAFE",
}


def error_name(subsystem: str, code: int) -> str:
    """ArduPilot's name of error ``code`` of ``subsystem`` (a :data:`ERR_SUBSYSTEMS` name).

    Failsafe subsystems log 1 when the failsafe occurs and 0 when it is
    resolved; ``FLIGHT_MODE`` logs the number of the mode it could not enter,
    ``EKF_PRIMARY`` the EKF core that became primary.
    """
    if subsystem.startswith("FAILSAFE_"):
        return {0: "FAILSAFE_RESOLVED", 1: "FAILSAFE_OCCURRED"}.get(code, f"CODE_{code}")
    if subsystem == "FLIGHT_MODE":
        return f"MODE_CHANGE_REFUSED (mode {_MODE_NAMES.get(code, code)})" if code else "ERROR_RESOLVED"
    if subsystem == "EKF_PRIMARY":
        return f"EKF_PRIMARY_CHANGED (core {code})"
    return _ERR_SPECIFIC.get(subsystem, {}).get(code) or _ERR_GENERAL.get(code, f"CODE_{code}")


@dataclass(frozen=True)
class ModeChange:
    """One MODE message: the flight mode entered at ``t_s``."""

    t_s: float
    mode: str
    mode_num: int
    reason: int | None = None
    reason_name: str | None = None
    placed_after_gap: bool = False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModeChange":
        return cls(**d)


@dataclass(frozen=True)
class LogEvent:
    """One EV message: ArduPilot event ``id`` and its name."""

    t_s: float
    id: int
    name: str
    placed_after_gap: bool = False

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LogErrorEvent:
    """One ERR message: subsystem (name and number), error code and its name."""

    t_s: float
    subsystem: str
    subsystem_id: int
    code: int
    name: str
    placed_after_gap: bool = False

    @property
    def is_failsafe(self) -> bool:
        return self.subsystem.startswith("FAILSAFE_")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Failsafe:
    """A failsafe: what (``kind``, e.g. ``battery``), ``occurred`` or ``resolved``, and the mode it led to."""

    t_s: float
    kind: str
    state: str
    source: str
    action_mode: str | None = None
    action_t_s: float | None = None
    placed_after_gap: bool = False

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Segment:
    """A time interval [``t_start_s``, ``t_end_s``]."""

    t_start_s: float
    t_end_s: float

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s

    def to_dict(self) -> dict:
        return {"t_start_s": self.t_start_s, "t_end_s": self.t_end_s}

    @classmethod
    def from_dict(cls, d: dict) -> "Segment":
        return cls(float(d["t_start_s"]), float(d["t_end_s"]))


@dataclass(frozen=True)
class LoadEvent:
    """A load release: when, seen where, PWM before and after, altitude then (NaN if unknown)."""

    t_s: float
    source: str
    pwm_before: float
    pwm_after: float
    altitude_m: float

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LoadEvent":
        return dataclass_from_json(cls, d)


_MODE_NAMES = dict(mavutil.mode_mapping_acm)


def _mode_names(log) -> dict:
    mav_type = getattr(log, "mav_type", mavutil.mavlink.MAV_TYPE_QUADROTOR)
    return mavutil.mode_mapping_bynumber(mav_type) or mavutil.mode_mapping_acm


#: the types whose records at a logging stop are placed by file order (:func:`placed_times`)
PLACED_TYPES = ("EV", "MODE", "ERR", "MSG")


def placed_times(log, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The times of the records of ``name`` (one of :data:`PLACED_TYPES`) and which were placed after a gap.

    When logging stops while disarmed and resumes at re-arm, the records the
    re-arm writes (``EV ARMED``, ``MODE``, ``ERR``, ``MSG``) sit in the file
    after the stop but carry no newer time than the data before it (untimed,
    or stamped stale).  File order places them: of the records in one stop
    (:func:`logtool.io.timeline.resumptions`), those after the stop's last
    ``EV DISARMED`` (all of them when it has none: nothing was logged while
    stopped) take the time logging resumed, and are flagged.  Records up to
    the ``DISARMED`` keep their time: they were written as logging stopped.
    """
    placed = _placement(log)
    if name in placed:
        return placed[name]
    t = log[name]["t"].to_numpy(dtype=float)
    return t, np.zeros(t.size, dtype=bool)


def _placement(log) -> dict:
    cached = getattr(log, "_events_placement", None)
    if cached is not None:
        return cached
    out: dict = {}
    slots: dict[int, list] = {}
    for name in PLACED_TYPES:
        if name not in log:
            continue
        df = log[name]
        t = df["t"].to_numpy(dtype=float).copy()
        out[name] = (t, np.zeros(t.size, dtype=bool))
        offs = _timeline.offsets_of(log, name)
        if offs is None or offs.size != t.size:
            continue
        slot, t_res = _timeline.resumptions(log, offs, t)
        disarm = np.zeros(t.size, dtype=bool)
        if name == "EV" and "Id" in df and df["Id"].dtype.kind in "iu":
            disarm = df["Id"].to_numpy() == EV_DISARMED
        for j in np.flatnonzero(slot >= 0):
            slots.setdefault(int(slot[j]), []).append((int(offs[j]), name, int(j), float(t_res[j]), bool(disarm[j])))
    for recs in slots.values():
        recs.sort()
        last = max((k for k, r in enumerate(recs) if r[4]), default=-1)
        for _, name, j, t_res, _ in recs[last + 1:]:
            out[name][0][j] = t_res
            out[name][1][j] = True
    try:
        log._events_placement = out
    except AttributeError:  # a log object that takes no attributes: placed again when asked
        pass
    return out


def mode_changes(log) -> list[ModeChange]:
    """Every MODE message, with the vehicle's mode name (ArduCopter names for copters)."""
    if "MODE" not in log:
        return []
    df = log["MODE"]
    names = _mode_names(log)
    num_col = "ModeNum" if "ModeNum" in df else ("Mode" if "Mode" in df else None)
    if num_col is None:  # a MODE format without its mode field: no mode changes to read
        return []
    times, placed = placed_times(log, "MODE")
    out = []
    for k in range(len(df)):
        raw = df[num_col].iloc[k]
        if isinstance(raw, str):
            num, name = -1, raw.upper()
        else:
            num = _integer(raw)
            if num is None:
                continue  # a damaged value: not a mode
            name = names.get(num, f"MODE{num}")
        reason = _integer(df["Rsn"].iloc[k]) if "Rsn" in df else None
        why = None if reason is None else MODE_REASONS.get(reason, f"REASON_{reason}")
        out.append(ModeChange(float(times[k]), name, num, reason, why, bool(placed[k])))
    return sorted(out, key=lambda m: m.t_s)


def _integer(value) -> int | None:
    """``value`` as an int when it is a finite whole number of a plain kind, else None."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        return None
    if not np.isfinite(value) or float(value) != int(value):
        return None
    return int(value)


def _log_end(log) -> float:
    end = getattr(log, "t_end_s", None)
    return float(end) if end is not None else float("inf")


def _events(log, with_placed: bool = False):
    """(times, ids) of the EV records in time order (file order among equal times), placed at logging stops."""
    none = np.zeros(0), np.zeros(0, dtype=np.int64)
    if "EV" not in log:
        return none + (np.zeros(0, dtype=bool),) if with_placed else none
    ev = log["EV"]
    if "Id" not in ev or ev["Id"].dtype.kind not in "iu":  # an EV format without an integer Id
        return none + (np.zeros(0, dtype=bool),) if with_placed else none
    t, placed = placed_times(log, "EV")
    order = np.argsort(t, kind="stable")
    ids = ev["Id"].to_numpy().astype(np.int64)[order]
    return (t[order], ids, placed[order]) if with_placed else (t[order], ids)


def log_events(log) -> list[LogEvent]:
    """Every EV message with its ArduPilot name (``EV_<id>`` for an id the table does not know)."""
    t, ids, placed = _events(log, with_placed=True)
    return [LogEvent(float(ti), int(i), EV_NAMES.get(int(i), f"EV_{int(i)}"), bool(p))
            for ti, i, p in zip(t, ids, placed)]


def log_errors(log) -> list[LogErrorEvent]:
    """Every ERR message, with the subsystem's and the error code's ArduPilot names."""
    if "ERR" not in log:
        return []
    df = log["ERR"]
    if "Subsys" not in df or "ECode" not in df:
        return []
    out = []
    times, placed = placed_times(log, "ERR")
    for ti, p, sub, code in zip(times, placed, df["Subsys"].to_numpy(), df["ECode"].to_numpy()):
        sub, code = _integer(sub), _integer(code)
        if sub is None or code is None:
            continue  # a damaged value: not an error report
        name = ERR_SUBSYSTEMS.get(sub, f"SUBSYSTEM_{sub}")
        out.append(LogErrorEvent(float(ti), name, sub, code, error_name(name, code), bool(p)))
    return sorted(out, key=lambda e: e.t_s)


# ERR subsystem FAILSAFE_<X> and mode reason <X>_FAILSAFE name the same failsafe: one kind
_FAILSAFE_KIND = {"BATT": "battery", "EKFINAV": "ekf", "DEADRECKON": "dead reckoning"}
# MSG text words for a failsafe's kind -> the kind (the same as the ERR and mode-reason kinds where there is one)
_TEXT_KIND = {"radio": "radio", "rc": "radio", "throttle": "radio", "gcs": "gcs", "ekf": "ekf",
              "battery": "battery", "batt": "battery", "fence": "fence", "terrain": "terrain",
              "vibration": "vibe", "vibe": "vibe", "dead reckoning": "dead reckoning", "deadreckoning": "dead reckoning",
              "adsb": "adsb", "leak": "leak", "sensor": "sensors", "sensors": "sensors", "gps": "gps"}
_RESOLVED_RE = re.compile(r"\b(clear(ed)?|resolved|recovered|off)\b", re.IGNORECASE)
#: MSG texts of failsafes, from the vehicles' ``send_text`` calls: ArduPlane's "Failsafe - Short event on"
#: (4.x "Failsafe. Short event on: ..."), ArduCopter's "Radio Failsafe", "GCS Failsafe - Disarming",
#: "EKF Failsafe", "... Failsafe Cleared", and the battery monitor's "Low Battery" / "Battery 1 is low"
_TEXT_FAILSAFES = (
    (re.compile(r"fail-?safe\W*\s*(short|long)\s+event\s+(on|off)", re.IGNORECASE),
     lambda m: (f"{m.group(1).lower()} event", "occurred" if m.group(2).lower() == "on" else "resolved")),
    (re.compile(r"\b(rc|gcs)\s+(short|long)\s+fail-?safe\b", re.IGNORECASE),
     lambda m: (f"{m.group(2).lower()} event", None)),
    (re.compile(r"\b(radio|rc|throttle|gcs|ekf|battery|batt|fence|terrain|vibration|vibe|dead ?reckoning|adsb|leak"
                r"|sensors?|gps)\s+fail-?safe\b", re.IGNORECASE),
     lambda m: (_TEXT_KIND[m.group(1).lower().replace(" ", " ")], None)),
    (re.compile(r"\b(low|critical)\s+battery\b|\bbattery\s*\d*\s+(is\s+)?(low|critical)\b", re.IGNORECASE),
     lambda m: ("battery", "occurred")),
)


def text_failsafes(log) -> list[tuple[float, str, str, str, bool]]:
    """Failsafes the MSG texts announce: ``(t_s, kind, state, source, placed_after_gap)``, by :data:`_TEXT_FAILSAFES`.

    ``state`` is ``resolved`` when the text says cleared, resolved, recovered
    or off, else ``occurred``.
    """
    if "MSG" not in log or "Message" not in log["MSG"]:
        return []
    times, placed = placed_times(log, "MSG")
    out = []
    for ti, p, text in zip(times, placed, log["MSG"]["Message"].tolist()):
        text = str(text).strip()
        for pattern, read in _TEXT_FAILSAFES:
            m = pattern.search(text)
            if m:
                kind, state = read(m)
                if state is None:
                    state = "resolved" if _RESOLVED_RE.search(text[m.end():]) else "occurred"
                out.append((float(ti), kind, state, f"MSG '{text}'", bool(p)))
                break
    return out


def failsafes(log, errors=None, modes=None) -> list[Failsafe]:
    """Failsafes: ERR of a ``FAILSAFE_*`` subsystem, EKF variance and crash-check errors, mode
    changes whose reason (``MODE.Rsn``) is a failsafe, and the MSG texts of failsafes and low
    batteries (:func:`text_failsafes`); each with the mode it led to within :data:`FAILSAFE_ACTION_S`.
    One failsafe seen by several of these (the same kind and state within that time) is listed once.
    """
    errors = log_errors(log) if errors is None else errors
    modes = mode_changes(log) if modes is None else modes
    found = []
    for e in errors:
        if e.is_failsafe:
            kind = _FAILSAFE_KIND.get(e.subsystem[len("FAILSAFE_"):], e.subsystem[len("FAILSAFE_"):].lower())
            found.append((e.t_s, kind, "occurred" if e.code else "resolved", f"ERR {e.subsystem}", e.placed_after_gap))
        elif e.subsystem == "EKFCHECK" and e.code in (0, 2):
            found.append((e.t_s, "ekf variance", "occurred" if e.code else "resolved", f"ERR {e.name}",
                          e.placed_after_gap))
        elif e.subsystem == "CRASH_CHECK" and e.code:
            found.append((e.t_s, "crash", "occurred", f"ERR {e.name}", e.placed_after_gap))
    for m in modes:
        why = MODE_REASONS.get(m.reason) if m.reason is not None else None
        if why and why.endswith("FAILSAFE") and why != "FAILSAFE":
            kind = why[: -len("_FAILSAFE")].lower()
            if not _seen(found, m.t_s, kind, "occurred"):
                found.append((m.t_s, kind, "occurred", f"MODE reason {why}", m.placed_after_gap))
    for item in text_failsafes(log):
        if not _seen(found, item[0], item[1], item[2]):
            found.append(item)
    out = []
    for t, kind, state, source, placed in sorted(found):
        nxt = next((m for m in modes if t - 1e-6 <= m.t_s <= t + FAILSAFE_ACTION_S), None) \
            if state == "occurred" else None
        out.append(Failsafe(t, kind, state, source, nxt.mode if nxt else None, nxt.t_s if nxt else None, placed))
    return out


def _seen(found, t: float, kind: str, state: str) -> bool:
    return any(abs(ft - t) <= FAILSAFE_ACTION_S and fk == kind and fs == state for ft, fk, fs, *_ in found)


def _intervals(t, on, end) -> list[Segment]:
    out, start = [], None
    for ti, is_on in zip(t, on):
        if is_on and start is None:
            start = float(ti)
        elif not is_on and start is not None:
            out.append(Segment(start, float(ti)))
            start = None
    if start is not None:
        out.append(Segment(start, max(end, start) if np.isfinite(end) else start))
    return out


def debounced(spans: list[Segment], chatter_s: float = CHATTER_S) -> list[Segment]:
    """``spans`` merged across breaks shorter than ``chatter_s``, then those shorter than it dropped."""
    merged: list[list[float]] = []
    for s in sorted(spans, key=lambda s: s.t_start_s):
        if merged and s.t_start_s - merged[-1][1] < chatter_s:
            merged[-1][1] = max(merged[-1][1], s.t_end_s)
        else:
            merged.append([s.t_start_s, s.t_end_s])
    return [Segment(a, b) for a, b in merged if b - a >= chatter_s]


def _log_start(log, t: np.ndarray) -> float:
    start = _timeline.first_stamp(log)  # the first data, not the header written before it
    if start is not None:
        return float(start)
    return float(t[0]) if t.size else 0.0


def armed_intervals(log, chatter_s: float = CHATTER_S) -> list[Segment]:
    """Intervals between arming and disarming (EV 10/11, or ARM.ArmState); open ones end with the log.

    A log whose first arming event is a disarm was armed when logging began:
    its first interval starts with the log.  Merged across chatter
    (:func:`debounced`, :data:`CHATTER_S`).
    """
    t, ids = _events(log)
    sel = np.isin(ids, (EV_ARMED, EV_DISARMED))
    if sel.any():
        tt, on = t[sel], ids[sel] == EV_ARMED
    elif "ARM" in log and "ArmState" in log["ARM"]:
        arm = log["ARM"]
        tt, on = arm["t"].to_numpy(float), arm["ArmState"].to_numpy() != 0
    else:
        return []
    if tt.size and not on[0]:  # disarmed first: armed since before the log began
        tt, on = np.concatenate(([_log_start(log, t)], tt)), np.concatenate(([True], on))
    return debounced(_intervals(tt, on, _log_end(log)), chatter_s)


#: how a flight's take-off or landing was found when the log does not hold it
TAKEOFF_AT_START = "already airborne at the log's start"
LANDING_AT_END = "still airborne at the log's end"
#: a stop in logging (s) while the throttle out (CTUN.ThO, 0..1) is at most this is a landing
MIN_THROTTLE = 0.1


@dataclass(frozen=True)
class Flight:
    """One flight: take-off to landing (s since boot), and how each was found.

    ``takeoff`` / ``landing`` name the record that gave the time (``EV NOT_LANDED``,
    ``EV LAND_COMPLETE``, ...), or say :data:`TAKEOFF_AT_START` / :data:`LANDING_AT_END`,
    whose time is then the log's first / last time stamp.
    """

    flight: int
    t_takeoff_s: float
    t_landing_s: float
    takeoff: str
    landing: str

    @property
    def duration_s(self) -> float:
        return self.t_landing_s - self.t_takeoff_s

    @property
    def airborne_at_start(self) -> bool:
        return self.takeoff == TAKEOFF_AT_START

    @property
    def airborne_at_end(self) -> bool:
        return self.landing == LANDING_AT_END

    def to_dict(self) -> dict:
        return dict(asdict(self), duration_s=self.duration_s, airborne_at_start=self.airborne_at_start,
                    airborne_at_end=self.airborne_at_end)

    @property
    def segment(self) -> Segment:
        return Segment(self.t_takeoff_s, self.t_landing_s)


def flights(log, chatter_s: float = CHATTER_S) -> list[Flight]:
    """The flights of ``log``: each armed interval split at its landings.

    With land-detector events (EV 28 ``NOT_LANDED``, 18 ``LAND_COMPLETE``): a
    flight starts at ``NOT_LANDED`` (or with the log, when the detector's first
    word is a landing and no arming came before it: :data:`TAKEOFF_AT_START`)
    and ends at ``LAND_COMPLETE``, at ``DISARMED``, at a ``LAND_COMPLETE_MAYBE``
    followed by a ``NOT_LANDED`` at least ``chatter_s`` later, at a second
    ``NOT_LANDED`` (the landing between them was not logged), or with the log
    (:data:`LANDING_AT_END`).  Without them: armed and the altitude channel
    more than :data:`AIRBORNE_MARGIN_M` above its value at arming.  Landings
    followed by a take-off within ``chatter_s`` are the detector's chatter
    (merged); a logging stop inside a flight while the throttle out is at most
    :data:`MIN_THROTTLE` is a landing; flights shorter than ``chatter_s`` are dropped.
    A log with neither arming nor land-detector records whose throttle out is
    above :data:`MIN_THROTTLE` from its start began in the air: one flight from
    its start (:data:`TAKEOFF_AT_START`) to where the throttle falls to its minimum.
    """
    given = getattr(log, "_events_flights", None)  # the one flight of select_flight
    if given is not None:
        return list(given)
    t, ids = _events(log)
    if np.isin(ids, (EV_NOT_LANDED, EV_LAND_COMPLETE)).any():
        raw = _detector_flights(log, t, ids, chatter_s)
    else:
        raw = _altitude_flights(log, chatter_s)
        if not raw and not np.isin(ids, (EV_ARMED, EV_DISARMED)).any() and "ARM" not in log:
            raw = _throttle_flight(log, chatter_s)
    merged: list[list] = []
    for r in raw:
        if merged and r[0] - merged[-1][1] < chatter_s and not merged[-1][3].startswith("a second"):
            merged[-1][1], merged[-1][3] = r[1], r[3]
        else:
            merged.append(list(r))
    merged = _split_at_stops(log, merged)
    kept = [r for r in merged if r[1] - r[0] >= chatter_s]
    return [Flight(k + 1, float(a), float(b), how_a, how_b) for k, (a, b, how_a, how_b) in enumerate(kept)]


def _detector_flights(log, t: np.ndarray, ids: np.ndarray, chatter_s: float) -> list[list]:
    """Raw flights ``[t0, t1, takeoff, landing]`` from the land detector's events (see :func:`flights`)."""
    land = np.isin(ids, (EV_NOT_LANDED, EV_LAND_COMPLETE, EV_LAND_COMPLETE_MAYBE))
    first = int(np.flatnonzero(land)[0])
    cur = None
    if ids[first] != EV_NOT_LANDED and not np.isin(ids[:first], (EV_ARMED, EV_DISARMED)).any():
        cur = [_log_start(log, t), None, TAKEOFF_AT_START]
    out, maybe = [], None
    for ti, i in zip(t.tolist(), ids.tolist()):
        if i == EV_NOT_LANDED:
            if cur is None:
                cur = [ti, None, "EV NOT_LANDED"]
            elif maybe is not None and ti - maybe >= chatter_s:
                out.append([cur[0], maybe, cur[2], "EV LAND_COMPLETE_MAYBE (then NOT_LANDED again)"])
                cur = [ti, None, "EV NOT_LANDED"]
            elif maybe is None and ti - cur[0] >= chatter_s:
                out.append([cur[0], ti, cur[2], "a second NOT_LANDED (the landing between was not logged)"])
                cur = [ti, None, "EV NOT_LANDED"]
            maybe = None
        elif i == EV_LAND_COMPLETE_MAYBE and cur is not None:
            maybe = ti
        elif i in (EV_LAND_COMPLETE, EV_DISARMED) and cur is not None:
            out.append([cur[0], ti, cur[2], "EV LAND_COMPLETE" if i == EV_LAND_COMPLETE else "EV DISARMED"])
            cur, maybe = None, None
    if cur is not None:
        end = _log_end(log)
        out.append([cur[0], max(end, cur[0]) if np.isfinite(end) else cur[0], cur[2], LANDING_AT_END])
    return out


def _altitude_flights(log, chatter_s: float) -> list[list]:
    """Raw flights from the altitude channel inside the armed intervals (logs without land-detector events)."""
    try:
        alt = _channels.get(log, "altitude")
    except ChannelError:
        return []
    rule = f"{alt.source} {AIRBORNE_MARGIN_M:g} m above its value at arming"
    out = []
    end = _log_end(log)
    for seg in armed_intervals(log):
        m = (alt.t_s >= seg.t_start_s) & (alt.t_s <= seg.t_end_s)
        if not m.any():
            continue
        tt, vv = alt.t_s[m], alt.values[m]
        up = vv > vv[0] + AIRBORNE_MARGIN_M
        runs = debounced([s for s in _intervals(np.append(tt, tt[-1]), np.append(up, False), tt[-1])
                          if s.duration_s > 0], chatter_s)
        for s in runs:
            if s.t_end_s < tt[-1]:
                landing = f"{alt.source} back within {AIRBORNE_MARGIN_M:g} m of its value at arming"
            else:
                landing = LANDING_AT_END if seg.t_end_s >= end else "disarmed"
            out.append([s.t_start_s, s.t_end_s, rule, landing])
    return out


def _throttle_flight(log, chatter_s: float) -> list[list]:
    """A log with no arming and no land-detector record whose throttle out is above :data:`MIN_THROTTLE` in
    its first second: logging began in the air; the flight ends where the throttle stays at its minimum
    for ``chatter_s``, or with the log."""
    try:
        thr = _channels.get(log, "throttle_out")
    except ChannelError:
        return []
    ok = np.isfinite(thr.values)
    t, v = thr.t_s[ok], thr.values[ok]
    if t.size < 2 or not float(np.median(v[t <= t[0] + 1.0])) > MIN_THROTTLE:
        return []
    low = v <= MIN_THROTTLE
    start = _log_start(log, t)
    for a in _intervals(np.append(t, t[-1]), np.append(low, False), float(t[-1])):
        if a.duration_s >= chatter_s:
            return [[start, a.t_start_s, TAKEOFF_AT_START, f"{thr.source} at its minimum ({MIN_THROTTLE:g})"]]
    end = _log_end(log)
    return [[start, end if np.isfinite(end) else float(t[-1]), TAKEOFF_AT_START, LANDING_AT_END]]


def _split_at_stops(log, raw: list[list]) -> list[list]:
    """``raw`` flights split where logging stopped while the throttle out was at its minimum (a landing)."""
    found = _timeline.stops(log)
    if not found or not raw:
        return raw
    try:
        thr = _channels.get(log, "throttle_out")
    except ChannelError:
        return raw

    def at_min(a: float, b: float) -> bool:
        m = (thr.t_s >= a) & (thr.t_s <= b) & np.isfinite(thr.values)
        return bool(m.any()) and float(np.median(thr.values[m])) <= MIN_THROTTLE

    out = []
    for r in raw:
        cur = list(r)
        for a, b in found:
            if not (cur[0] < a and b < cur[1]):
                continue
            if not at_min(a - 1.0, a):
                continue
            out.append([cur[0], a, cur[2], "logging stopped at minimum throttle"])
            cur = [b, cur[1], "logging resumed (the take-off was not logged)", cur[3]]
            if at_min(b, b + 1.0):  # on the ground when logging resumed: no flight until the next take-off
                cur = None
                break
        if cur is not None:
            out.append(cur)
    return out


def file_flights(log) -> list[tuple[int, Flight]]:
    """Every flight of the file ``log``, boot by boot: ``(boot, flight)``, numbered from 1 over the file.

    Each boot's flights are found on that boot's own log
    (:func:`logtool.io.timeline.select_boot`): times of different boots never mix.
    """
    found = _timeline.boots(log)
    out = []
    for b in found:
        sub = _timeline.select_boot(log, b.boot) if len(found) > 1 else log
        out.extend((b.boot, f) for f in flights(sub))
    return [(boot, replace(f, flight=k + 1)) for k, (boot, f) in enumerate(out)]


def select_flight(log, flight: int, boot: int | None = None):
    """Flight number ``flight`` (from 1, over the file: as ``logtool inspect`` lists them) as a log of its own.

    The log is the flight's boot from the previous flight's landing to the
    next one's take-off (the whole boot when there is none), and its
    :func:`flights` are that one flight.  ``boot``, when given, must be the
    flight's boot.

    Raises
    ------
    ConfigError
        ``flight`` is not one of the file's flights, or not in ``boot``.
    """
    import copy

    found = file_flights(log)
    name = log.path.name
    if isinstance(flight, bool) or not isinstance(flight, (int, np.integer)) or not 1 <= flight <= len(found):
        spans = "; ".join(f"flight {f.flight}: {f.t_takeoff_s:.1f}-{f.t_landing_s:.1f} s (boot {b})"
                          for b, f in found[:6])
        raise ConfigError(f"--flight {flight!r}: {name} holds {len(found)} flight(s)"
                          + (f" ({spans}); expected 1..{len(found)}" if found else "; nothing to select"))
    b, f = found[flight - 1]
    if boot is not None and boot != b:
        raise ConfigError(f"--flight {flight} is in boot {b} of {name}, not in --boot {boot}")
    same = [g for bb, g in found if bb == b]
    k = next(i for i, g in enumerate(same) if g.flight == f.flight)
    if getattr(log, "_file", None) is None or len(same) == 1 and len(_timeline.boots(log)) == 1:
        sub = copy.copy(log)  # the whole log is the flight's: only its flights change
    else:
        bootlog = _timeline.select_boot(log, b) if len(_timeline.boots(log)) > 1 else log
        lo = same[k - 1].t_landing_s if k > 0 else None
        hi = same[k + 1].t_takeoff_s if k + 1 < len(same) else None
        sub = _timeline.window_log(log, *_timeline.offsets_between(bootlog, lo, hi))
    sub.boot = b
    sub.flight = f.flight
    sub._events_flights = (f,)
    return sub


def airborne_intervals(log, chatter_s: float = CHATTER_S) -> list[Segment]:
    """The flights' take-off to landing intervals (:func:`flights`).

    Land-detector events where the log has them (EV 28 not landed, to EV 18
    land complete or disarm); logs without them fall back to: armed, and the
    altitude channel more than :data:`AIRBORNE_MARGIN_M` above its value at
    arming.  Both are merged across chatter (:data:`CHATTER_S`).
    """
    return [f.segment for f in flights(log, chatter_s)]


def _levels(t: np.ndarray, v: np.ndarray):
    """Idle level (the start of the log), release level, threshold halfway; None if one level."""
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    if v.size < 2:
        return None
    head = v[t <= t[0] + 1.0]
    idle = float(np.median(head))
    far = v[np.abs(v - idle) >= MIN_PWM_STEP_US]
    if far.size == 0:
        return None
    up, down = far[far > idle], far[far < idle]
    other = up if up.size >= down.size else down
    release = float(np.median(other))
    return idle, release, 0.5 * (idle + release)


def _debounced(t: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Drop runs of ``state`` shorter than :data:`DEBOUNCE_S` (they keep the state before)."""
    state = state.copy()
    if state.size == 0:
        return state
    edges = np.flatnonzero(np.diff(state.astype(np.int8))) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [state.size]))
    for s, e in zip(starts[1:], ends[1:]):  # the first run is the state the log starts in
        t_end = t[e] if e < t.size else t[-1]
        if t_end - t[s] < DEBOUNCE_S and e < state.size:
            state[s:e] = state[s - 1]
    return state


def _median_in(t, v, lo, hi) -> float:
    m = (t >= lo) & (t < hi) & np.isfinite(v)
    return float(np.median(v[m])) if m.any() else float("nan")


def load_releases(log, load_channel: str | None = None) -> list[LoadEvent]:
    """Load-release events, merged across sources, sorted by time.

    Sources: (1) the load PWM channel (:func:`logtool.channels.load_source`)
    moving from its idle level (its value in the first second of the log) to
    its release level (the median of the values at least
    :data:`MIN_PWM_STEP_US` away from idle), threshold halfway, each level
    holding at least :data:`DEBOUNCE_S`; (2) gripper release events EV 47;
    (3) mission gripper commands CMD 211 with ``Prm2`` 0 (release).  Events
    from different sources within :data:`MERGE_S` are one release, with the
    sources joined by ``+`` and the earliest time.  PWM before/after are the
    medians of the load channel in the second before / after (NaN without a
    load channel); altitude is the altitude channel interpolated there.  On
    one flight's log (:func:`select_flight`) only the releases between its
    take-off and landing are listed.
    """
    found: list[tuple[float, str]] = []
    src = _channels.load_source(log, load_channel)
    load = None
    if src is not None:
        load = _channels.field(log, src, name="load_pwm")
        lv = _levels(load.t_s, load.values)
        if lv is not None:
            idle, release, thr = lv
            released = (load.values > thr) if release > idle else (load.values < thr)
            state = _debounced(load.t_s, released & np.isfinite(load.values))
            rises = np.flatnonzero(state[1:] & ~state[:-1]) + 1
            found.extend((float(load.t_s[i]), src) for i in rises)
    t, ids = _events(log)
    found.extend((float(ti), "EV.47") for ti in t[ids == EV_GRIPPER_RELEASE])
    if "CMD" in log:
        cmd = log["CMD"]
        if "CId" in cmd:
            sel = cmd["CId"].to_numpy() == CMD_DO_GRIPPER
            if "Prm2" in cmd:
                sel &= cmd["Prm2"].to_numpy() == 0
            found.extend((float(ti), "CMD.211") for ti in cmd["t"].to_numpy(float)[sel])
    found.sort()
    given = getattr(log, "_events_flights", None)
    if given:  # one flight's log (select_flight): the releases in the air, not a gripper reset on the ground
        found = [x for x in found if any(f.t_takeoff_s <= x[0] <= f.t_landing_s for f in given)]
    merged: list[list] = []
    for ti, s in found:
        if merged and ti - merged[-1][0] <= MERGE_S:
            if s not in merged[-1][1].split("+"):
                merged[-1][1] += "+" + s
            continue
        merged.append([ti, s])
    try:
        alt = _channels.get(log, "altitude")
    except ChannelError:
        alt = None
    out = []
    for ti, s in merged:
        before = after = float("nan")
        if load is not None:
            before = _median_in(load.t_s, load.values, ti - 1.0, ti)
            after = _median_in(load.t_s, load.values, ti, ti + 1.0)
        h = float("nan")
        if alt is not None and alt.t_s.size and alt.t_s[0] <= ti <= alt.t_s[-1]:
            h = float(np.interp(ti, alt.t_s, alt.values))
        out.append(LoadEvent(ti, s, before, after, h))
    return out


def hover_segments(channel, band_m: float = 0.15, min_duration_s: float = 2.0) -> list[Segment]:
    """Intervals where ``channel`` (altitude) stays inside a +/- ``band_m`` band.

    The seed's steady-state margin is +/-0.15 m (its sec. 4.5.1).  A segment
    is a maximal run of samples whose spread (max - min) is at most
    ``2 * band_m``, i.e. all within ``band_m`` of the run's mid-range, lasting
    at least ``min_duration_s``; scanned greedily from the start, segments do
    not overlap.  Non-finite samples are ignored.  Neighbouring segments
    separated by less than ``min_duration_s`` (a hover is not left and
    re-entered in less time than one lasts) whose mid-ranges are within
    the band's width ``2 band_m`` of each other are merged: a greedy scan otherwise splits one
    hover wherever a single noisy sample leaves the band.
    """
    if not (band_m > 0) or not (min_duration_s >= 0):
        raise ConfigError(
            f"hover_segments: band_m={band_m!r} and min_duration_s={min_duration_s!r}, "
            "expected band_m > 0 and min_duration_s >= 0"
        )
    ok = np.isfinite(channel.t_s) & np.isfinite(channel.values)
    t = channel.t_s[ok].tolist()
    v = channel.values[ok].tolist()
    n = len(v)
    width = 2.0 * band_m
    out = []
    hi_q: deque = deque()
    lo_q: deque = deque()
    i = j = 0  # window [i, j)
    while i < n:
        if j <= i:
            j = i
            hi_q.clear()
            lo_q.clear()
        while j < n:
            hi = max(v[hi_q[0]], v[j]) if hi_q else v[j]
            lo = min(v[lo_q[0]], v[j]) if lo_q else v[j]
            if hi - lo > width:
                break
            while hi_q and v[hi_q[-1]] <= v[j]:
                hi_q.pop()
            hi_q.append(j)
            while lo_q and v[lo_q[-1]] >= v[j]:
                lo_q.pop()
            lo_q.append(j)
            j += 1
        if t[j - 1] - t[i] >= min_duration_s and j - 1 > i:
            mid = 0.5 * (v[hi_q[0]] + v[lo_q[0]])
            if out and t[i] - out[-1][1] < min_duration_s and abs(mid - out[-1][2]) <= width:
                out[-1][1] = float(t[j - 1])
            else:
                out.append([float(t[i]), float(t[j - 1]), mid])
            i = j
        else:
            i += 1
            while hi_q and hi_q[0] < i:
                hi_q.popleft()
            while lo_q and lo_q[0] < i:
                lo_q.popleft()
    return [Segment(a, b) for a, b, _ in out]
