"""Columnar decoding of DataFlash binary logs on logtool's own per-type index.

Each message type is decoded with one numpy structured dtype built from the
log's own FMT definition (:class:`logtool.io._index.Format`), by gathering the
bytes of that type's messages at the offsets :func:`logtool.io._index.build_index`
found, in chunks so that memory stays close to the size of the result.  Values
are those pymavlink's ``DFMessage`` gives (the reference of
``tests/test_io_equality.py``), each column in a dtype that holds them exactly
and does not wrap in ordinary arithmetic (:func:`column_dtype`: integers
signed and twice their stored width, ``H`` int32, ``f`` float32, ...), the
``c/C/e/E/L`` scalings in float64 dividing by ``1/mult``, strings decoded as
UTF-8 falling back to ISO-8859-1 and cut at the first NUL, ``a`` fields arrays
of 32 int16.
"""

from __future__ import annotations

import re
import warnings
import weakref
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ChannelError, LogDamageWarning, LogFormatError
from . import _index

CHUNK_BYTES = 2 << 20  # message bytes gathered per step
SPAN_BYTES = 4 << 20  # bytes of file gathered from per step

_FIRMWARE_RE = re.compile(
    r"\b(ArduCopter|APM:Copter|ArduPlane|APM:Plane|ArduRover|APM:Rover|Rover|ArduSub|"
    r"Blimp|AntennaTracker|ArduHeli|Copter|Plane)\s+V?\d", re.IGNORECASE
)
_INSTANCE_RE = re.compile(r"^([A-Za-z0-9_]+)\[(\d+)\]$")
_GPS_TYPES = {"GPS", "GPS2", "GPA", "GPA2"}
_INT_CHARS = set("bBhHiIqQ")
#: The column dtype of each format character: integers signed and twice the width they
#: are stored in, so that the difference of any two values, or a value less a constant
#: of the field's range, is exact (``RCOU.C1 - 1500``, ``.diff()``); 8-byte integers
#: int64 (``Q`` uint64 only when a value is 2**63 or more).  Floats keep their width:
#: they do not wrap, and float32 halves a table of them.  The scaled ``c/C/e/E/L`` are
#: float64, as pymavlink's scaling computes them; ``g`` (half precision) widens
#: exactly to float32.
_COLUMN_DTYPES = {
    "b": np.int16, "M": np.int16, "B": np.int16, "h": np.int32, "H": np.int32,
    "i": np.int64, "I": np.int64, "q": np.int64, "Q": np.int64,
    "f": np.float32, "g": np.float32, "d": np.float64,
    "c": np.float64, "C": np.float64, "e": np.float64, "E": np.float64, "L": np.float64,
    "n": object, "N": object, "Z": object, "a": object,
}


def params_from(names, values, where: str = "") -> dict[str, float]:
    """Parameter name -> value from two columns (PARM.Name/Value, PARAM_VALUE.param_id/param_value).

    A value that is not a finite number (a damaged record, a format that
    makes Value a string) is left out, with a :class:`LogDamageWarning`
    naming the first such parameter.
    """
    # plain lists: iterating pandas Series element by element is slow
    v = pd.to_numeric(pd.Series(values), errors="coerce").astype(np.float64).to_numpy()
    names = pd.Series(names).astype(str).tolist()
    ok = np.isfinite(v)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        first = int(bad[0])
        warnings.warn(f"{where}damaged log, {bad.size} parameter value{'s' * (bad.size > 1)} not a "
                      f"finite number left out (first: {names[first]} = {pd.Series(values).iloc[first]!r})",
                      LogDamageWarning, stacklevel=2)
    return {n: float(x) for n, x, g in zip(names, v.tolist(), ok.tolist()) if g}


def firmware_from(texts) -> str | None:
    """The first of ``texts`` (MSG.Message, STATUSTEXT.text) naming a firmware version, stripped."""
    for text in texts:
        if _FIRMWARE_RE.search(str(text)):
            return str(text).strip()
    return None


def _decode_str(raw: bytes) -> str:
    """pymavlink's decoding: whole field as UTF-8, else ISO-8859-1, then cut at NUL."""
    try:
        v = raw.decode("utf-8")
    except UnicodeDecodeError:
        v = raw.decode("ISO-8859-1")
    i = v.find("\0")
    return v if i < 0 else v[:i]


