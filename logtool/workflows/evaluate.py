"""The ``logtool evaluate`` batch: model files are replayed, logs are scored, results written.

Inputs ending in ``.json`` are model files (``logtool identify``) and are
replayed with every requested controller for the scenario (and each
``--load`` when the load is an input step; once, labelled, when the model
file switches the plant at its own release).  Other inputs are flight logs,
scored at each load release (:mod:`logtool.workflows.flight`).  Every input is
checked before any run: a missing model file, a model file of another schema
or version, an unknown controller, an invalid parameter or scenario raise
:class:`~logtool.errors.LogtoolError` and nothing is written.  A model file
:func:`replay_refusal` refuses (its position loop tracks its command, is
refused or rejected; the model rejected; a throttle plant) is left out with its
reason (a :class:`SkipWarning`, and ``skipped``), unless ``--force`` replays it
anyway; the other inputs go on.  A log without
a release event (or that cannot be read) is skipped with its reason (a
:class:`~logtool.errors.LogtoolWarning`) and the others go on; a replay that
diverges is a record with ``stable = false``.

Results: ``DIR/results.json`` (:mod:`logtool.formats.results`) and
``DIR/results.csv`` (the records), both written atomically
(:func:`write_results`).  The records and their table are
:mod:`logtool.replay.batch`'s.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import warnings
from pathlib import Path
from typing import Callable, Sequence

from .. import __version__
from .._jsonio import atomic_dir, sha256_file, to_jsonable
from .._parallel import check_jobs, run_jobs
from ..control.registry import check_name, make_config, names as controller_names
from ..errors import ConfigError, LogFormatError, LogtoolError, LogtoolWarning, about
from ..io.sidecar import sidecar_labels
from ..numbers import sample_time
from ..formats.model import REFUSED, REJECTED, TRACKS, WARNED_VERDICTS, read_model_file
from ..formats.results import RECORD_KEYS, ResultsFile, write_results_file
from ..replay.batch import Settings
from ..replay.run import plant_models, replay
from ..replay.scenarios import ReplayConfig, check_scenario
from .flight import evaluate_log
from .flags import naming_flags
from .models import load_replay_models

#: the loads of a replay when none is given (kg)
DEFAULT_LOADS = (0.3, 0.4)

__all__ = ["DEFAULT_LOADS", "SkipWarning", "Settings", "parse_controllers", "read_config", "model_verdict",
           "replay_refusal", "REPLAY_LOOP", "make_settings", "plan_tasks", "run_batch", "write_results", "evaluate_log"]


class SkipWarning(LogtoolWarning):
    """An input of the batch was skipped (the reason is the message)."""


def parse_controllers(text: str | Sequence[str]) -> tuple:
    """``--controllers``: comma-separated names (repeats dropped), each one of the table's."""
    items = text.split(",") if isinstance(text, str) else [p for t in text for p in t.split(",")]
    names = tuple(dict.fromkeys(s.strip() for s in items if s.strip()))
    if not names:
        raise ConfigError(f"--controllers {text!r}: expected names from {', '.join(controller_names())}")
    for n in names:
        check_name(n)
    return names


def make_settings(controllers, scenario: str = "dropoff", load=None, config=None, controller: str | None = None,
                  load_channel: str | None = None, disturbance: str | None = None, horizons: str | None = None,
                  force: bool = False, boot: int | None = None, timing: bool | None = None, plant=None,
                  plant_ts: float | None = None, flight: int | None = None) -> Settings:
    """The batch's :class:`Settings` from ``logtool evaluate``'s options, each checked (errors name the flag).

    ``controllers``: :func:`parse_controllers`; ``config``: the ``--config``
    file (:func:`read_config`), whose ``replay`` section ``disturbance``,
    ``horizons`` and ``timing`` override; ``load``: loads in kg (one given
    is also the flight logs' label); ``plant``: seed plant names (repeatable
    or comma-separated).
    """
    from ..replay.plants import check_plant
    from ..replay.scenarios import HORIZONS

    names = parse_controllers(controllers)
    check_scenario(scenario)
    if controller is not None:
        check_name(controller)
    params, rcfg = read_config(config)
    if disturbance is not None:
        rcfg = dataclasses.replace(rcfg, disturbance=disturbance).validate()
    if horizons is not None:
        if horizons not in HORIZONS:
            raise ConfigError(f"--horizons {horizons!r}: expected one of {', '.join(HORIZONS)}")
        rcfg = dataclasses.replace(rcfg, horizons=horizons).validate()
    if timing is not None:
        rcfg = dataclasses.replace(rcfg, timing=timing).validate()
    loads = tuple(float(x) for x in (load or ()))
    for x in loads:
        if not (0.0 <= x < math.inf):
            raise ConfigError(f"--load {x!r}: expected a finite mass >= 0 kg")
    plants = tuple(dict.fromkeys(p.strip() for t in (plant or ()) for p in t.split(",") if p.strip()))
    for p in plants:
        check_plant(p)
    if plant_ts is not None:
        sample_time(plant_ts, "--plant-ts", sep=" ")
    return Settings(controllers=names, scenario=scenario, loads=loads, params=params, rcfg=rcfg,
                    controller_label=controller, load_label=loads[0] if len(loads) == 1 else None,
                    load_channel=load_channel, force=force, boot=boot, plants=plants,
                    plant_ts_s=plant_ts if plant_ts is not None else rcfg.plant_ts_s,  # the flag wins over --config
                    flight=flight)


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
        if key not in controller_names():
            raise ConfigError(f"--config {p}: unknown section {key!r}: expected 'replay' or one of "
                              f"{', '.join(controller_names())}")
        if not isinstance(value, dict):
            raise ConfigError(f"--config {p}: section {key!r} must be an object of parameters")
        make_config(key, **value)  # validates
        params[key] = value
    return params, ReplayConfig.from_dict(doc.get("replay"))


