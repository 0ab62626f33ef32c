"""The model file: schema ``logtool.model``, version 1.

:class:`IdentifiedModel` is what ``logtool identify`` found, with typed views
of its sections; :func:`write_model` puts it on disk atomically and
:func:`load_model` reads it back, refusing another schema or version.
:func:`model_section` is how an ARX model is written in it (coefficients,
poles, DC gain, time constants).

The pipeline that fills it is :mod:`logtool.sysid.pipeline`
(:func:`identify`, :func:`identify_logs`, :func:`identify_each`), the
sections about the load release are :mod:`logtool.sysid.release`; their
names stay importable from here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._jsonio import read_json, to_jsonable, write_json
from ..errors import IdentificationError, LogtoolError, about
from .arx import ArxModel
from .foptd import settle_samples

SCHEMA = "logtool.model"
VERSION = 1
#: Most points stored per time series in the file (decimated for figures).
MAX_POINTS = 2000


@dataclass(frozen=True)
class IdentifiedModel:
    """Everything ``logtool identify`` found; ``doc`` is the model file's content.

    Convenience accessors give typed views; ``doc`` keeps every key so that
    files round-trip exactly.
    """

    doc: dict

    @property
    def arx(self) -> ArxModel:
        return ArxModel.from_dict(self.doc["arx"])

    @property
    def refined(self) -> ArxModel | None:
        r = self.doc.get("refined")
        return ArxModel.from_dict(r) if r else None

    @property
    def best(self) -> ArxModel:
        """The model a replay should use (``doc["preferred"]``: ``"arx"`` or ``"refined"``)."""
        r = self.doc.get("refined")
        if r and self.doc.get("preferred") == "refined":
            return ArxModel.from_dict(r)
        return self.arx

    @property
    def before_release(self) -> ArxModel | None:
        r = self.doc.get("before_release")
        return ArxModel.from_dict(r) if r else None

    @property
    def after_release(self) -> ArxModel | None:
        r = self.doc.get("after_release")
        return ArxModel.from_dict(r) if r else None

    @property
    def release_disturbance(self) -> ArxModel | None:
        """The step-driven model of the flight's release disturbance (its ``step_response`` is d)."""
        r = self.doc.get("release_disturbance")
        return ArxModel.from_dict(r["model"]) if r and r.get("model") else None

    @property
    def fit_percent(self) -> dict:
        return dict(self.doc.get("fit_percent") or {})

    @property
    def dmc(self):
        from .foptd import DmcTuning

        d = self.doc.get("dmc_tuning")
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
        doc = {k: v for k, v in d.items() if k not in ("schema", "schema_version")}
        if "arx" not in doc:
            raise IdentificationError("model file has no 'arx' section")
        ArxModel.from_dict(doc["arx"])  # validates
        return cls(doc)


def load_model(path) -> IdentifiedModel:
    """Read a model file written by ``logtool identify`` (schema logtool.model v1)."""
    doc = read_json(path, SCHEMA, VERSION)
    try:
        return IdentifiedModel.from_dict(doc)
    except LogtoolError as exc:
        raise type(exc)(about(path, exc)) from None


def write_model(model: IdentifiedModel, path) -> Path:
    """Write the model file atomically (``write_json`` makes the document JSON-ready)."""
    return write_json(path, model.doc, SCHEMA, VERSION)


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


# The pipeline and the release sections import this module (IdentifiedModel,
# model_section); their public names are re-exported here, where callers have
# always found them.  ``logtool.sysid`` imports this module before them.
from .pipeline import FOPTD_METHODS, EachResult, each_out_path, identify, identify_each, identify_logs  # noqa: E402
from .release import release_disturbance, release_model, rls_summary  # noqa: E402

__all__ = [
    "SCHEMA", "VERSION", "MAX_POINTS", "IdentifiedModel", "load_model", "write_model", "decimated", "t63",
    "model_section", "FOPTD_METHODS", "EachResult", "each_out_path", "identify",
    "identify_each", "identify_logs", "release_disturbance", "release_model", "rls_summary",
]
