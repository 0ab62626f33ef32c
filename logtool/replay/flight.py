"""The seed's indices on real flights, at each load release of a log (section 4.5.1-4.5.2).

For each release event (:func:`logtool.events.load_releases`):

* window: from the release to ``post_s`` seconds later (default 10 s), cut
  0.5 s before the next release, at the end of the altitude data, at the end
  of the airborne interval and at the start of the landing descent (the final
  sustained fall of the altitude command,
  :func:`logtool.sysid.data.landing_start_s`): the seed scores the response
  before "the pilot takes control to land" (section 4.5.1);
* reference: the altitude at the release (the event's ``altitude_m``, else the
  altitude interpolated there), the seed's reference (section 4.5.1);
* signals: the ``measured`` altitude (``channels.get(log, "altitude")``, as
  logged) and the ``filtered`` altitude: resampled on a uniform grid at the
  median sample spacing and passed through a zero-phase 2nd-order Butterworth
  low-pass (``scipy.signal.filtfilt``) at ``cutoff_hz`` (1 Hz, under the
  altitude loop's bandwidth, over the barometer noise), with the data from 5 s
  before the release to the window's end so the filter has settled;
* control effort from the altitude command (``desired_altitude``) when logged.

Labels: ``controller`` and ``load_kg`` as the caller gives them
(:func:`logtool.workflows.flight.evaluate_log` takes them from the log's
simulator sidecar, :mod:`logtool.io.sidecar`, or the user's options).
This module scores flights and replays nothing; it reads no file.
"""

from __future__ import annotations

import math

import numpy as np

from .. import channels, events
from ..errors import ChannelError, LogtoolError, about
from ..formats.results import ReplayRecord
from ..metrics import compute_indices
from ..numbers import finite_or_none
from ..signal import CUTOFF_HZ, lowpass
from ..sysid.data import landing_start_s

POST_S = 10.0
PRE_FILTER_S = 5.0


_num = finite_or_none


def score_flight(log, name: str, sha256: str | None, controller: str = "unknown", load_kg: float | None = None,
                 load_channel: str | None = None, post_s: float = POST_S,
                 cutoff_hz: float = CUTOFF_HZ) -> tuple[dict, list[ReplayRecord], str | None]:
    """Flight entry, records and a skip reason (None when scored) for one read log (one boot).

    ``name``: the log's path as the records name it; ``sha256``: its file's
    hash; ``controller``/``load_kg``: the labels of its records.  Reading
    the log and its sidecar is :func:`logtool.workflows.flight.evaluate_log`'s.
    """
    rel = events.load_releases(log, load_channel=load_channel)
    flight = {
        "log": name, "sha256": sha256, "firmware": log.firmware,
        "duration_s": _num(log.duration_s), "controller": controller, "load_kg": load_kg,
        "release_events": [{"t_s": e.t_s, "source": e.source, "pwm_before": _num(e.pwm_before),
                            "pwm_after": _num(e.pwm_after), "altitude_m": _num(e.altitude_m)} for e in rel],
    }
    if not rel:
        return flight, [], f"{name}: no load-release event in the log (drop-off evaluation skipped)"
    try:
        alt = channels.get(log, "altitude")
    except ChannelError as exc:
        return flight, [], f"{about(name, exc)} (drop-off evaluation skipped)"
    try:
        cmd = channels.get(log, "desired_altitude")
    except (ChannelError, LogtoolError):
        cmd = None
    t_all, y_all = alt.t_s, alt.values
    ok = np.isfinite(t_all) & np.isfinite(y_all)
    t_all, y_all = t_all[ok], y_all[ok]
    if t_all.size == 0:  # nothing to score: said, not null indices in silence
        return flight, [], (f"{name}: altitude channel {alt.source} has no finite samples "
                            f"({alt.values.size} samples, all NaN or inf); drop-off evaluation skipped")
    air = events.airborne_intervals(log)
    records = []
    for i, ev in enumerate(rel):
        t_next = (rel[i + 1].t_s - 0.5) if i + 1 < len(rel) else math.inf
        t_end, land_note = _window_end(ev, t_next, t_all, air, cmd, post_s)
        records.extend(_release_records(flight, ev, t_all, y_all, t_end, land_note, cmd, cutoff_hz))
    return flight, records, None


def _window_end(ev, t_next: float, t_all: np.ndarray, air, cmd, post_s: float) -> tuple[float, str]:
    """End of the scoring window after the release ``ev``, and the note when the landing ended it."""
    t_end = min(ev.t_s + post_s, t_next, float(t_all[-1]) if t_all.size else -math.inf)
    seg = next((a for a in air if a.t_start_s <= ev.t_s <= a.t_end_s), None)
    if seg is not None:
        t_land = landing_start_s(cmd.t_s, cmd.values, seg.t_end_s) if cmd is not None else None
        if t_land is not None and ev.t_s < t_land < t_end:
            return float(t_land), f"window ended at the landing descent ({t_land:.1f} s)"
        if seg.t_end_s < t_end:
            return float(seg.t_end_s), f"window ended at the landing ({seg.t_end_s:.1f} s)"
    return t_end, ""


def _release_records(flight, ev, t_all, y_all, t_end: float, land_note: str, cmd, cutoff_hz: float) -> list[ReplayRecord]:
    """The ``measured`` and ``filtered`` records of one release (one skipped record when too short)."""
    sel = (t_all >= ev.t_s) & (t_all <= t_end)
    if np.count_nonzero(sel) < 5:
        return [_skipped(flight, ev, "too few altitude samples after the release")]
    ref = ev.altitude_m if ev.altitude_m is not None and math.isfinite(ev.altitude_m) else \
        float(np.interp(ev.t_s, t_all, y_all))
    fsel = (t_all >= ev.t_s - PRE_FILTER_S) & (t_all <= t_end)
    tf, yf = lowpass(t_all[fsel], y_all[fsel], cutoff_hz)
    ctrl, load, name = flight["controller"], flight["load_kg"], flight["log"]
    records = []
    for sig, (tt, yy) in (("measured", (t_all[sel], y_all[sel])), ("filtered", (tf, yf))):
        u = np.interp(tt, cmd.t_s, cmd.values) if cmd is not None and cmd.t_s.size else None
        try:
            ix = compute_indices(tt, yy, ref, t0_s=ev.t_s, u=u)
        except LogtoolError as exc:
            records.append(_skipped(flight, ev, str(exc), sig))
            continue
        note = "; ".join(x for x in (land_note, "" if ix.settled else "never settled inside +/-0.15 m") if x)
        records.append(ReplayRecord.make(
            source="flight", log=name, model=None, controller=ctrl, load_kg=load,
            scenario="dropoff", signal=sig, release_t_s=ev.t_s, reference_m=ref,
            max_error_m=ix.max_error_m, steady_state_error_m=ix.steady_state_error_m,
            compensation_time_s=ix.compensation_time_s, overshoot_pct=ix.overshoot_pct,
            iae=ix.iae, ise=ix.ise, itae=ix.itae, control_effort=ix.control_effort, step_time_us=None, stable=True,
            diverged_at_s=None, note=note, window_end_s=float(t_end)))
    return records


def _skipped(flight, ev, why, sig="measured") -> ReplayRecord:
    """A release that could not be scored: its record without indices (every index null)."""
    return ReplayRecord.make(source="flight", log=flight["log"], model=None, controller=flight["controller"],
                             load_kg=flight["load_kg"], scenario="dropoff", signal=sig, release_t_s=ev.t_s,
                             reference_m=ev.altitude_m, stable=True, note=why)
