"""The simulator's sidecar beside a log: ``<name>.truth.json`` (or ``<name>.bin.truth.json``).

What the replay and the flight scores take from it: the labels
(``controller``, ``load_kg``), the PID gains that flew the log, the
vehicle's mass.  An absent sidecar is no sidecar (None or an empty dict): the
labels are then ``unknown``, never a guess.  A sidecar that is there but
cannot be read (empty, truncated, not JSON, not an object) is no sidecar too,
with a :class:`~logtool.errors.LogtoolWarning` naming it: the flight's labels
are lost, and the user is told.  A ``load_kg`` that is not a mass (negative,
over :data:`~logtool.formats.truth.MAX_LOAD_KG`, not finite) is refused.  A sidecar that
declares the simulator's schema (``logtool.truth``) is read through
:mod:`logtool.formats.truth`: one that lacks a required key is refused
(:class:`~logtool.errors.SchemaError` naming the file and the key); one
without a schema header (another tool's) is searched for the labels.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from ..errors import LogtoolWarning, SchemaError
from ..formats._fields import check_structure, int_literal
from ..formats.truth import SCHEMA as TRUTH_SCHEMA
from ..formats.truth import load_mass_kg, truth_file_of

#: A sidecar holds a flight's labels and configuration: a few kB.  A larger file is not one.
MAX_SIDECAR_BYTES = 16 << 20


def sidecar_path(path) -> Path | None:
    """The sidecar of the log ``path`` when there is one."""
    path = Path(path)
    for cand in (path.with_suffix(".truth.json"), Path(str(path) + ".truth.json")):
        if cand.is_file():
            return cand
    return None


def read_sidecar(path) -> dict | None:
    """The sidecar document of the log ``path`` (None when absent, unreadable or not an object)."""
    sc = sidecar_path(path)
    if sc is None:
        return None
    doc = _parse(sc)
    if doc is None:
        return None
    if doc.get("schema") == TRUTH_SCHEMA:
        return truth_file_of(sc, doc).to_dict()
    return doc


def _lost(sc: Path, why: str) -> None:
    warnings.warn(f"{sc}: sidecar {why}; its labels (controller, load_kg) are not used", LogtoolWarning,
                  stacklevel=4)


def _parse(sc: Path) -> dict | None:
    """The JSON object in the sidecar ``sc``, or None with a warning naming it and why."""
    try:
        size = sc.stat().st_size
        if size > MAX_SIDECAR_BYTES:
            _lost(sc, f"is {size} bytes, over {MAX_SIDECAR_BYTES} (not a sidecar)")
            return None
        text = sc.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        _lost(sc, f"cannot be read ({getattr(exc, 'strerror', None) or exc})")
        return None
    if not text.strip():
        _lost(sc, "is empty")
        return None
    try:
        check_structure(text.encode("utf-8"))  # the readers' bounds: depth, array lengths
        doc = json.loads(text, parse_int=int_literal)
    except SchemaError as exc:
        _lost(sc, f"is over the readers' bounds ({exc})")
        return None
    except RecursionError:
        _lost(sc, "is nested too deeply")
        return None
    except ValueError as exc:
        _lost(sc, f"is not valid JSON (truncated? {exc})")
        return None
    if not isinstance(doc, dict):
        _lost(sc, f"holds a JSON {type(doc).__name__}, expected an object")
        return None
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
    if load is not None:
        try:
            out["load_kg"] = load_mass_kg("load_kg", load)
        except SchemaError as exc:
            raise SchemaError(f"{sidecar_path(path)}: {exc}") from None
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
