"""The per-type message offsets of a DataFlash log, and the damage they reveal.

pymavlink's compiled indexer (``pymavlink.dfindexer.build_offsets``, what
``DFReader_binary`` calls) finds every message of a whole log fast, but it
prints (from C, on file descriptor 2) for every byte it cannot place, and
records a message cut off at the end or an id that has no FMT as if they were
whole.  We run it with the standard streams silenced and then check, from the
counts alone, whether the walk was clean: in a sequential walk that never
skipped a byte, the lengths of the whole messages add up exactly to the end of
the last one.  Only when they do not (garbage, an id without FMT, a damaged
FMT) do we build the offsets ourselves with :func:`walk_offsets`, a vectorised
header search plus one pass along the chain of message lengths, which skips
what cannot be read and counts the bytes it dropped.
"""

from __future__ import annotations

import array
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
from pymavlink import DFReader as _dfr
from pymavlink import dfindexer

HEAD1, HEAD2 = 0xA3, 0x95
FMT_TYPE = 0x80
FMT_LEN = 89  # the FMT message's own length, as DFReader_binary defines it


@contextlib.contextmanager
def quiet_stdio():
    """Silence stdout and stderr, at the file-descriptor level too.

    pymavlink prints from Python and from its compiled indexer (``fprintf``);
    logtool's library never prints, so both are sent to ``/dev/null`` for the
    duration.  (File descriptors are process-wide: do not read logs from two
    threads while another thread prints.)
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


@dataclass
class Index:
    """Offsets of every whole message, by type id, and what was dropped."""

    offsets: list  # 256 int64 arrays (or empty lists) of offsets, DFReader_binary's layout
    lengths: dict  # type id -> message length in bytes (header included)
    dropped_bytes: int = 0
    notes: list = field(default_factory=list)  # what the dropped bytes were


CHUNK_BYTES = 2 << 20  # bytes of log handed to the indexer at a time


def _cut_short(buf, end: int, rest: int, lengths: dict) -> bool:
    """Are the ``rest`` bytes at ``end`` the start of one message cut short?"""
    head = bytes(buf[end:end + 3])
    if head[:1] != bytes([HEAD1]):
        return False
    if rest < 3:
        return head[1:2] in (b"", bytes([HEAD2]))
    return head[1] == HEAD2 and lengths.get(head[2], 0) > rest


def build_index(data: memoryview, progress=None, release=None) -> Index:
    """Index ``data`` with pymavlink's indexer; fall back to our walk on damage.

    A large log goes to the indexer in pieces of :data:`CHUNK_BYTES`, each
    preceded by the FMT messages seen so far (the indexer learns message
    lengths only from FMTs it reads), so that its Python lists of offsets
    never hold more than one piece: they are turned into int64 arrays as
    they come.  ``release(start, stop)`` is told which bytes are done with,
    so the caller can drop their pages.  A piece ends at the end of its last
    whole message; the next one starts there.
    """
    size = len(data)
    lengths = {FMT_TYPE: FMT_LEN}
    parts: list = [[] for _ in range(256)]
    prefix = bytearray()
    fmt_bytes: dict = {}
    start = 0
    while True:
        stop = min(size, start + CHUNK_BYTES)
        if start == 0 and stop == size:
            buf, base = data, 0
        else:
            buf = bytearray(prefix)
            buf += data[start:stop]
            base = len(prefix)
        n = stop - start
        view = buf if isinstance(buf, memoryview) else memoryview(buf)
        with quiet_stdio():
            offs = dfindexer.build_offsets(view, FMT_TYPE, FMT_LEN, 3, 4, HEAD1, HEAD2)
        if view is not buf:
            view.release()
        for o in offs[FMT_TYPE]:
            if o >= base and o + FMT_LEN <= base + n:
                t, length = buf[o + 3], buf[o + 4]
                lengths[t] = length  # the indexer, too, uses the latest definition
                rec = bytes(buf[o:o + FMT_LEN])
                if t != FMT_TYPE and fmt_bytes.get(t) != rec:
                    fmt_bytes[t] = rec
                    prefix += rec
        whole_sum, end, clean = 0, base, True
        got = {}
        for t in range(256):
            if not offs[t]:
                continue
            arr = np.array(offs[t], dtype=np.int64)
            offs[t] = None
            arr = arr[arr >= base]
            if arr.size == 0:
                continue
            length = lengths.get(t)
            if length is None or length < 3:
                clean = False
                break
            whole = arr[arr + length <= base + n]
            if arr.size - whole.size > 1:
                clean = False
                break
            whole_sum += whole.size * length
            if whole.size:
                end = max(end, int(whole[-1]) + length)
            got[t] = whole
        del offs
        rest = base + n - end
        if not clean or whole_sum != end - base or (rest > 0 and not _cut_short(buf, end, rest, lengths)):
            del buf
            return walk_offsets(data)
        for t, whole in got.items():
            parts[t].append(whole + (start - base))
        if progress is not None:
            progress(stop / size)
        done = stop == size or end == base
        if release is not None:  # the last piece too: the tables are decoded from pages read again
            release(start, stop if done else start + end - base)
        if done:
            break
        start += end - base
    offsets = [np.concatenate(p) if len(p) > 1 else (p[0] if p else []) for p in parts]
    index = Index(offsets, lengths)
    tail = size - (start + end - base)
    if tail > 0:
        index.dropped_bytes = tail
        index.notes.append(f"{tail} bytes at the end (a message cut off)")
    return index


def walk_offsets(data: memoryview) -> Index:
    """Offsets of the whole, readable messages of a damaged log.

    Vectorised: every ``A3 95`` pair is a candidate header; a candidate is
    *chained* when its type has an FMT length and the next header (or the end
    of the file) starts exactly where the message ends.  FMT definitions are
    taken from chained FMT candidates, so a definition found later in the log
    still counts.  Then one pass follows the chain from the first chained
    candidate; where the chain breaks (garbage, an id without FMT, a cut-off
    message) it resumes at the next chained candidate and counts the bytes in
    between as dropped.
    """
    buf = np.frombuffer(data, dtype=np.uint8)
    size = buf.size
    offsets: list = [[] for _ in range(256)]
    if size < 3:
        return Index(offsets, {FMT_TYPE: FMT_LEN}, size, [f"{size} bytes that hold no message"])
    # header search in blocks, so the boolean temporaries stay small
    parts = []
    for s0 in range(0, size - 2, CHUNK_BYTES):
        e0 = min(size - 2, s0 + CHUNK_BYTES)
        blk = buf[s0:e0 + 1]
        parts.append(np.flatnonzero((blk[:-1] == HEAD1) & (blk[1:] == HEAD2)) + s0)
    cand = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)
    types = buf[cand + 2].astype(np.int64)

    def chained(lens):
        ends = cand + lens
        pos = np.searchsorted(cand, ends)
        pos_c = np.minimum(pos, max(cand.size - 1, 0))
        hit = (cand.size > 0) & (cand[pos_c] == ends) if cand.size else np.zeros(0, bool)
        return (lens >= 3) & ((ends == size) | hit), pos

    # FMT lengths first: the FMT message's length is fixed, so its chain test needs nothing else.
    fmt_idx = np.flatnonzero(types == FMT_TYPE)
    fmt_idx = fmt_idx[cand[fmt_idx] + FMT_LEN <= size]
    table = np.zeros(256, dtype=np.int64)
    table[FMT_TYPE] = FMT_LEN
    ok_fmt, _ = chained(np.where(types == FMT_TYPE, FMT_LEN, 0))
    for i in fmt_idx[ok_fmt[fmt_idx]]:
        c = int(cand[i])
        t, n = buf[c + 3], buf[c + 4]
        if t != FMT_TYPE and table[t] == 0 and n >= 3:
            table[t] = n
    lens = table[types]
    ok, nxt = chained(lens)
    ok_idx = np.flatnonzero(ok)
    # memoryviews give Python ints fast, without lists as big as the arrays
    whole = memoryview(((lens >= 3) & (cand + lens <= size)).astype(np.uint8))
    nxt_l = memoryview(nxt.astype(np.int64))
    cand_l = memoryview(cand)
    types_l = memoryview(types)
    lens_l = memoryview(lens)
    dropped = 0
    notes = []
    unknown = []
    i = int(ok_idx[0]) if ok_idx.size else cand.size
    pos = 0  # first byte not yet accounted for
    ncand = len(cand_l)
    visited = array.array("q")
    while i < ncand:
        c = cand_l[i]
        if c > pos:
            dropped += c - pos
            notes.append(f"{c - pos} bytes at offset {pos}")
        visited.append(i)
        pos = c + lens_l[i]
        j = nxt_l[i]
        if j < ncand and cand_l[j] == pos and whole[j]:
            i = j  # the next message starts where this one ends and is whole
            continue
        if j < ncand and cand_l[j] == pos and table[types_l[j]] == 0:
            unknown.append(types_l[j])
        # the chain breaks here: resume at the next candidate whose own chain holds
        k = int(np.searchsorted(ok_idx, np.searchsorted(cand, pos)))
        if k >= ok_idx.size:
            break
        i = int(ok_idx[k])
    if pos < size:
        what = "a message cut off" if size - pos < 256 else "unreadable"
        dropped += size - pos
        notes.append(f"{size - pos} bytes at the end ({what})")
    if unknown:
        notes.append("message ids without FMT: " + ", ".join(str(t) for t in sorted(set(unknown))))
    lengths = {t: int(table[t]) for t in range(256) if table[t]}
    idx = np.frombuffer(visited, dtype=np.int64) if len(visited) else np.zeros(0, np.int64)
    vtypes = types[idx]
    for t in np.unique(vtypes).tolist():
        offsets[t] = cand[idx[vtypes == t]]
    return Index(offsets, lengths, dropped, notes)


def make_reader(path: str, index_fn=build_index, progress=None):
    """A ``DFReader_binary`` set up on our (possibly repaired) offsets and checked formats.

    pymavlink's constructor also works out a wall clock by reading messages
    one by one (``init_clock``), which logtool does not need, and its
    ``init_arrays_fast`` raises on the first malformed FMT, FMTU or UNIT; this
    sets up the same attributes with :func:`read_definitions`, which builds
    pymavlink's ``DFFormat`` objects from the FMT records that are well formed
    and drops (with the reason) the types whose definition is not.  The file
    is closed if anything fails.
    """
    reader = _LogtoolReader.__new__(_LogtoolReader)
    reader._setup(path, index_fn, progress)
    return reader


DEFINITION_TYPES = (b"FMTU", b"UNIT", b"MULT")


def definition_offsets(data, offsets: list) -> list:
    """``offsets`` with repeated identical FMT/FMTU/UNIT/MULT records left out.

    pymavlink's ``init_arrays_fast`` builds a Python object for every one of
    these records; a log that repeats its definitions (after a reboot, or a
    concatenated log) pays that many times for the same result.  Keeping only
    the *last* occurrence of each distinct record gives the same final
    formats, units and multipliers, because init_arrays_fast applies all FMTs,
    then all UNITs, MULTs and FMTUs, each overwriting the previous value.
    """
    out = list(offsets)

    def last_distinct(type_id: int, length: int):
        offs = offsets[type_id]
        if len(offs) < 2:
            return offs
        seen, keep = set(), []
        for o in reversed(np.asarray(offs, dtype=np.int64).tolist()):
            rec = bytes(data[o:o + length])
            if rec not in seen:
                seen.add(rec)
                keep.append(o)
        return np.array(keep[::-1], dtype=np.int64)

    out[FMT_TYPE] = last_distinct(FMT_TYPE, FMT_LEN)
    for o in np.asarray(out[FMT_TYPE], dtype=np.int64).tolist():
        name = bytes(data[o + 5:o + 9]).rstrip(b"\0")
        if name in DEFINITION_TYPES:
            t, length = data[o + 3], data[o + 4]
            out[t] = last_distinct(t, length)
    return out


_NAME_RE = re.compile(r"^[A-Za-z0-9_]{1,4}$")
_COLUMN_RE = re.compile(r"^[A-Za-z0-9_.]{1,32}$")
#: format characters a time field may have (integers; pymavlink's FORMAT_TO_STRUCT)
_TIME_CHARS = set("bBhHiIqQ")
_NUMBER_CHARS = set("bBhHiIqQfdgcCeELM")
#: format characters pymavlink can size as an instance column (struct has no 'M')
_INSTANCE_CHARS = set("bBhHiIqQ")


@dataclass
class Definitions:
    """The message formats of a log, checked, and the types dropped with the reason."""

    formats: dict  # type id -> DFFormat (only well-formed, unambiguous definitions)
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
    """A ``DFFormat`` for one FMT record, or the reason it cannot be used (str).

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
    bad = sorted(set(c for c in fmt if c not in _dfr.FORMAT_TO_STRUCT))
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
    held = struct.calcsize("<" + "".join(_dfr.FORMAT_TO_STRUCT[c][0] for c in fmt)) + 3
    if held != length:
        return f"its length {length} bytes is not the {held} its format {fmt!r} holds"
    for tcol in ("TimeUS", "TimeMS"):
        if tcol in cols and fmt[cols.index(tcol)] not in _TIME_CHARS:
            return f"its time field {tcol} has format {fmt[cols.index(tcol)]!r}, not an integer"
    with quiet_stdio():
        return _dfr.DFFormat(ftype, name, length, fmt, cols_text)


