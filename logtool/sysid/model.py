"""The model file: schema ``logtool.model``, version 1.

:class:`IdentifiedModel` is what ``logtool identify`` found, with typed views
of its sections; :func:`write_model` puts it on disk atomically and
:func:`load_model` reads it back, refusing another schema or version.
:func:`model_section` is how an ARX model is written in it (coefficients,
poles, DC gain, time constants).

The pipeline that fills it is :mod:`logtool.sysid.pipeline`, the sections
about the load release are :mod:`logtool.sysid.release` (both import this
module, never the other way); files are read and written for the commands
by :mod:`logtool.workflows.identify`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._jsonio import read_json, to_jsonable, write_json
from ..errors import LogtoolError, SchemaError, about
from ..numbers import integer, is_integer, is_number, number
from .arx import ArxModel
from .foptd import settle_samples

SCHEMA = "logtool.model"
VERSION = 1
#: Most points stored per time series in the file (decimated for figures).
MAX_POINTS = 2000

# Bounds a model file is held to (a model outside them is refused on reading,
# and identify does not make one).  An altitude loop needs a handful of
# coefficients; these leave a wide margin and keep a replay's work bounded.
MAX_ORDER = 10  #: largest na and nb
MAX_DELAY_SAMPLES = 500  #: largest nk
TS_RANGE_S = (1e-4, 10.0)  #: physical sample times: a 10 kHz logger to one sample in 10 s
MAX_HORIZON = 5000  #: largest DMC prediction horizon p (samples) in dmc_tuning
PREFERRED = ("arx", "refined")
ARX_SECTIONS = ("arx", "refined", "before_release", "after_release")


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
        """Check ``d`` (:func:`check_model_doc`) and wrap it; keys it does not know are kept."""
        if not isinstance(d, dict):
            raise SchemaError(f"model file holds a {type(d).__name__}, expected a JSON object")
        doc = {k: v for k, v in d.items() if k not in ("schema", "schema_version")}
        check_model_doc(doc)
        return cls(doc)


# the number checks of logtool.numbers, bound to the model file's error and field style
_is_int, _is_num = is_integer, is_number


def _finite(where: str, v, *, null_ok: bool = False) -> float | None:
    return number(where, v, parse=False, null_ok=null_ok, error=SchemaError, sep=" = ")


def _integer(where: str, v, low: int, high: int) -> int:
    return integer(where, v, low, high, expected=f"an integer {low}..{high}", expected_range=f"{low}..{high}",
                   error=SchemaError, sep=" = ")


def check_sample_time(where: str, v) -> float:
    """A sample time in seconds inside :data:`TS_RANGE_S`."""
    ts = _finite(where, v)
    lo, hi = TS_RANGE_S
    if not lo <= ts <= hi:
        raise SchemaError(f"{where} = {v!r}: expected a sample time of {lo:g}..{hi:g} s")
    return ts


def check_arx_section(where: str, d) -> ArxModel:
    """One ARX model of the file: integer orders within bounds, finite coefficients, ``ts_s`` in range."""
    if not isinstance(d, dict):
        raise SchemaError(f"{where} = {d!r}: expected an ARX model object (na, nb, nk, a, b, ts_s)")
    for key in ("na", "nb", "nk", "a", "b", "ts_s"):
        if key not in d:
            raise SchemaError(f"{where} has no {key!r}; expected na, nb, nk, a, b and ts_s")
    na = _integer(f"{where}.na", d["na"], 1, MAX_ORDER)
    nb = _integer(f"{where}.nb", d["nb"], 1, MAX_ORDER)
    _integer(f"{where}.nk", d["nk"], 0, MAX_DELAY_SAMPLES)
    for key, n in (("a", na), ("b", nb)):
        coef = d[key]
        if not isinstance(coef, list):
            raise SchemaError(f"{where}.{key} = {coef!r}: expected a list of {n} numbers")
        if len(coef) != n:
            raise SchemaError(f"{where}.{key} has {len(coef)} coefficients, expected n{key} = {n}")
        for i, c in enumerate(coef):
            _finite(f"{where}.{key}[{i}]", c)
    check_sample_time(f"{where}.ts_s", d["ts_s"])
    _finite(f"{where}.offset", d.get("offset"), null_ok=True)
    try:
        return ArxModel.from_dict(d)
    except LogtoolError as exc:
        raise SchemaError(f"{where}: {exc}") from None


def check_model_doc(doc: dict) -> None:
    """Refuse a model file whose required fields are missing, mistyped, non-finite or out of bounds.

    Required: ``arx`` (:func:`check_arx_section`).  Checked when present:
    ``refined``, ``before_release``, ``after_release``,
    ``release_disturbance.model`` (the same way), ``preferred`` (``arx`` or
    ``refined``, and ``refined`` then present), ``foptd`` (finite K, tau_s > 0,
    delay_s >= 0) and ``dmc_tuning`` (integers ``1 <= c <= p <=``
    :data:`MAX_HORIZON`, ``0 <= k <=`` :data:`MAX_DELAY_SAMPLES` + 1, ``ts_s`` in
    range).  Other keys are left alone (a newer logtool may add some).
    Raises :class:`SchemaError` naming the field.
    """
    if "arx" not in doc:
        raise SchemaError("model file has no 'arx' section; expected the output of logtool identify")
    src = doc.get("source")
    if src is not None:
        logs = src.get("logs", []) if isinstance(src, dict) else None
        if not isinstance(logs, list) or not all(isinstance(x, dict) for x in logs):
            raise SchemaError(f"source = {src!r}: expected an object whose 'logs' is a list of objects")
    for key in ARX_SECTIONS:
        if key == "arx" or doc.get(key) is not None:
            check_arx_section(key, doc[key])
    rd = doc.get("release_disturbance")
    if rd is not None:
        if not isinstance(rd, dict):
            raise SchemaError(f"release_disturbance = {rd!r}: expected an object")
        if rd.get("model") is not None:
            check_arx_section("release_disturbance.model", rd["model"])
    pref = doc.get("preferred")
    if pref is not None:
        if pref not in PREFERRED:
            raise SchemaError(f"preferred = {pref!r}: expected one of {', '.join(PREFERRED)}")
        if pref == "refined" and doc.get("refined") is None:
            raise SchemaError("preferred = 'refined' but the file has no 'refined' model")
    fo = doc.get("foptd")
    if fo is not None:
        if not isinstance(fo, dict):
            raise SchemaError(f"foptd = {fo!r}: expected an object with K, tau_s, delay_s")
        for key in ("K", "tau_s", "delay_s"):
            if key not in fo:
                raise SchemaError(f"foptd has no {key!r}; expected K, tau_s and delay_s")
            _finite(f"foptd.{key}", fo[key])
        if fo["tau_s"] <= 0:
            raise SchemaError(f"foptd.tau_s = {fo['tau_s']!r}: expected a positive time constant")
        if fo["delay_s"] < 0:
            raise SchemaError(f"foptd.delay_s = {fo['delay_s']!r}: expected a delay >= 0 s")
    dt = doc.get("dmc_tuning")
    if dt is not None:
        if not isinstance(dt, dict):
            raise SchemaError(f"dmc_tuning = {dt!r}: expected an object with p, c, k, ts_s")
        for key in ("p", "c", "k", "ts_s"):
            if key not in dt:
                raise SchemaError(f"dmc_tuning has no {key!r}; expected p, c, k and ts_s")
        p = _integer("dmc_tuning.p", dt["p"], 1, MAX_HORIZON)
        _integer("dmc_tuning.c", dt["c"], 1, p)
        _integer("dmc_tuning.k", dt["k"], 0, MAX_DELAY_SAMPLES + 1)
        check_sample_time("dmc_tuning.ts_s", dt["ts_s"])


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


__all__ = [
    "SCHEMA", "VERSION", "MAX_POINTS", "MAX_ORDER", "MAX_DELAY_SAMPLES", "TS_RANGE_S", "MAX_HORIZON",
    "check_model_doc", "check_arx_section", "check_sample_time", "IdentifiedModel", "load_model", "write_model", "decimated", "t63",
    "model_section",
]
