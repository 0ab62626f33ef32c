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
from ._sections import (BOOL, INTEGER, MAX_MEASURE, MEASURE_OR_NULL, OBJECT, TEXT, Section, choice, keyed,
                        list_of, opt, req, section)
from .model import VERDICTS

SCHEMA = "logtool.results"
VERSION = 1
MIGRATES_FROM: tuple = ()
#: where a record comes from: a flight's score or a replay
SOURCES = ("flight", "replay")

_N = MEASURE_OR_NULL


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
        """A record of ``values`` (numpy scalars, NaN, infinities and numbers beyond +-:data:`MAX_MEASURE`, a
        diverged replay's, as the file holds them: null), checked."""
        values = to_jsonable(values)
        big = {k for k, v in values.items() if type(v) is float and abs(v) > MAX_MEASURE}
        return cls.from_dict({k: None if k in big else v for k, v in values.items()}, "record")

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
RECORD_NUMBERS = tuple(key for key, _, kind, *_ in keyed(ReplayRecord) if kind is _N)
_PARTS = ("inputs", "config", "records", "flights", "traces", "skipped", "failed", "assumptions")
_SERIES = list_of(_N)


@dataclass(frozen=True)
class ReleaseEvent(Section):
    """A load release found in a flight's log: when (``t_s``), from what, the PWM either side, the altitude."""

    t_s: float | None = opt(_N)
    source: str | None = opt(TEXT)
    pwm_before: float | None = opt(_N)
    pwm_after: float | None = opt(_N)
    altitude_m: float | None = opt(_N)


def _a_path(where: str, v: str) -> None:
    if not v:
        raise SchemaError(f"{where} = {v!r}: expected the path of the flight's log")


@dataclass(frozen=True)
class FlightEntry(Section):
    """One flight log scored (``flights``): its path and hash, firmware, duration, labels and releases."""

    KEYS_OF: ClassVar[str] = "the flight's log"

    log: str = req(TEXT, check=_a_path)
    sha256: str | None = opt(TEXT)
    firmware: str | None = opt(TEXT)
    duration_s: float | None = opt(_N)
    controller: str | None = opt(TEXT)
    load_kg: float | None = opt(_N)
    release_events: tuple = opt(list_of(section(ReleaseEvent)), ())


@dataclass(frozen=True)
class Trace(Section):
    """One replay's signals, decimated for the report's figures (``traces``): a number or null per sample."""

    log: str | None = opt(TEXT)
    controller: str | None = opt(TEXT)
    scenario: str | None = opt(TEXT)
    load_kg: float | None = opt(_N)
    plant: str | None = opt(TEXT)
    t_s: tuple | None = opt(_SERIES)
    reference_m: tuple | None = opt(_SERIES)
    output_m: tuple | None = opt(_SERIES)
    command_m: tuple | None = opt(_SERIES)
    k: tuple | None = opt(_SERIES)
    a1_hat: tuple | None = opt(_SERIES)


@dataclass(frozen=True)
class InputEntry(Section):
    """One input of the evaluation (``inputs``): its ``path`` (a plant's name), ``sha256`` and ``kind``."""

    KEYS_OF: ClassVar[str] = "a file path"

    path: str = req(TEXT)
    sha256: str | None = opt(TEXT)
    kind: str | None = opt(TEXT)


#: each part of the file but ``records``: its kind (lists of sections, of strings; the configuration)
_PART_KINDS = {"flights": list_of(section(FlightEntry)), "traces": list_of(section(Trace)),
               "inputs": list_of(section(InputEntry)), "config": OBJECT, "skipped": list_of(TEXT),
               "failed": list_of(TEXT), "assumptions": list_of(TEXT)}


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
    assumptions: tuple | None = None  #: None: the file has none (an older evaluate's)
    sections: dict = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        d = {}
        for k in _PARTS:
            v = getattr(self, k)
            if k == "config":
                d[k] = dict(v)
            elif v is None:
                continue
            else:
                d[k] = [x.to_dict() if isinstance(x, Section) else x for x in v]
        return to_jsonable({**self.sections, **d})

    @classmethod
    def of(cls, doc: dict) -> "ResultsFile":
        """The file of the document ``logtool evaluate`` made (numpy values, NaN as null), checked."""
        return cls.from_dict(to_jsonable(doc))

    @classmethod
    def from_dict(cls, d: dict) -> "ResultsFile":
        """Refuse a document whose parts are missing or mistyped (:class:`SchemaError` naming the field).

        Required: ``records`` and ``flights`` (not both empty: a results file
        is about at least one log, or replays of the seed plants); each
        record's ``source`` (``flight`` or ``replay``), ``scenario`` and
        ``controller``; each flight's ``log``; each input's ``path``.  Every
        part is typed field by field (:class:`FlightEntry`, :class:`Trace`,
        :class:`InputEntry`; ``skipped``, ``failed``, ``assumptions``: lists of strings).
        """
        obj("results file", d, "a JSON object")
        d = body(d)
        for key in ("records", "flights"):
            if key not in d:
                raise SchemaError(f"results file has no {key!r}; expected the results of logtool evaluate")
        value = d["records"]
        if not isinstance(value, list) or not all(isinstance(x, (dict, ReplayRecord)) for x in value):
            raise SchemaError("'records' is not a list of objects, expected the results of logtool evaluate")
        if not d["flights"] and not d["records"]:
            raise SchemaError("results file has no flights and no replays (its 'flights' and 'records' lists are "
                              "empty); expected the results of logtool evaluate")
        parts = {k: kind.read(k, d[k]) for k, kind in _PART_KINDS.items() if k in d}
        rest = {k: v for k, v in d.items() if k not in _PARTS}
        for key, kind in (("logtool_version", TEXT), ("command", list_of(TEXT))):
            if rest.get(key) is not None:
                kind.read(key, rest[key])
        OBJECT.read("results file", rest)  # the keys carried as written: no NaN
        return cls(_records(d), parts["flights"], parts.get("traces", ()), parts.get("inputs", ()),
                   dict(parts.get("config", {})), parts.get("skipped", ()), parts.get("failed", ()),
                   parts.get("assumptions"), rest)


def results_file_from_document(doc: dict) -> ResultsFile:
    check_version(doc, SCHEMA, VERSION, MIGRATES_FROM)
    return ResultsFile.from_dict(doc)


def read_results_file(path: str | Path) -> ResultsFile:
    """Read a results file (version 1); every refusal names the file and the field."""
    return read_document(path, SCHEMA, VERSION, results_file_from_document)


def write_results_file(results: ResultsFile, path: str | Path) -> Path:
    """Write ``results`` atomically."""
    return write_json(path, results.to_dict(), SCHEMA, VERSION)


__all__ = ["SCHEMA", "VERSION", "SOURCES", "ReplayRecord", "ReleaseEvent", "FlightEntry", "Trace", "InputEntry", "RECORD_KEYS", "RECORD_NUMBERS", "ResultsFile", "results_file_from_document",
           "read_results_file", "write_results_file"]