_FMT_STRUCT = struct.Struct("<BB4s16s64s")


def read_definitions(data, offsets: list) -> Definitions:
    """Checked formats, units and multipliers of a log (what pymavlink's ``init_arrays_fast`` sets up).

    Every FMT record is checked (:func:`check_fmt`).  A type whose FMT is
    malformed, or that is defined more than once with different contents, is
    dropped (with the reason); FMT's own definition is fixed (DataFlash's),
    whatever the log says about it.  A name defined under two ids (two logs
    of different firmware joined) keeps the id that has messages, the other
    is dropped.  UNIT, MULT and FMTU records that do not fit their formats are
    left out and noted.  Never raises on any bytes.
    """
    formats = {FMT_TYPE: _dfr.DFFormat(FMT_TYPE, "FMT", FMT_LEN, "BBnNZ", "Type,Length,Name,Format,Columns")}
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
    # one name, one id: keep the id that has messages (the most)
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
    units, mults, notes = {}, {}, []
    _read_units(data, offsets, formats, units, mults, notes)
    return Definitions(formats, dropped, units, mults, notes)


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


def _read_units(data, offsets, formats, units, mults, notes) -> None:
    """UNIT/MULT lookups and each format's units and instance field from FMTU, as pymavlink does."""
    by_name = {f.name: f for f in formats.values()}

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
            mults[chr(el[i_id] & 0xFF)] = float("%.7g" % v)  # pymavlink's rounding
        if bad:
            notes.append(f"{bad} MULT record{'s' * (bad > 1)} with a multiplier that is not a finite number")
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
            target.set_instance_field(inst)
        elif inst >= 0:
            # pymavlink sizes the instance column with struct, which has no 'M' (and a float
            # or text instance means nothing): the type is read without instances
            no_instance.add(target.name)
        target.units = [units.get(uid[i], "") if i < len(uid) else "" for i in range(ncol)]
        if mid is not None:
            for i in range(ncol):
                if target.msg_mults[i] is not None or not target.units[i] or i >= len(mid):
                    continue
                m = mults.get(mid[i])
                if m is not None:
                    prefix = _dfr.MULT_TO_PREFIX.get(m)
                    target.units[i] = prefix + target.units[i] if prefix is not None else f"{m:.4g} {target.units[i]}"
    if bad:
        notes.append("FMTU for " + ", ".join(sorted(bad)) + " names more units than the type has "
                     "columns; their units are left out")
    if no_instance:
        notes.append("FMTU for " + ", ".join(sorted(no_instance)) + " marks as instance a column that "
                     "is not an integer; read without instances")


