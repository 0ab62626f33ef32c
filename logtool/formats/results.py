"""The results file ``logtool evaluate`` writes: schema ``logtool.results``, version 1.

:class:`ResultsFile` holds its parts: ``records`` (one per flight score or
replay, each a :class:`ReplayRecord`, whose keys :data:`RECORD_KEYS` are
also the CSV's columns), ``flights``,
``traces``, ``inputs``, ``config``, ``skipped`` and ``failed``; other keys
(``logtool_version``, ``command``) are carried as written.  Fields and
units: docs/formats.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from .._jsonio import to_jsonable, write_json
from ..errors import SchemaError
from ._fields import read_document, body, check_version, obj
from ._sections import BOOL, INTEGER, NUMBER_OR_NULL, TEXT, Section, choice, keyed, opt, req
from .model import VERDICTS

SCHEMA = "logtool.results"
VERSION = 1
MIGRATES_FROM: tuple = ()
#: where a record comes from: a flight's score or a replay
SOURCES = ("flight", "replay")

_N = NUMBER_OR_NULL


@dataclass(frozen=True, kw_only=True)
class ReplayRecord(Section):
    """One record of a results file: a replay (``source`` ``replay``) or a flight's score (``flight``).

    The one source of the record's keys (:data:`RECORD_KEYS`, the results
    file's and its CSV's columns, in this order); every field typed (a number
    is finite or null: not computed).  :func:`logtool.replay.run.replay` and
    :func:`logtool.replay.flight.score_flight` return these.  Read access by
    key (``record["max_error_m"]``, ``record.get("note")``) is the JSON key's
    value, for tables that go over columns by name.
    """

    KEYS_OF: ClassVar[str] = "source, scenario and controller"
    WRITE_NULLS: ClassVar[bool] = True

    source: str = req(choice(SOURCES))
    log: str | None = opt(TEXT)
    model: str | None = opt(TEXT)
    controller: str = req(TEXT)
    load_kg: float | None = opt(_N)
    scenario: str = req(TEXT)
    #: measured, filtered or simulated
    signal: str | None = opt(TEXT)
    release_t_s: float | None = opt(_N)
    reference_m: float | None = opt(_N)
    max_error_m: float | None = opt(_N)
    steady_state_error_m: float | None = opt(_N)
    compensation_time_s: float | None = opt(_N)
    overshoot_pct: float | None = opt(_N)
    iae: float | None = opt(_N)
    ise: float | None = opt(_N)
    itae: float | None = opt(_N)
    control_effort: float | None = opt(_N)
    step_time_us: float | None = opt(_N)
    stable: bool | None = opt(BOOL)
    diverged_at_s: float | None = opt(_N)
    note: str | None = opt(TEXT)
    load_mode: str | None = opt(TEXT)
    plant_switched: bool | None = opt(BOOL)
    horizons: str | None = opt(TEXT)
    p: int | None = opt(INTEGER)
    c: int | None = opt(INTEGER)
    n_model: int | None = opt(INTEGER)
    #: the seed's prediction horizon was meaningless on this model and the tuning rule's was used
    seed_horizon_replaced: bool | None = opt(BOOL)
    #: ADMC's Figure 3.4 perturbation (m, standard deviation)
    excitation_m: float | None = opt(_N)
    #: ADMC's a1 -> k slope (eq. 4.1)
    k_gain: float | None = opt(_N)
    model_verdict: str | None = opt(choice(VERDICTS))
    plant: str | None = opt(TEXT)
    ts_s: float | None = opt(_N)
    kp: float | None = opt(_N)
    ki: float | None = opt(_N)
    kd: float | None = opt(_N)
    gains: str | None = opt(TEXT)
    closed_loop_spectral_radius: float | None = opt(_N)
    unstable_reason: str | None = opt(TEXT)
    unstable_at_s: float | None = opt(_N)
    load_step_m: float | None = opt(_N)
    load_direction: str | None = opt(TEXT)
    noise_m: float | None = opt(_N)
    max_error_noise_free_m: float | None = opt(_N)
    steady_state_error_noise_free_m: float | None = opt(_N)
    compensation_time_noise_free_s: float | None = opt(_N)
    overshoot_noise_free_pct: float | None = opt(_N)
    window_end_s: float | None = opt(_N)

    @classmethod
    def make(cls, **values) -> "ReplayRecord":
        """A record of ``values`` (numpy scalars, NaN and infinities as the file holds them: null), checked."""
        return cls.from_dict(to_jsonable(values), "record")

    def with_labels(self, **labels) -> "ReplayRecord":
        """The record with keys it does not declare added (kept as written, e.g. ``reproduce``'s ``baseline``)."""
        return dataclasses.replace(self, extra={**self.extra, **to_jsonable(labels)})

    def __getitem__(self, key: str):
        if key in _FIELD_OF:
            return getattr(self, _FIELD_OF[key])
        return self.extra[key]

    def get(self, key: str, default=None):
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key: str) -> bool:
        return key in _FIELD_OF or key in self.extra

    def keys(self) -> list:
        return [*RECORD_KEYS, *self.extra]

    def values(self) -> list:
        return [self[k] for k in self.keys()]

    def items(self) -> list:
        return [(k, self[k]) for k in self.keys()]


