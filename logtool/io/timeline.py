"""A log's time line: the boots it holds, its logging gaps, and the rates over the time logged.

All times are seconds since boot (the log's ``t``).

* **Boots.** ArduPilot's time stamps count from power-on; a file whose time
  jumps back by more than :data:`BOOT_BACKSTEP_S` and stays back, in every one
  of its most frequent message types at the same place, holds several boots (a log appended to after a reboot, or the same bytes twice).
  Each boot is a range of file offsets; :func:`select_boot` gives it as a
  :class:`~logtool.io.Log` of its own, whose times never mix with another's.
  Boots are found on the binary reader's time index (the three most
  frequent time-stamped message types); text and tlog files are one boot.
* **Gaps.** A message type is *periodic* when 90 % of its intervals are
  within :data:`PERIODIC_SPREAD` times its median interval and it has at least
  :data:`MIN_PERIODIC_COUNT` messages, and it is not one of the
  :data:`EVENT_TYPES` (written in bursts).  A gap is an interval of a periodic
  type longer than :data:`GAP_FACTOR` times its median interval and than
  :data:`MIN_GAP_S` (shorter stalls are the logger's buffering).  A *log gap*
  is a gap in the merged time stamps of every periodic type: nothing at all
  was logged.
* **Rates.** A type's rate is its number of intervals over the time it was
  actually logged: its span in each boot minus its own gaps (periodic types)
  or minus the log gaps inside its span (others).  The header types
  (:data:`HEADER_TYPES`: formats, units, multipliers, the parameters written
  at start-up) get no rate, only a count, and so does a burst (every message
  within :data:`BURST_S`, or an event type within :data:`MIN_GAP_S`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

BOOT_BACKSTEP_S = 1.0
#: a backstep is a new boot when the medians of this many stamps before and after it differ by BOOT_BACKSTEP_S
BOOT_CONFIRM = 5
GAP_FACTOR = 5.0
MIN_GAP_S = 1.0
PERIODIC_SPREAD = 3.0
MIN_PERIODIC_COUNT = 20
#: types written on events or in bursts (parameters, formats, text, events, batch samples), never periodic
#: the log's header, written at start-up (and PARM again on a change): counted, never given a rate
HEADER_TYPES = frozenset({"FMT", "FMTU", "UNIT", "MULT", "PARM"})
#: messages of one type all written within this long (s) are a burst: counted, never given a rate
BURST_S = 0.1
EVENT_TYPES = frozenset({"FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG", "EV", "ERR", "MODE", "CMD", "FILE",
                         "ISBH", "ISBD", "VER", "ORGN", "ARM", "EVT", "STAK", "MAVC", "MAVH"})


@dataclass(frozen=True)
class Boot:
    """One boot in a file: its number (from 1), time span and file offsets ``[offset_start, offset_end)``."""

    boot: int
    t_start_s: float
    t_end_s: float
    offset_start: int
    offset_end: int

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Gap:
    """No ``message`` logged from ``t_s`` for ``duration_s`` (``message`` is ``"*"`` for a log gap)."""

    t_s: float
    duration_s: float
    message: str
    boot: int = 1

    @property
    def t_end_s(self) -> float:
        return self.t_s + self.duration_s

    def to_dict(self) -> dict:
        return asdict(self)


def _root(log):
    """The whole-file log a boot's log was cut from (``log`` itself for a whole file)."""
    return getattr(log, "_timeline_root", None) or log


