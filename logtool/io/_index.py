"""logtool's own DataFlash walker: message offsets per type, and the formats they follow.

A DataFlash binary log is a sequence of messages, each a header ``A3 95``, a
type id and the payload its FMT record lays out (ArduPilot's ``AP_Logger``).
:func:`build_index` finds every message of a whole log without a Python loop
over messages: in pieces of :data:`CHUNK_BYTES`, every ``A3 95`` pair is a
candidate header; a message's length is that of the latest FMT of its type
before it (FMT itself is 89 bytes); each candidate's successor is the
candidate where it ends when that one is whole, else (damage) the next
candidate whose own chain holds; and the walk from the first such candidate
is the chain of successors, taken from a guess checked link by link, or by
pointer doubling when the guess fails.  What the chain skips (garbage, an id
without FMT, a message cut off) is counted as dropped bytes.

:func:`read_definitions` turns the FMT, UNIT, MULT and FMTU records into
checked :class:`Format` objects (a malformed or conflicting FMT drops its type,
with the reason), and :func:`open_log` maps a file and does both.  pymavlink
is not used here: its readers are the reference the tests compare with.
"""

from __future__ import annotations

import contextlib
import io
import math
import mmap
import os
import re
import struct
import sys
from dataclasses import dataclass, field

import numpy as np

HEAD1, HEAD2 = 0xA3, 0x95
FMT_TYPE = 0x80
FMT_LEN = 89  # the FMT message's own length (header, type, length, name, format, columns)

#: DataFlash format character -> (struct code, numpy dtype of the stored field, multiplier).
#: ``c/C/e/E/L`` are integers scaled by their multiplier on decoding; ``a`` is int16[32].
FIELDS = {
    "a": ("64s", ("<i2", (32,)), None),
    "b": ("b", "i1", None),
    "B": ("B", "u1", None),
    "g": ("e", "<f2", None),
    "h": ("h", "<i2", None),
    "H": ("H", "<u2", None),
    "i": ("i", "<i4", None),
    "I": ("I", "<u4", None),
    "f": ("f", "<f4", None),
    "n": ("4s", "S4", None),
    "N": ("16s", "S16", None),
    "Z": ("64s", "S64", None),
    "c": ("h", "<i2", 0.01),
    "C": ("H", "<u2", 0.01),
    "e": ("i", "<i4", 0.01),
    "E": ("I", "<u4", 0.01),
    "L": ("i", "<i4", 1.0e-7),
    "d": ("d", "<f8", None),
    "M": ("b", "i1", None),
    "q": ("q", "<i8", None),
    "Q": ("Q", "<u8", None),
}

#: a unit's multiplier -> SI prefix, as ArduPilot's tools write them
MULT_TO_PREFIX = {0: "", 1: "", 1.0e-1: "d", 1.0e-2: "c", 1.0e-3: "m", 1.0e-6: "\u00b5", 1.0e-9: "n"}


@contextlib.contextmanager
def quiet_stdio():
    """Silence stdout and stderr, at the file-descriptor level too.

    pymavlink's text and telemetry readers (:mod:`logtool.io._slow`) print from
    Python and C; logtool's library never prints, so both are sent to
    ``/dev/null`` for the duration.  (File descriptors are process-wide: do
    not read logs from two threads while another thread prints.)
    """
    saved = []
    with contextlib.ExitStack() as stack:
        stack.enter_context(contextlib.redirect_stdout(io.StringIO()))
        stack.enter_context(contextlib.redirect_stderr(io.StringIO()))
        try:
            for f in (sys.__stdout__, sys.__stderr__):
                if f is not None:
                    with contextlib.suppress(Exception):
                        f.flush()
            devnull = os.open(os.devnull, os.O_WRONLY)
            try:
                for fd in (1, 2):
                    with contextlib.suppress(OSError):
                        saved.append((fd, os.dup(fd)))
                        os.dup2(devnull, fd)
            finally:
                os.close(devnull)
            yield
        finally:
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)