_FIELD_OF = {key: f.name for key, f, *_ in keyed(ReplayRecord)}
#: the columns of a record, in the results file and its CSV (:class:`ReplayRecord`'s keys)
RECORD_KEYS = tuple(_FIELD_OF)
#: record fields that are numbers (or null: not computed)
RECORD_NUMBERS = tuple(key for key, _, kind, *_ in keyed(ReplayRecord) if kind is NUMBER_OR_NULL)
_PARTS = ("inputs", "config", "records", "flights", "traces", "skipped", "failed")


def _records(d: dict) -> tuple:
    out = []
    for i, r in enumerate(d["records"]):
        out.append(r if isinstance(r, ReplayRecord) else ReplayRecord.from_dict(r, f"records[{i}]"))
    return tuple(out)


@dataclass(frozen=True)
class ResultsFile:
    """A results file's content; see the module docstring and docs/formats.md."""

    records: tuple
    flights: tuple
    traces: tuple = ()
    inputs: tuple = ()
    config: dict = field(default_factory=dict)
    skipped: tuple = ()
    failed: tuple = ()
    sections: dict = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        d = {k: list(getattr(self, k)) if k != "config" else dict(self.config) for k in _PARTS}
        d["records"] = [r.to_dict() for r in self.records]
        return to_jsonable({**self.sections, **d})

    @classmethod
    def from_dict(cls, d: dict) -> "ResultsFile":
        """Refuse a document whose required parts are missing or mistyped (:class:`SchemaError` naming them).

        Required: ``records`` and ``flights`` (not both empty: a results file
        is about at least one log, or replays of the seed plants); each
        record's ``source`` (``flight`` or ``replay``), ``scenario`` and
        ``controller``; each flight's ``log``; each input's ``path``.
        """
        obj("results file", d, "a JSON object")
        d = body(d)
        for key in ("records", "flights"):
            if key not in d:
                raise SchemaError(f"results file has no {key!r}; expected the results of logtool evaluate")
        for key in ("records", "flights", "traces", "inputs"):
            value = d.get(key, [])
            if not isinstance(value, list) or not all(isinstance(x, (dict, ReplayRecord)) for x in value):
                raise SchemaError(f"{key!r} is not a list of objects, expected the results of logtool evaluate")
        if not d["flights"] and not d["records"]:
            raise SchemaError("results file has no flights and no replays (its 'flights' and 'records' lists are "
                              "empty); expected the results of logtool evaluate")
        for i, f in enumerate(d["flights"]):
            if not isinstance(f.get("log"), str) or not f["log"]:
                raise SchemaError(f"flights[{i}].log = {f.get('log')!r}: expected the path of the flight's log")
        for i, item in enumerate(d.get("inputs", [])):
            if not isinstance(item.get("path"), str):
                raise SchemaError(f"inputs[{i}].path = {item.get('path')!r}: expected a file path")
        obj("config", d.get("config", {}), "an object")
        for key in ("skipped", "failed"):
            if not isinstance(d.get(key, []), list):
                raise SchemaError(f"{key} = {d.get(key)!r}: expected a list")
        rest = {k: v for k, v in d.items() if k not in _PARTS}
        return cls(_records(d), tuple(d["flights"]), tuple(d.get("traces", [])), tuple(d.get("inputs", [])),
                   dict(d.get("config", {})), tuple(d.get("skipped", [])), tuple(d.get("failed", [])), rest)


def results_file_from_document(doc: dict) -> ResultsFile:
    check_version(doc, SCHEMA, VERSION, MIGRATES_FROM)
    return ResultsFile.from_dict(doc)


def read_results_file(path: str | Path) -> ResultsFile:
    """Read a results file (version 1); every refusal names the file and the field."""
    return read_document(path, SCHEMA, VERSION, results_file_from_document)


def write_results_file(results: ResultsFile, path: str | Path) -> Path:
    """Write ``results`` atomically."""
    return write_json(path, results.to_dict(), SCHEMA, VERSION)


__all__ = ["SCHEMA", "VERSION", "SOURCES", "ReplayRecord", "RECORD_KEYS", "RECORD_NUMBERS", "ResultsFile", "results_file_from_document",
           "read_results_file", "write_results_file"]
