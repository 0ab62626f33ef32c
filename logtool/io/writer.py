"""A small DataFlash (ArduPilot ``.bin``) writer.

The binary format is the one ArduPilot's ``AP_Logger`` writes and pymavlink's
``DFReader_binary`` reads: every message is ``0xA3 0x95 <type id>`` followed by
the packed little-endian fields of its format.  A ``FMT`` message (type 128,
whose own definition is written first, as ArduPilot does) defines each type;
``UNIT`` and ``MULT`` map one-character ids to unit names and multipliers, and
``FMTU`` attaches them to the fields of a type.

Format characters and their struct codes are pymavlink's own table
(:data:`pymavlink.DFReader.FORMAT_TO_STRUCT`).  Scaled types (``c``, ``C``,
``e``, ``E``, ``L``) take the *physical* value, the one pymavlink returns on
reading (for instance metres for ``e``), and store ``round(value / scale)``.

The units and multipliers are ArduPilot's tables (``libraries/AP_Logger/
LogStructure.h``, ``log_Units`` and ``log_Multipliers``); the message type ids
used by :mod:`logtool.sim` are those of ArduCopter 4.6 (``FMT`` 128, ``PARM``
32, ``MSG`` 59, ``RCIN`` 60, ``RCOU`` 62, ``BARO`` 64, ...).
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

from pymavlink.DFReader import FORMAT_TO_STRUCT

from .._jsonio import atomic_path
from ..errors import ConfigError, OutputError

HEAD = b"\xa3\x95"

FMT_TYPE = 128
FMT_FORMAT = "BBnNZ"
FMT_COLUMNS = "Type,Length,Name,Format,Columns"

#: ArduPilot's unit ids (LogStructure.h, ``log_Units``).
UNITS: dict[str, str] = {
    "-": "", "?": "UNKNOWN", "A": "A", "a": "Ah", "d": "deg", "b": "B", "k": "deg/s",
    "D": "deglatitude", "e": "deg/s/s", "E": "rad/s", "G": "Gauss", "h": "degheading",
    "i": "A.s", "J": "W.s", "l": "l", "L": "rad/s/s", "m": "m", "n": "m/s", "o": "m/s/s",
    "O": "degC", "%": "%", "S": "satellites", "s": "s", "q": "rpm", "r": "rad",
    "U": "deglongitude", "u": "ppm", "v": "V", "P": "Pa", "w": "Ohm", "W": "Watt",
    "X": "W.h", "y": "l/s", "Y": "us", "z": "Hz", "#": "instance",
}

#: ArduPilot's multiplier ids (LogStructure.h, ``log_Multipliers``).
MULTIPLIERS: dict[str, float] = {
    "-": 0.0, "?": 1.0, "2": 1e2, "1": 1e1, "0": 1e0, "A": 1e-1, "B": 1e-2, "C": 1e-3,
    "D": 1e-4, "E": 1e-5, "F": 1e-6, "G": 1e-7, "I": 1e-9, "!": 3.6, "/": 3600.0,
}

_STRING_CHARS = {"n", "N", "Z"}


@dataclass(frozen=True)
class MessageFormat:
    """One message type: id, name, format characters, columns, units and multipliers."""

    type_id: int
    name: str
    fmt: str
    columns: tuple
    units: str | None
    mults: str | None
    struct: struct.Struct

    @property
    def length(self) -> int:
        """Message length in bytes, header included (the FMT ``Length``)."""
        return 3 + self.struct.size


def _encode_text(value, size: int, name: str, column: str) -> bytes:
    raw = str(value).encode("ascii")
    if len(raw) > size:
        raise ConfigError(f"{name}.{column} = {value!r}: longer than {size} characters")
    return raw


def _decoded(f: MessageFormat, packed: list) -> tuple:
    """The packed values of one message as a reader decodes them (physical units)."""
    out = []
    for ch, raw in zip(f.fmt, packed):
        code, mul, _ = FORMAT_TO_STRUCT[ch]
        if ch in _STRING_CHARS:
            out.append(raw.decode("ascii"))
        elif ch in ("f", "d"):
            out.append(struct.unpack("<" + code, struct.pack("<" + code, raw))[0])
        elif mul is not None:
            out.append(raw * mul)
        else:
            out.append(raw)
    return tuple(out)


def _public_mode(path: Path) -> None:
    """Give a file from ``mkstemp`` (mode 0600) the usual mode of a new file (umask applied)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


