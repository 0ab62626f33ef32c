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

from collections import deque
from dataclasses import asdict, dataclass

import numpy as np
from pymavlink import mavutil

from . import channels as _channels
from ._jsonio import dataclass_from_json
from .errors import ChannelError, ConfigError

EV_ARMED, EV_DISARMED = 10, 11
EV_LAND_COMPLETE, EV_NOT_LANDED = 18, 28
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


def mode_changes(log) -> list[ModeChange]:
    """Every MODE message, with the vehicle's mode name (ArduCopter names for copters)."""
    if "MODE" not in log:
        return []
    df = log["MODE"]
    names = _mode_names(log)
    num_col = "ModeNum" if "ModeNum" in df else ("Mode" if "Mode" in df else None)
    if num_col is None:  # a MODE format without its mode field: no mode changes to read
        return []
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
        out.append(ModeChange(float(df["t"].iloc[k]), name, num, reason, why))
    return out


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


def _events(log) -> tuple[np.ndarray, np.ndarray]:
    if "EV" not in log:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    ev = log["EV"]
    if "Id" not in ev or ev["Id"].dtype.kind not in "iu":
        return np.zeros(0), np.zeros(0, dtype=np.int64)  # an EV format without an integer Id
    return ev["t"].to_numpy(dtype=float), ev["Id"].to_numpy().astype(np.int64)


def log_events(log) -> list[LogEvent]:
    """Every EV message with its ArduPilot name (``EV_<id>`` for an id the table does not know)."""
    t, ids = _events(log)
    return [LogEvent(float(ti), int(i), EV_NAMES.get(int(i), f"EV_{int(i)}")) for ti, i in zip(t, ids)]


def log_errors(log) -> list[LogErrorEvent]:
    """Every ERR message, with the subsystem's and the error code's ArduPilot names."""
    if "ERR" not in log:
        return []
    df = log["ERR"]
    if "Subsys" not in df or "ECode" not in df:
        return []
    out = []
    for ti, sub, code in zip(df["t"].to_numpy(float), df["Subsys"].to_numpy(), df["ECode"].to_numpy()):
        sub, code = _integer(sub), _integer(code)
        if sub is None or code is None:
            continue  # a damaged value: not an error report
        name = ERR_SUBSYSTEMS.get(sub, f"SUBSYSTEM_{sub}")
        out.append(LogErrorEvent(float(ti), name, sub, code, error_name(name, code)))
    return out


# ERR subsystem FAILSAFE_<X> and mode reason <X>_FAILSAFE name the same failsafe: one kind
_FAILSAFE_KIND = {"BATT": "battery", "EKFINAV": "ekf", "DEADRECKON": "dead reckoning"}


def failsafes(log, errors=None, modes=None) -> list[Failsafe]:
    """Failsafes: ERR of a ``FAILSAFE_*`` subsystem, EKF variance and crash-check errors, and mode
    changes whose reason (``MODE.Rsn``) is a failsafe; each with the mode it led to within
    :data:`FAILSAFE_ACTION_S`.
    """
    errors = log_errors(log) if errors is None else errors
    modes = mode_changes(log) if modes is None else modes
    found = []
    for e in errors:
        if e.is_failsafe:
            kind = _FAILSAFE_KIND.get(e.subsystem[len("FAILSAFE_"):], e.subsystem[len("FAILSAFE_"):].lower())
            found.append((e.t_s, kind, "occurred" if e.code else "resolved", f"ERR {e.subsystem}"))
        elif e.subsystem == "EKFCHECK" and e.code in (0, 2):
            found.append((e.t_s, "ekf variance", "occurred" if e.code else "resolved", f"ERR {e.name}"))
        elif e.subsystem == "CRASH_CHECK" and e.code:
            found.append((e.t_s, "crash", "occurred", f"ERR {e.name}"))
    for m in modes:
        why = MODE_REASONS.get(m.reason) if m.reason is not None else None
        if why and why.endswith("FAILSAFE") and why != "FAILSAFE":
            kind = why[: -len("_FAILSAFE")].lower()
            if not any(abs(t - m.t_s) <= FAILSAFE_ACTION_S and k == kind for t, k, *_ in found):
                found.append((m.t_s, kind, "occurred", f"MODE reason {why}"))
    out = []
    for t, kind, state, source in sorted(found):
        nxt = next((m for m in modes if t - 1e-6 <= m.t_s <= t + FAILSAFE_ACTION_S), None) \
            if state == "occurred" else None
        out.append(Failsafe(t, kind, state, source, nxt.mode if nxt else None, nxt.t_s if nxt else None))
    return out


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


def armed_intervals(log, chatter_s: float = CHATTER_S) -> list[Segment]:
    """Intervals between arming and disarming (EV 10/11, or ARM.ArmState); open ones end with the log.

    Merged across chatter (:func:`debounced`, :data:`CHATTER_S`).
    """
    t, ids = _events(log)
    sel = np.isin(ids, (EV_ARMED, EV_DISARMED))
    if sel.any():
        return debounced(_intervals(t[sel], ids[sel] == EV_ARMED, _log_end(log)), chatter_s)
    if "ARM" in log and "ArmState" in log["ARM"]:
        arm = log["ARM"]
        return debounced(_intervals(arm["t"].to_numpy(float), arm["ArmState"].to_numpy() != 0, _log_end(log)),
                         chatter_s)
    return []


def airborne_intervals(log, chatter_s: float = CHATTER_S) -> list[Segment]:
    """Intervals the land detector calls airborne (EV 28 not landed, to EV 18 land complete or disarm).

    Logs without land-detector events fall back to: armed, and the altitude
    channel more than :data:`AIRBORNE_MARGIN_M` above its value at arming.
    Both are merged across chatter (:func:`debounced`, :data:`CHATTER_S`).
    """
    t, ids = _events(log)
    if (ids == EV_NOT_LANDED).any():
        sel = np.isin(ids, (EV_NOT_LANDED, EV_LAND_COMPLETE, EV_DISARMED))
        return debounced(_intervals(t[sel], ids[sel] == EV_NOT_LANDED, _log_end(log)), chatter_s)
    try:
        alt = _channels.get(log, "altitude")
    except ChannelError:
        return []
    out = []
    for seg in armed_intervals(log):
        m = (alt.t_s >= seg.t_start_s) & (alt.t_s <= seg.t_end_s)
        if not m.any():
            continue
        tt, vv = alt.t_s[m], alt.values[m]
        up = vv > vv[0] + AIRBORNE_MARGIN_M
        out.extend(_intervals(np.append(tt, tt[-1]), np.append(up, False), tt[-1]))
    return debounced([s for s in out if s.duration_s > 0], chatter_s)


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
    load channel); altitude is the altitude channel interpolated there.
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
