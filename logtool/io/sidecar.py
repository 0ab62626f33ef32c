"""The simulator's sidecar beside a log: ``<name>.truth.json`` (or ``<name>.bin.truth.json``).

What the replay and the flight scores take from it: the labels
(``controller``, ``load_kg``), the PID gains that flew the log, the
vehicle's mass.  An absent sidecar is no sidecar (None or an empty dict):
the labels are then ``unknown``, never a guess; one that is there but
damaged (empty, truncated, not JSON, over the readers' bounds) is refused,
naming the file, so that a flight's labels are never lost in silence.  A sidecar that
declares the simulator's schema (``logtool.truth``) is read through
:mod:`logtool.formats.truth`: one that lacks a required key is refused
(:class:`~logtool.errors.SchemaError` naming the file and the key); one
without a schema header (another tool's) is searched for the labels.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..formats.truth import SCHEMA as TRUTH_SCHEMA
from ..formats._fields import load_bounded
from ..formats.truth import MAX_LOAD_KG, truth_file_of


def sidecar_path(path) -> Path | None:
    """The sidecar of the log ``path`` when there is one."""
    path = Path(path)
    for cand in (path.with_suffix(".truth.json"), Path(str(path) + ".truth.json")):
        if cand.is_file():
            return cand
    return None


def read_sidecar(path) -> dict | None:
    """The sidecar document of the log ``path`` (None when absent or not an object; a damaged one refused,
    :func:`logtool.formats._fields.load_bounded`)."""
    sc = sidecar_path(path)
    if sc is None:
        return None
    doc = load_bounded(sc, "a sidecar: a JSON object of the flight's labels")
    if not isinstance(doc, dict):
        return None
    if doc.get("schema") == TRUTH_SCHEMA:
        return truth_file_of(sc, doc).to_dict()
    return doc


def _find_key(doc, names):
    """First value of one of ``names`` at the top level or one level down."""
    if not isinstance(doc, dict):
        return None
    for n in names:
        if n in doc and doc[n] is not None and not isinstance(doc[n], dict):
            return doc[n]
    for v in doc.values():
        if isinstance(v, dict):
            for n in names:
                if n in v and v[n] is not None and not isinstance(v[n], dict):
                    return v[n]
    return None


def sidecar_labels(path) -> dict:
    """``controller`` and ``load_kg`` from the sidecar (empty dict when absent or unreadable)."""
    doc = read_sidecar(path)
    if doc is None:
        return {}
    out = {}
    ctrl = doc.get("controller")
    if isinstance(ctrl, dict):  # the simulator's sidecar: {"name": ..., "params": ..., "ts_s": ...}
        ctrl = ctrl.get("name")
    if not isinstance(ctrl, str):
        ctrl = _find_key(doc, ("controller", "controller_name"))
    if isinstance(ctrl, str):
        out["controller"] = ctrl
    load = _find_key(doc, ("load_kg",))
    if isinstance(load, (int, float)) and not isinstance(load, bool) and 0 <= load <= MAX_LOAD_KG:
        out["load_kg"] = float(load)
    return out


def sidecar_gains(path) -> dict | None:
    """``kp``, ``ki``, ``kd`` of the PID that flew the log (the sidecar's ``controller.params``), else None.

    A PID or MRAC flight flew the PID of those gains (MRAC adapting its output
    gain); other controllers have none.  The dict also holds ``controller``.
    """
    doc = read_sidecar(path)
    ctrl = doc.get("controller") if doc is not None else None
    if not isinstance(ctrl, dict) or not isinstance(ctrl.get("params"), dict):
        return None
    p = ctrl["params"]
    vals = [p.get(k) for k in ("kp", "ki", "kd")]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals):
        return None
    return {"kp": float(vals[0]), "ki": float(vals[1]), "kd": float(vals[2]),
            "controller": str(ctrl.get("name", "unknown"))}


def sidecar_mass_kg(path) -> tuple[float, str] | None:
    """The vehicle's mass (kg) in the sidecar's ``config.vehicle.mass_kg`` and the sidecar's name, else None."""
    sc = sidecar_path(path)
    doc = read_sidecar(path)
    try:
        vm = doc["config"]["vehicle"]["mass_kg"]
    except (KeyError, TypeError):
        return None
    if isinstance(vm, (int, float)) and not isinstance(vm, bool) and math.isfinite(vm) and vm > 0:
        return float(vm), sc.name
    return None
