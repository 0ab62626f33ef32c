"""The simulator's sidecar beside a log, ``<name>.truth.json``: schema ``logtool.truth``, version 1.

:class:`TruthFile` holds what the simulator knew: the load and its release,
the controller that flew (:class:`TruthController`: name, parameters,
outer-loop sample time), the configuration (with ``config.vehicle.mass_kg``)
and the linearised truth models; the other keys (rates, channels, flight
times, parameters) are carried as written.  The simulator writes it
(:mod:`logtool.sim.write`), :mod:`logtool.io.sidecar` reads it.  Fields and
units: docs/formats.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .._jsonio import to_jsonable, write_json
from ..errors import SchemaError
from ..numbers import sample_time
from ._fields import document_of, read_document, body, check_version, finite, need, obj, text
from ._sections import MAX_MEASURE, OBJECT

SCHEMA = "logtool.truth"
VERSION = 1
MIGRATES_FROM: tuple = ()
def _measure(key: str, v) -> float | None:
    x = finite(key, v, null_ok=True)
    if x is not None and abs(x) > MAX_MEASURE:
        raise SchemaError(f"{key} = {x!r}: expected a finite number within +-{MAX_MEASURE:g}")
    return x

#: The largest payload a sidecar may label (kg): the seed's loads are 0.3 and 0.4 kg, and no
#: delivery quadrotor lifts a tonne; a larger value is a damaged file, not a load.
MAX_LOAD_KG = 1000.0


def load_mass_kg(where: str, v) -> float:
    """``v`` as a payload mass: a finite number of kg in ``0..MAX_LOAD_KG``, else a :class:`SchemaError`."""
    load = finite(where, v)
    if not 0.0 <= load <= MAX_LOAD_KG:
        raise SchemaError(f"{where} = {v!r}: expected a load mass 0..{MAX_LOAD_KG:g} kg")
    return load


@dataclass(frozen=True)
class TruthController:
    """The outer-loop controller that flew: ``name``, its ``params`` (PID: ``kp``, ``ki``, ``kd``), ``ts_s``."""

    name: str
    params: dict
    ts_s: float

    def to_dict(self) -> dict:
        return {"name": self.name, "params": dict(self.params), "ts_s": self.ts_s}

    @classmethod
    def from_dict(cls, d) -> "TruthController":
        obj("controller", d, "an object with name, params and ts_s")
        name = text("controller.name", need(d, "name", "controller", "name, params and ts_s"))
        params = OBJECT.read("controller.params", need(d, "params", "controller", "name, params and ts_s"))
        ts = sample_time(need(d, "ts_s", "controller", "name, params and ts_s"), "controller.ts_s",
                         error=SchemaError, sep=" = ", parse=False)
        return cls(name, dict(params), ts)

    def pid_gains(self) -> dict | None:
        """``kp``, ``ki``, ``kd`` when the params hold all three as finite numbers, else None."""
        vals = [self.params.get(k) for k in ("kp", "ki", "kd")]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals):
            return None
        return {"kp": float(vals[0]), "ki": float(vals[1]), "kd": float(vals[2])}


@dataclass(frozen=True)
class TruthFile:
    """A sidecar's content; see the module docstring and docs/formats.md."""

    load_kg: float
    controller: TruthController
    config: dict
    log: str | None = None
    release_t_s: float | None = None
    load_leaves_t_s: float | None = None
    reference_m: float | None = None
    truth_model: dict | None = None
    sections: dict = field(default_factory=dict, compare=False)

    @property
    def vehicle_mass_kg(self) -> float | None:
        """``config.vehicle.mass_kg`` (the vehicle without its load), None when absent or not positive."""
        vm = (self.config.get("vehicle") or {}).get("mass_kg") if isinstance(self.config.get("vehicle"), dict) else None
        ok = isinstance(vm, (int, float)) and not isinstance(vm, bool) and math.isfinite(vm) and vm > 0
        return float(vm) if ok else None

    def to_dict(self) -> dict:
        d = {"log": self.log, **{k: v for k, v in self.sections.items() if k in _HEAD},
             "load_kg": self.load_kg, "release_t_s": self.release_t_s, "load_leaves_t_s": self.load_leaves_t_s,
             "reference_m": self.reference_m, "controller": self.controller.to_dict(), "config": self.config}
        rest = {k: v for k, v in self.sections.items() if k not in _HEAD}
        if self.truth_model is not None:
            rest = {**{k: v for k, v in rest.items() if k in _BEFORE_TRUTH}, "truth_model": self.truth_model,
                    **{k: v for k, v in rest.items() if k not in _BEFORE_TRUTH}}
        return to_jsonable({**d, **rest})

    @classmethod
    def of(cls, d: dict) -> "TruthFile":
        """The sidecar of the simulator's dictionary ``d`` (numpy values, tuples; NaN as null), checked."""
        return cls.from_dict(to_jsonable(d))

    @classmethod
    def from_dict(cls, d: dict) -> "TruthFile":
        """Required: ``load_kg``, ``controller`` (name, params, ts_s), ``config``; each missing one named."""
        obj("sidecar", d, "a JSON object")
        d = body(d)
        load = load_mass_kg("load_kg", need(d, "load_kg", "sidecar", "the load carried, load_kg (kg)"))
        ctrl = TruthController.from_dict(need(d, "controller", "sidecar", "the controller that flew"))
        cfg = OBJECT.read("config", need(d, "config", "sidecar", "the simulator's configuration"))
        opt = {k: _measure(k, d.get(k)) for k in ("release_t_s", "load_leaves_t_s", "reference_m")}
        tm = d.get("truth_model")
        if tm is not None:
            obj("truth_model", tm, "an object with before_release and after_release")
            OBJECT.read("truth_model", tm)
        rest = {k: v for k, v in d.items() if k not in _TYPED}
        OBJECT.read("sidecar", rest)  # the keys carried as written: plain JSON, no NaN
        return cls(load, ctrl, dict(cfg), text("log", d.get("log"), null_ok=True), opt["release_t_s"],
                   opt["load_leaves_t_s"], opt["reference_m"], tm, rest)


_TYPED = ("log", "load_kg", "release_t_s", "load_leaves_t_s", "reference_m", "controller", "config", "truth_model")
#: untyped keys written before ``load_kg`` and before ``truth_model`` (the writer's order)
_HEAD = ("logtool_version", "generator", "seed")
_BEFORE_TRUTH = ("rates_hz", "integration_step_s", "channels")


def truth_file_from_document(doc: dict) -> TruthFile:
    check_version(doc, SCHEMA, VERSION, MIGRATES_FROM)
    return TruthFile.from_dict(doc)


def truth_file_of(path: str | Path, doc: dict) -> TruthFile:
    """The sidecar ``doc`` already read from ``path``; a refusal names the file and the field."""
    return document_of(path, doc, truth_file_from_document)


def read_truth_file(path: str | Path) -> TruthFile:
    """Read a sidecar (version 1); every refusal names the file and the field."""
    return read_document(path, SCHEMA, VERSION, truth_file_from_document)


def write_truth_file(truth: TruthFile, path: str | Path) -> Path:
    """Write ``truth`` atomically."""
    return write_json(path, truth.to_dict(), SCHEMA, VERSION)


__all__ = ["SCHEMA", "VERSION", "MAX_LOAD_KG", "TruthController", "TruthFile", "truth_file_from_document", "truth_file_of", "read_truth_file",
           "write_truth_file"]
