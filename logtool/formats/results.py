"""The results file ``logtool evaluate`` writes: schema ``logtool.results``, version 1.

:class:`ResultsFile` holds its parts: ``records`` (one per flight score or
replay, the columns :data:`RECORD_KEYS`, also the CSV's), ``flights``,
``traces``, ``inputs``, ``config``, ``skipped`` and ``failed``; other keys
(``logtool_version``, ``command``) are carried as written.  Fields and
units: docs/formats.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .._jsonio import to_jsonable, write_json
from ..errors import SchemaError
from ._fields import read_document, body, check_version, obj, text

SCHEMA = "logtool.results"
VERSION = 1
MIGRATES_FROM: tuple = ()

#: the columns of a record, in the results file and its CSV
RECORD_KEYS = ("source", "log", "model", "controller", "load_kg", "scenario", "signal", "release_t_s",
               "reference_m", "max_error_m", "steady_state_error_m", "compensation_time_s", "overshoot_pct",
               "iae", "ise", "itae", "control_effort", "step_time_us", "stable", "diverged_at_s", "note",
               "load_mode", "plant_switched",
               "horizons", "p", "c", "n_model", "seed_horizon_replaced", "excitation_m", "k_gain",
               "model_verdict",
               "plant", "ts_s", "kp", "ki", "kd", "gains",
               "closed_loop_spectral_radius", "unstable_reason", "unstable_at_s", "load_step_m", "load_direction",
               "noise_m", "max_error_noise_free_m", "steady_state_error_noise_free_m",
               "compensation_time_noise_free_s", "overshoot_noise_free_pct", "window_end_s")
#: record fields that are numbers (or null: not computed) when present
RECORD_NUMBERS = ("load_kg", "release_t_s", "reference_m", "max_error_m", "steady_state_error_m",
                  "compensation_time_s", "overshoot_pct", "iae", "ise", "itae", "control_effort")
_PARTS = ("inputs", "config", "records", "flights", "traces", "skipped", "failed")


def _check_record(i: int, r: dict) -> dict:
    for key in ("source", "scenario", "controller"):
        if key not in r:
            raise SchemaError(f"records[{i}] has no {key!r}; expected source, scenario and controller")
        text(f"records[{i}].{key}", r[key])
    if r["source"] not in ("flight", "replay"):
        raise SchemaError(f"records[{i}].source = {r['source']!r}: expected 'flight' or 'replay'")
    for key in RECORD_NUMBERS:
        v = r.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise SchemaError(f"records[{i}].{key} = {v!r}: expected a number or null")
    return r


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
            if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
                raise SchemaError(f"{key!r} is not a list of objects, expected the results of logtool evaluate")
        if not d["flights"] and not d["records"]:
            raise SchemaError("results file has no flights and no replays (its 'flights' and 'records' lists are "
                              "empty); expected the results of logtool evaluate")
        for i, r in enumerate(d["records"]):
            _check_record(i, r)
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
        return cls(tuple(d["records"]), tuple(d["flights"]), tuple(d.get("traces", [])), tuple(d.get("inputs", [])),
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


__all__ = ["SCHEMA", "VERSION", "RECORD_KEYS", "RECORD_NUMBERS", "ResultsFile", "results_file_from_document",
           "read_results_file", "write_results_file"]
