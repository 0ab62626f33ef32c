"""What is in a flight log and what happened in the flight: the ``logtool inspect`` report.

:func:`summarize` builds it as a JSON-ready dict from a read log
(:class:`~logtool.io.Log`): firmware, vehicle type, boots, message rates,
logging gaps, channels, altitude sources, modes, EV events, ERR errors,
failsafes, armed and airborne intervals, load releases and hovers.  It reads
no file and prints nothing: ``logtool inspect`` prints it, the fleet review
counts from the same functions.
"""

from __future__ import annotations

import re
import warnings

from . import channels as _channels
from . import events as _events
from ._jsonio import to_jsonable
from .errors import ChannelError, LogtoolWarning
from .io import timeline as _timeline
from .io import vehicle as _vehicle

_FRAME_RE = re.compile(r"^Frame:\s*(.+)$")


def _frame(log) -> str | None:
    if "MSG" not in log or "Message" not in log["MSG"]:
        return None
    for text in log["MSG"]["Message"]:
        m = _FRAME_RE.match(str(text).strip())
        if m:
            return m.group(1).strip()
    return None


def _hovers(log, airborne) -> list:
    try:
        alt = _channels.get(log, "altitude")
    except ChannelError:  # no altitude channel: nothing to report
        return []
    if airborne:
        spans = airborne
    elif len(alt):
        spans = [_events.Segment(float(alt.t_s[0]), float(alt.t_s[-1]))]
    else:
        spans = []
    out = []
    for seg in spans:
        m = (alt.t_s >= seg.t_start_s) & (alt.t_s <= seg.t_end_s)
        part = _channels.Channel(alt.name, alt.source, alt.unit, alt.t_s[m], alt.values[m])
        out.extend(_events.hover_segments(part))
    return out


def _flight(log, load_channel: str | None, boot: int, copter: bool) -> dict:
    """Modes, events, errors, failsafes, intervals, releases, hovers and altitude sources of one boot."""
    tag = {"boot": boot}
    modes = _events.mode_changes(log)
    errors = _events.log_errors(log)
    flown = _events.flights(log)
    airborne = [f.segment for f in flown]
    alt = _channels.altitude_cross_check(log)
    for a in alt:
        if a.get("agrees") is False:
            warnings.warn(
                f"{log.path.name}: altitude sources disagree: {a['source']} differs from {alt[0]['source']} by "
                f"{a['p95_abs_difference_m']:.1f} m (95th percentile; up to {a['max_abs_difference_m']:.1f} m), "
                f"more than {a['threshold_m']:g} m" + (f" in boot {boot}" if boot > 1 else ""),
                LogtoolWarning, stacklevel=2)
    return {
        "modes": [dict(m.to_dict(), **tag) for m in modes],
        "events": [dict(e.to_dict(), **tag) for e in _events.log_events(log)],
        "errors": [dict(e.to_dict(), **tag) for e in errors],
        "failsafes": [dict(f.to_dict(), **tag) for f in _events.failsafes(log, errors, modes)],
        "armed_intervals": [dict(x.to_dict(), **tag) for x in _events.armed_intervals(log)],
        "flights": [dict(f.to_dict(), **tag) for f in flown],
        "airborne_intervals": [dict(x.to_dict(), **tag) for x in airborne],
        "load_events": [dict(e.to_dict(), **tag) for e in _events.load_releases(log, load_channel)],
        # hovers of a plane (or a rover) are no hovers: its altitude is not held by thrust
        "hover_segments": [dict(x.to_dict(), **tag) for x in _hovers(log, airborne)] if copter else [],
        "altitude_sources": [dict(a, **tag) for a in alt],
    }


FLIGHT_KEYS = ("modes", "events", "errors", "failsafes", "armed_intervals", "flights", "airborne_intervals",
               "load_events", "hover_segments", "altitude_sources")


def summarize(log, load_channel: str | None = None) -> dict:
    """The inspect report of ``log`` as a JSON-ready dict.

    A file holding several boots (:func:`logtool.io.timeline.boots`) is
    reported boot by boot: ``boots`` lists them, and every entry of the
    flight lists (modes, events, intervals, ...) carries its ``boot``.
    Rates are over the time actually logged (:func:`logtool.io.timeline.gaps`).
    ``flights`` lists the flights (:func:`logtool.events.flights`: take-off and
    landing times and how each was found), numbered over the file.
    """
    kind, evidence = _vehicle.vehicle_type(log)
    copter = kind in ("copter", "unknown")
    found = _timeline.boots(log)
    flights = {k: [] for k in FLIGHT_KEYS}
    gaps, boots = [], []
    intervals: dict[str, list] = {}
    for b in found:
        sub = _timeline.select_boot(log, b.boot)
        g, rates = _timeline.gaps(sub, b.boot)
        gaps.extend(g)
        for name, (n, secs) in rates.items():
            acc = intervals.setdefault(name, [0, 0.0])
            acc[0] += n
            acc[1] += secs
        f = _flight(sub, load_channel, b.boot, copter)
        for k in FLIGHT_KEYS:
            flights[k].extend(f[k])
        boots.append(dict(b.to_dict(), duration_s=b.duration_s, n_armed=len(f["armed_intervals"]),
                          n_airborne=len(f["airborne_intervals"])))
    for k, f in enumerate(flights["flights"]):
        f["flight"] = k + 1  # numbered over the file, as --flight takes them
    messages = {}
    for name in log.types:
        n, secs = intervals.get(name, (0, 0.0))
        rate = n / secs if n > 0 and secs > 0 else None
        messages[name] = {"count": log.counts[name], "rate_hz": None if rate is None else round(rate, 3)}
    notes = []
    if not copter:
        notes.append(f"a {kind} log: identification and replay need a multicopter (logtool identify and "
                     "evaluate refuse it); no hover segments are listed")
    if len(found) > 1:
        notes.append(f"{len(found)} boots in one file (time since boot restarts): times of different boots do not "
                     "mix; identify and evaluate take one with --boot")
    if len(flights["flights"]) > 1:
        notes.append(f"{len(flights['flights'])} flights (take-off to landing): identify and evaluate take one "
                     "with --flight")
    for note in (_timeline.cut_off_note(log), _timeline.spliced_note(log)):
        if note:
            notes.append(note)
    return to_jsonable({
        "path": str(log.path),
        "firmware": log.firmware,
        "vehicle": log.vehicle,
        "vehicle_type": kind,
        "vehicle_type_evidence": evidence,
        "frame": _frame(log),
        "duration_s": sum(b.duration_s for b in found) if len(found) > 1 else log.duration_s,
        "t_start_s": log.t_start_s,
        "t_end_s": log.t_end_s,
        "n_params": len(log.params),
        "boots": boots,
        "messages": messages,
        "gaps": [g.to_dict() for g in gaps],
        "gap_rule": f"an interval of a periodic message type longer than {_timeline.GAP_FACTOR:g} x its median "
                    f"interval and {_timeline.MIN_GAP_S:g} s; message '*': nothing logged at all",
        "channels": _channels.available(log, load_channel),
        "altitude_agree_rule": _channels.agree_rule(),
        **flights,
        "notes": notes,
    })