def _time_index(log) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, times) of the reader's time index, in file order (the whole file's)."""
    root = _root(log)
    root._times_for_offsets(np.zeros(0, dtype=np.int64))  # builds the index once
    return root._time_index


def times_of(log, name: str) -> np.ndarray:
    """The time stamps (s since boot) of type ``name`` in ``log``, in file order.

    On a binary log each type's time field is decoded once for the whole file
    and a boot's log takes its slice by file offset, so that reading every
    boot costs one pass over the file, not one per boot.
    """
    root = _root(log)
    f = getattr(root, "_file", None)
    if f is None or name not in f.name_to_id:
        return log.times(name)
    cache = root.__dict__.setdefault("_timeline_times", {})
    if name not in cache:
        col, div = root._time_field(name)
        oo = f.offsets(f.name_to_id[name])
        stamps = None
        if col is not None:
            stamps = root.times(name) if name in root._tables else _stamps(f, name, col, oo) / div
        cache[name] = (oo, stamps)
    oo, tt = cache[name]
    lo, hi = (0, oo.size) if log.window is None else np.searchsorted(oo, log.window)
    if tt is None:  # an untimed type: the stamps before it, of this boot only
        return log._times_for_offsets(oo[lo:hi])
    return tt[lo:hi]


#: messages whose time field is gathered per step (bounds the gather's temporary memory)
_STAMP_STEP = 1 << 20


def _stamps(f, name: str, col: str, offsets: np.ndarray) -> np.ndarray:
    """The integer time field ``col`` of every message of ``name`` at ``offsets``, as float64.

    Only the field's own bytes are gathered from the file (the reader's decode
    copies whole messages): the same values as ``log.times``, for a fraction
    of the memory traffic on the biggest types.
    """
    fmt = f.formats[f.name_to_id[name]]
    i = fmt.colhash[col]
    field_dtype, field_off = fmt.dtype.fields[f"f{i}"][:2]
    width = field_dtype.itemsize
    data = np.frombuffer(f.reader.data_map, dtype=np.uint8)
    window = np.lib.stride_tricks.as_strided(data, shape=(max(data.size - width + 1, 0), width),
                                             strides=(1, 1), writeable=False)
    out = np.empty(offsets.size, dtype=np.float64)
    for lo in range(0, offsets.size, _STAMP_STEP):
        sel = offsets[lo:lo + _STAMP_STEP] + 3 + field_off
        out[lo:lo + sel.size] = window[sel].copy().view(field_dtype).reshape(-1)
    del window, data
    return out


def offsets_of(log, name: str) -> np.ndarray | None:
    """File offsets of the messages of ``name`` in ``log`` (None for a text or tlog log)."""
    f = getattr(_root(log), "_file", None)
    if f is None or name not in f.name_to_id:
        return None
    oo = f.offsets(f.name_to_id[name])
    lo, hi = (0, oo.size) if log.window is None else np.searchsorted(oo, log.window)
    return oo[lo:hi]


def boots(log) -> list[Boot]:
    """The boots in ``log`` (one for a file whose time never restarts), found once per file."""
    cached = log.__dict__.get("_timeline_boots")
    if cached is None:
        cached = _find_boots(log)
        log._timeline_boots = cached
    return list(cached)


def _find_boots(log) -> list[Boot]:
    whole = Boot(1, float(log.t_start_s or 0.0), float(log.t_end_s or 0.0), 0, _file_end(log))
    if getattr(log, "_file", None) is None or log.window is not None:
        return [whole]
    o, t = _time_index(log)
    ok = np.isfinite(t)
    o, t = o[ok], t[ok]
    if t.size < 2:
        return [whole]
    # a restart: the time steps back, and the stamps around it agree (a lone corrupt stamp does not)
    cand = np.flatnonzero(np.diff(t) < -BOOT_BACKSTEP_S) + 1
    per_type = list(_per_type(log)) if cand.size else []
    cuts = []
    for k in cand:
        # the types with stamps on both sides of the place: there must be one, and each steps back
        around = [(tt, int(np.searchsorted(oo, o[k]))) for oo, tt in per_type]
        around = [(tt, i) for tt, i in around if 0 < i < tt.size]
        if _steps_back(t, int(k)) and around and all(_steps_back(tt, i) for tt, i in around):
            cuts.append(int(k))
    if not cuts:
        return [whole]
    bounds = [0] + [_boundary(log, o, t, k) for k in cuts] + [_file_end(log)]
    starts, ends = [0] + cuts, cuts + [t.size]
    return [Boot(i + 1, float(np.min(t[a:b])), float(np.max(t[a:b])), bounds[i], bounds[i + 1])
            for i, (a, b) in enumerate(zip(starts, ends))]


def _boundary(log, o: np.ndarray, t: np.ndarray, k: int) -> int:
    """The file offset where the boot that starts at index stamp ``k`` begins.

    Between the old boot's last index stamp and the new one's first, a message
    whose own time stamp is nearer the old boot's time belongs to the old boot
    (its ``LAND_COMPLETE`` and ``DISARMED`` are written after its last data);
    the new boot starts at its first ``FMT`` after them (its start-up), or
    right after them when there is none.
    """
    lo_off, hi_off = int(o[k - 1]), int(o[k])
    mid = 0.5 * (float(t[k - 1]) + float(t[k]))
    last_old = lo_off
    for name in log.types:
        if log._time_field(name)[0] is None:
            continue
        oo = offsets_of(log, name)
        a, b = np.searchsorted(oo, (lo_off + 1, hi_off))
        if b > a:
            tt = times_of(log, name)[a:b]
            old = np.flatnonzero(tt > mid)
            if old.size:
                last_old = max(last_old, int(oo[a + old[-1]]))
    fmt = offsets_of(log, "FMT")
    if fmt is not None:
        j = int(np.searchsorted(fmt, last_old + 1))
        if j < fmt.size and fmt[j] < hi_off:
            return int(fmt[j])
    return last_old + 1


def _steps_back(t: np.ndarray, k: int) -> bool:
    """Whether the times ``t`` (file order) step back at ``k``: the medians of the
    :data:`BOOT_CONFIRM` stamps either side differ by :data:`BOOT_BACKSTEP_S` (a lone
    corrupt stamp does not)."""
    if k <= 0 or k >= t.size:
        return False
    return bool(np.median(t[max(0, k - BOOT_CONFIRM):k]) - np.median(t[k:k + BOOT_CONFIRM]) > BOOT_BACKSTEP_S)


def _per_type(log):
    """(offsets, times) in file order of each type of the reader's time index.

    A reboot restarts every type's clock at the same place in the file; types
    written one after the other (a tool appending a message type at the end)
    step back only in the merged index.
    """
    # the header's and the events' stamps do not run with the clock (UNIT's are all one): not evidence
    timed = (n for n in log.counts if log._time_field(n)[0] is not None and n not in HEADER_TYPES | EVENT_TYPES)
    best = sorted(timed, key=lambda n: -log.counts[n])[:3]
    for name in best:
        oo = offsets_of(log, name)
        tt = times_of(log, name)
        ok = np.isfinite(tt)
        yield oo[ok], tt[ok]


def _file_end(log) -> int:
    f = getattr(log, "_file", None)
    return int(f.size) if f is not None else 0


def select_boot(log, boot: int):
    """Boot number ``boot`` (from 1) of ``log`` as a Log of its own (``log`` itself for a one-boot file).

    The boot's log shares the file's time index and decoded time stamps
    (:func:`times_of`): selecting every boot in turn reads the file once.

    Raises
    ------
    ConfigError
        ``boot`` is not one of the file's boots.
    """
    from ..errors import ConfigError

    found = boots(log)
    if isinstance(boot, bool) or not isinstance(boot, (int, np.integer)) or not 1 <= boot <= len(found):
        raise ConfigError(f"--boot {boot!r}: {log.path.name} holds {len(found)} boot(s); "
                          f"expected 1..{len(found)}")
    if len(found) == 1:
        return log
    b = found[boot - 1]
    sub = window_log(log, b.offset_start, b.offset_end)
    sub.boot = int(boot)
    return sub


def window_log(log, offset_start: int, offset_end: int):
    """The messages of ``log`` at file offsets ``[offset_start, offset_end)`` as a Log of their own.

    It shares the file's time index and decoded time stamps (:func:`times_of`),
    and takes the file's parameters and firmware when its window holds none.
    """
    from .dataflash import Log

    root = _root(log)
    sub = Log(root.path, root._file, window=(int(offset_start), int(offset_end)))
    sub._timeline_root = root
    sub._time_index = _time_index(root)
    _finish_window(sub)
    if not sub.params:
        sub.params = dict(root.params)
    if not sub.firmware:
        sub.firmware = root.firmware
    return sub


def offsets_between(log, t_after_s: float | None, t_before_s: float | None) -> tuple[int, int]:
    """File offsets ``[start, end)`` of ``log``'s window from its first index stamp after ``t_after_s``
    to its first at or after ``t_before_s`` (None: the window's own start or end)."""
    o, tt, _ = _index_stops(log)
    start, end = log.window if log.window is not None else (0, _file_end(log))
    if t_after_s is not None:
        j = np.flatnonzero(tt > t_after_s)
        start = int(o[j[0]]) if j.size else end
    if t_before_s is not None:
        j = np.flatnonzero(tt >= t_before_s)
        end = int(o[j[0]]) if j.size else end
    return start, max(start, end)


def _finish_window(sub) -> None:
    """Parameters, firmware, spans and duration of a window's log, from the file's shared stamps."""
    from .dataflash import firmware_from, params_from

    if "PARM" in sub:
        parm = sub["PARM"]
        if "Name" in parm and "Value" in parm:
            sub.params = params_from(parm["Name"], parm["Value"], f"{sub.path}: ")
    if "MSG" in sub:
        sub.firmware = firmware_from(sub["MSG"].get("Message", []))
    first, last = [], []
    for name in sub.counts:
        if sub._time_field(name)[0] is None:
            continue
        tt = times_of(sub, name)
        if tt.size:
            sub.spans_s[name] = (float(tt[0]), float(tt[-1]))
            first.append(float(tt[0]))
            last.append(float(tt[-1]))
    if first:
        sub.t_start_s = min(first)
        sub.t_end_s = max(sub.t_start_s, max(last))
        sub.duration_s = sub.t_end_s - sub.t_start_s


def one_boot(log, boot: int | None = None):
    """The log of boot ``boot``; with ``boot`` None, the log itself, refused when it holds several boots.

    Times since boot of different boots do not mix (a regressor or an index
    across a restart would join two flights): :class:`~logtool.errors.ConfigError`.
    """
    from ..errors import ConfigError

    if boot is not None:
        return select_boot(log, boot)
    found = boots(log)
    if len(found) > 1:
        spans = "; ".join(f"boot {b.boot}: {b.t_start_s:.1f}-{b.t_end_s:.1f} s" for b in found[:6])
        raise ConfigError(
            f"{log.path.name} holds {len(found)} boots (its time since boot restarts: {spans}); "
            f"times of different boots do not mix: give --boot 1..{len(found)}"
        )
    return log


def _gaps_of(t: np.ndarray) -> tuple[list[tuple[float, float]], bool]:
    """Gaps ``[(t0, t1)]`` of one time series, and whether it is periodic."""
    return _gaps_and_median(t)[:2]


def _gaps_and_median(t: np.ndarray) -> tuple[list[tuple[float, float]], bool, float]:
    """Gaps ``[(t0, t1)]`` of one time series, whether it is periodic, and its median interval."""
    t = t[np.isfinite(t)]
    if t.size < MIN_PERIODIC_COUNT:
        return [], False, float("nan")
    dt = np.diff(t)
    if (dt < 0).any():  # stamps out of file order: sorted (in file order they are, mostly)
        t = np.sort(t)
        dt = np.diff(t)
    med, p90 = (float(x) for x in np.quantile(dt, (0.5, 0.9)))  # one partition for both
    if not med > 0 or p90 > PERIODIC_SPREAD * med:
        return [], False, med
    lim = max(GAP_FACTOR * med, MIN_GAP_S)
    return [(float(t[k]), float(t[k + 1])) for k in np.flatnonzero(dt > lim)], True, med


def gaps(log, boot: int = 1) -> tuple[list[Gap], dict[str, float]]:
    """Logging gaps of every periodic message type and of the log as a whole (``message="*"``).

    Returns the gaps sorted by time and, for every type with at least two
    messages, ``(intervals, seconds logged)``: its rate over the time actually
    logged is their ratio (Hz), and the sums over boots give the file's.
    """
    series = {}
    for name in log.types:
        try:
            t = times_of(log, name)
        except Exception:  # noqa: BLE001 - a type that cannot be decoded has no time line
            continue
        t = t[np.isfinite(t)]
        if t.size:
            series[name] = t
    out: list[Gap] = []
    periodic = {}  # name -> median interval
    own: dict[str, list] = {}
    for name, t in series.items():
        g, is_periodic, med = _gaps_and_median(t) if name not in EVENT_TYPES else ([], False, 0.0)
        if is_periodic:
            periodic[name] = med
            own[name] = g
            out.extend(Gap(a, b - a, name, boot) for a, b in g)
    whole: list[tuple[float, float]] = []
    if periodic:
        merged = np.sort(np.concatenate([series[n] for n in periodic]))
        if merged.size >= 2:
            dt = np.diff(merged)
            med = max(float(np.median(dt)), max(periodic.values()))
            lim = max(GAP_FACTOR * med, MIN_GAP_S)
            whole = [(float(merged[k]), float(merged[k + 1])) for k in np.flatnonzero(dt > lim)]
            out.extend(Gap(a, b - a, "*", boot) for a, b in whole)
    rates = {}
    for name, t in series.items():
        if t.size < 2 or name in HEADER_TYPES:
            continue
        t0, t1 = float(np.min(t)), float(np.max(t))
        if t1 - t0 < BURST_S or (name in EVENT_TYPES and name not in own and t1 - t0 < MIN_GAP_S):
            continue  # a burst (a mission upload, a fence table): a count, not a rate
        lost = own.get(name)
        if lost is None:
            lost = [(max(a, t0), min(b, t1)) for a, b in whole if b > t0 and a < t1]
        logged = (t1 - t0) - sum(b - a for a, b in lost)
        if logged > 0:
            rates[name] = (t.size - 1 - len(lost), logged)
    out.sort(key=lambda g: (g.t_s, g.message))
    return out, rates


def _index_stops(log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The time index of ``log``'s window (offsets, finite times) and, per interval, whether logging stopped."""
    if getattr(_root(log), "_file", None) is None:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool)
    cached = log.__dict__.get("_timeline_stops")
    if cached is None:
        cached = log._timeline_stops = _find_index_stops(log)
    return cached


def _find_index_stops(log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_index_stops` computed (once per log: it is kept on the log)."""
    o, tt = _time_index(log)
    if log.window is not None:
        lo, hi = np.searchsorted(o, log.window)
        o, tt = o[lo:hi], tt[lo:hi]
    ok = np.isfinite(tt)
    o, tt = o[ok], tt[ok]
    if tt.size < 2:
        return o, tt, np.zeros(max(tt.size - 1, 0), bool)
    dt = np.diff(tt)
    pos_dt = dt[dt > 0]
    lim = max(GAP_FACTOR * float(np.median(pos_dt)), MIN_GAP_S) if pos_dt.size else MIN_GAP_S
    return o, tt, dt > lim


def first_stamp(log) -> float | None:
    """The first time stamp of ``log``'s data (not of its header or events), or its ``t_start_s``."""
    if getattr(_root(log), "_file", None) is not None:
        firsts = []
        for name in log.types:
            if name in HEADER_TYPES or name in EVENT_TYPES or log._time_field(name)[0] is None:
                continue
            tt = times_of(log, name)
            tt = tt[np.isfinite(tt)]
            if tt.size:
                firsts.append(float(tt[0]))
        if firsts:
            return min(firsts)
    start = getattr(log, "t_start_s", None)
    return None if start is None else float(start)


def stops(log) -> list[tuple[float, float]]:
    """``(last stamp before, first stamp after)`` of every logging stop of ``log``'s time index, in file order.

    A binary log's only (text and tlog logs: none); the stop rule is :func:`resumptions`'.
    """
    _, tt, stop = _index_stops(log)
    return [(float(tt[k]), float(tt[k + 1])) for k in np.flatnonzero(stop)]


def resumptions(log, offsets: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where records at file ``offsets`` (times ``t``) sit in a logging stop, by file order.

    A *stop* is a place in the time index (in file order) where the time moves
    on by more than :data:`GAP_FACTOR` median intervals and :data:`MIN_GAP_S`:
    nothing was logged in between.  A record written there whose time is no
    newer than the stamp before the stop (an untimed record takes that stamp;
    some firmware writes the re-arm's records with a stale one) may belong to
    either side.  Returns, per record, the stop's number (``-1``: not in a stop,
    or timed after it) and the time logging resumed (the first stamp after it).
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    none = np.full(offsets.size, -1, dtype=np.int64), np.full(offsets.size, np.nan)
    o, tt, stop = _index_stops(log)
    if offsets.size == 0 or tt.size < 2:
        return none
    pos = np.searchsorted(o, offsets, side="right")  # index stamps at or before each record
    inside = (pos >= 1) & (pos < o.size)
    k = np.clip(pos - 1, 0, o.size - 2)
    with np.errstate(invalid="ignore"):
        stale = np.asarray(t, dtype=float) <= tt[k] + MIN_GAP_S
    hit = inside & stop[k] & stale
    return np.where(hit, k, -1), np.where(hit, tt[np.clip(pos, 0, o.size - 1)], np.nan)


def _file_of(log):
    """The DataflashFile of a Log or a boot's log (or ``log`` itself when it is one); None for other logs."""
    return log if hasattr(log, "reader") else getattr(_root(log), "_file", None)


def cut_off(log) -> tuple[int, int] | None:
    """``(bytes written, bytes missing)`` of a message cut off at the end of the file, or None
    (:func:`logtool.io.dataflash.cut_off` on the log's file)."""
    from .dataflash import cut_off as _cut_off

    f = _file_of(log)
    return None if f is None else _cut_off(f)


def cut_off_note(log) -> str | None:
    """The one line saying a log's last message is cut off (None when it is not)."""
    from .dataflash import cut_off_note as _note

    f = _file_of(log)
    return None if f is None else _note(f)


def spliced_note(log) -> str | None:
    """A line saying the file looks like several logs spliced together, or None.

    Two logs joined in one file bring two FMT tables: types defined twice with
    different formats (the reader leaves them out, :mod:`logtool.io`).
    """
    dropped = getattr(getattr(_root(log), "_file", None), "dropped_types", None) or {}
    twice = sorted(n for n, why in dropped.items() if "defined twice" in why)
    if not twice:
        return None
    return (f"looks like two or more logs spliced into one file: {len(twice)} message types are defined twice "
            f"with different formats ({', '.join(twice[:6])}{', ...' if len(twice) > 6 else ''}), "
            "as a second log's FMT table does; they are left out and the rest is read as one log")


def grouped(found: list[Gap]) -> list[dict]:
    """Gaps that overlap in time as one entry: start, end, duration and the message types."""
    out: list[dict] = []
    for g in sorted(found, key=lambda g: g.t_s):
        if out and g.boot == out[-1]["boot"] and g.t_s <= out[-1]["t_end_s"]:
            cur = out[-1]
            cur["t_end_s"] = max(cur["t_end_s"], g.t_end_s)
            if g.message not in cur["messages"]:
                cur["messages"].append(g.message)
        else:
            out.append({"boot": g.boot, "t_s": g.t_s, "t_end_s": g.t_end_s, "messages": [g.message]})
    for e in out:
        e["duration_s"] = e["t_end_s"] - e["t_s"]
    return out


__all__ = ["Boot", "Gap", "boots", "select_boot", "one_boot", "gaps", "grouped", "times_of", "offsets_of",
           "window_log", "offsets_between", "first_stamp", "resumptions", "stops", "cut_off", "cut_off_note", "spliced_note", "HEADER_TYPES", "BOOT_BACKSTEP_S", "GAP_FACTOR",
           "MIN_GAP_S"]
