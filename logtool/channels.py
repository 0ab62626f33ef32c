"""Named signals of the post-flight review, in SI units, from a :class:`~logtool.io.Log`.

A :class:`Channel` is one time series that knows where it came from
(``source``, a ``MESSAGE.Field``) and its SI unit.  Conversion to SI applies
exactly one scale per field: a ``c/C/e/E/L`` field is already scaled by its
format character (as pymavlink scales it) and is used as decoded; any other
field is multiplied by the log's own MULT for it (FMTU).  Logs older than
FMTU declare no multipliers; for them the few review fields whose legacy
units are not SI use the table :data:`LEGACY_SCALE` (ArduCopter 3.2-3.5
conventions: climb rates in cm/s, throttle in 0..1000).

Channel names and sources (first present wins; ``source=`` overrides):

========================  =====================================================
``altitude``              ``CTUN.Alt`` (the altitude the flight controller's
                          own altitude loop acts on: the barometer fused with
                          the accelerometers, far less noisy than the raw
                          barometer), then ``BARO.Alt`` (the seed's measured
                          altitude, sec. 4.4.3), ``CTUN.BAlt``, ``RFND.Dist``
                          (rangefinder, the seed's ultrasound sensor; older
                          logs ``RFND.Dist1``), ``GPS.Alt``
``desired_altitude``      ``CTUN.DAlt``
``climb_rate``            ``CTUN.CRt`` (cm/s in the log, m/s here)
``throttle_in``           ``CTUN.ThI`` (older logs ``CTUN.ThrIn``), 0..1
``throttle_out``          ``CTUN.ThO`` (older logs ``CTUN.ThrOut``), 0..1
``hover_throttle``        ``CTUN.ThH`` where logged
``motor1`` .. ``motor4``  ``RCOU.C1`` .. ``C4`` (older logs ``RCOU.Ch1``..), us
``pilot_throttle_pwm``    ``RCIN.C<n>``, n = parameter ``RCMAP_THROTTLE``
                          (default 3), us
``load_pwm``              the RC input whose ``RCn_OPTION`` (older firmware
                          ``CHn_OPT``) is 19 (gripper), else the servo output
                          whose ``SERVOn_FUNCTION`` is 28 (gripper), else the
                          field named by ``load_channel`` (``"RCIN.C7"``), us;
                          a ``load_channel`` the user names explicitly wins
                          over the parameters (the user knows the wiring)
========================  =====================================================

Multi-instance messages (``BARO``, ``GPS``, ``RFND`` with an instance field)
give instance 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .errors import ChannelError, ConfigError
from .numbers import sample_time
from .signal import median_interval_s

ALTITUDE_SOURCES = ("CTUN.Alt", "BARO.Alt", "CTUN.BAlt", "RFND.Dist", "RFND.Dist1", "GPS.Alt")
GRIPPER_RC_OPTION = 19
GRIPPER_SERVO_FUNCTION = 28

#: (message, field) -> (multiplier to SI, SI unit) for logs that declare no FMTU.
LEGACY_SCALE = {
    ("CTUN", "CRt"): (0.01, "m/s"),
    ("CTUN", "DCRt"): (0.01, "m/s"),
    ("CTUN", "ThrIn"): (0.001, "1"),
    ("CTUN", "ThrOut"): (0.001, "1"),
}

# name -> (candidate sources, SI unit)
_SOURCES = {
    "altitude": (ALTITUDE_SOURCES, "m"),
    "desired_altitude": (("CTUN.DAlt",), "m"),
    "climb_rate": (("CTUN.CRt",), "m/s"),
    "throttle_in": (("CTUN.ThI", "CTUN.ThrIn"), "1"),
    "throttle_out": (("CTUN.ThO", "CTUN.ThrOut"), "1"),
    "hover_throttle": (("CTUN.ThH",), "1"),
    "motor1": (("RCOU.C1", "RCOU.Ch1"), "us"),
    "motor2": (("RCOU.C2", "RCOU.Ch2"), "us"),
    "motor3": (("RCOU.C3", "RCOU.Ch3"), "us"),
    "motor4": (("RCOU.C4", "RCOU.Ch4"), "us"),
}
NAMES = tuple(_SOURCES) + ("pilot_throttle_pwm", "load_pwm")

# unit strings the log may declare -> (factor, SI unit)
_UNIT_SI = {
    "m": (1.0, "m"), "m/s": (1.0, "m/s"), "s": (1.0, "s"), "us": (1.0, "us"),
    "PWM": (1.0, "us"), "cm": (0.01, "m"), "cm/s": (0.01, "m/s"), "mm": (0.001, "m"),
}


@dataclass(frozen=True)
class Channel:
    """A named time series in SI units: ``values`` at times ``t_s`` (s since boot)."""

    name: str
    source: str
    unit: str
    t_s: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.size)

    def to_dict(self) -> dict:
        return {"name": self.name, "source": self.source, "unit": self.unit,
                "t_s": self.t_s.tolist(), "values": self.values.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Channel":
        return cls(d["name"], d["source"], d["unit"], np.asarray(d["t_s"], float),
                   np.asarray(d["values"], float))


def _split(source: str) -> tuple[str, str]:
    if not isinstance(source, str) or source.count(".") != 1 or not all(source.split(".")):
        raise ConfigError(f"channel source {source!r}: expected MESSAGE.Field, e.g. 'RCIN.C7'")
    msg, col = source.split(".")
    return msg, col


def _has(log, source: str) -> bool:
    msg, col = _split(source)
    base = msg.split("[")[0]
    if base not in log:
        return False
    try:
        return col in log.units(base)  # the format's columns: no table decoded to look
    except ChannelError:
        return False


def _table(log, msg: str) -> pd.DataFrame:
    if "[" not in msg:
        inst = log.instance_field(msg) if hasattr(log, "instance_field") else None
        df = log[msg]
        if inst is not None and inst in df:
            values = df[inst].to_numpy()
            if values.size and (values != values[0]).any():
                first = 0 if (values == 0).any() else values[0]
                df = df[values == first]
        return df
    return log[msg]


def field(log, source: str, name: str | None = None) -> Channel:
    """Any ``MESSAGE.Field`` of the log as a :class:`Channel` in SI units.

    ``MESSAGE[i].Field`` selects an instance; a bare multi-instance message
    gives instance 0.  Raises :class:`ChannelError` naming the fields the
    message does have.
    """
    msg, col = _split(source)
    base = msg.split("[")[0]
    if base not in log:
        raise ChannelError(
            f"{source}: the log has no {base} messages; it has: " + ", ".join(log.types)
        )
    df = _table(log, msg)
    if col not in df.columns:
        have = [c for c in df.columns if c != "t"]
        raise ChannelError(f"{source}: {base} has no field {col!r}; its fields are: " + ", ".join(have))
    raw = df[col].to_numpy()
    if raw.dtype == object:
        raise ChannelError(f"{source}: {base}.{col} is not numeric")
    values = raw.astype(np.float64)
    factor, unit = _si_scale(log, base, col)
    if factor != 1.0:
        with np.errstate(all="ignore"):  # a damaged huge value becomes inf, not a warning
            values = values * factor
    t = df["t"].to_numpy(dtype=np.float64)
    order = np.argsort(t, kind="stable")
    if (np.diff(order) < 0).any():
        t, values = t[order], values[order]
    return Channel(name or source, source, unit, t, values)


def _si_scale(log, msg: str, col: str) -> tuple[float, str]:
    """The one scale that puts ``msg.col`` (as decoded) in SI, and the SI unit."""
    mult, base_unit, format_scaled = (None, "", False)
    if hasattr(log, "field_scale"):
        mult, base_unit, format_scaled = log.field_scale(msg, col)
    if format_scaled:
        # pymavlink already applied the format's own scale; the declared unit
        # (never prefixed by MULT for these fields) is the unit of the value.
        declared = log.units(msg).get(col, "") if hasattr(log, "units") else ""
        return 1.0, declared or _guess_unit(col)
    if mult is not None:
        factor, unit = _UNIT_SI.get(base_unit, (1.0, base_unit))
        return float(mult) * factor, unit or "1"
    if (msg, col) in LEGACY_SCALE:
        return LEGACY_SCALE[(msg, col)]
    declared = log.units(msg).get(col, "") if hasattr(log, "units") else ""
    if declared in _UNIT_SI:
        return _UNIT_SI[declared]
    return 1.0, declared or _guess_unit(col)


def _guess_unit(col: str) -> str:
    if col.startswith(("C", "Ch")) and col.lstrip("Ch").isdigit():
        return "us"
    if "Alt" in col or col.startswith("Dist"):
        return "m"
    return "1"


def _param_channel(log, prefix: str, suffix: str, value: float) -> list[int]:
    out = []
    for name, v in log.params.items():
        if name.startswith(prefix) and name.endswith(suffix):
            mid = name[len(prefix):len(name) - len(suffix)]
            if mid.isdigit() and abs(v - value) < 1e-6:
                out.append(int(mid))
    return sorted(out)


def _rc_field(log, msg: str, n: int) -> str | None:
    for src in (f"{msg}.C{n}", f"{msg}.Ch{n}"):
        if _has(log, src):
            return src
    return None


def load_source(log, load_channel: str | None = None) -> str | None:
    """Where the load (gripper) PWM is, by the rule in the module docstring, or None."""
    if load_channel:
        _split(load_channel)
        return load_channel
    for n in _param_channel(log, "RC", "_OPTION", GRIPPER_RC_OPTION) + \
            _param_channel(log, "CH", "_OPT", GRIPPER_RC_OPTION):
        src = _rc_field(log, "RCIN", n)
        if src:
            return src
    for n in _param_channel(log, "SERVO", "_FUNCTION", GRIPPER_SERVO_FUNCTION):
        src = _rc_field(log, "RCOU", n)
        if src:
            return src
    return None


def _candidates(log, name: str, load_channel=None) -> tuple[tuple[str, ...], str]:
    if name in _SOURCES:
        return _SOURCES[name]
    if name == "pilot_throttle_pwm":
        n = log.params.get("RCMAP_THROTTLE", 3)
        # a damaged or odd value (not an RC channel number 1..32) means the default, channel 3
        n = int(n) if isinstance(n, (int, float)) and n == n and n in range(1, 33) else 3
        return (f"RCIN.C{n}", f"RCIN.Ch{n}"), "us"
    if name == "load_pwm":
        src = load_source(log, load_channel)
        return ((src,) if src else ()), "us"
    raise ChannelError(f"unknown channel {name!r}; channels are: " + ", ".join(NAMES))


def available(log, load_channel: str | None = None) -> dict[str, str | None]:
    """Channel name -> the source it would come from in this log, or None."""
    out = {}
    for name in NAMES:
        cands, _ = _candidates(log, name, load_channel)
        out[name] = next((s for s in cands if _has(log, s)), None)
    return out


def get(log, name: str, source: str | None = None, load_channel: str | None = None) -> Channel:
    """The channel ``name`` from ``log`` (SI units), from ``source`` if given.

    Raises :class:`ChannelError` when the log has none of the channel's
    sources, naming the channels it does have.
    """
    cands, unit = _candidates(log, name, load_channel)
    if source is not None:
        ch = field(log, source, name=name)
        return ch
    for src in cands:
        if _has(log, src):
            ch = field(log, src, name=name)
            if name == "altitude" and src.startswith("RFND") and ch.unit == "1":
                ch = Channel(ch.name, ch.source, "m", ch.t_s, ch.values)
            return ch
    have = [n for n, s in available(log, load_channel).items() if s]
    if name == "load_pwm":
        raise ChannelError(
            "no load channel: no RCn_OPTION=19 (gripper) input and no SERVOn_FUNCTION=28 "
            "(gripper) output in the log's parameters; name one with --load-channel, "
            "e.g. --load-channel RCIN.C7"
        )
    raise ChannelError(
        f"the log has no {name!r} channel (looked for {', '.join(cands)}); "
        f"channels it has: {', '.join(have) or 'none'}"
    )


def resample(channels, ts_s: float | None = None) -> pd.DataFrame:
    """Several channels on one uniform time grid, by linear interpolation.

    The grid runs over the time span all channels share (so no channel is
    ever extrapolated past its own ends), at ``ts_s`` seconds, by default the
    median sample interval of the slowest channel.  Returns a DataFrame with
    column ``t_s`` and one column per channel name.
    """
    channels = list(channels)
    if not channels:
        raise ConfigError("resample: expected at least one channel, got none")
    names = [c.name for c in channels]
    if len(set(names)) != len(names):
        raise ConfigError(f"resample: channel names must differ, got {names}")
    clean = []
    for c in channels:
        ok = np.isfinite(c.t_s) & np.isfinite(c.values)
        t, v = c.t_s[ok], c.values[ok]
        if t.size < 2:
            raise ChannelError(f"resample: channel {c.name} ({c.source}) has fewer than 2 samples")
        t, keep = np.unique(t, return_index=True)  # sorted, duplicate times dropped
        clean.append((t, v[keep]))
    if ts_s is None:
        ts_s = max(median_interval_s(t) for t, _ in clean)
    sample_time(ts_s, "resample: sample time ts_s")
    t0 = max(t[0] for t, _ in clean)
    t1 = min(t[-1] for t, _ in clean)
    if t1 < t0:
        raise ChannelError(f"resample: channels {', '.join(names)} share no time span")
    n = int(np.floor((t1 - t0) / ts_s + 1e-9)) + 1
    grid = t0 + ts_s * np.arange(n)
    out = {"t_s": grid}
    for name, (t, v) in zip(names, clean):
        out[name] = np.interp(grid, t, v)
    return pd.DataFrame(out)


#: altitude sources that disagree with the altitude channel by more than this (m, 95th percentile) are flagged
ALT_DISAGREE_M = 5.0
#: sources whose zero is another datum (GPS: above sea level): compared after removing the median offset
_ABSOLUTE_ALTITUDE = ("GPS.Alt",)
#: GPS fix types (GPS.Status) below this (a 3D fix) give no altitude: their samples are left out
GPS_3D_FIX = 3
RANGEFINDER_SOURCES = ("RFND.Dist", "RFND.Dist1")


def agree_rule(threshold_m: float = ALT_DISAGREE_M) -> str:
    """The rule :func:`altitude_cross_check` calls agreeing, in words."""
    return (f"a source agrees with the altitude channel when the 95th percentile of their absolute difference "
            f"is at most {threshold_m:g} m (GPS only at a 3D fix, its median offset removed)")


def altitude_source(log, src: str) -> Channel | None:
    """The altitude source ``src`` as a channel (GPS only at a 3D fix), or None when the log cannot give it."""
    if not _has(log, src):
        return None
    try:
        ch = field(log, src)
        if src.startswith("GPS.") and _has(log, "GPS.Status"):
            fix = field(log, "GPS.Status").values >= GPS_3D_FIX
            ch = Channel(ch.name, ch.source, ch.unit, ch.t_s[fix], ch.values[fix])
    except ChannelError:
        return None
    return ch


def _difference(ref: Channel, ch: Channel) -> np.ndarray | None:
    """``ch`` minus ``ref`` (interpolated at ``ch``'s times) over their common span; None under two samples."""
    ok = np.isfinite(ref.t_s) & np.isfinite(ref.values)
    rt, rv = ref.t_s[ok], ref.values[ok]
    if rt.size < 2:
        return None
    m = np.isfinite(ch.t_s) & np.isfinite(ch.values) & (ch.t_s >= rt[0]) & (ch.t_s <= rt[-1])
    if m.sum() < 2:
        return None
    return ch.values[m] - np.interp(ch.t_s[m], rt, rv)


def altitude_cross_check(log, threshold_m: float = ALT_DISAGREE_M) -> list[dict]:
    """Every available altitude source against the altitude channel (:func:`get`), over their common span.

    For each source: the median and the 95th percentile of the absolute
    difference (the altitude channel interpolated at the source's times), and
    ``agrees`` when that percentile is within ``threshold_m`` (:func:`agree_rule`).
    GPS altitude is read only at a 3D fix (``GPS.Status`` >= :data:`GPS_3D_FIX`;
    a no-fix sample reads 0) and is above sea level: its median offset is
    removed first (and reported).  A rangefinder reads height above the
    ground below, which terrain changes; it is compared as it is.  The
    altitude channel itself is the first entry.
    """
    try:
        ref = get(log, "altitude")
    except ChannelError:
        return []
    ok = np.isfinite(ref.t_s) & np.isfinite(ref.values)
    out = [{"source": ref.source, "reference": True, "n": int(ok.sum())}]
    for src in ALTITUDE_SOURCES:
        if src == ref.source:
            continue
        ch = altitude_source(log, src)
        diff = None if ch is None else _difference(ref, ch)
        if diff is None:
            continue
        offset = float(np.median(diff)) if src in _ABSOLUTE_ALTITUDE else 0.0
        diff = diff - offset
        p95 = float(np.percentile(np.abs(diff), 95))
        entry = {
            "source": src, "reference": False, "n": int(diff.size),
            "offset_removed_m": offset if src in _ABSOLUTE_ALTITUDE else None,
            "median_difference_m": float(np.median(diff)), "p95_abs_difference_m": p95,
            "max_abs_difference_m": float(np.max(np.abs(diff))),
            "agrees": bool(p95 <= threshold_m), "threshold_m": threshold_m,
        }
        if src.startswith("GPS."):
            entry["n_without_3d_fix"] = int(field(log, src).values.size - ch.values.size)
        out.append(entry)
    return out


def _p95(a: Channel | None, b: Channel | None) -> float | None:
    diff = None if a is None or b is None else _difference(a, b)
    return None if diff is None else float(np.percentile(np.abs(diff), 95))


def identification_altitude(log, threshold_m: float = ALT_DISAGREE_M) -> tuple[str, str | None]:
    """The altitude source identification uses, and a note when it is not the altitude channel's.

    The altitude channel (``CTUN.Alt``) unless it disagrees with the barometer
    ``BARO.Alt`` by more than ``threshold_m`` (95th percentile): then the one
    of the two that agrees with the rangefinder (``RFND.Dist``) while the
    other does not.  With no rangefinder to decide, or one that agrees with
    both or neither, :class:`ChannelError` names both.
    """
    ref = get(log, "altitude")
    baro = altitude_source(log, "BARO.Alt")
    if ref.source != "CTUN.Alt" or baro is None:
        return ref.source, None
    apart = _p95(ref, baro)
    if apart is None or apart <= threshold_m:
        return ref.source, None
    said = (f"altitude sources disagree: CTUN.Alt and BARO.Alt differ by {apart:.1f} m (95th percentile; more "
            f"than {threshold_m:g} m)")
    rf = next((c for c in (altitude_source(log, s) for s in RANGEFINDER_SOURCES) if c is not None), None)
    if rf is not None:
        p_ctun, p_baro = _p95(ref, rf), _p95(baro, rf)
        if p_baro is not None and p_ctun is not None:
            if p_baro <= threshold_m < p_ctun:
                return "BARO.Alt", f"{said}; {rf.source} agrees with BARO.Alt ({p_baro:.1f} m): BARO.Alt used"
            if p_ctun <= threshold_m < p_baro:
                return "CTUN.Alt", f"{said}; {rf.source} agrees with CTUN.Alt ({p_ctun:.1f} m): CTUN.Alt used"
        if p_ctun is None or p_baro is None:
            why = f"{rf.source} shares no time span with them"
        else:
            why = f"{rf.source} agrees with {'both' if p_ctun <= threshold_m else 'neither'}"
    else:
        why = "no rangefinder to tell which is right"
    raise ChannelError(f"{said}, and {why}; give `output` CTUN.Alt or `output` BARO.Alt")
