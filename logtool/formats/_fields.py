"""Required keys and typed values of the file formats, each refusal naming the field."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .._jsonio import input_file
from ..errors import LogFormatError, LogtoolError, SchemaError, about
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
    """The document's schema version: ``version`` or one of ``migrates`` (an integer: not ``true``,
    not ``1.0``); anything else refused."""
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        got = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise SchemaError(f"schema is {got!r}, expected {schema!r}")
    v = doc.get("schema_version")
    if type(v) is int and (v == version or v in migrates):
        return v
    known = " or ".join(str(x) for x in (*migrates, version))
    raise SchemaError(f"{schema} schema version {v!r}, this logtool reads version {known}")


def body(doc: dict) -> dict:
    """The document without its ``schema`` / ``schema_version`` header."""
    return {k: v for k, v in doc.items() if k not in ("schema", "schema_version")}


# ---------------------------------------------------------------------- bounds before parsing
#: the largest file any reader parses (bytes); a larger one is refused by its size, unread
MAX_FILE_BYTES = 64 * 1024 * 1024
#: the deepest nesting of arrays and objects (the formats need fewer than 8 levels)
MAX_DEPTH = 64
#: the most values in one array (or members in one object): a time series of a long flight fits
MAX_ITEMS = 2_000_000
#: the most digits of an integer literal (a microsecond time stamp has 16)
MAX_INT_DIGITS = 30

_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"')
_NOT_STRUCTURE = bytes(c for c in range(256) if c not in b"[]{},")


def int_literal(s: str) -> int:
    """An integer literal of at most :data:`MAX_INT_DIGITS` digits (json's ``parse_int``)."""
    digits = len(s.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise SchemaError(f"an integer of {digits} digits; at most {MAX_INT_DIGITS} are read")
    return int(s)


def _constant(s: str) -> float:
    # NaN and infinities are read (as Python's json does) and refused where a finite number is needed
    return float(s)


def check_structure(raw: bytes) -> None:
    """Refuse JSON text nested deeper than :data:`MAX_DEPTH` or with an array (object) of more than
    :data:`MAX_ITEMS` values, before parsing it: a scan of its brackets and commas outside strings."""
    skel = np.frombuffer(_STRING.sub(b"", raw).translate(None, _NOT_STRUCTURE), np.uint8)
    commas = skel == ord(",")
    if int(np.count_nonzero(commas)) == skel.size:  # no container at all (a bare value)
        return
    opens = (skel == ord("[")) | (skel == ord("{"))
    depth = np.cumsum(opens.astype(np.int32) - (~commas & ~opens), dtype=np.int32)
    deepest = int(depth.max())
    if deepest > MAX_DEPTH:
        raise SchemaError(f"nested too deeply (arrays and objects nested {deepest} deep; at most {MAX_DEPTH} "
                          "levels are read)")
    n_commas = int(np.count_nonzero(commas))
    if n_commas < MAX_ITEMS:
        return
    brackets = np.flatnonzero(~commas)
    run = int(np.diff(brackets).max()) if brackets.size > 1 else 1  # commas between two brackets, plus one
    most = run
    if run <= MAX_ITEMS:
        # each comma belongs to the last container opened at its depth: count them per container
        n = skel.size + 1
        at_open, at_comma = np.flatnonzero(opens), np.flatnonzero(commas)
        keys = np.sort(depth[at_open].astype(np.int64) * n + at_open)
        owner = np.searchsorted(keys, depth[at_comma].astype(np.int64) * n + at_comma, side="right") - 1
        most = int(np.bincount(owner[owner >= 0]).max()) + 1
    if most > MAX_ITEMS:
        raise SchemaError(f"an array of {most:,} values; at most {MAX_ITEMS:,} are read")


def load_bounded(path, expected: str) -> Any:
    """The JSON value of the file ``path``, its size, nesting, array lengths and integer digits bounded
    before (or while) parsing; every refusal a :class:`SchemaError` (or :class:`LogFormatError`:
    unreadable) naming the file and ``expected`` (what it should have been)."""
    path = input_file(path, expected)
    try:
        size = os.stat(path).st_size
        if size > MAX_FILE_BYTES:
            raise SchemaError(f"{path}: {size:,} bytes, larger than the {MAX_FILE_BYTES:,} bytes logtool "
                              f"reads; expected {expected}")
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        check_structure(raw)
        return json.loads(raw.decode("utf-8"), parse_int=int_literal, parse_constant=_constant)
    except SchemaError as exc:
        raise SchemaError(f"{path}: {exc}; expected {expected}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SchemaError(f"{path}: not a JSON file ({exc}); expected {expected}") from None
    except RecursionError:  # a nesting the scan did not see (it never should): still one line
        raise SchemaError(f"{path}: nested too deep; expected {expected}") from None


def read_bounded(path, schema: str, version) -> dict:
    """The document of the JSON file ``path`` (:func:`load_bounded`) of ``schema`` at ``version`` (an int or
    a tuple of them: the versions the caller reads), else a :class:`SchemaError` naming the file."""
    versions = (version,) if isinstance(version, int) else tuple(version)
    doc = load_bounded(path, f"a {schema} JSON file")
    try:
        check_version(doc, schema, versions[-1], versions[:-1])
    except SchemaError as exc:
        raise SchemaError(f"{input_file(path, schema)}: {exc}") from None
    return doc


def read_document(path, schema: str, versions, from_document: Callable[[dict], Any]):
    """``from_document`` of the JSON file ``path`` of ``schema`` at one of ``versions``, bounded before
    parsing (:func:`load_bounded`); every refusal names the file (and the field, as ``from_document`` does)."""
    return document_of(path, read_bounded(path, schema, versions), from_document)


def document_of(path, doc: dict, from_document: Callable[[dict], Any]):
    """``from_document(doc)`` for ``doc`` already read from ``path``, a refusal naming the file."""
    try:
        return from_document(doc)
    except LogtoolError as exc:
        raise type(exc)(about(path, exc)) from None
