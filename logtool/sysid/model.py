"""The model file's sections as identification makes them, and typed views of a model file.

:class:`IdentifiedModel` is what ``logtool identify`` found: its ``file``
is the model file, typed (:class:`~logtool.formats.model.ModelFile`, the
current version: ``ts_s`` once, at the top), with its sections as
:class:`~logtool.sysid.arx.ArxModel` & co; ``doc`` its JSON-ready content.
:func:`model_section` is how an ARX model is written in it (coefficients,
poles, DC gain, time constants); reading and writing the file
are in :mod:`logtool.workflows.identify` (sysid does no file I/O).
:func:`arx_plant` / :func:`foptd_plant` are the model-kind table's plants
(:mod:`logtool.formats.kinds`).

The pipeline that fills it is :mod:`logtool.sysid.pipeline`, the sections
about the load release are :mod:`logtool.sysid.release` (both import this
module, never the other way); files are read and written for the commands
by :mod:`logtool.workflows.identify`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .._jsonio import to_jsonable
from ..errors import SchemaError
from ..formats.model import (MAX_DELAY_SAMPLES, MAX_HORIZON, MAX_ORDER, TS_RANGE_S, ArxSection, FoptdSection,
                             ModelFile)
from .arx import ArxModel
from .foptd import settle_samples

#: Most points stored per time series in the file (decimated for figures).
MAX_POINTS = 2000


@dataclass(frozen=True)
class IdentifiedModel:
    """Everything ``logtool identify`` found: ``file``, the model file's typed content
    (:class:`~logtool.formats.model.ModelFile`, current version, checked once),
    with the sections as :class:`~logtool.sysid.arx.ArxModel` & co.
    """

    file: ModelFile

    @cached_property
    def doc(self) -> dict:
        """The model file's content as a JSON-ready dictionary (version 2, without the header)."""
        return self.file.to_dict()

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
        fp = self.file.fit_percent
        return {} if fp is None else dict(fp.values)

    @property
    def dmc(self):
        from .foptd import DmcTuning

        d = self.file.dmc_dict()
        return DmcTuning.from_dict(d) if d else None

    @property
    def foptd(self):
        fo = self.file.foptd
        return None if fo is None else foptd_model(fo)

    def with_warnings(self, messages) -> "IdentifiedModel":
        """The same model with the file's ``warnings`` set to ``messages``."""
        return IdentifiedModel(dataclasses.replace(self.file, warnings=tuple(messages)))

    def to_dict(self) -> dict:
        return self.doc

    @classmethod
    def from_dict(cls, d: dict) -> "IdentifiedModel":
        """Read ``d``, a model file's content of the current version (:meth:`ModelFile.from_dict`)."""
        if not isinstance(d, dict):
            raise SchemaError(f"model file holds a {type(d).__name__}, expected a JSON object")
        # written in the file's declared order of sections (each section's keys as the writer made them)
        return cls(dataclasses.replace(ModelFile.from_dict(to_jsonable(d)), order=()))


# ---------------------------------------------------------------------- the model kinds' plants
def arx_plant(section: ArxSection, ts_s: float) -> ArxModel:
    """The replay plant of an ARX section (model-kind table, :mod:`logtool.formats.kinds`)."""
    return ArxModel.from_dict({"na": section.na, "nb": section.nb, "nk": section.nk, "a": list(section.a),
                               "b": list(section.b), "ts_s": ts_s, "offset": section.offset or 0.0})


def foptd_model(section: FoptdSection):
    """The :class:`~logtool.sysid.foptd.Foptd` of an ``foptd`` section."""
    from .foptd import Foptd

    return Foptd(float(section.K), float(section.tau_s), float(section.delay_s), section.method or "",
                 float(section.offset or 0.0))


def foptd_plant(section: FoptdSection, ts_s: float) -> ArxModel:
    """The replay plant of an ``foptd`` section: its exact zero-order-hold equivalent at ``ts_s``."""
    from .zoh import foptd_to_arx

    return foptd_to_arx(float(section.K), float(section.tau_s), float(section.delay_s), ts_s)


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
    del d["ts_s"]  # the file's one ts_s (schema version 2)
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
    "IdentifiedModel", "arx_plant", "foptd_model", "foptd_plant", "decimated", "t63", "model_section",
]
