"""DataFlash text logs (``.log``) and MAVLink telemetry logs (``.tlog``) through pymavlink.

These formats have no byte index to gather from, so they are read message by
message with pymavlink's own readers (``DFReader_text``, ``mavutil``'s tlog
reader) and turned into the same :class:`~logtool.io.dataflash.Log` tables.
They are slow next to ``.bin``; ArduPilot writes ``.bin`` on the SD card.
With no index to come back to later, every type is kept from the one pass
(``types`` is accepted and ignored), so that a type left out of ``types`` is
still there when asked for, as :func:`~logtool.io.read_log` promises.
"""

from __future__ import annotations

import contextlib
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import LogFormatError
from ._index import quiet_stdio
from .dataflash import Log, firmware_from, params_from


@contextlib.contextmanager
def _closing(reader):
    """Close pymavlink's ``reader`` (and the file it opened) however the reading ends."""
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def _close_parts(reader) -> None:
    """Close whatever file and mapping a pymavlink reader opened before its constructor failed."""
    for part in ("data_map", "filehandle", "f"):
        with contextlib.suppress(Exception):
            getattr(reader, part).close()


def _seconds(value, per_second: float) -> float:
    """A time stamp field in seconds; NaN when a damaged line made it something else."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return np.nan
    return float(value) / per_second


def _unit(fmt, column: str) -> str:
    """pymavlink's unit of ``column``, or "" where a damaged FMTU leaves it out."""
    try:
        return fmt.get_unit(column) if fmt.units else ""
    except (IndexError, KeyError):
        return ""


def _frames(rows: dict) -> dict:
    out = {}
    for name, recs in rows.items():
        out[name] = pd.DataFrame.from_records(recs)
    return out


def read_text(path: Path, types=None, progress=None) -> Log:
    """A DataFlash text log (``FMT, ...`` lines) via ``pymavlink.DFReader.DFReader_text``."""
    from pymavlink import DFReader

    # built in two steps so that the file it opens is closed when its constructor fails
    reader = DFReader.DFReader_text.__new__(DFReader.DFReader_text)
    try:
        with quiet_stdio():
            reader.__init__(str(path), zero_time_base=True)
    except Exception:  # pymavlink's text parser: its own words are Python's, not the log's
        _close_parts(reader)
        raise LogFormatError(f"{path}: not a readable DataFlash text log (its 'FMT,' lines "
                             "do not define the messages that follow)") from None
    rows = defaultdict(list)
    units = {}
    counts = defaultdict(int)
    with quiet_stdio(), _closing(reader):
        while True:
            try:
                m = reader.recv_msg()
            except Exception:
                continue
            if m is None:
                break
            name = m.get_type()
            counts[name] += 1
            d = m.to_dict()
            d.pop("mavpackettype", None)
            if "TimeUS" in d:
                d = {"t": _seconds(d["TimeUS"], 1e6), **d}
            elif "TimeMS" in d and name not in ("GPS", "GPS2"):
                d = {"t": _seconds(d["TimeMS"], 1e3), **d}
            else:
                d = {"t": np.nan, **d}
            rows[name].append(d)
            if name not in units:
                units[name] = {"t": "s", **{c: _unit(m.fmt, c) for c in m.fmt.columns}}
    if not counts or "FMT" not in counts:
        raise LogFormatError(f"{path}: no DataFlash text messages found (expected lines 'FMT, ...')")
    return _finish(path, _frames(rows), dict(counts), units)


def read_tlog(path: Path, types=None, progress=None) -> Log:
    """A MAVLink telemetry log via ``pymavlink.mavutil``: MAVLink message types as tables.

    ``t`` is ``time_boot_ms``/``time_usec`` where the message has it, else the
    tlog's receive time since the first message.  DataFlash types (CTUN, BARO,
    ...) are not in a tlog, so most channels of :mod:`logtool.channels` are
    unavailable from one.
    """
    from pymavlink import mavutil

    # pymavlink's mmap tlog reader itself: mavlink_connection() would read a name with ':'
    # as a network address and would execute a file whose path has '/bin/' in it.  Built
    # in two steps so that the file it opens is closed when its constructor fails.
    conn = mavutil.mavmmaplog.__new__(mavutil.mavmmaplog)
    try:
        with quiet_stdio():
            conn.__init__(str(path))
    except Exception:  # pymavlink's words are Python's, not the log's
        _close_parts(conn)
        raise LogFormatError(f"{path}: not a readable MAVLink telemetry log (no MAVLink packets "
                             "after 8-byte time stamps)") from None
    rows = defaultdict(list)
    counts = defaultdict(int)
    t0 = None
    with quiet_stdio(), _closing(conn):
        while True:
            try:
                m = conn.recv_match()
            except Exception:
                continue
            if m is None:
                break
            name = m.get_type()
            if name == "BAD_DATA":
                continue
            counts[name] += 1
            d = m.to_dict()
            d.pop("mavpackettype", None)
            ts = getattr(m, "_timestamp", None)
            if t0 is None and ts is not None:
                t0 = ts
            if "time_boot_ms" in d:
                t = _seconds(d["time_boot_ms"], 1e3)
            elif "time_usec" in d:
                t = _seconds(d["time_usec"], 1e6)
            else:
                t = (ts - t0) if ts is not None and t0 is not None else np.nan
            rows[name].append({"t": t, **d})
    if not counts:
        raise LogFormatError(f"{path}: no MAVLink messages found (expected a .tlog telemetry log)")
    return _finish(path, _frames(rows), dict(counts), {},
                   params=("PARAM_VALUE", "param_id", "param_value"), texts=("STATUSTEXT", "text"))


def _span(log, tables) -> None:
    """Each type's (first, last) time stamp in ``log.spans_s``, and the log's own span."""
    lo, hi = [], []
    for name, df in tables.items():
        t = df["t"].to_numpy(dtype=float) if "t" in df else np.zeros(0)
        t = t[np.isfinite(t)]
        if t.size:
            lo.append(t.min())
            hi.append(t.max())
            log.spans_s[name] = (float(t.min()), float(t.max()))
    if lo:
        log.t_start_s, log.t_end_s = float(min(lo)), float(max(hi))
        log.duration_s = log.t_end_s - log.t_start_s


def _finish(path, tables, counts, units, params=("PARM", "Name", "Value"),
            texts=("MSG", "Message")) -> Log:
    """The :class:`Log` of ``tables``: parameters from the ``params`` (type, name, value)
    table, firmware from the ``texts`` (type, text) table, time spans."""
    ptype, pname, pvalue = params
    parm = tables.get(ptype)
    values = params_from(parm[pname], parm[pvalue]) if parm is not None else {}
    ttype, tcol = texts
    firmware = firmware_from(tables[ttype][tcol]) if ttype in tables else None
    log = Log(path, None, tables, counts=counts, units=units, firmware=firmware, params=values)
    _span(log, tables)
    return log

