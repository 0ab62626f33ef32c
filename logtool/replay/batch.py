"""The ``logtool evaluate`` batch: model files are replayed, logs are scored, results written.

Inputs ending in ``.json`` are model files (``logtool identify``) and are
replayed with every requested controller for the scenario (and each
``--load`` when the load is an input step; once, labelled, when the model
file switches the plant at its own release).  Other inputs are flight logs,
scored at each load release (:mod:`logtool.replay.flight`).  Every input is
checked before any run: a missing model file, a model file of another schema
or version, an unknown controller, an invalid parameter or scenario raise
:class:`~logtool.errors.LogtoolError` and nothing is written.  A log without
a release event (or that cannot be read) is skipped with its reason (a
:class:`~logtool.errors.LogtoolWarning`) and the others go on; a replay that
diverges is a record with ``stable = false``.

Results: ``DIR/results.json`` (schema ``logtool.results`` v1) and
``DIR/results.csv`` (the records), both written atomically.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from .. import __version__
from .._jsonio import atomic_path, output_dir, sha256_file, to_jsonable, write_json
from .._parallel import check_jobs, run_jobs
from ..control.config import CONTROLLER_NAMES, check_name, make_config
from ..errors import ConfigError, LogFormatError, LogtoolError, LogtoolWarning, about
from .flight import evaluate_log, sidecar_labels
from .run import load_replay_models, plant_models, replay
from .scenarios import ReplayConfig, check_scenario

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
DEFAULT_LOADS = (0.3, 0.4)


class SkipWarning(LogtoolWarning):
    """An input of the batch was skipped (the reason is the message)."""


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


def parse_controllers(text: str | Sequence[str]) -> tuple:
    items = text.split(",") if isinstance(text, str) else [p for t in text for p in t.split(",")]
    names = tuple(dict.fromkeys(s.strip() for s in items if s.strip()))
    if not names:
        raise ConfigError(f"--controllers {text!r}: expected names from {', '.join(CONTROLLER_NAMES)}")
    for n in names:
        check_name(n)
    return names


def read_config(path: str | os.PathLike | None) -> tuple[dict, ReplayConfig]:
    """``--config`` JSON: ``{"pid": {...}, ..., "replay": {...}}``, validated."""
    if path is None:
        return {}, ReplayConfig()
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"--config {p}: no such file (expected a JSON object of controller parameters)")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"--config {p}: not a JSON file ({exc})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"--config {p}: expected a JSON object, got {type(doc).__name__}")
    params = {}
    for key, value in doc.items():
        if key == "replay":
            continue
        if key not in CONTROLLER_NAMES:
            raise ConfigError(f"--config {p}: unknown section {key!r}: expected 'replay' or one of "
                              f"{', '.join(CONTROLLER_NAMES)}")
        if not isinstance(value, dict):
            raise ConfigError(f"--config {p}: section {key!r} must be an object of parameters")
        make_config(key, **value)  # validates
        params[key] = value
    return params, ReplayConfig.from_dict(doc.get("replay"))


def _is_model(path: Path) -> bool:
    return path.suffix.lower() == ".json"


def model_verdict(path) -> tuple[str | None, list]:
    """The model file's ``verdict`` and ``verdict_reasons`` (None, [] for a file written before verdicts).

    A model of a throttle input (a manual-throttle plant) is refused: the
    replay closes an altitude loop on an altitude-command model.
    """
    from ..sysid.data import is_throttle_input
    from ..sysid.model import load_model

    doc = load_model(path).doc
    src = doc.get("source") or {}
    if isinstance(src.get("input"), str) and is_throttle_input(src["input"]):
        raise ConfigError(f"{path}: a model of {src['input']} -> {src.get('output')} (a manual-throttle plant); "
                          "the replay needs an altitude-command -> altitude model (identify with --input CTUN.DAlt)")
    v = doc.get("verdict")
    return (v if v in ("accepted", "caution", "rejected") else None), list(doc.get("verdict_reasons") or [])


def _task_model(path: str, s: Settings, load: float | None, plant: bool = False) -> dict:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        models = plant_models(path, s.plant_ts_s) if plant else load_replay_models(path)
        recs, traces = replay(models, s.controllers, s.scenario, load, s.params, s.rcfg)
        # a seed plant is the dissertation's own, not an identification with a verdict
        verdict = None if plant else model_verdict(path)[0]
        for r in recs:
            r["model_verdict"] = verdict
    return {"records": recs, "traces": traces, "warnings": [str(w.message) for w in caught]}


def _task_log(path: str, s: Settings, sha256: str) -> dict:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            flight, recs, skip = evaluate_log(path, s.controller_label, s.load_label, s.load_channel,
                                              sha256=sha256, boot=s.boot)
        except LogtoolError as exc:
            return {"records": [], "traces": [], "flight": None, "skip": f"{about(path, exc)} (skipped)",
                    "failed": True, "warnings": [str(w.message) for w in caught]}
        except Exception as exc:  # noqa: BLE001 - one bad log must not stop the batch (as identify --each)
            return {"records": [], "traces": [], "flight": None,
                    "skip": f"{path}: internal error {type(exc).__name__}: {exc} (skipped)",
                    "failed": True, "warnings": [str(w.message) for w in caught]}
    return {"records": recs, "traces": [], "flight": flight, "skip": skip,
            "warnings": [str(w.message) for w in caught]}


def _run(task):
    kind, path, s, arg = task  # arg: the load of a model or plant task, the file hash of a log task
    if kind == "log":
        return _task_log(path, s, arg)
    return _task_model(path, s, arg, plant=kind == "plant")


def plan_tasks(inputs: Sequence[str | os.PathLike], s: Settings) -> tuple[list, list]:
    """Check every input and list the tasks ``(kind, path, settings, load or sha256)`` and input entries."""
    if not inputs and not s.plants:
        raise LogFormatError("no inputs: give model files (logtool identify), flight logs and/or --plant")
    tasks, entries = [], []
    for name in s.plants:
        plant_models(name, s.plant_ts_s)  # name and sample time checked here
        entries.append({"path": name, "sha256": None, "kind": "plant"})
        for load in (s.loads or DEFAULT_LOADS):
            tasks.append(("plant", name, s, float(load)))
    for raw in inputs:
        p = Path(raw)
        if not p.exists():
            kind = "model" if _is_model(p) else "log"
            raise LogFormatError(f"{p}: no such file (expected a {'logtool.model file' if kind == 'model' else 'flight log'})")
        if p.is_dir():
            raise LogFormatError(f"{p}: is a directory, expected a model file or a flight log")
        if _is_model(p):
            models = load_replay_models(p)  # schema and version checked here
            verdict, reasons = model_verdict(p)
            worst = next((r for r in reasons if r.startswith("rejected")), "")
            if verdict == "rejected" and not s.force:
                raise ConfigError(f"{p}: the identification rejected this model ({worst.removeprefix('rejected: ')}); "
                                  "its replay would score the model, not the controllers: give --force to replay "
                                  "it anyway")
            if verdict in ("caution", "rejected"):
                warnings.warn(f"{p}: model verdict {verdict}" + (f" ({reasons[0].split(': ', 1)[-1]})" if reasons
                                                                  else "") + "; its records are labelled",
                              LogtoolWarning, stacklevel=2)
            entries.append({"path": str(p), "sha256": sha256_file(p), "kind": "model"})
            if models.uses_flight_release(s.rcfg.disturbance):
                load = s.loads[0] if s.loads else _source_load(models.log)
                tasks.append(("model", str(p), s, load))
            else:
                for load in (s.loads or DEFAULT_LOADS):
                    tasks.append(("model", str(p), s, float(load)))
        else:
            sha = sha256_file(p)
            entries.append({"path": str(p), "sha256": sha, "kind": "log"})
            tasks.append(("log", str(p), s, sha))  # hashed once: the flight entry takes it
    return tasks, entries


def _source_load(log: str | None):
    if not log:
        return None
    return sidecar_labels(Path(log)).get("load_kg")


def run_batch(inputs, s: Settings, jobs: int = 1, progress: Callable[[int, int], None] | None = None,
              argv: Sequence[str] | None = None) -> dict:
    """Run everything; return the results document (not yet written)."""
    check_jobs(jobs)
    check_scenario(s.scenario)
    tasks, entries = plan_tasks(inputs, s)
    # a model runs every controller; a log is scored once
    weights = [1 if t[0] == "log" else len(s.controllers) for t in tasks]
    results = run_jobs(_run, tasks, jobs=jobs, progress=progress, weights=weights)
    records, traces, flights, skipped, failed = [], [], [], [], []
    for res in results:
        for msg in res.get("warnings", []):
            warnings.warn(msg, LogtoolWarning, stacklevel=2)
        if res.get("failed"):
            failed.append(res["skip"])
        if res.get("skip"):
            skipped.append(res["skip"])
            warnings.warn(res["skip"], SkipWarning, stacklevel=2)
        records.extend(res["records"])
        traces.extend(res["traces"])
        if res.get("flight"):
            flights.append(res["flight"])
    if not records:
        why = "; ".join(skipped) if skipped else "no runs"
        raise LogFormatError(f"nothing to evaluate: {why}")
    config = {name: make_config(name, **s.params.get(name, {})).to_dict() for name in s.controllers}
    config["replay"] = s.rcfg.to_dict()
    config["scenario"] = s.scenario
    return {
        "logtool_version": __version__,
        "command": list(argv) if argv is not None else list(sys.argv),
        "inputs": entries,
        "config": config,
        "records": [{k: r.get(k) for k in RECORD_KEYS} for r in records],
        "flights": flights,
        "traces": traces,
        "skipped": skipped,
        "failed": failed,  # inputs that could not be read: evaluate exits 1 after writing the rest
    }


#: record fields that are numbers (or null: not computed) when present
_RECORD_NUMBERS = ("load_kg", "release_t_s", "reference_m", "max_error_m", "steady_state_error_m",
                   "compensation_time_s", "overshoot_pct", "iae", "ise", "itae", "control_effort")


def check_results_doc(doc: dict) -> None:
    """Refuse a results document whose required parts are missing or mistyped (:class:`SchemaError`).

    ``records``, ``flights`` and ``traces`` are lists of objects (not both
    ``flights`` and ``records`` empty: a results file is about at least one
    log or one replayed seed plant); each record has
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
        # a replay of the seed plants alone (evaluate --plant) has records and no flights
        raise SchemaError("results file has no flights and no replays (its 'flights' and 'records' lists "
                          "are empty); expected the results of logtool evaluate")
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


def write_results(doc: dict, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """``results.json`` and ``results.csv`` in ``out_dir``, each atomically."""
    out = output_dir(out_dir)
    jpath, cpath = out / "results.json", out / "results.csv"
    with atomic_path(cpath) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=list(RECORD_KEYS))
            w.writeheader()
            for r in doc["records"]:
                w.writerow({k: ("" if to_jsonable(r.get(k)) is None else to_jsonable(r.get(k))) for k in RECORD_KEYS})
        write_json(jpath, doc, *RESULTS_SCHEMA)
    return jpath, cpath


def table_rows(records: Sequence[dict]) -> list[dict]:
    """Table 4.3 layout: mean E_M, E_SS, T_C, O_V per (source, plant, scenario, controller, load).

    Flight records are grouped per signal (``flight (measured)``, ``flight (filtered)``); replays
    per plant (``identified`` model files, or a seed plant).  The means are over the *stable*
    runs only (``n``); ``unstable`` counts the others, which are listed apart, never averaged.
    """
    order = {n: i for i, n in enumerate(CONTROLLER_NAMES)}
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