def _is_model(path: Path) -> bool:
    return path.suffix.lower() == ".json"


def model_verdict(path) -> tuple[str | None, list]:
    """The model file's ``verdict`` and ``verdict_reasons`` (None, [] for a file written before verdicts)."""
    mf = read_model_file(path)
    return mf.verdict, list(mf.verdict_reasons or ())


#: the loop the replay closes: the controllers command the altitude (``CTUN.DAlt``), the position loop's input
REPLAY_LOOP = "position"


def replay_refusal(mf) -> dict | None:
    """Why ``evaluate`` does not replay the model file ``mf`` (a :class:`~logtool.formats.model.ModelFile`):
    None when it does, else ``{"reason": text, "remedy": None | {"args", "why"}, "forced": bool}``
    (``forced``: ``--force`` replays it all the same).

    In order: a throttle-input model (a manual-throttle plant: the replay closes an altitude loop; the
    remedy is identify's default input, not overridden by ``--force``); the replay's loop
    (:data:`REPLAY_LOOP`, the file's ``loops``) ``tracks`` its command (the replay would be on the
    identity-plus-lag plant ``y(k) = u(k - nk)``, where the controllers' indices measure the lag, not
    the controllers: refused with the tracking error RMS and the lag bound; no remedy in the flight),
    is ``refused`` (its physical cause and remedy) or ``rejected``; the command-to-altitude model
    ``rejected``.
    """
    from ..sysid.data import is_throttle_input

    src = mf.source
    if src is not None and src.input is not None and is_throttle_input(src.input):
        return {"reason": f"a model of {src.input} -> {src.output} (a manual-throttle plant); the replay needs an "
                          "altitude-command -> altitude model (identify with --input CTUN.DAlt --output altitude)",
                "remedy": {"args": ["--input", "CTUN.DAlt", "--output", "altitude"],
                           "why": "identify the altitude-command -> altitude model, the replay's"},
                "forced": False}
    lp = next((x for x in (mf.loops or ()) if x.loop == REPLAY_LOOP), None)
    why = lp.verdict_reasons[0] if lp is not None and lp.verdict_reasons else ""
    force = "; give --force to replay the command-to-altitude ARX anyway"
    if lp is not None and lp.verdict == TRACKS:
        return {"reason": f"the {REPLAY_LOOP} loop tracks its command ({lp.input} -> {lp.output}: error RMS "
                          f"{lp.tracking_error_rms:.3g} m, lag at most {lp.lag_bound_s:.3g} s): its plant is the "
                          f"identity plus that lag, on which every controller's indices would measure the lag, "
                          f"not the controller; no remedy in this flight{_inner(mf)}{force}", "remedy": None,
                "forced": True}
    if lp is not None and lp.verdict == REFUSED:
        return {"reason": f"the {REPLAY_LOOP} loop, the replay's, is refused: {why}{force}",
                "remedy": lp.remedy, "forced": True}
    if mf.verdict == REJECTED or (lp is not None and lp.verdict == REJECTED):
        reasons = list(mf.verdict_reasons or ())
        worst = next((r for r in reasons if r.startswith(REJECTED)), "").removeprefix(REJECTED + ": ")
        what = "this model" if mf.verdict == REJECTED else f"the {REPLAY_LOOP} loop, the replay's"
        return {"reason": f"the identification rejected {what} ({worst if mf.verdict == REJECTED else why}); its "
                          "replay would score the model, not the controllers: give --force to replay it anyway",
                "remedy": None, "forced": True}
    return None


def _inner(mf) -> str:
    """`` (the inner loops: velocity caution, thrust rejected)``: the other loops' verdicts, where the
    flight's dynamics would be (empty when the file has none)."""
    got = [f"{x.loop} {x.verdict}" for x in (mf.loops or ()) if x.loop != REPLAY_LOOP]
    return f" (the inner loops: {', '.join(got)})" if got else ""


