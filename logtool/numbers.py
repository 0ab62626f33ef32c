"""Checks of the numbers a caller passes: one family, one message shape.

Every refusal names the value received and what was expected,
``{name}{sep}{value!r}: expected {what}`` (``sep`` ``"="`` for parameters,
``" = "`` for the fields of a file), and raises the caller's error class
(:class:`~logtool.errors.ConfigError` by default, ``SchemaError`` for files).
"""

from __future__ import annotations

import math
import numbers as _abc
from typing import Any

from .errors import ConfigError


def refuse(name: str, value: Any, expected: str, *, error: type = ConfigError, sep: str = "="):
    """Raise ``error`` with ``{name}{sep}{value!r}: expected {expected}``."""
    raise error(f"{name}{sep}{value!r}: expected {expected}")


def _is_bool(value: Any) -> bool:
    # numpy's scalars register as numbers.Real/Integral, its bool does not; the check is by
    # type so that the CLI's choices (the controller table) import no numpy
    t = type(value)
    return t is bool or (t.__module__ == "numpy" and t.__name__ in ("bool", "bool_"))


def is_number(value: Any) -> bool:
    """A real number of a numeric type (int, float, numpy scalar), never a bool."""
    return isinstance(value, _abc.Real) and not _is_bool(value)


def is_integer(value: Any) -> bool:
    """An integer of an integer type, never a bool."""
    return isinstance(value, _abc.Integral) and not _is_bool(value)


def is_finite_number(value: Any) -> bool:
    """A number (:func:`is_number`) that is finite."""
    return is_number(value) and math.isfinite(value)


def finite_or_none(value: Any) -> float | None:
    """``value`` as a float when it is a finite number, else None (not computed, NaN, infinite, not a number).

    The one "finite or None" of the package: records and rows keep None where
    an index could not be computed (JSON has no NaN).
    """
    return float(value) if is_finite_number(value) else None


def number(name: str, value: Any, *, finite: bool = True, parse: bool = True, null_ok: bool = False,
           error: type = ConfigError, sep: str = "=") -> float | None:
    """``value`` as a float: a number (``parse``: or what ``float()`` reads, e.g. ``"0.5"``), finite by default.

    ``null_ok``: ``None`` passes through.  A bool is never a number.
    """
    if value is None and null_ok:
        return None
    if _is_bool(value) or not (parse or is_number(value)):
        refuse(name, value, "a number", error=error, sep=sep)
    try:
        v = float(value)
    except (TypeError, ValueError):
        refuse(name, value, "a number", error=error, sep=sep)
    if finite and not math.isfinite(v):
        refuse(name, value, "a finite number", error=error, sep=sep)
    return v


def positive(name: str, value: Any, *, zero_ok: bool = False, expected: str | None = None, parse: bool = True,
             error: type = ConfigError, sep: str = "=") -> float:
    """``value`` as a finite float > 0 (``zero_ok``: >= 0); every refusal says ``expected``."""
    what = expected or ("a non-negative number" if zero_ok else "a positive number")
    if _is_bool(value) or not (parse or is_number(value)):
        refuse(name, value, what, error=error, sep=sep)
    try:
        v = float(value)
    except (TypeError, ValueError):
        refuse(name, value, what, error=error, sep=sep)
    if not (math.isfinite(v) and (v >= 0.0 if zero_ok else v > 0.0)):
        refuse(name, value, what, error=error, sep=sep)
    return v


#: physical sample times (s): a 10 kHz logger to one sample in 10 s.  Every sample time logtool
#: takes (an option, a model file, a sidecar, a seed plant's) is held to these by :func:`sample_time`.
TS_RANGE_S = (1e-4, 10.0)


def sample_time(value: Any, name: str = "sample time ts_s", *, error: type = ConfigError, sep: str = "=",
                parse: bool = True) -> float:
    """A sample time: a finite number of seconds in :data:`TS_RANGE_S` (the one check of the package).

    ``parse``: a string ``float()`` reads passes too (options); a file's field is a number.
    """
    lo, hi = TS_RANGE_S
    what = f"a sample time of {lo:g}..{hi:g} s"
    ts = positive(name, value, expected=what, parse=parse, error=error, sep=sep)
    if not lo <= ts <= hi:
        refuse(name, value, what, error=error, sep=sep)
    return ts


def integer(name: str, value: Any, low: int, high: int | None = None, *, integral_float: bool = False,
            expected: str | None = None, expected_range: str | None = None,
            error: type = ConfigError, sep: str = "=") -> int:
    """``value`` as an int in ``low..high`` (``high`` None: no upper bound).

    ``integral_float``: a float with an integer value (``3.0``, as JSON may hold it)
    passes.  ``expected``: what a non-integer is told (default ``an integer >= low``
    or ``an integer between low and high``); ``expected_range``: what an integer
    out of range is told (default the same).
    """
    default = f"an integer >= {low}" if high is None else f"an integer between {low} and {high}"
    what = expected or default
    ok_type = is_integer(value)
    if not ok_type and integral_float and is_number(value):
        v = float(value)
        ok_type = math.isfinite(v) and v == int(v)
    if not ok_type:
        refuse(name, value, what, error=error, sep=sep)
    v = int(value)
    if v < low or (high is not None and v > high):
        refuse(name, value, expected_range or what, error=error, sep=sep)
    return v
