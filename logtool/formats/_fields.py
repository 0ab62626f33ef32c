"""Required keys and typed values of the file formats, each refusal naming the field."""

from __future__ import annotations

from typing import Any, Callable

from .._jsonio import read_json
from ..errors import LogtoolError, SchemaError, about
from ..numbers import integer as _integer
from ..numbers import is_integer, is_number, number


# the number checks are logtool.numbers', bound here to the files' error class and field style
is_int, is_num = is_integer, is_number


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
    return number(where, v, parse=False, null_ok=null_ok, error=SchemaError, sep=" = ")


def integer(where: str, v, low: int, high: int) -> int:
    return _integer(where, v, low, high, expected=f"an integer {low}..{high}", expected_range=f"{low}..{high}",
                    error=SchemaError, sep=" = ")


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


def read_document(path, schema: str, versions, from_document: Callable[[dict], Any]):
    """``from_document`` of the JSON file ``path`` of ``schema`` at one of ``versions``; every
    refusal names the file (and the field, as ``from_document`` does)."""
    return document_of(path, read_json(path, schema, versions), from_document)


def document_of(path, doc: dict, from_document: Callable[[dict], Any]):
    """``from_document(doc)`` for ``doc`` already read from ``path``, a refusal naming the file."""
    try:
        return from_document(doc)
    except LogtoolError as exc:
        raise type(exc)(about(path, exc)) from None