class Format:
    """One message type as its FMT record defines it (checked by :func:`check_fmt`).

    ``dtype`` is the payload's numpy structured dtype (fields ``f0``, ``f1``,
    ...); ``msg_mults`` the multiplier of each ``c/C/e/E/L`` field (None for
    the others); ``units`` and ``instance_field`` come from the log's FMTU.
    """

    def __init__(self, type_id: int, name: str, length: int, fmt: str, columns: str):
        self.type = type_id
        self.name = name
        self.len = length
        self.format = fmt
        self.columns = columns.split(",") if columns else []
        self.colhash = {c: i for i, c in enumerate(self.columns)}
        self.msg_fmts = list(fmt)
        self.msg_mults = [FIELDS[c][2] for c in fmt]
        self.msg_struct = "<" + "".join(FIELDS[c][0] for c in fmt)
        self.dtype = np.dtype({"names": [f"f{i}" for i in range(len(fmt))],
                               "formats": [FIELDS[c][1] for c in fmt]})
        self.units: list | None = None
        self.instance_field: str | None = None

    def get_unit(self, col: str) -> str:
        """The unit of column ``col`` as FMTU declares it ("" without FMTU)."""
        return "" if self.units is None else self.units[self.colhash[col]]

    def __repr__(self):
        return f"Format({self.type}, {self.name!r}, {self.format!r}, {self.columns})"


def payload_bytes(fmt: str) -> int:
    """Bytes of the payload that format string ``fmt`` lays out."""
    return struct.calcsize("<" + "".join(FIELDS[c][0] for c in fmt))


@dataclass
class Index:
    """Offsets of every whole message, by type id, and what was dropped."""

    offsets: list  # 256 int64 arrays (empty for an id without messages)
    lengths: dict  # type id -> message length in bytes (header included), its last definition
    dropped_bytes: int = 0
    notes: list = field(default_factory=list)  # what the dropped bytes were
    covered_bytes: int = 0  # bytes of the whole messages found


CHUNK_BYTES = 2 << 20  # bytes of log walked at a time
MARGIN = 1024  # bytes looked at past a piece: a message that starts in it ends within 255
MAX_GAP_NOTES = 8  # dropped stretches named one by one; the rest are counted


@dataclass
class _Walk:
    """The walk's state from piece to piece."""

    size: int
    table: np.ndarray  # type id -> length of its latest FMT before the piece (0: none)
    pos: int = 0  # first byte not yet accounted for
    mode: str = "first"  # first | continue (a message ended at pos) | resume (the chain broke)
    dropped: int = 0
    gaps: int = 0
    covered: int = 0
    notes: list = field(default_factory=list)
    unknown: set = field(default_factory=set)