def column_dtype(char: str) -> np.dtype:
    """The dtype :meth:`Log.__getitem__` gives a field of DataFlash format character ``char``.

    Integers become signed and twice their stored width (``B`` int16, ``H``
    int32, ``I`` int64; 8-byte ``q``/``Q`` int64), so that ordinary arithmetic
    on a raw column (a PWM less its trim, a difference of two samples) is the
    arithmetic on pymavlink's Python ints; a ``Q`` column holding a value of
    2**63 or more comes out uint64 (no int64 holds it).  Floats keep their
    width (``f`` float32), so that a table stays near the room of its messages.
    """
    try:
        return np.dtype(_COLUMN_DTYPES[char])
    except KeyError:
        raise LogFormatError(f"format character {char!r}: not a DataFlash type "
                             f"(expected one of {''.join(sorted(_COLUMN_DTYPES))})") from None


class DataflashFile:
    """An open, indexed DataFlash binary log (logtool's own walker and formats)."""

    def __init__(self, path: Path, progress=None):
        self.path = Path(path)
        try:
            self.reader = _index.open_log(str(self.path), progress=progress)
        except (OSError, ValueError) as exc:  # ValueError: mmap of a file that cannot be mapped
            raise LogFormatError(f"{self.path}: cannot read ({exc.strerror or exc})") from None
        r = self.reader
        weakref.finalize(self, r.close)
        self.index = r.index
        self.size = r.data_len
        defs = r.definitions
        self.formats = {t: f for t, f in defs.formats.items() if len(self.index.offsets[t]) or t == 0x80}
        # a type whose FMT is malformed or ambiguous is left out, with a warning naming it
        # (only when the log has messages of it: an unused definition loses nothing)
        skipped = sorted((name, why, len(self.index.offsets[t])) for t, (name, why) in defs.dropped.items()
                         if len(self.index.offsets[t]))
        self.dropped_types = {name: why for name, why, _ in skipped}
        self.name_to_id = {f.name: t for t, f in self.formats.items()}
        self._np_offsets: dict[int, np.ndarray] = {}
        # counts are those of the offsets decode reads: counts, types and tables agree
        self.counts = {f.name: int(self.offsets(t).size) for t, f in self.formats.items()
                       if self.offsets(t).size}
        self.mult_lookup = dict(defs.mult_lookup)
        self.unit_lookup = dict(defs.unit_lookup)
        covered = self.index.covered_bytes
        if not self.counts.get("FMT") or covered < 0.5 * self.size:
            self.close()
            raise LogFormatError(
                f"{self.path}: not a DataFlash log (expected messages with header 0xA3 0x95 "
                f"after FMT definitions; {covered} of {self.size} bytes look like messages)"
            )
        cut = cut_off_note(self) if self.index.dropped_bytes else None
        if cut is not None and cut_off(self)[0] == self.index.dropped_bytes:
            # only the last message is missing bytes: say so, not "damaged" (the file's inside is whole)
            warnings.warn(f"{self.path}: {cut}", LogDamageWarning, stacklevel=3)
        elif self.index.dropped_bytes:
            warnings.warn(
                f"{self.path}: damaged log, dropped {self.index.dropped_bytes} bytes "
                f"({'; '.join(self.index.notes[:4])})",
                LogDamageWarning,
                stacklevel=3,
            )
        for name, why, n in skipped[:8]:
            warnings.warn(f"{self.path}: damaged log, {name} left out ({n} message{'s' * (n > 1)}): "
                          f"its FMT cannot be used, {why}; the rest of the log is read",
                          LogDamageWarning, stacklevel=3)
        if len(skipped) > 8:
            warnings.warn(f"{self.path}: damaged log, {len(skipped) - 8} more types left out for "
                          f"malformed FMTs: {', '.join(n for n, _, _ in skipped[8:])}",
                          LogDamageWarning, stacklevel=3)
        for note in defs.notes:
            warnings.warn(f"{self.path}: damaged log, {note}", LogDamageWarning, stacklevel=3)

    def close(self):
        self.reader.close()

    def offsets(self, type_id: int) -> np.ndarray:
        o = self._np_offsets.get(type_id)
        if o is None:
            o = np.asarray(self.index.offsets[type_id], dtype=np.int64)
            fmt = self.formats.get(type_id)
            if fmt is not None and o.size and int(o[-1]) + fmt.len > self.size:
                o = o[o + fmt.len <= self.size]  # never read past the end of the file
            self._np_offsets[type_id] = o
        return o

    def decode(self, name: str, fields=None, rows=None) -> pd.DataFrame:
        """Decode one message type (optionally only some fields / rows) as columns."""
        out, count = self.columns(name, fields, rows)
        if not out and count:
            return pd.DataFrame(index=pd.RangeIndex(count))
        return pd.DataFrame(out, copy=False)

    def columns(self, name: str, fields=None, rows=None) -> tuple[dict, int]:
        """The columns of :meth:`decode` as a dict of arrays, and the number of rows.

        The caller can add columns (``Log``'s ``t``) before making the one
        DataFrame, which then takes every array as it is instead of copying.
        """
        return self.columns_of([(name, fields, rows)])[0]

    def columns_of(self, requests, progress=None) -> list:
        """:meth:`columns` of several ``(name, fields, rows)`` requests, in one pass over the file.

        The types of a log are interleaved, so decoding them one after the
        other would read (and fault in) the whole file once per type; here
        the file is walked once in spans of :data:`SPAN_BYTES`, each span's
        messages of every requested type gathered while its pages are at
        hand, and the span's pages dropped when no row is chosen (``rows``
        None), so that memory stays near the size of the results.
        ``progress(fraction)`` is called after each span.  Without pages to
        drop or progress to tell (rows chosen: a boot, a table's two ends)
        the pass is one span.
        """
        gathers = [_Gather(self, *req) for req in requests]
        busy = [g for g in gathers if g.count]
        release = all(req[2] is None for req in requests)
        try:
            if busy:
                first = min(int(g.sel[0]) for g in busy)
                last = max(int(g.sel[-1]) for g in busy)
                ends = [last + 1]
                if release or progress is not None:
                    ends[:0] = range((first // SPAN_BYTES + 1) * SPAN_BYTES, last + 1, SPAN_BYTES)
                start = 0
                # a damaged float (a signalling NaN, a huge value times its scale) becomes NaN or inf
                # without numpy's floating-point warnings, which are not the caller's business
                with np.errstate(all="ignore"):
                    for k, end in enumerate(ends):
                        for g in busy:
                            g.until(end)
                        if release:
                            self.reader.release_pages(start, min(end + 255, self.size))
                            start = end
                        if progress is not None:
                            progress((k + 1) / len(ends))
            return [g.result() for g in gathers]
        finally:
            for g in gathers:
                g.recs = None  # the views of the map go, so that it can be closed

    @staticmethod
    def _convert(fmt, i, raw, out, pos, k):
        c = fmt.msg_fmts[i]
        dst = out[pos:pos + k]
        if c == "a":
            for j in range(k):
                dst[j] = raw[j].copy()
            return
        if c in "nNZ":
            if fmt.name == "FILE" and c == "Z":
                # pymavlink hands FILE contents over as the raw 64 bytes
                full = raw.view(np.dtype("V64"))
                for j in range(k):
                    dst[j] = full[j].tobytes()
                return
            uniq, inv = np.unique(raw, return_inverse=True)
            # numpy drops trailing NULs, which changes neither decoding nor the NUL cut
            decoded = np.array([_decode_str(bytes(u)) for u in uniq], dtype=object)
            dst[:] = decoded[inv.reshape(-1)]
            return
        mult = fmt.msg_mults[i]
        if mult is not None:
            v = raw.astype(np.float64)
            if 0.0 < mult < 1.0:
                v /= 1 / mult  # pymavlink divides by 1/mult for accuracy
            else:
                v *= mult
            dst[:] = v
        elif c == "Q":
            dst[:] = raw.view(np.int64)  # the bits, read back as uint64 when one is 2**63 or more
        elif c == "f":
            # a signalling NaN kept as float32 would warn in every later cast to float64: the product
            # by one quiets it (as pymavlink's conversion to a Python float does) in the copy itself,
            # and leaves every other value, -0.0 and the infinities included, as it is
            np.multiply(raw, _ONE_F32, out=dst)
        else:
            dst[:] = raw


_ONE_F32 = np.float32(1.0)


class _Gather:
    """One type's columns being filled from the mapped log, span by span (:meth:`DataflashFile.columns_of`).

    Messages are gathered as whole records (``n`` bytes from each offset, a
    1-D view of the file with one ``n``-byte item per start byte: one copy per
    message, faster than a 2-D strided gather), at most :data:`CHUNK_BYTES`
    of them at a time, then converted column by column into the results.
    """

    def __init__(self, src: DataflashFile, name: str, fields=None, rows=None):
        type_id = src.name_to_id[name]
        self.fmt = fmt = src.formats[type_id]
        offs = src.offsets(type_id)
        self.sel = offs if rows is None else offs[rows]
        self.count = int(self.sel.size)
        self.wanted = fmt.columns if fields is None else [c for c in fmt.columns if c in fields]
        n = fmt.len - 3
        if n <= 0:  # a message type without fields: rows, no columns
            self.wanted, self.count = [], 0
            self.rows = int(self.sel.size)
        else:
            self.rows = self.count
        self.out = {col: np.empty(self.count, dtype=column_dtype(fmt.msg_fmts[fmt.colhash[col]]))
                    for col in self.wanted}
        # item o is the payload of a message at offset o (its 3 header bytes skipped by the view)
        self.recs = None if n <= 0 else np.ndarray(
            shape=(max(0, src.size - n - 2),), dtype=np.dtype((np.void, n)),
            buffer=src.reader.data_map, offset=min(3, src.size), strides=(1,))
        self.step = max(1, CHUNK_BYTES // max(n, 1))
        self.done = 0
        self.plan = [(col, fmt.colhash[col]) for col in self.wanted]

    def until(self, end: int) -> None:
        """Gather and convert the rows not yet done whose offsets are below ``end``."""
        hi = int(np.searchsorted(self.sel, end)) if self.plan else self.done
        fmt = self.fmt
        for lo in range(self.done, hi, self.step):
            top = min(hi, lo + self.step)
            rec = self.recs[self.sel[lo:top]].view(fmt.dtype)
            for col, i in self.plan:
                DataflashFile._convert(fmt, i, rec[f"f{i}"], self.out[col], lo, top - lo)
            del rec
        self.done = max(self.done, hi)

    def result(self) -> tuple[dict, int]:
        """The columns (a ``Q`` holding 2**63 or more as uint64) and the number of rows."""
        out = self.out
        for col, i in self.plan:
            if self.fmt.msg_fmts[i] == "Q" and out[col].size and out[col].min() < 0:
                out[col] = out[col].view(np.uint64)  # a value of 2**63 or more: no int64 holds it
        return out, self.rows


class Log:
    """A DataFlash log: message tables, parameters, firmware, units.

    ``log["CTUN"]`` is a :class:`pandas.DataFrame` with a float64 column ``t``
    (seconds since boot, from ``TimeUS`` or ``TimeMS``; for messages without a
    time field, the time of the latest timestamped message before them in the
    file) and the log's own field names; ``log["BARO[1]"]`` one instance.
    Types are decoded when first asked for and kept.
    """

    def __init__(self, path, source: DataflashFile | None, tables=None, *,
                 counts=None, units=None, firmware=None, params=None, duration_s=None,
                 instance_fields=None, window=None):
        self.path = Path(path)
        self._file = source
        self._tables: dict[str, pd.DataFrame] = dict(tables or {})
        # (first, end) file offsets of one boot (logtool.io.timeline.select_boot); None: the whole file
        self.window: tuple[int, int] | None = window
        self._owns_file = window is None
        if source is not None:
            if window is None:
                self.counts = dict(source.counts)
            else:
                self.counts = {n: int(self._rows(n).size) for n in source.counts}
                self.counts = {n: c for n, c in self.counts.items() if c}
            self._instance = {f.name: f.instance_field for f in source.formats.values()}
            self._time_index = None
        else:
            self.counts = dict(counts or {})
            self._instance = dict(instance_fields or {})
        self._units = dict(units or {})
        self.params = dict(params or {})
        self.firmware = firmware
        self.duration_s = duration_s
        self.t_start_s: float | None = None  # first and last time stamp (s since boot)
        self.t_end_s: float | None = None
        self.spans_s: dict[str, tuple[float, float]] = {}  # type -> (first, last) time stamp

    # -- construction helpers -------------------------------------------------------
    def _rows(self, name):
        """Row numbers of type ``name`` inside the window (None: every row)."""
        if self.window is None:
            return None
        offs = self._file.offsets(self._file.name_to_id[name])
        lo, hi = np.searchsorted(offs, self.window, side="left")
        return np.arange(lo, hi)

    def _finish(self):
        self.read_params_and_firmware()
        self.duration_s = self._duration()

    def read_params_and_firmware(self) -> None:
        """``params`` from the PARM records and ``firmware`` from the MSG texts, where the log has them."""
        if "PARM" in self:
            parm = self["PARM"]
            if "Name" in parm and "Value" in parm:
                self.params = params_from(parm["Name"], parm["Value"], f"{self.path}: ")
        if "MSG" in self:
            self.firmware = firmware_from(self["MSG"].get("Message", []))

    def _time_field(self, name):
        fmt = self._file.formats[self._file.name_to_id[name]]
        cols = fmt.colhash

        def integer(col):  # a time stamp is an integer field (checked FMTs guarantee TimeUS/TimeMS)
            return col in cols and fmt.msg_fmts[cols[col]] in _INT_CHARS

        if integer("TimeUS"):
            return "TimeUS", 1e6
        if name in _GPS_TYPES:
            return ("T", 1e3) if integer("T") else (None, None)
        if integer("TimeMS"):
            return "TimeMS", 1e3
        return None, None

    def _duration(self):
        if self._file is None:
            return self.duration_s
        first, last = [], []
        for name, n in self.counts.items():
            col, div = self._time_field(name)
            if col is None or n == 0:
                continue
            rows = self._rows(name)
            # the column's two ends as decode gives them (no DataFrame: this runs for every type)
            cols, _ = self._file.columns(name, [col], [0, n - 1] if rows is None else rows[[0, -1]])
            ends = cols[col]
            first.append(ends[0] / div)
            last.append(ends[-1] / div)
            self.spans_s[name] = (float(ends[0] / div), float(ends[-1] / div))
        if not first:
            return None
        self.t_start_s, self.t_end_s = float(min(first)), float(max(last))
        self.t_end_s = max(self.t_end_s, self.t_start_s)
        return self.t_end_s - self.t_start_s

    def _times_for_offsets(self, offs: np.ndarray) -> np.ndarray:
        """Time of the latest timestamped message at or before each offset."""
        if self._time_index is None:
            best = sorted(
                (n for n in self.counts if self._time_field(n)[0] is not None),
                key=lambda n: -self.counts[n],
            )[:3]
            o_all, t_all = [], []
            for name in best:
                col, div = self._time_field(name)
                o_all.append(self._file.offsets(self._file.name_to_id[name]))
                t_all.append(self._file.decode(name, fields=[col])[col].to_numpy() / div)
            if o_all:
                o = np.concatenate(o_all)
                t = np.concatenate(t_all)
                order = np.argsort(o, kind="stable")
                self._time_index = (o[order], t[order])
            else:
                self._time_index = (np.zeros(0, np.int64), np.zeros(0))
        o, t = self._time_index
        if self.window is not None:  # a boot's untimed messages take that boot's stamps only
            lo, hi = np.searchsorted(o, self.window)
            o, t = o[lo:hi], t[lo:hi]
        if o.size == 0:
            return np.full(offs.size, np.nan)
        pos = np.searchsorted(o, offs, side="right") - 1
        res = t[np.maximum(pos, 0)].astype(np.float64)
        res[pos < 0] = t[0] if t.size else np.nan
        return res

    # -- public API -----------------------------------------------------------------
    @property
    def types(self) -> list[str]:
        """Message types present in the log (with at least one message)."""
        return sorted(n for n, c in self.counts.items() if c > 0)

    def __contains__(self, name: str) -> bool:
        m = _INSTANCE_RE.match(name)
        base = m.group(1) if m else name
        return self.counts.get(base, 0) > 0

    def _load(self, name: str) -> pd.DataFrame:
        df = self._tables.get(name)
        if df is not None:
            return df
        if name not in self or self._file is None:
            raise ChannelError(
                f"{self.path.name}: no {name!r} messages in this log; it has: "
                + ", ".join(self.types)
            )
        self.load([name])
        return self._tables[name]

    def load(self, names, progress=None) -> None:
        """Decode the tables of ``names`` (types of this log, or instances of them) in one pass over the file.

        ``log[name]`` then returns them at once; ``progress(fraction)`` is
        called as the pass goes (:meth:`DataflashFile.columns_of`).
        """
        todo = []
        for name in names:
            m = _INSTANCE_RE.match(name)
            base = m.group(1) if m else name
            if base not in self._tables and base not in todo and base in self and self._file is not None:
                todo.append(base)
        rows = [self._rows(name) for name in todo]
        got = self._file.columns_of([(n, None, r) for n, r in zip(todo, rows)], progress) if todo else []
        for name, r, (cols, count) in zip(todo, rows, got):
            col, div = self._time_field(name)
            if col is not None:
                t = np.true_divide(cols[col], div, dtype=np.float64)
            else:
                offs = self._file.offsets(self._file.name_to_id[name])
                t = self._times_for_offsets(offs if r is None else offs[r])
            # one DataFrame of the arrays as they are (inserting ``t`` afterwards would copy it)
            self._tables[name] = pd.DataFrame({"t": t, **cols}, index=pd.RangeIndex(count), copy=False)

    def __getitem__(self, name: str) -> pd.DataFrame:
        m = _INSTANCE_RE.match(name)
        if not m:
            return self._load(name)
        base, inst = m.group(1), int(m.group(2))
        df = self._load(base)
        field = self._instance.get(base)
        if field is None or field not in df:
            raise ChannelError(
                f"{self.path.name}: {base} has no instance field in this log, so {name!r} "
                f"cannot be selected; use {base!r}"
            )
        sub = df[df[field] == inst]
        if sub.empty:
            have = sorted(set(df[field].tolist()))
            raise ChannelError(f"{self.path.name}: no {name!r}; {base} instances are {have}")
        return sub.reset_index(drop=True)

    def instance_field(self, name: str) -> str | None:
        """The instance column of a multi-instance message type (from FMTU), or None."""
        return self._instance.get(name)

    def units(self, name: str) -> dict[str, str]:
        """Column -> unit as the log declares it (pymavlink's ``get_unit``); ``t`` is s."""
        m = _INSTANCE_RE.match(name)
        base = m.group(1) if m else name
        if base in self._units:
            return dict(self._units[base])
        if self._file is None or base not in self._file.name_to_id:
            raise ChannelError(f"{self.path.name}: no {base!r} messages in this log")
        fmt = self._file.formats[self._file.name_to_id[base]]
        out = {"t": "s"}
        for col in fmt.columns:
            out[col] = fmt.get_unit(col) if fmt.units is not None else ""
        return out

    def field_scale(self, name: str, column: str) -> tuple[float | None, str, bool]:
        """How to put a decoded column in SI: (multiplier or None, base unit, format-scaled).

        ``format-scaled`` is True for ``c/C/e/E/L`` fields, which pymavlink (and
        so :meth:`__getitem__`) has already scaled: their MULT must not be
        applied again.  The multiplier is the log's MULT for the field (FMTU),
        or None when the log declares none.
        """
        if self._file is None or name not in self._file.name_to_id:
            return None, "", False
        fmt = self._file.formats[self._file.name_to_id[name]]
        i = fmt.colhash.get(column)
        if i is None:
            return None, "", False
        if fmt.msg_mults[i] is not None:
            return None, "", True
        ids = self._fmtu().get(fmt.type)
        if ids is None:
            return None, "", False
        unit_ids, mult_ids = ids
        unit = self._file.unit_lookup.get(unit_ids[i], "") if i < len(unit_ids) else ""
        mult = self._file.mult_lookup.get(mult_ids[i]) if i < len(mult_ids) else None
        if mult is not None and mult == 0:
            mult = None
        return mult, unit, False

    def _fmtu(self) -> dict:
        cache = getattr(self, "_fmtu_cache", None)
        if cache is None:
            cache = {}
            if "FMTU" in self:
                fm = self["FMTU"]
                if {"FmtType", "UnitIds", "MultIds"} <= set(fm.columns):
                    for t, u, m in zip(fm["FmtType"], fm["UnitIds"], fm["MultIds"]):
                        cache[int(t)] = (str(u), str(m))
            self._fmtu_cache = cache
        return cache

    @property
    def vehicle(self) -> str | None:
        """Vehicle kind named by the firmware string (copter, plane, rover, sub...)."""
        fw = (self.firmware or "").lower()
        for key, kind in (("copter", "copter"), ("heli", "copter"), ("plane", "plane"),
                          ("rover", "rover"), ("sub", "sub"), ("blimp", "blimp"),
                          ("tracker", "antenna tracker")):
            if key in fw:
                return kind
        return None

    @property
    def mav_type(self) -> int:
        from pymavlink import mavutil  # MAVLink's constants; a .bin log is read without pymavlink

        kind = self.vehicle
        return {
            "plane": mavutil.mavlink.MAV_TYPE_FIXED_WING,
            "rover": mavutil.mavlink.MAV_TYPE_GROUND_ROVER,
            "sub": mavutil.mavlink.MAV_TYPE_SUBMARINE,
        }.get(kind, mavutil.mavlink.MAV_TYPE_QUADROTOR)

    def times(self, name: str) -> np.ndarray:
        """The time stamps (s since boot) of type ``name``, decoding only its time field."""
        if name in self._tables or self._file is None:
            return self[name]["t"].to_numpy(dtype=np.float64)
        col, div = self._time_field(name)
        if col is None:
            return self[name]["t"].to_numpy(dtype=np.float64)
        return self._file.decode(name, fields=[col], rows=self._rows(name))[col].to_numpy(np.float64) / div

    def close(self):
        if self._file is not None and self._owns_file:
            self._file.close()

    def __repr__(self):
        return f"Log({str(self.path)!r}, firmware={self.firmware!r}, types={len(self.types)})"


def read_binary(path: Path, types=None, progress=None) -> Log:
    """Open a DataFlash ``.bin`` log; decode ``types`` now, others when asked."""
    index_progress = None if progress is None else (lambda f: progress(0.5 * f))
    src = DataflashFile(path, progress=index_progress)
    try:
        log = Log(path, src)
        wanted = [t for t in (types or []) if t in log]
        # the tables _finish reads (parameters, firmware) are decoded in the same pass as the
        # asked-for ones: each pass faults the pages of the whole file in
        extra = [t for t in ("PARM", "MSG") if t in log and t not in wanted]
        log.load(wanted + extra, None if progress is None else (lambda f: progress(0.5 + 0.5 * f)))
        log._finish()
    except BaseException:
        src.close()  # the file is closed on every path
        raise
    if progress is not None:
        progress(1.0)
    return log


__all__ = ["Log", "read_binary", "DataflashFile"]


def cut_off(f) -> tuple[int, int] | None:
    """``(bytes written, bytes missing)`` of a message cut off at the end of DataflashFile ``f``, or None.

    The file ends inside a message: after the end of the last whole message
    there are fewer bytes than one more message, and they start like one (the
    header and a known type, whose length says how many bytes are missing).
    """
    end = 0
    for type_id, fmt in f.formats.items():
        oo = f.offsets(type_id)
        if oo.size:
            end = max(end, int(oo[-1]) + int(fmt.len))
    tail = int(f.size) - end
    if not 0 < tail < 256 or end == 0:
        return None
    head = bytes(f.reader.data_map[end:end + min(tail, 3)])
    if head[:2] != b"\xa3\x95"[:len(head[:2])]:
        return None
    fmt = f.formats.get(head[2]) if len(head) == 3 else None
    if fmt is None:
        return (tail, 0) if len(head) < 3 else None
    return (tail, int(fmt.len) - tail) if fmt.len > tail else None


def cut_off_note(f) -> str | None:
    """The one line saying a log's last message is cut off (None when it is not)."""
    cut = cut_off(f)
    if cut is None:
        return None
    written, missing = cut
    if missing:
        return f"cut off: the last message is {missing} bytes short ({written} of its {written + missing} bytes written)"
    return f"cut off: the last message is cut off after {written} bytes"
