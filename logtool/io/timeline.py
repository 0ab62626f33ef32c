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
  or minus the log gaps inside its span (others).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..signal import median_interval_s

BOOT_BACKSTEP_S = 1.0
#: a backstep is a new boot when the medians of this many stamps before and after it differ by BOOT_BACKSTEP_S
BOOT_CONFIRM = 5
GAP_FACTOR = 5.0
MIN_GAP_S = 1.0
PERIODIC_SPREAD = 3.0
MIN_PERIODIC_COUNT = 20
#: types written on events or in bursts (parameters, formats, text, events, batch samples), never periodic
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


def _time_index(log) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, times) of the reader's time index, in file order."""
    log._times_for_offsets(np.zeros(0, dtype=np.int64))  # builds the index once
    return log._time_index


def boots(log) -> list[Boot]:
    """The boots in ``log`` (one for a file whose time never restarts)."""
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
    out = []
    starts = [0] + cuts
    ends = cuts + [t.size]
    for i, (a, b) in enumerate(zip(starts, ends)):
        off_lo = 0 if i == 0 else int(o[a - 1]) + 1  # everything after the old boot's last stamp
        off_hi = _file_end(log) if b == t.size else int(o[b - 1]) + 1
        out.append(Boot(i + 1, float(np.min(t[a:b])), float(np.max(t[a:b])), off_lo, off_hi))
    return out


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
    best = sorted((n for n in log.counts if log._time_field(n)[0] is not None), key=lambda n: -log.counts[n])[:3]
    for name in best:
        oo = log._file.offsets(log._file.name_to_id[name])
        tt = log.times(name)
        ok = np.isfinite(tt)
        yield oo[ok], tt[ok]


def _file_end(log) -> int:
    f = getattr(log, "_file", None)
    return int(f.size) if f is not None else 0


def select_boot(log, boot: int):
    """Boot number ``boot`` (from 1) of ``log`` as a Log of its own (``log`` itself for a one-boot file).

    Raises
    ------
    ConfigError
        ``boot`` is not one of the file's boots.
    """
    from ..errors import ConfigError
    from .dataflash import Log

    found = boots(log)
    if isinstance(boot, bool) or not isinstance(boot, (int, np.integer)) or not 1 <= boot <= len(found):
        raise ConfigError(f"--boot {boot!r}: {log.path.name} holds {len(found)} boot(s); "
                          f"expected 1..{len(found)}")
    if len(found) == 1:
        return log
    b = found[boot - 1]
    sub = Log(log.path, log._file, window=(b.offset_start, b.offset_end))
    sub._finish()
    if not sub.params:
        sub.params = dict(log.params)
    if not sub.firmware:
        sub.firmware = log.firmware
    sub.boot = boot
    return sub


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
    t = np.sort(t[np.isfinite(t)])
    if t.size < MIN_PERIODIC_COUNT:
        return [], False
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0 or float(np.percentile(dt, 90)) > PERIODIC_SPREAD * med:
        return [], False
    lim = max(GAP_FACTOR * med, MIN_GAP_S)
    return [(float(t[k]), float(t[k + 1])) for k in np.flatnonzero(dt > lim)], True


def gaps(log, boot: int = 1) -> tuple[list[Gap], dict[str, float]]:
    """Logging gaps of every periodic message type and of the log as a whole (``message="*"``).

    Returns the gaps sorted by time and, for every type with at least two
    messages, ``(intervals, seconds logged)``: its rate over the time actually
    logged is their ratio (Hz), and the sums over boots give the file's.
    """
    series = {}
    for name in log.types:
        try:
            t = log.times(name)
        except Exception:  # noqa: BLE001 - a type that cannot be decoded has no time line
            continue
        t = t[np.isfinite(t)]
        if t.size:
            series[name] = t
    out: list[Gap] = []
    periodic = []
    own: dict[str, list] = {}
    for name, t in series.items():
        g, is_periodic = _gaps_of(t) if name not in EVENT_TYPES else ([], False)
        if is_periodic:
            periodic.append(name)
            own[name] = g
            out.extend(Gap(a, b - a, name, boot) for a, b in g)
    whole: list[tuple[float, float]] = []
    if periodic:
        merged = np.sort(np.concatenate([series[n] for n in periodic]))
        if merged.size >= 2:
            dt = np.diff(merged)
            med = max(float(np.median(dt)), max(median_interval_s(np.sort(series[n])) for n in periodic))
            lim = max(GAP_FACTOR * med, MIN_GAP_S)
            whole = [(float(merged[k]), float(merged[k + 1])) for k in np.flatnonzero(dt > lim)]
            out.extend(Gap(a, b - a, "*", boot) for a, b in whole)
    rates = {}
    for name, t in series.items():
        if t.size < 2:
            continue
        t0, t1 = float(np.min(t)), float(np.max(t))
        lost = own.get(name)
        if lost is None:
            lost = [(max(a, t0), min(b, t1)) for a, b in whole if b > t0 and a < t1]
        logged = (t1 - t0) - sum(b - a for a, b in lost)
        if logged > 0:
            rates[name] = (t.size - 1 - len(lost), logged)
    out.sort(key=lambda g: (g.t_s, g.message))
    return out, rates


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


__all__ = ["Boot", "Gap", "boots", "select_boot", "one_boot", "gaps", "grouped", "BOOT_BACKSTEP_S", "GAP_FACTOR",
           "MIN_GAP_S"]