class _LogtoolReader(_dfr.DFReader_binary):
    def _setup(self, path, index_fn, progress):
        _dfr.DFReader.__init__(self)
        self.filehandle = open(path, "rb")
        try:
            self._open(index_fn, progress)
        except BaseException:
            self.close()
            raise

    def _open(self, index_fn, progress):
        self.filehandle.seek(0, 2)
        self.data_len = self.filehandle.tell()
        self.filehandle.seek(0)
        self.data_map = mmap.mmap(self.filehandle.fileno(), self.data_len, access=mmap.ACCESS_READ)
        self.HEAD1, self.HEAD2 = HEAD1, HEAD2
        self.unpackers = {}
        self._zero_time_base = True
        self.prev_type = None
        view = memoryview(self.data_map)
        try:
            self.index = index_fn(view, progress, self.release_pages)
        finally:
            view.release()
        with memoryview(self.data_map) as view:
            defs = read_definitions(view, definition_offsets(view, self.index.offsets))
        self.definitions = defs
        self.formats = defs.formats
        self.unit_lookup.update(defs.unit_lookup)
        self.mult_lookup.update(defs.mult_lookup)
        self.name_to_id = {f.name: t for t, f in defs.formats.items()}
        self.id_to_name = {t: f.name for t, f in defs.formats.items()}
        self.offsets = self.index.offsets
        self.counts = [len(self.index.offsets[t]) if t in defs.formats else 0 for t in range(256)]
        self._count = sum(self.counts)
        self.offset = 0
        self.clock = None
        self._rewind(keep_messages=True)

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
