"""What the ``logtool evaluate`` batch is made of: its settings, its records, their table.

:class:`Settings` (what every run of a batch shares), :data:`RECORD_KEYS`
(the columns of a record, the results file's and the CSV's),
:func:`check_results_doc` (the results file's rules) and :func:`table_rows`
(the seed's Table 4.3 layout).  Running the batch and writing its files is
:mod:`logtool.workflows.evaluate`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..control import registry
from .scenarios import ReplayConfig

RESULTS_SCHEMA = ("logtool.results", 1)
RECORD_KEYS = ("source", "log", "model", "controller", "load_kg", "scenario", "signal", "release_t_s",
               "reference_m", "max_error_m", "steady_state_error_m", "compensation_time_s", "overshoot_pct",
               "iae", "ise", "itae", "control_effort", "step_time_us", "stable", "diverged_at_s", "note", "load_mode", "plant_switched",
               "horizons", "p", "c", "n_model", "seed_horizon_replaced", "excitation_m", "k_gain",
               "model_verdict",
               "plant", "ts_s", "kp", "ki", "kd", "gains",
               "closed_loop_spectral_radius", "unstable_reason", "unstable_at_s", "load_step_m", "load_direction",
               "noise_m", "max_error_noise_free_m", "steady_state_error_noise_free_m",
               "compensation_time_noise_free_s", "overshoot_noise_free_pct", "window_end_s")


@dataclass(frozen=True)
class Settings:
    controllers: tuple
    scenario: str
    loads: tuple
    params: dict
    rcfg: ReplayConfig
    controller_label: str | None = None
    load_label: float | None = None
    load_channel: str | None = None
    #: replay a model whose verdict is ``rejected`` all the same
    force: bool = False
    #: the boot of flight logs that hold several
    boot: int | None = None
    #: named seed plants replayed beside the model files (logtool.replay.plants)
    plants: tuple = ()
    #: their sample time (None: the seed's 0.01 s)
    plant_ts_s: float | None = None


#: record fields that are numbers (or null: not computed) when present
_RECORD_NUMBERS = ("load_kg", "release_t_s", "reference_m", "max_error_m", "steady_state_error_m",
                   "compensation_time_s", "overshoot_pct", "iae", "ise", "itae", "control_effort")


def check_results_doc(doc: dict) -> None:
    """Refuse a results document whose required parts are missing or mistyped (:class:`SchemaError`).

    ``records``, ``flights`` and ``traces`` are lists of objects (not both
    ``flights`` and ``records`` empty: a results file is about at least one
    log, or replays of the seed plants, ``evaluate --plant``); each record has
    string ``source`` (``flight`` or ``replay``), ``scenario`` and
    ``controller``, and its numeric fields are numbers or null; each flight
    names its ``log``; ``inputs`` is a list of objects with a ``path``,
    ``config`` an object, ``skipped`` a list.  Other keys are left alone.
    """
    from ..errors import SchemaError

    for key in ("records", "flights", "traces", "inputs"):
        value = doc.get(key, [])
        if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
            raise SchemaError(f"{key!r} is not a list of objects, expected the results of logtool evaluate")
    if "records" not in doc or "flights" not in doc:
        raise SchemaError("no 'records' and 'flights': not the results of logtool evaluate")
    if not doc["flights"] and not doc["records"]:
        raise SchemaError("results file has no flights and no replays (its 'flights' and 'records' lists are "
                          "empty); expected the results of logtool evaluate")
    for i, r in enumerate(doc["records"]):
        for key in ("source", "scenario", "controller"):
            if not isinstance(r.get(key), str):
                raise SchemaError(f"records[{i}].{key} = {r.get(key)!r}: expected a string")
        if r["source"] not in ("flight", "replay"):
            raise SchemaError(f"records[{i}].source = {r['source']!r}: expected 'flight' or 'replay'")
        for key in _RECORD_NUMBERS:
            v = r.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise SchemaError(f"records[{i}].{key} = {v!r}: expected a number or null")
    for i, f in enumerate(doc["flights"]):
        if not isinstance(f.get("log"), str) or not f["log"]:
            raise SchemaError(f"flights[{i}].log = {f.get('log')!r}: expected the path of the flight's log")
    for i, item in enumerate(doc.get("inputs", [])):
        if not isinstance(item.get("path"), str):
            raise SchemaError(f"inputs[{i}].path = {item.get('path')!r}: expected a file path")
    if not isinstance(doc.get("config", {}), dict):
        raise SchemaError(f"config = {doc.get('config')!r}: expected an object")
    if not isinstance(doc.get("skipped", []), list):
        raise SchemaError(f"skipped = {doc.get('skipped')!r}: expected a list")


def table_rows(records: Sequence[dict]) -> list[dict]:
    """Table 4.3 layout: mean E_M, E_SS, T_C, O_V per (source, plant, scenario, controller, load).

    Flight records are grouped per signal (``flight (measured)``, ``flight (filtered)``); replays
    per plant (``identified`` model files, or a seed plant).  The means are over the *stable*
    runs only (``n``); ``unstable`` counts the others, which are listed apart, never averaged.
    """
    order = {n: i for i, n in enumerate(registry.names())}
    groups: dict = {}
    for r in records:
        src = r["source"] if r["source"] == "replay" else f"flight ({r.get('signal')})"
        plant = r.get("plant") or ("identified" if r["source"] == "replay" else None)
        key = (src, r["scenario"], r["controller"], r.get("load_kg"), plant)
        groups.setdefault(key, []).append(r)
    rows = []
    rank = {"flight (measured)": 0, "flight (filtered)": 1, "replay": 2}
    for key in sorted(groups, key=lambda k: (rank.get(k[0], 3), str(k[4]), k[1], order.get(k[2], 99), k[2],
                                             -1 if k[3] is None else k[3])):
        recs = groups[key]
        stable = [r for r in recs if r.get("stable", True)]
        row = {"source": key[0], "plant": key[4], "scenario": key[1], "controller": key[2], "load_kg": key[3],
               "n": len(stable), "unstable": len(recs) - len(stable)}
        for m in ("max_error_m", "steady_state_error_m", "compensation_time_s", "overshoot_pct", "step_time_us"):
            vals = [r[m] for r in stable if isinstance(r.get(m), (int, float)) and math.isfinite(r[m])]
            row[m] = sum(vals) / len(vals) if vals else None
        rows.append(row)
    return rows
