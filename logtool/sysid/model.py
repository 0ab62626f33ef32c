"""The model file's sections as identification makes them, and typed views of a model file.

:class:`IdentifiedModel` is what ``logtool identify`` found: its ``doc`` is
the model file's content in the current schema (:mod:`logtool.formats.model`:
``ts_s`` once, at the top), with typed views of its sections.
:func:`model_section` is how an ARX model is written in it (coefficients,
poles, DC gain, time constants).  :func:`load_model` / :func:`write_model`
read and write the file through :mod:`logtool.formats.model`.

The pipeline that fills it is :mod:`logtool.sysid.pipeline`, the sections
about the load release are :mod:`logtool.sysid.release` (both import this
module, never the other way); files are read and written for the commands
by :mod:`logtool.workflows.identify`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .._jsonio import to_jsonable
from ..errors import SchemaError
from ..formats.model import (MAX_DELAY_SAMPLES, MAX_HORIZON, MAX_ORDER, TS_RANGE_S, ModelFile, migrate_v1,
                             read_model_file, write_model_file)
from .arx import ArxModel
from .foptd import settle_samples

#: Most points stored per time series in the file (decimated for figures).
MAX_POINTS = 2000


@dataclass(frozen=True)
class IdentifiedModel:
    """Everything ``logtool identify`` found; ``doc`` is the model file's content.

    Convenience accessors give typed views (through :class:`~logtool.formats.model.ModelFile`,
    checked once); ``doc`` keeps every key so that files round-trip exactly.
    """

    doc: dict

    @cached_property
    def file(self) -> ModelFile:
        """The typed model file (refusing a document that is not one, naming the field)."""
        return ModelFile.from_dict(self.doc)

    def _model(self, name: str) -> ArxModel | None:
        d = self.file.arx_dict(name)
        return None if d is None else ArxModel.from_dict(d)

    @property
    def arx(self) -> ArxModel:
        return self._model("arx")

    @property
    def refined(self) -> ArxModel | None:
        return self._model("refined")

    @property
    def best(self) -> ArxModel:
        """The model to use (:attr:`logtool.formats.model.ModelFile.preferred_section`)."""
        return ArxModel.from_dict(self.file.arx_dict())

    @property
    def before_release(self) -> ArxModel | None:
        return self._model("before_release")

    @property
    def after_release(self) -> ArxModel | None:
        return self._model("after_release")

    @property
    def release_disturbance(self) -> ArxModel | None:
        """The step-driven model of the flight's release disturbance (its ``step_response`` is d)."""
        return self._model("release_disturbance")

    @property
    def fit_percent(self) -> dict:
        return dict(self.doc.get("fit_percent") or {})

    @property
    def dmc(self):
        from .foptd import DmcTuning

        d = self.file.dmc_dict()
        return DmcTuning.from_dict(d) if d else None

    @property
    def foptd(self):
        from .foptd import Foptd

        d = self.doc.get("foptd")
        return Foptd.from_dict(d) if d else None

    def to_dict(self) -> dict:
        return to_jsonable(self.doc)

    @classmethod
    def from_dict(cls, d: dict) -> "IdentifiedModel":
        """Check ``d`` (:meth:`ModelFile.from_dict`) and wrap it; keys it does not know are kept."""
        if not isinstance(d, dict):
            raise SchemaError(f"model file holds a {type(d).__name__}, expected a JSON object")
        return cls(ModelFile.from_dict(d).to_dict())

    @classmethod
    def from_sections(cls, d: dict) -> "IdentifiedModel":
        """The pipeline's document (a sample time in each section) with ``ts_s`` collapsed to one."""
        return cls.from_dict(migrate_v1(to_jsonable(d)))


def load_model(path) -> IdentifiedModel:
    """Read a model file written by ``logtool identify`` (:func:`logtool.formats.model.read_model_file`)."""
    return IdentifiedModel(read_model_file(path).to_dict())


def write_model(model: IdentifiedModel, path) -> Path:
    """Write the model file atomically (:func:`logtool.formats.model.write_model_file`)."""
    return write_model_file(ModelFile.from_dict(model.doc), path)


def decimated(n: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spaced samples of ``n`` (a time series in the file)."""
    step = max(1, int(math.ceil(n / max_points)))
    return np.arange(0, n, step)


def t63(m: ArxModel) -> float | None:
    """Time the unit-step response takes to reach 63.2 % of its final value (the seed's
    definition of the time constant, section 3.2.10); None for an unstable model."""
    if not m.is_stable or not math.isfinite(m.dc_gain) or m.dc_gain == 0:
        return None
    n = settle_samples(m)
    y = m.step_response(n) / m.dc_gain
    idx = np.flatnonzero(y >= 1.0 - math.exp(-1.0))
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return 0.0
    frac = (1.0 - math.exp(-1.0) - y[i - 1]) / (y[i] - y[i - 1])
    return float((i - 1 + frac) * m.ts_s)


def model_section(m: ArxModel, **extra) -> dict:
    """An ARX model as the file keeps it: its coefficients, stability, DC gain, poles, time constants, ``extra``."""
    d = m.to_dict()
    d.update(
        stable=m.is_stable,
        dc_gain=m.dc_gain,
        poles=[[float(p.real), float(p.imag)] for p in m.poles],
        pole_moduli=[float(abs(p)) for p in m.poles],
        dominant_time_constant_s=m.dominant_time_constant_s,
        t63_s=t63(m),
    )
    d.update(extra)
    return d


__all__ = [
    "MAX_POINTS", "MAX_ORDER", "MAX_DELAY_SAMPLES", "TS_RANGE_S", "MAX_HORIZON",
    "IdentifiedModel", "load_model", "write_model", "decimated", "t63", "model_section",
]
