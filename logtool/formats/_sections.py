"""Typed sections of the file formats: each field declared once with its kind, read and written by one code.

A :class:`Section` is a frozen dataclass whose fields are declared with
:func:`req` (the key must be there) or :func:`opt` (absent or null: the
default), each with a :class:`Kind` (how a JSON value is checked and
converted, what a refusal says).  :meth:`Section.from_dict` reads a JSON
object field by field: a missing required key, a value of the wrong type,
a NaN or infinity where a finite number is needed, are each one
:class:`~logtool.errors.SchemaError` naming the key (``rls.a1[3] = nan:
expected a finite number``); never another exception.  Keys the section
does not know are kept as written (``extra``), so a newer logtool's file
round-trips (they hold no NaN or infinity either); an optional key written as
null is written back as null.

:meth:`Kind.bad` gives values each kind refuses, so that a test can try
every field of every section (tests/test_formats.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar

from .._jsonio import finite_floats, finite_floats_or_none
from ..errors import SchemaError
from ..numbers import is_finite_number, is_integer


@dataclass(frozen=True)
class Kind:
    """How one field's JSON value is read (``read(where, value)``) and written (``write(value)``).

    ``expected``: what a refusal says; ``bad``: values of the wrong type (or
    not finite) this kind refuses, for the generated tests; ``finite``: a
    NaN is among them.
    """

    expected: str
    read: Callable[[str, Any], Any]
    write: Callable[[Any], Any] = lambda v: v
    bad: tuple = ()
    section: type | None = None  #: the Section class of a nested (or list of) section kind
    #: ``all_ok(values)``: True when every value of a list is read unchanged (and written unchanged), checked
    #: in one pass; a list of this kind is then taken as it is, and only a list it refuses is read value by
    #: value for the refusal's message (a long flight's series: 500k values, 3 s read one by one)
    all_ok: Callable[[list], bool] | None = None


def _refuse(where: str, v, expected: str):
    raise SchemaError(f"{where} = {_short(v)}: expected {expected}")


def _short(v) -> str:
    s = repr(v)
    return s if len(s) <= 80 else s[:77] + "..."


def _scalar(expected: str, ok: Callable[[Any], bool], bad: tuple) -> Kind:
    def read(where, v):
        if not ok(v):
            _refuse(where, v, expected)
        return v
    return Kind(expected, read, bad=bad)


#: a finite number (int or float, never a bool)
NUMBER = dataclasses.replace(_scalar("a finite number", is_finite_number, ("x", True, math.nan, math.inf)),
                             all_ok=finite_floats)
#: a finite number, or null when it could not be computed (NaN and infinities are written as null)
NUMBER_OR_NULL = dataclasses.replace(_scalar("a finite number or null", lambda v: v is None or is_finite_number(v),
                                             ("x", True, math.nan, math.inf)), all_ok=finite_floats_or_none)
INTEGER = _scalar("an integer", is_integer, (1.5, "1", True))
#: the largest magnitude of a measure (a metric of a replay, a time, a load): beyond it a value is no measure
MAX_MEASURE = 1e15
#: a finite number within +-MAX_MEASURE, or null (a report's axes and bins are made of these)
MEASURE_OR_NULL = dataclasses.replace(
    _scalar(f"a finite number within +-{MAX_MEASURE:g} or null",
            lambda v: v is None or (is_finite_number(v) and abs(v) <= MAX_MEASURE), ("x", True, math.nan, math.inf, -1e308)),
    all_ok=lambda v: finite_floats_or_none(v, MAX_MEASURE))
BOOL = _scalar("true or false", lambda v: type(v) is bool, (1, "true"))
TEXT = _scalar("a string", lambda v: isinstance(v, str), (1, ["x"]))


def choice(values: tuple) -> Kind:
    """One string of ``values``."""
    return _scalar(f"one of {', '.join(values)}", lambda v: isinstance(v, str) and v in values, (1, "unknown"))


#: the most values of a list field unless it says fewer (a long flight's time series fits)
MAX_LIST = 2_000_000


def list_of(item: Kind, expected: str | None = None, *, max_len: int = MAX_LIST) -> Kind:
    """A JSON list of at most ``max_len`` ``item`` values, kept as a tuple (a longer one refused before
    any of its values is read)."""
    what = expected or f"a list, each {item.expected}"

    def read(where, v):
        if not isinstance(v, list):
            _refuse(where, v, what)
        if len(v) > max_len:
            raise SchemaError(f"{where} has {len(v):,} values; expected at most {max_len:,}")
        if item.all_ok is not None and item.all_ok(v):
            return tuple(v)
        return tuple(item.read(f"{where}[{i}]", x) for i, x in enumerate(v))

    def write(v):
        if item.all_ok is not None and item.all_ok(v):
            return list(v)
        return [item.write(x) for x in v]

    bad = ("x", *([b] for b in item.bad))
    return Kind(what, read, write, bad, item.section)


def pair(expected: str = "[start, end]: two finite numbers") -> Kind:
    """Two finite numbers (an interval, a pole's ``[re, im]``)."""
    def read(where, v):
        if not isinstance(v, list) or len(v) != 2:
            _refuse(where, v, expected)
        return tuple(NUMBER.read(f"{where}[{i}]", x) for i, x in enumerate(v))
    return Kind(expected, read, list, ("x", [1.0], [math.nan, 1.0]))


def mapping(value: Kind, expected: str | None = None) -> Kind:
    """A JSON object of ``value`` values, keyed by name."""
    what = expected or f"an object, each value {value.expected}"

    def read(where, v):
        if not isinstance(v, dict):
            _refuse(where, v, what)
        return {str(k): value.read(f"{where}.{k}", x) for k, x in v.items()}

    return Kind(what, read, lambda v: {k: value.write(x) for k, x in v.items()}, ("x", {"k": value.bad[0]}))


def _plain(v) -> bool:
    """A JSON value without NaN or infinities (what the writer makes of any value)."""
    if isinstance(v, dict):
        return all(isinstance(k, str) and _plain(x) for k, x in v.items())
    if isinstance(v, list):
        return all(_plain(x) for x in v)
    return v is None or isinstance(v, (str, bool, int)) or (isinstance(v, float) and math.isfinite(v))


#: a JSON object kept as written (the identify options as given): its values plain JSON, no NaN
OBJECT = Kind("a JSON object (no NaN or infinities)",
              lambda w, v: v if isinstance(v, dict) and _plain(v) else _refuse(w, v, "a JSON object"),
              lambda v: dict(v), ("x", [1], {"k": math.nan}))


def section(cls: type) -> Kind:
    """A nested section of class ``cls``."""
    return Kind(f"an object ({cls.__name__})", lambda where, v: cls.from_dict(v, where),
                lambda v: v.to_dict(), ("x", [1]), cls)


def req(kind: Kind, *, null: bool = False, check: Callable | None = None, key: str | None = None):
    """A required key of kind ``kind`` (``null``: it may be null; ``check(where, value)``: a further rule;
    ``key``: the JSON key when it is not the field's name, e.g. ``pass``)."""
    return field(metadata={"kind": kind, "required": True, "null": null, "check": check, "key": key})


def opt(kind: Kind, default=None, *, check: Callable | None = None, key: str | None = None):
    """An optional key (absent or null: ``default``; ``{}`` a new empty dict each time) of kind ``kind``."""
    meta = {"kind": kind, "required": False, "null": True, "check": check, "key": key}
    if isinstance(default, dict):
        return field(default_factory=dict, metadata=meta)
    return field(default=default, metadata=meta)


def keyed(cls) -> list:
    """``cls``'s declared fields: ``(JSON key, dataclass field, kind, required, null)``."""
    return [(f.metadata["key"] or f.name, f, f.metadata["kind"], f.metadata["required"], f.metadata["null"])
            for f in dataclasses.fields(cls) if "kind" in f.metadata]


@dataclass(frozen=True)
class Section:
    """A JSON object of the file formats with declared keys (module docstring).

    Subclasses are frozen dataclasses declaring fields with :func:`req` / :func:`opt`;
    ``KEYS_OF`` (a class attribute) names what a missing required key's refusal
    says the section should hold.
    """

    KEYS_OF: ClassVar[str] = ""
    #: a whole document: its keys are named alone (``ts_s``), not under the document's name
    TOP: ClassVar[bool] = False
    #: every key written, null when unset, in the declared order (a table's row: the same columns every time)
    WRITE_NULLS: ClassVar[bool] = False
    #: keys the section does not declare, kept as written
    extra: dict = field(default_factory=dict, compare=False, repr=False, kw_only=True)
    #: optional keys written as null (written back as null)
    nulls: frozenset = field(default=frozenset(), compare=False, repr=False, kw_only=True)
    #: the keys' order as read (written back in it, so that a file round-trips byte for byte)
    order: tuple = field(default=(), compare=False, repr=False, kw_only=True)

    @classmethod
    def from_dict(cls, d, where: str = ""):
        """Read ``d`` field by field; every refusal is a :class:`SchemaError` naming ``where.key``."""
        where = where or cls.__name__
        if not isinstance(d, dict):
            _refuse(where, d, f"an object{' with ' + cls.KEYS_OF if cls.KEYS_OF else ''}")
        values, nulls = {}, []
        prefix = "" if cls.TOP else f"{where}."
        declared = keyed(cls)
        for key, f, kind, required, null in declared:
            if key not in d:
                if required:
                    raise SchemaError(f"{where} has no {key!r}; expected {cls.KEYS_OF or kind.expected}")
                continue
            v = d[key]
            if v is None:
                if not null:
                    _refuse(f"{prefix}{key}", v, kind.expected)
                nulls.append(key)
                if required:
                    values[f.name] = None
                continue
            values[f.name] = kind.read(f"{prefix}{key}", v)
            if f.metadata["check"] is not None:
                f.metadata["check"](f"{prefix}{key}", values[f.name])
        names = {key for key, *_ in declared}
        extra = {k: v for k, v in d.items() if k not in names}
        for k, v in extra.items():  # carried as written, but never a NaN or an infinity
            if cls.carried(k) and not _plain(v):
                _refuse(f"{prefix}{k}", v, "plain JSON (no NaN or infinities)")
        obj = cls(**values, extra=extra, nulls=frozenset(nulls), order=tuple(d))
        obj.validate(where)
        return obj

    @classmethod
    def carried(cls, key: str) -> bool:
        """Whether an undeclared ``key`` is carried as written (else a subclass types it after reading)."""
        return True

    def validate(self, where: str) -> None:
        """Rules across fields (a subclass's); refusals are :class:`SchemaError` naming ``where``."""

    def to_dict(self) -> dict:
        """The JSON object: every required key, each optional one that is set (or was written as null)."""
        out = {}
        for key, f, kind, required, _ in keyed(type(self)):
            v = getattr(self, f.name)
            if v is None:
                if required or self.WRITE_NULLS or key in self.nulls:
                    out[key] = None
                continue
            out[key] = kind.write(v)
        out.update(self.extra)
        if self.order and not self.WRITE_NULLS:  # a table's row keeps its columns' order
            out = {**{k: out[k] for k in self.order if k in out}, **out}
        return out


def positive(where: str, v) -> None:
    if v <= 0:
        _refuse(where, v, "a positive number")


def non_negative(where: str, v) -> None:
    if v < 0:
        _refuse(where, v, "a number >= 0")


def bounded(low: int, high: int) -> Callable[[str, Any], None]:
    """A check that an integer is within ``low..high``."""
    def check(where, v):
        if not low <= v <= high:
            _refuse(where, v, f"{low}..{high}")
    return check


__all__ = ["Kind", "Section", "NUMBER", "NUMBER_OR_NULL", "MEASURE_OR_NULL", "MAX_MEASURE", "MAX_LIST", "INTEGER", "BOOL", "TEXT", "OBJECT", "choice", "list_of",
           "pair", "mapping", "section", "req", "opt", "keyed", "positive", "non_negative", "bounded"]