def _headers(buf: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Positions in [lo, hi) of ``A3 95`` pairs that have a type byte."""
    blk = buf[lo:hi]
    a = np.flatnonzero(blk[:-1] == HEAD1)
    a = a[blk[a + 1] == HEAD2].astype(np.int64, copy=False)
    a += lo
    if a.size and a[-1] + 2 >= buf.size:  # only the log's last bytes can lack a type byte
        a = a[a + 2 < buf.size]
    return a


def _next_at(cand: np.ndarray, idx: np.ndarray, ends: np.ndarray):
    """For the candidates ``idx`` ending at ``ends``: the first candidate index at or after
    each end, and whether one starts exactly there.

    Most messages end where the next candidate starts, so only the others are searched for.
    """
    n = cand.size
    j = idx + 1
    at = ends == np.append(cand, -1)[j]
    miss = np.flatnonzero(~at)
    if miss.size:
        jm = np.searchsorted(cand, ends[miss])
        j[miss] = jm
        at[miss] = (jm < n) & (cand[np.minimum(jm, max(n - 1, 0))] == ends[miss]) if n else False
    return j, at


def _fmt_records(buf, cand, types, size):
    """(position, type, length) of the FMT candidates whose next header follows them, in file order."""
    f = np.flatnonzero(types == FMT_TYPE)
    f = f[cand[f] + FMT_LEN <= size]
    ends = cand[f] + FMT_LEN
    _, at = _next_at(cand, f, ends)
    f = f[at | (ends == size)]
    c = cand[f]
    t = buf[c + 3].astype(np.int64)
    n = buf[c + 4].astype(np.int64)
    keep = (t != FMT_TYPE) & (n >= 3)
    return c[keep], t[keep], n[keep]


def _lengths(table, cand, types, defs):
    """Each candidate's length: its type's latest FMT before it (``table``, then ``defs`` in the piece)."""
    lens = table[types]
    dpos, dt, dn = defs
    if dpos.size == 0:
        return lens
    keys = (dt << 40) | dpos  # by type, then position; positions stay below 2**40 (1 TB)
    order = np.argsort(keys, kind="stable")
    keys, dt_s, dn_s = keys[order], dt[order], dn[order]
    # only a definition that changes its type's length matters (a log repeats its FMTs)
    new_type = np.append(True, dt_s[1:] != dt_s[:-1])
    before = np.where(new_type, table[dt_s], np.append(0, dn_s[:-1]))
    if not (dn_s != before).any():
        return lens
    sub = np.flatnonzero(np.isin(types, np.unique(dt_s[dn_s != before])))
    st = types[sub].astype(np.int64)
    k = np.searchsorted(keys, (st << 40) | cand[sub]) - 1
    kc = np.maximum(k, 0)
    mine = (k >= 0) & ((keys[kc] >> 40) == st)
    lens[sub[mine]] = dn_s[kc[mine]]
    return lens


def _successors(cand, lens, size):
    """Each candidate's successor on a walk (index ``n`` past the last), and its chain facts.

    Returns ``(succ, s, whole, at, cont, j)``: ``s`` is the first candidate
    whose message is whole and followed by a header (or the end), ``j`` the
    first candidate at or after each one's end and ``at`` whether it starts
    exactly there.  In a clean piece nearly every message ends where the next
    candidate starts, so that is checked on whole arrays with slices, and the
    few others (damage, an ``A3 95`` inside a payload) are looked up one by one.
    """
    n = cand.size
    ends = cand + lens
    # a candidate without a usable length is never visited: only where the others end is looked up
    valid = lens >= 3
    j = np.arange(1, n + 1)
    at = np.zeros(n, bool)
    np.equal(ends[:-1], cand[1:], out=at[:-1])
    at &= valid
    miss = np.flatnonzero(valid & ~at)
    if miss.size:
        jm = np.searchsorted(cand, ends[miss])
        j[miss] = jm
        at[miss] = (jm < n) & (cand[np.minimum(jm, n - 1)] == ends[miss])
    # a message that starts 255 bytes or more before the end ends inside the log (lengths are bytes)
    inside = n == 0 or int(cand[-1]) + 255 < size
    whole = valid if inside else valid & (ends <= size)
    ok = whole & at if inside else whole & (at | (ends == size))
    # whether the message at j is whole: j is the next candidate but where a message missed it
    cont = np.zeros(n, bool)
    np.logical_and(at[:-1], whole[1:], out=cont[:-1])
    if miss.size:
        jm = j[miss]
        cont[miss] = at[miss] & (jm < n) & whole[np.minimum(jm, n - 1)]
    # where the chain breaks, the walk resumes at the first ok candidate at or after j
    ok_at = np.append(np.flatnonzero(ok), n)
    succ = np.append(j, n)
    broke = np.flatnonzero(~cont)
    succ[broke] = ok_at[np.searchsorted(ok_at, j[broke])]
    return succ, int(ok_at[0]), whole, at, cont, j


def _chain(succ: np.ndarray, s: int) -> np.ndarray:
    """The indices visited from ``s`` along ``succ`` (sorted; the sentinel ``n`` left out).

    A guess (``s`` and every candidate's successor, refined a few times) is
    taken when it checks link by link, which it does at once for a clean log;
    otherwise pointer doubling finds the chain in log2(n) steps.
    """
    n = succ.size - 1
    if s >= n:
        return np.zeros(0, np.int64)
    guess = succ[s:n]
    for _ in range(3):
        on = np.zeros(n + 1, bool)
        on[guess] = True
        on[s] = True
        g = np.flatnonzero(on[:n])
        if g[0] == s and np.array_equal(succ[g[:-1]], g[1:]) and succ[g[-1]] == n:
            return g
        guess = succ[g]
    on = np.zeros(n + 1, bool)
    on[s] = True
    have = np.array([s])
    jump = succ
    while True:
        on[jump[have]] = True
        grown = np.flatnonzero(on)
        if grown.size == have.size:
            return grown[grown < n]
        have = grown
        jump = jump[jump]


def _piece(buf, w: _Walk, start: int, parts: list) -> int:
    """Walk the piece from ``start``; add its messages to ``parts``; return where the next starts."""
    size = w.size
    stop = min(size, start + CHUNK_BYTES)
    hi = min(size, stop + MARGIN)
    last = hi == size
    cand = _headers(buf, start, hi)
    types = buf[cand + 2]
    defs = _fmt_records(buf, cand, types, size)
    lens = _lengths(w.table, cand, types, defs)
    succ, s, whole, at, cont, j = _successors(cand, lens, size)
    n = cand.size
    if w.mode == "continue" and n and cand[0] == w.pos:
        if whole[0]:
            s = 0
        elif lens[0] == 0:
            w.unknown.add(int(types[0]))
    path = _chain(succ, s)
    # the messages that start in the piece (the chain and the candidates are in file order)
    acc = path if last else path[:np.searchsorted(path, np.searchsorted(cand, stop))]
    if acc.size:
        _accept(w, cand, lens, types, acc, parts)
        broke = np.flatnonzero(at & ~cont)  # a message followed by a header whose message is not whole
        if broke.size:  # (few) those on the walk
            k = np.minimum(np.searchsorted(acc, broke), acc.size - 1)
            broke = broke[acc[k] == broke]
        nxt = np.minimum(j[broke], n - 1)
        w.unknown.update(types[nxt[lens[nxt] == 0]].tolist())
        w.mode = "continue"
        nstart = w.pos
    else:
        w.mode = "resume" if w.mode != "first" else "first"
        nstart = stop
    dpos, dt, dn = defs
    early = dpos < nstart
    if early.any():  # the latest definition of each type before the next piece
        rt, rn = dt[early][::-1], dn[early][::-1]
        u, first = np.unique(rt, return_index=True)
        w.table[u] = rn[first]
    return size if last else nstart


def _accept(w: _Walk, cand, lens, types, acc, parts) -> None:
    """Record the messages ``acc`` of a piece: offsets by type, the gaps before them."""
    starts = cand[acc]
    ends = starts + lens[acc]
    gap = np.empty(starts.size, np.int64)  # bytes between a message and the one before (>= 0)
    gap[0] = starts[0] - w.pos
    np.subtract(starts[1:], ends[:-1], out=gap[1:])
    g = np.flatnonzero(gap)
    dropped = 0
    if g.size:
        dropped = int(gap[g].sum())
        w.dropped += dropped
        for k in g[:max(0, MAX_GAP_NOTES - w.gaps)].tolist():
            w.notes.append(f"{int(gap[k])} bytes at offset {int(starts[k] - gap[k])}")
        w.gaps += g.size
    w.covered += int(ends[-1]) - w.pos - dropped
    w.pos = int(ends[-1])
    t = types[acc]
    order = np.argsort(t, kind="stable")
    counts = np.bincount(t, minlength=256)
    for tid, chunk in zip(np.flatnonzero(counts).tolist(), _split(starts[order], counts)):
        parts[tid].append(chunk)


def _split(sorted_starts: np.ndarray, counts: np.ndarray) -> list:
    """``sorted_starts`` (grouped by type) cut into one array per type present."""
    edges = np.cumsum(counts)
    return [sorted_starts[edges[t] - counts[t]:edges[t]] for t in np.flatnonzero(counts).tolist()]


def build_index(data, progress=None, release=None) -> Index:
    """The offsets of every whole message of ``data`` (a buffer), by type id.

    The log is walked in pieces of :data:`CHUNK_BYTES` (each looked at
    :data:`MARGIN` bytes further, so a message starting in it is checked
    whole), which keeps the temporary arrays to a piece's size.
    ``progress(fraction)`` is called after each piece and
    ``release(start, stop)`` told which bytes are done with, so the caller
    can drop their pages; the released ranges tile the file in order.
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    size = buf.size
    table = np.zeros(256, np.int64)
    table[FMT_TYPE] = FMT_LEN
    w = _Walk(size, table)
    parts: list = [[] for _ in range(256)]
    start = 0
    while start < size:
        nstart = _piece(buf, w, start, parts)
        if release is not None:
            release(start, nstart)
        if progress is not None:
            progress(nstart / size)
        start = nstart
    if w.gaps > MAX_GAP_NOTES:
        w.notes.append(f"{w.gaps - MAX_GAP_NOTES} more stretches")
    if w.pos < size:
        what = "a message cut off" if size - w.pos < 256 else "unreadable"
        w.dropped += size - w.pos
        w.notes.append(f"{size - w.pos} bytes at the end ({what})")
    if w.unknown:
        w.notes.append("message ids without FMT: " + ", ".join(str(t) for t in sorted(w.unknown)))
    offsets = [np.concatenate(p) if len(p) > 1 else (p[0] if p else np.zeros(0, np.int64)) for p in parts]
    lengths = {t: int(w.table[t]) for t in range(256) if w.table[t]}
    return Index(offsets, lengths, w.dropped, w.notes, w.covered)


DEFINITION_TYPES = (b"FMTU", b"UNIT", b"MULT")


def _distinct(buf: np.ndarray, offs, length: int, last: bool) -> np.ndarray:
    """The offsets of the first (or last) occurrence of each distinct ``length``-byte record, in file order."""
    offs = np.asarray(offs, dtype=np.int64)
    offs = offs[offs + length <= buf.size]
    if offs.size < 2:
        return offs
    window = np.lib.stride_tricks.as_strided(buf, shape=(buf.size - length + 1, length), strides=(1, 1),
                                             writeable=False)
    keys = np.ascontiguousarray(window[offs]).view(np.dtype((np.void, length))).reshape(-1)
    if last:
        _, k = np.unique(keys[::-1], return_index=True)
        k = offs.size - 1 - k
    else:
        _, k = np.unique(keys, return_index=True)
    return offs[np.sort(k)]


def definition_offsets(data, offsets: list) -> list:
    """``offsets`` with repeated identical FMT/FMTU/UNIT/MULT records left out.

    A log that repeats its definitions (after a reboot, or a concatenated log)
    would pay for each copy in :func:`read_definitions`' Python loop for the
    same result.  FMT keeps the first occurrence of each distinct record (the
    first definition of a type is the one a conflicting later one is named
    after), UNIT, MULT and FMTU the last (each overwrites what an earlier one
    set), so the formats, units and multipliers are those of every record.
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    out = list(offsets)
    out[FMT_TYPE] = _distinct(buf, offsets[FMT_TYPE], FMT_LEN, last=False)
    for o in out[FMT_TYPE].tolist():
        name = bytes(buf[o + 5:o + 9]).rstrip(b"\0")
        if name in DEFINITION_TYPES:
            t, length = int(buf[o + 3]), int(buf[o + 4])
            if length >= 3:
                out[t] = _distinct(buf, offsets[t], length, last=True)
    return out


_NAME_RE = re.compile(r"^[A-Za-z0-9_]{1,4}$")
_COLUMN_RE = re.compile(r"^[A-Za-z0-9_.]{1,32}$")
#: format characters a time field may have (integers)
_TIME_CHARS = set("bBhHiIqQ")
_NUMBER_CHARS = set("bBhHiIqQfdgcCeELM")
#: format characters an instance column may have (integers; a mode 'M', float or text means nothing)
_INSTANCE_CHARS = set("bBhHiIqQ")


@dataclass
class Definitions:
    """The message formats of a log, checked, and the types dropped with the reason."""

    formats: dict  # type id -> Format (only well-formed, unambiguous definitions)
    dropped: dict  # type id -> (name, reason): FMTs that could not be used
    unit_lookup: dict
    mult_lookup: dict
    notes: list  # FMTU/UNIT/MULT records that were left out


def _text(raw: bytes) -> str | None:
    """An ASCII field cut at its first NUL, or None when it holds other bytes."""
    raw = raw.split(b"\0", 1)[0]
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError:
        return None


def check_fmt(ftype: int, length: int, name_raw: bytes, fmt_raw: bytes, cols_raw: bytes):
    """A :class:`Format` for one FMT record, or the reason it cannot be used (str).

    The checks are those that make a type unreadable or ambiguous: a name or
    columns that are not ASCII identifiers, an unknown format character, a
    number of columns other than of format characters, a repeated column, a
    length other than the format holds, a time field that is not an integer.
    """
    name = _text(name_raw)
    if name is None or not _NAME_RE.match(name):
        return f"its name {name_raw.split(bytes(1), 1)[0]!r} is not 1-4 ASCII letters, digits or _"
    fmt = _text(fmt_raw)
    if fmt is None:
        return f"its format {fmt_raw.split(bytes(1), 1)[0]!r} is not ASCII"
    bad = sorted(set(c for c in fmt if c not in FIELDS))
    if bad:
        return f"its format {fmt!r} has unknown character{'s' * (len(bad) > 1)} {''.join(bad)!r}"
    cols_text = _text(cols_raw)
    if cols_text is None:
        return "its column names are not ASCII"
    cols = cols_text.split(",") if cols_text else []
    if len(cols) != len(fmt):
        return f"it names {len(cols)} columns for the {len(fmt)} fields of its format {fmt!r}"
    odd = [c for c in cols if not _COLUMN_RE.match(c)]
    if odd:
        return f"its column name {odd[0]!r} is not an identifier"
    if len(set(cols)) != len(cols):
        dup = sorted(c for c in set(cols) if cols.count(c) > 1)
        return f"its columns repeat {', '.join(dup)}"
    held = payload_bytes(fmt) + 3
    if held != length:
        return f"its length {length} bytes is not the {held} its format {fmt!r} holds"
    for tcol in ("TimeUS", "TimeMS"):
        if tcol in cols and fmt[cols.index(tcol)] not in _TIME_CHARS:
            return f"its time field {tcol} has format {fmt[cols.index(tcol)]!r}, not an integer"
    return Format(ftype, name, length, fmt, cols_text)


_FMT_STRUCT = struct.Struct("<BB4s16s64s")


def read_definitions(data, offsets: list) -> Definitions:
    """Checked formats, units and multipliers of a log.

    Every FMT record is checked (:func:`check_fmt`).  A type whose FMT is
    malformed, or that is defined more than once with different contents, is
    dropped (with the reason); FMT's own definition is fixed (DataFlash's),
    whatever the log says about it.  A name defined under two ids (two logs
    of different firmware joined) keeps the id that has messages, the other
    is dropped.  UNIT, MULT and FMTU records that do not fit their formats are
    left out and noted.  Never raises on any bytes.
    """
    formats = {FMT_TYPE: Format(FMT_TYPE, "FMT", FMT_LEN, "BBnNZ", "Type,Length,Name,Format,Columns")}
    dropped: dict = {}
    seen: dict = {}  # type id -> record bytes of its first definition
    size = len(data)
    for o in np.asarray(offsets[FMT_TYPE], dtype=np.int64).tolist():
        if o + FMT_LEN > size:
            continue
        rec = bytes(data[o + 3:o + FMT_LEN])
        ftype, length, name_raw, fmt_raw, cols_raw = _FMT_STRUCT.unpack(rec)
        if ftype == FMT_TYPE:
            continue  # FMT's own layout is DataFlash's, not the log's to change
        label = _text(name_raw) or f"id {ftype}"
        if ftype in dropped:
            continue
        if ftype in seen:
            if seen[ftype] != rec:
                first = formats.get(ftype)
                was = f"{first.name} {first.format!r}" if first is not None else "another format"
                now = _text(fmt_raw)
                dropped[ftype] = (label, f"id {ftype} is defined twice with different formats "
                                         f"({was}, then {label} {now!r})")
                formats.pop(ftype, None)
            continue
        seen[ftype] = rec
        got = check_fmt(ftype, length, name_raw, fmt_raw, cols_raw)
        if isinstance(got, str):
            dropped[ftype] = (label, got)
        else:
            formats[ftype] = got
    _one_id_per_name(formats, dropped, offsets)
    units, mults, notes = {}, {}, []
    _read_units(data, offsets, formats, units, mults, notes)
    return Definitions(formats, dropped, units, mults, notes)


def _one_id_per_name(formats: dict, dropped: dict, offsets: list) -> None:
    """One name, one id: keep the id that has the most messages, drop the others."""
    by_name: dict = {}
    for t, f in formats.items():
        by_name.setdefault(f.name, []).append(t)
    for name, ids in by_name.items():
        if len(ids) < 2:
            continue
        ids.sort(key=lambda t: -len(offsets[t]))
        for t in ids[1:]:
            dropped[t] = (name, f"{name} is also defined under id {ids[0]}")
            del formats[t]


def _records(data, offsets, fmt):
    """(offset, decoded tuple) of each whole record of ``fmt``, skipping any that does not unpack."""
    st = struct.Struct(fmt.msg_struct)
    size = len(data)
    for o in np.asarray(offsets[fmt.type], dtype=np.int64).tolist():
        if o + fmt.len > size:
            continue
        try:
            yield o, st.unpack(bytes(data[o + 3:o + fmt.len]))
        except struct.error:
            continue


def _read_lookups(data, offsets, by_name, units, mults, notes) -> None:
    """The UNIT (id -> label) and MULT (id -> multiplier) tables."""
    def columns(name, *need):
        f = by_name.get(name)
        if f is None or not set(need) <= set(f.columns):
            return None, [0] * len(need)
        return f, [f.colhash[c] for c in need]

    f, (i_id, i_label) = columns("UNIT", "Id", "Label")
    if f is not None and f.msg_fmts[i_id] in "bBM" and f.msg_fmts[i_label] in "nNZ":
        for _, el in _records(data, offsets, f):
            label = _text(el[i_label])
            if label is not None:
                units[chr(el[i_id] & 0xFF)] = label
    f, (i_id, i_mult) = columns("MULT", "Id", "Mult")
    if f is not None and f.msg_fmts[i_id] in "bBM" and f.msg_fmts[i_mult] in _NUMBER_CHARS:
        bad = 0
        for _, el in _records(data, offsets, f):
            v = float(el[i_mult])
            if not math.isfinite(v):
                bad += 1
                continue
            mults[chr(el[i_id] & 0xFF)] = float("%.7g" % v)  # the 7 digits a float32 multiplier holds
        if bad:
            notes.append(f"{bad} MULT record{'s' * (bad > 1)} with a multiplier that is not a finite number")


def _read_units(data, offsets, formats, units, mults, notes) -> None:
    """UNIT/MULT lookups and each format's units and instance field from FMTU."""
    by_name = {f.name: f for f in formats.values()}
    _read_lookups(data, offsets, by_name, units, mults, notes)
    f = by_name.get("FMTU")
    if f is None or "FmtType" not in f.colhash:
        return
    i_t = f.colhash["FmtType"]
    i_u, i_m = f.colhash.get("UnitIds"), f.colhash.get("MultIds")
    if f.msg_fmts[i_t] not in "bBhHiI" or any(i is not None and f.msg_fmts[i] not in "nNZ" for i in (i_u, i_m)):
        notes.append(f"FMTU format {f.format!r} does not hold a type id and unit/multiplier ids; units not read")
        return
    bad, no_instance = set(), set()
    for _, el in _records(data, offsets, f):
        t = int(el[i_t])
        target = formats.get(t)
        if target is None or t == FMT_TYPE:
            continue
        ncol = len(target.columns)
        uid = _text(el[i_u]) if i_u is not None else None
        mid = _text(el[i_m]) if i_m is not None else None
        if uid is None or len(uid) > ncol or (mid is not None and len(mid) > ncol):
            bad.add(target.name)
            continue
        inst = uid.find("#")
        if inst >= 0 and target.msg_fmts[inst] in _INSTANCE_CHARS:
            target.instance_field = target.columns[inst]
        elif inst >= 0:
            no_instance.add(target.name)  # read without instances
        target.units = [units.get(uid[i], "") if i < len(uid) else "" for i in range(ncol)]
        if mid is not None:
            _apply_mults(target, mid, mults)
    if bad:
        notes.append("FMTU for " + ", ".join(sorted(bad)) + " names more units than the type has "
                     "columns; their units are left out")
    if no_instance:
        notes.append("FMTU for " + ", ".join(sorted(no_instance)) + " marks as instance a column that "
                     "is not an integer; read without instances")


def _apply_mults(target: Format, mid: str, mults: dict) -> None:
    """Prefix each unit with its MULT (``cm``, ``µs``; ``"2.5 m"`` without a prefix), as ArduPilot's tools do.

    A ``c/C/e/E/L`` field is scaled by its format, so its unit stays as declared.
    """
    for i in range(len(target.columns)):
        if target.msg_mults[i] is not None or not target.units[i] or i >= len(mid):
            continue
        m = mults.get(mid[i])
        if m is not None:
            prefix = MULT_TO_PREFIX.get(m)
            target.units[i] = prefix + target.units[i] if prefix is not None else f"{m:.4g} {target.units[i]}"


class LogFile:
    """A DataFlash binary log mapped read-only, with its index and checked definitions."""

    def __init__(self, path: str, progress=None):
        self.filehandle = open(path, "rb")
        try:
            self._open(progress)
        except BaseException:
            self.close()
            raise

    def _open(self, progress):
        self.filehandle.seek(0, 2)
        self.data_len = self.filehandle.tell()
        self.filehandle.seek(0)
        self.data_map = mmap.mmap(self.filehandle.fileno(), self.data_len, access=mmap.ACCESS_READ)
        with memoryview(self.data_map) as view:
            self.index = build_index(view, progress, self.release_pages)
            self.definitions = read_definitions(view, definition_offsets(view, self.index.offsets))

    def release_pages(self, start: int, stop: int) -> None:
        """Drop the resident pages of bytes [start, stop) of the mapped log.

        They stay in the page cache and come back on the next access; this
        only keeps the process's resident set near what it is working on.
        """
        advice = getattr(mmap, "MADV_DONTNEED", None)
        if advice is None or stop <= start:
            return
        lo = (start // mmap.PAGESIZE) * mmap.PAGESIZE
        with contextlib.suppress(Exception):
            self.data_map.madvise(advice, lo, stop - lo)

    def close(self):
        with contextlib.suppress(Exception):
            self.data_map.close()
        with contextlib.suppress(Exception):
            self.filehandle.close()


def open_log(path: str, progress=None) -> LogFile:
    """Map the log at ``path``, index it and read its definitions (the file is closed if that fails)."""
    return LogFile(path, progress)