class DataFlashWriter:
    """Build a DataFlash log in memory; :meth:`save` writes it atomically.

    Usage::

        w = DataFlashWriter()
        w.define(64, "BARO", "QBf", "TimeUS,I,Alt", units="s#m", mults="F-0")
        w.write("BARO", 1000, 0, 1.25)
        w.save("flight.bin")

    Parameters
    ----------
    keep : bool
        Keep every written message as ``(name, values)`` in :attr:`messages`
        (the values as a reader will decode them), for tests.
    """

    def __init__(self, keep: bool = False) -> None:
        self._buf = bytearray()
        self._formats: dict[str, MessageFormat] = {}
        self._by_id: dict[int, MessageFormat] = {}
        self.keep = keep
        self.messages: list[tuple[str, tuple]] = []
        self._units_written = False
        self._last_time_us = 0
        fmt = self._make_format(FMT_TYPE, "FMT", FMT_FORMAT, FMT_COLUMNS, "-b---", "-----")
        self._register(fmt)

    # ------------------------------------------------------------------ formats
    @staticmethod
    def _make_format(type_id, name, fmt, columns, units, mults) -> MessageFormat:
        if not (0 <= int(type_id) <= 255):
            raise ConfigError(f"message type id {type_id!r}: expected 0..255")
        if not (1 <= len(name) <= 4):
            raise ConfigError(f"message name {name!r}: expected 1..4 characters")
        cols = tuple(columns.split(",")) if columns else ()
        if len(cols) != len(fmt):
            raise ConfigError(f"{name}: {len(cols)} columns for {len(fmt)} format characters {fmt!r}")
        if len(fmt) > 16 or len(columns) > 64:
            raise ConfigError(f"{name}: format {fmt!r} or columns too long for FMT (16 / 64 characters)")
        codes = "<"
        for ch in fmt:
            if ch not in FORMAT_TO_STRUCT or ch == "a":
                raise ConfigError(f"{name}: format character {ch!r} is not supported")
            codes += FORMAT_TO_STRUCT[ch][0]
        for label, ids, table in (("units", units, UNITS), ("multipliers", mults, MULTIPLIERS)):
            if ids is not None:
                if len(ids) != len(fmt):
                    raise ConfigError(f"{name}: {label} {ids!r} do not match format {fmt!r}")
                bad = [c for c in ids if c not in table]
                if bad:
                    raise ConfigError(f"{name}: unknown {label} ids {bad!r}")
        st = struct.Struct(codes)
        if 3 + st.size > 255:
            raise ConfigError(f"{name}: message of {3 + st.size} bytes, longer than 255")
        return MessageFormat(int(type_id), name, fmt, cols, units, mults, st)

    def _register(self, f: MessageFormat) -> None:
        if f.name in self._formats or f.type_id in self._by_id:
            raise ConfigError(f"message {f.name!r} (type {f.type_id}) is already defined")
        self._formats[f.name] = f
        self._by_id[f.type_id] = f
        self._emit(self._formats["FMT"], (f.type_id, f.length, f.name, f.fmt, ",".join(f.columns)))
        if self._units_written and f.units is not None:
            self._emit_fmtu(f, self._last_time_us)

    def define(self, type_id: int, name: str, fmt: str, columns: str,
               units: str | None = None, mults: str | None = None) -> MessageFormat:
        """Define a message type and write its FMT (and FMTU once units are written)."""
        f = self._make_format(type_id, name, fmt, columns, units, mults)
        self._register(f)
        return f

    def write_units(self, time_us: int = 0) -> None:
        """Write the UNIT and MULT tables, then FMTU for every type defined so far.

        Types defined afterwards get their FMTU with their FMT.
        """
        for need in ("UNIT", "MULT", "FMTU"):
            if need not in self._formats:
                raise ConfigError(f"write_units needs the {need} message defined first")
        for uid, label in UNITS.items():
            self.write("UNIT", time_us, uid, label)
        for mid, mult in MULTIPLIERS.items():
            self.write("MULT", time_us, mid, mult)
        self._units_written = True
        for f in list(self._formats.values()):
            if f.units is not None:
                self._emit_fmtu(f, time_us)

    def _emit_fmtu(self, f: MessageFormat, time_us: int) -> None:
        # pymavlink's message parser takes FMTU's first element (TimeUS) for
        # the type id it describes; a TimeUS below 256 would be misread.
        time_us = max(int(time_us), 256)
        self._emit(self._formats["FMTU"], (time_us, f.type_id, f.units, f.mults or "-" * len(f.fmt)))

    # ------------------------------------------------------------------ messages
    def write(self, name: str, *values) -> None:
        """Append one message; ``values`` in column order, physical units."""
        try:
            f = self._formats[name]
        except KeyError:
            raise ConfigError(f"message {name!r} is not defined") from None
        if len(values) != len(f.fmt):
            raise ConfigError(f"{name}: {len(values)} values for {len(f.fmt)} columns")
        self._emit(f, values)

    def _emit(self, f: MessageFormat, values) -> None:
        packed = []
        for ch, col, v in zip(f.fmt, f.columns, values):
            code, mul, _ = FORMAT_TO_STRUCT[ch]
            if ch in _STRING_CHARS:
                packed.append(_encode_text(v, int(code[:-1]), f.name, col))
            elif ch in ("f", "d"):
                packed.append(float(v))
            elif ch in ("b", "B") and isinstance(v, str) and len(v) == 1:
                # UNIT/MULT ids are characters stored as an 8-bit integer
                packed.append(ord(v))
            elif mul is not None:
                fx = float(v)
                if not math.isfinite(fx):
                    raise ConfigError(f"{f.name}.{col} = {v!r}: a scaled field needs a finite value")
                packed.append(int(round(fx / mul)))
            else:
                packed.append(int(v))
        try:
            body = f.struct.pack(*packed)
        except struct.error as exc:
            raise ConfigError(f"{f.name}: value out of range for its format {f.fmt!r} ({exc})") from None
        self._buf += HEAD + bytes((f.type_id,)) + body
        if f.fmt[:1] == "Q" and f.columns[:1] == ("TimeUS",):
            self._last_time_us = max(self._last_time_us, int(packed[0]))
        if self.keep:  # decoded only for the tests that ask: this runs once per message
            self.messages.append((f.name, _decoded(f, packed)))

    # ------------------------------------------------------------------ output
    @property
    def formats(self) -> dict[str, MessageFormat]:
        return dict(self._formats)

    def getvalue(self) -> bytes:
        """The log's bytes so far."""
        return bytes(self._buf)

    def __len__(self) -> int:
        return len(self._buf)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the log to ``path`` atomically (temporary file, then rename)."""
        path = Path(path)
        with atomic_path(path) as tmp:
            try:
                tmp.write_bytes(self._buf)
                _public_mode(tmp)
            except OSError as exc:
                raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        return path
