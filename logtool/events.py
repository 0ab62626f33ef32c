"""What happened in a flight: modes, armed and airborne intervals, load releases, hovers.

All times are seconds since boot (the log's ``t``).  ArduCopter event ids
(``EV.Id``, from ArduPilot's ``LogEvent``): 10 armed, 11 disarmed, 18 land
complete, 28 not landed (the land detector says airborne), 46 gripper grab,
47 gripper release.  Mission gripper commands are ``CMD`` with ``CId`` 211
(``MAV_CMD_DO_GRIPPER``; ``Prm2`` 0 is release, 1 grab).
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
EV_GRIPPER_GRAB, EV_GRIPPER_RELEASE = 46, 47
CMD_DO_GRIPPER = 211
#: a PWM move smaller than this (us) is not a switch between two levels
MIN_PWM_STEP_US = 100.0
#: a PWM level must hold this long (s) to count (debounce)
DEBOUNCE_S = 0.3
#: events from different sources closer than this (s) are one release
MERGE_S = 1.0
#: airborne fallback (no land-detector events): this far (m) above the altitude at arming
AIRBORNE_MARGIN_M = 0.5


@dataclass(frozen=True)
class ModeChange:
    """One MODE message: the flight mode entered at ``t_s``."""

    t_s: float
    mode: str
    mode_num: int
    reason: int | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModeChange":
        return cls(**d)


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
        out.append(ModeChange(float(df["t"].iloc[k]), name, num, reason))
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


def armed_intervals(log) -> list[Segment]:
    """Intervals between arming and disarming (EV 10/11, or ARM.ArmState); open ones end with the log."""
    t, ids = _events(log)
    sel = np.isin(ids, (EV_ARMED, EV_DISARMED))
    if sel.any():
        return _intervals(t[sel], ids[sel] == EV_ARMED, _log_end(log))
    if "ARM" in log and "ArmState" in log["ARM"]:
        arm = log["ARM"]
        return _intervals(arm["t"].to_numpy(float), arm["ArmState"].to_numpy() != 0, _log_end(log))
    return []


def airborne_intervals(log) -> list[Segment]:
    """Intervals the land detector calls airborne (EV 28 not landed, to EV 18 land complete or disarm).

    Logs without land-detector events fall back to: armed, and the altitude
    channel more than :data:`AIRBORNE_MARGIN_M` above its value at arming.
    """
    t, ids = _events(log)
    if (ids == EV_NOT_LANDED).any():
        sel = np.isin(ids, (EV_NOT_LANDED, EV_LAND_COMPLETE, EV_DISARMED))
        return _intervals(t[sel], ids[sel] == EV_NOT_LANDED, _log_end(log))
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
    return [s for s in out if s.duration_s > 0]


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
    not overlap.  Non-finite samples are ignored.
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
            out.append(Segment(float(t[i]), float(t[j - 1])))
            i = j
        else:
            i += 1
            while hi_q and hi_q[0] < i:
                hi_q.popleft()
            while lo_q and lo_q[0] < i:
                lo_q.popleft()
    return out