def _assumed(path: str, models, s: Settings, load: float | None, recs: list[dict]) -> list[str]:
    """The replay's assumed quantities (:func:`logtool.replay.scenarios.assumptions`), each naming ``path``."""
    from ..replay.run import DEFAULT_NOISE_M
    from ..replay.scenarios import assumptions

    step = next((r.get("load_step_m") for r in recs if r.get("load_step_m") is not None), None)
    sizing = models.load_sizing().with_config(s.rcfg) if step is not None else None
    noise = DEFAULT_NOISE_M if models.noise_m is None else None
    return [f"{path}: {line}" for line in assumptions(sizing, s.rcfg, load_kg=load, step_m=step, noise_m=noise)]


def _task_model(path: str, s: Settings, load: float | None, plant: bool = False) -> dict:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with naming_flags():
            models = plant_models(path, s.plant_ts_s) if plant else load_replay_models(path)
            recs, traces = replay(models, s.controllers, s.scenario, load, s.params, s.rcfg)
        # a seed plant is the dissertation's own, not an identification with a verdict
        verdict = None if plant else model_verdict(path)[0]
        refusal = None if plant else replay_refusal(read_model_file(path))
        forced = "" if refusal is None else "forced (--force): " + refusal["reason"].split("; give --force")[0] + "; "
        recs = [dataclasses.replace(r, model_verdict=verdict, note=forced + (r.note or "")) for r in recs]
        assumed = _assumed(path, models, s, load, recs)
        for line in assumed:
            warnings.warn(line, LogtoolWarning, stacklevel=2)
    return {"records": recs, "traces": traces, "warnings": [str(w.message) for w in caught], "assumptions": assumed}


def _task_log(path: str, s: Settings, sha256: str) -> dict:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            flight, recs, skip = evaluate_log(path, s.controller_label, s.load_label, s.load_channel,
                                              sha256=sha256, boot=s.boot, flight=s.flight)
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


def plan_tasks(inputs: Sequence[str | os.PathLike], s: Settings, skips: list | None = None) -> tuple[list, list]:
    """Check every input and list the tasks ``(kind, path, settings, load or sha256)`` and input entries.

    A model file :func:`replay_refusal` refuses (and ``--force`` does not replay) is left out, its
    line (the file and the reason) appended to ``skips``.
    """
    if not inputs and not s.plants:
        raise LogFormatError("no inputs: give model files (logtool identify), flight logs and/or --plant")
    skips = [] if skips is None else skips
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
            refusal = replay_refusal(read_model_file(p))
            if refusal is not None and not (s.force and refusal["forced"]):
                # refused with its reason; the batch goes on (the flights are scored)
                skips.append(f"{p}: not replayed: {refusal['reason']}")
                continue
            if refusal is not None:
                warnings.warn(f"{p}: replayed with --force: {refusal['reason']}", LogtoolWarning, stacklevel=2)
            if verdict in WARNED_VERDICTS:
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
    refused: list = []
    tasks, entries = plan_tasks(inputs, s, refused)
    for line in refused:
        warnings.warn(line, SkipWarning, stacklevel=2)
    # a model runs every controller; a log is scored once
    weights = [1 if t[0] == "log" else len(s.controllers) for t in tasks]
    results = run_jobs(_run, tasks, jobs=jobs, progress=progress, weights=weights)
    records, traces, flights, skipped, failed = [], [], [], list(refused), []
    assumed = list(dict.fromkeys(a for res in results for a in res.get("assumptions", ())))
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
        "records": [r.to_dict() for r in records],  # every key of each ReplayRecord
        "flights": flights,
        "traces": traces,
        "skipped": skipped,
        "failed": failed,  # inputs that could not be read: evaluate exits 1 after writing the rest
        "assumptions": assumed,  # the replays' assumed quantities (the report shows them by the replays)
    }


def write_results(doc: dict, out_dir: str | os.PathLike, overwrite: bool = False) -> tuple[Path, Path]:
    """``results.json`` and ``results.csv`` in ``out_dir``, both or neither.

    The folder is written as a whole (:func:`logtool._jsonio.atomic_dir`): a
    folder holding files logtool cannot prove it wrote is refused unless
    ``overwrite``, which writes the two files into it and keeps the others.
    """
    out = Path(out_dir)
    with atomic_dir(out, overwrite=overwrite, kind="results") as tmp:
        with open(tmp / "results.csv", "w", newline="", encoding="utf-8") as f:
            # the record's columns, then any key a record adds (kept, never dropped)
            extra = [k for r in doc["records"] for k in r if k not in RECORD_KEYS]
            columns = [*RECORD_KEYS, *dict.fromkeys(extra)]
            w = csv.DictWriter(f, fieldnames=columns)
            w.writeheader()
            for r in doc["records"]:
                w.writerow({k: ("" if to_jsonable(r.get(k)) is None else to_jsonable(r.get(k))) for k in columns})
        write_results_file(ResultsFile.of(doc), tmp / "results.json")
    return out / "results.json", out / "results.csv"
