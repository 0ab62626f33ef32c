"""Required keys and typed values of the file formats, each refusal naming the field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import SchemaError


def is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def obj(where: str, v, expected: str) -> dict:
    """``v`` when it is a JSON object, else a :class:`SchemaError` naming ``where``."""
    if not isinstance(v, dict):
        raise SchemaError(f"{where} = {v!r}: expected {expected}")
    return v


def need(d: dict, key: str, where: str, expected: str) -> Any:
    """``d[key]``, or a :class:`SchemaError` naming the missing key and what ``where`` should hold."""
    if key not in d:
        raise SchemaError(f"{where} has no {key!r}; expected {expected}")
    return d[key]


def finite(where: str, v, *, null_ok: bool = False) -> float | None:
    if v is None and null_ok:
        return None
    if not is_num(v):
        raise SchemaError(f"{where} = {v!r}: expected a number")
    if not math.isfinite(float(v)):
        raise SchemaError(f"{where} = {v!r}: expected a finite number")
    return float(v)


def integer(where: str, v, low: int, high: int) -> int:
    if not is_int(v):
        raise SchemaError(f"{where} = {v!r}: expected an integer {low}..{high}")
    if not low <= v <= high:
        raise SchemaError(f"{where} = {v}: expected {low}..{high}")
    return int(v)


def text(where: str, v, *, null_ok: bool = False) -> str | None:
    if v is None and null_ok:
        return None
    if not isinstance(v, str):
        raise SchemaError(f"{where} = {v!r}: expected a string")
    return v


def check_version(doc: dict, schema: str, version: int, migrates: tuple = ()) -> int:
    """The document's schema version: ``version`` or one of ``migrates``; anything else refused."""
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        got = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise SchemaError(f"schema is {got!r}, expected {schema!r}")
    v = doc.get("schema_version")
    if v == version or v in migrates:
        return v
    known = ", ".join(str(x) for x in (*migrates, version))
    raise SchemaError(f"{schema} schema version {v!r}: this logtool reads version {known}")


def body(doc: dict) -> dict:
    """The document without its ``schema`` / ``schema_version`` header."""
    return {k: v for k, v in doc.items() if k not in ("schema", "schema_version")}
