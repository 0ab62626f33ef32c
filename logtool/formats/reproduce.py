"""The file ``logtool reproduce --out`` writes, ``reproduce.json``: schema ``logtool.reproduce``, version 1.

:class:`ReproduceFile` holds the seed's claims beside logtool's values
(``rows``, each a :class:`ClaimRowSection`: claim, section, seed_value,
logtool_value, status, why), the replay records behind the ordering rows
(``records``, :class:`~logtool.formats.results.ReplayRecord`, with their
``baseline`` label) and the Figure 4.2 traces (``figure_4_2``,
:class:`Figure42`).  :mod:`logtool.replay.reproduce` makes it; the report
reads it back (:func:`read_reproduce_file`).  Fields: docs/formats.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from .._jsonio import to_jsonable, write_json
from ._fields import body, check_version, read_document
from ._sections import NUMBER, NUMBER_OR_NULL, TEXT, Section, choice, list_of, opt, pair, req, section
from .results import ReplayRecord

SCHEMA = "logtool.reproduce"
VERSION = 1
MIGRATES_FROM: tuple = ()
#: a claim's status
STATUSES = ("reproduced", "partly", "not reproduced", "not comparable")


@dataclass(frozen=True)
class ClaimRowSection(Section):
    """One claim of the seed beside logtool's value, with a status and the reason in numbers."""

    KEYS_OF: ClassVar[str] = "claim, section, seed_value, logtool_value, status and why"

    claim: str = req(TEXT)
    section: str = req(TEXT)
    seed_value: str = req(TEXT)
    logtool_value: str = req(TEXT)
    status: str = req(choice(STATUSES))
    why: str = req(TEXT)


@dataclass(frozen=True)
class Panel(Section):
    """One panel of Figure 4.2: the supervisor's ``k`` and the RLS ``a1_hat`` at ``t_s``, the true a1."""

    KEYS_OF: ClassVar[str] = "label, t_s, k and a1_hat"

    label: str = req(TEXT)
    t_s: tuple = req(list_of(NUMBER))
    k: tuple = req(list_of(NUMBER_OR_NULL))
    a1_hat: tuple = req(list_of(NUMBER_OR_NULL))
    a1_true: tuple | None = opt(pair("[before, after]: two finite numbers"))


@dataclass(frozen=True)
class Figure42(Section):
    """ADMC's ``k(t)`` and RLS ``a1(t)`` across the seed plant's parameter change."""

    change_t_s: float | None = opt(NUMBER_OR_NULL)
    panels: tuple = opt(list_of(section(Panel)), ())
    title: str | None = opt(TEXT)
    caption: str | None = opt(TEXT)


@dataclass(frozen=True)
class ReproduceFile(Section):
    """A ``reproduce.json``'s content; see the module docstring."""

    TOP: ClassVar[bool] = True
    KEYS_OF: ClassVar[str] = "the output of logtool reproduce --out"

    rows: tuple = req(list_of(section(ClaimRowSection)))
    records: tuple = opt(list_of(section(ReplayRecord)), ())
    figure_4_2: Figure42 | None = opt(section(Figure42))

    @classmethod
    def of(cls, rows, records, figure_4_2: dict | None) -> "ReproduceFile":
        """The file of rows (objects with ``to_dict``), records (:class:`ReplayRecord`) and the figure's dict."""
        doc = {"rows": [r.to_dict() for r in rows], "records": [r.to_dict() for r in records],
               "figure_4_2": figure_4_2}
        return cls.from_dict(to_jsonable(doc), "reproduce.json")

    def to_dict(self) -> dict:
        return to_jsonable(super().to_dict())


def reproduce_file_from_document(doc: dict) -> ReproduceFile:
    check_version(doc, SCHEMA, VERSION, MIGRATES_FROM)
    return ReproduceFile.from_dict(body(doc), "reproduce.json")


def read_reproduce_file(path: str | Path) -> ReproduceFile:
    """Read a ``reproduce.json`` (version 1); every refusal names the file and the field."""
    return read_document(path, SCHEMA, VERSION, reproduce_file_from_document)


def write_reproduce_file(reproduction: ReproduceFile, path: str | Path) -> Path:
    """Write ``reproduction`` atomically."""
    return write_json(path, reproduction.to_dict(), SCHEMA, VERSION)


__all__ = ["SCHEMA", "VERSION", "STATUSES", "ClaimRowSection", "Panel", "Figure42", "ReproduceFile",
           "reproduce_file_from_document", "read_reproduce_file", "write_reproduce_file"]
