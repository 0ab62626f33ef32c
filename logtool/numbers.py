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


def sample_time(value: Any, name: str = "sample time ts_s", *, error: type = ConfigError, sep: str = "=") -> float:
    """A sample time: a finite number of seconds > 0."""
    return positive(name, value, expected="a positive number of seconds", error=error, sep=sep)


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
