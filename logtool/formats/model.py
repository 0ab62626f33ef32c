"""The model file ``logtool identify`` writes: schema ``logtool.model``, version 2.

:class:`ModelFile` is the file's typed view: the sample time ``ts_s`` (stored
once, at the top), the ARX sections (:class:`ArxSection`: ``arx``,
``refined``, ``before_release``, ``after_release``, the release
disturbance's ``model``), which of them is the model to use
(:attr:`ModelFile.preferred`), ``foptd`` and ``dmc_tuning``; the other
sections (source, fits, verdict, residuals, validation and RLS traces...)
are carried as written.  :func:`read_model_file` / :func:`write_model_file`
put it on disk (atomically, :mod:`logtool._jsonio`).

Version 1 stored ``ts_s`` in every section (up to seven copies); it is
migrated on reading (:func:`migrate_v1`): every copy must agree, else the
file is refused naming the two that differ.  Fields and units:
docs/formats.md.

The ARX sections are plain fields (orders, coefficients, offset), not
:class:`logtool.sysid.arx.ArxModel`: this layer sits below ``io`` and
``sysid`` so that every reader can use it; :meth:`ModelFile.arx_dict` gives
the dictionary ``ArxModel.from_dict`` takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .._jsonio import to_jsonable, write_json
from ..errors import SchemaError
from ._fields import read_document, body, check_version, finite, integer, need, obj

SCHEMA = "logtool.model"
VERSION = 2
#: older versions :func:`model_file_from_document` migrates
MIGRATES_FROM = (1,)

# Bounds a model file is held to (a model outside them is refused on reading,
# and identify does not make one).  An altitude loop needs a handful of
# coefficients; these leave a wide margin and keep a replay's work bounded.
MAX_ORDER = 10  #: largest na and nb
MAX_DELAY_SAMPLES = 500  #: largest nk
TS_RANGE_S = (1e-4, 10.0)  #: physical sample times: a 10 kHz logger to one sample in 10 s
MAX_HORIZON = 5000  #: largest DMC prediction horizon p (samples) in dmc_tuning
PREFERRED = ("arx", "refined")
ARX_SECTIONS = ("arx", "refined", "before_release", "after_release")
#: the sections (paths) that held a copy of the sample time in version 1
V1_TS_PATHS = (("source",), ("arx",), ("refined",), ("before_release",), ("after_release",),
               ("release_disturbance", "model"), ("dmc_tuning",), ("rls",))
_ARX_KEYS = ("na", "nb", "nk", "a", "b")
#: the version-1 sections that had to hold a ts_s
_V1_TS_REQUIRED = (*ARX_SECTIONS, "release_disturbance", "dmc_tuning")


def check_sample_time(where: str, v) -> float:
    """A sample time in seconds inside :data:`TS_RANGE_S`."""
    ts = finite(where, v)
    lo, hi = TS_RANGE_S
    if not lo <= ts <= hi:
        raise SchemaError(f"{where} = {v!r}: expected a sample time of {lo:g}..{hi:g} s")
    return ts


@dataclass(frozen=True)
class ArxSection:
    """One ARX model of the file: ``A(q) y = B(q) u(t - nk) + offset`` at the file's ``ts_s``.

    ``info``: what the writer adds beside the coefficients (stability, DC
    gain, poles, time constants, fits), kept as written.
    """

    na: int
    nb: int
    nk: int
    a: tuple
    b: tuple
    offset: float | None = None
    info: dict = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        return {"na": self.na, "nb": self.nb, "nk": self.nk, "a": list(self.a), "b": list(self.b),
                "offset": self.offset, **self.info}

    @classmethod
    def from_dict(cls, d, where: str = "arx") -> "ArxSection":
        """Refuse missing or mistyped orders and coefficients, naming ``where`` and the key."""
        obj(where, d, "an ARX model object (na, nb, nk, a, b)")
        for key in _ARX_KEYS:
            need(d, key, where, "na, nb, nk, a and b")
        if "ts_s" in d:
            raise SchemaError(f"{where} holds its own 'ts_s'; expected the file's one top-level ts_s "
                              f"(schema version {VERSION})")
        na = integer(f"{where}.na", d["na"], 1, MAX_ORDER)
        nb = integer(f"{where}.nb", d["nb"], 1, MAX_ORDER)
        nk = integer(f"{where}.nk", d["nk"], 0, MAX_DELAY_SAMPLES)
        coef = {}
        for key, n in (("a", na), ("b", nb)):
            c = d[key]
            if not isinstance(c, list):
                raise SchemaError(f"{where}.{key} = {c!r}: expected a list of {n} numbers")
            if len(c) != n:
                raise SchemaError(f"{where}.{key} has {len(c)} coefficients, expected n{key} = {n}")
            coef[key] = tuple(finite(f"{where}.{key}[{i}]", x) for i, x in enumerate(c))
        offset = finite(f"{where}.offset", d.get("offset"), null_ok=True)
        info = {k: v for k, v in d.items() if k not in (*_ARX_KEYS, "offset")}
        return cls(na, nb, nk, coef["a"], coef["b"], offset, info)

    def coefficients(self) -> list[tuple[str, float]]:
        """``[("a1", a1), ..., ("a<na>", ...), ("b1", b1), ..., ("b<nb>", ...)]``, of whatever order."""
        return ([(f"a{i + 1}", v) for i, v in enumerate(self.a)]
                + [(f"b{i + 1}", v) for i, v in enumerate(self.b)])


def _check_foptd(fo) -> dict:
    obj("foptd", fo, "an object with K, tau_s, delay_s")
    for key in ("K", "tau_s", "delay_s"):
        finite(f"foptd.{key}", need(fo, key, "foptd", "K, tau_s and delay_s"))
    if fo["tau_s"] <= 0:
        raise SchemaError(f"foptd.tau_s = {fo['tau_s']!r}: expected a positive time constant")
    if fo["delay_s"] < 0:
        raise SchemaError(f"foptd.delay_s = {fo['delay_s']!r}: expected a delay >= 0 s")
    return fo


def _check_dmc(dt) -> dict:
    obj("dmc_tuning", dt, "an object with p, c, k")
    for key in ("p", "c", "k"):
        need(dt, key, "dmc_tuning", "p, c and k (the file's ts_s is its sample time)")
    if "ts_s" in dt:
        raise SchemaError("dmc_tuning holds its own 'ts_s'; expected the file's one top-level ts_s")
    p = integer("dmc_tuning.p", dt["p"], 1, MAX_HORIZON)
    integer("dmc_tuning.c", dt["c"], 1, p)
    integer("dmc_tuning.k", dt["k"], 0, MAX_DELAY_SAMPLES + 1)
    return dt


@dataclass(frozen=True)
class ModelFile:
    """A model file's content (version 2); see the module docstring and docs/formats.md.

    ``sections``: the file's other top-level keys, as written (a newer
    logtool may add some; they are kept).
    """

    ts_s: float
    arx: ArxSection
    preferred: str
    refined: ArxSection | None = None
    before_release: ArxSection | None = None
    after_release: ArxSection | None = None
    release_disturbance: dict | None = None
    foptd: dict | None = None
    dmc_tuning: dict | None = None
    sections: dict = field(default_factory=dict, compare=False)

    # ------------------------------------------------------------------ the rule
    @property
    def preferred_section(self) -> ArxSection:
        """The model to use (replay, report, summaries): the section named by ``preferred``.

        The writer (``logtool identify``) names ``refined`` only when the
        output-error refinement beats the least-squares ARX on validation
        (else ``arx``), and always writes ``preferred``, so a file names the
        section it means.  A version-1 file without ``preferred`` is migrated
        to ``arx``: the writer's model unless a refinement was chosen, never a
        ``refined`` section that was not.
        """
        return self.refined if self.preferred == "refined" else self.arx

    def section(self, name: str) -> ArxSection | None:
        """The ARX section ``name`` (``arx``, ``refined``, ``before_release``, ``after_release``,
        ``release_disturbance`` for its model), None when the file has none."""
        if name == "release_disturbance":
            m = (self.release_disturbance or {}).get("model")
            return ArxSection.from_dict(m, "release_disturbance.model") if m is not None else None
        if name not in ARX_SECTIONS:
            raise KeyError(name)
        return getattr(self, name)

    def arx_dict(self, name: str | None = None) -> dict | None:
        """Section ``name`` (default: the preferred one) as ``ArxModel.from_dict`` takes it, with ``ts_s``."""
        s = self.preferred_section if name is None else self.section(name)
        if s is None:
            return None
        return {k: s.to_dict()[k] for k in _ARX_KEYS} | {"ts_s": self.ts_s, "offset": s.offset or 0.0}

    def dmc_dict(self) -> dict | None:
        """``dmc_tuning`` with the file's ``ts_s`` (as ``DmcTuning.from_dict`` takes it), None when absent."""
        return None if self.dmc_tuning is None else dict(self.dmc_tuning, ts_s=self.ts_s)

    def get(self, key: str, default=None):
        """A top-level key of the document (typed sections as their dictionaries)."""
        return self.to_dict().get(key, default) if key in _TYPED else self.sections.get(key, default)

    # ------------------------------------------------------------------ dicts
    def to_dict(self) -> dict:
        """The document (version 2, without the schema header), JSON-ready."""
        d = {"ts_s": self.ts_s, "preferred": self.preferred}
        for name in ARX_SECTIONS:
            s = getattr(self, name)
            d[name] = None if s is None else s.to_dict()
        d.update(release_disturbance=self.release_disturbance, foptd=self.foptd, dmc_tuning=self.dmc_tuning)
        return to_jsonable({**d, **self.sections})

    @classmethod
    def from_dict(cls, d: dict) -> "ModelFile":
        """A version-2 document (header optional); every required key missing is a :class:`SchemaError` naming it.

        Required: ``ts_s``, ``arx``, ``preferred``; checked when present:
        ``refined``, ``before_release``, ``after_release``,
        ``release_disturbance.model``, ``foptd``, ``dmc_tuning``, ``source``.
        """
        obj("model file", d, "a JSON object")
        d = body(d)
        ts = check_sample_time("ts_s", need(d, "ts_s", "model file", "the sample time ts_s (s)"))
        _need_arx(d)
        pref = need(d, "preferred", "model file", f"'preferred': one of {', '.join(PREFERRED)}")
        if pref not in PREFERRED:
            raise SchemaError(f"preferred = {pref!r}: expected one of {', '.join(PREFERRED)}")
        if pref == "refined" and d.get("refined") is None:
            raise SchemaError("preferred = 'refined' but the file has no 'refined' model")
        arx = {k: (ArxSection.from_dict(d[k], k) if d.get(k) is not None else None) for k in ARX_SECTIONS}
        rd = d.get("release_disturbance")
        if rd is not None and obj("release_disturbance", rd, "an object").get("model") is not None:
            ArxSection.from_dict(rd["model"], "release_disturbance.model")
        src = d.get("source")
        if src is not None:
            logs = src.get("logs", []) if isinstance(src, dict) else None
            if not isinstance(logs, list) or not all(isinstance(x, dict) for x in logs):
                raise SchemaError(f"source = {src!r:.80}: expected an object whose 'logs' is a list of objects")
        fo = None if d.get("foptd") is None else _check_foptd(d["foptd"])
        dt = None if d.get("dmc_tuning") is None else _check_dmc(d["dmc_tuning"])
        rest = {k: v for k, v in d.items() if k not in _TYPED}
        return cls(ts, arx["arx"], pref, arx["refined"], arx["before_release"], arx["after_release"],
                   rd, fo, dt, rest)


_TYPED = ("ts_s", "preferred", *ARX_SECTIONS, "release_disturbance", "foptd", "dmc_tuning")


def _need_arx(d: dict) -> None:
    if "arx" not in d:
        raise SchemaError("model file has no 'arx' section; expected the output of logtool identify")


def _at(d: dict, path: tuple):
    for key in path:
        if not isinstance(d, dict):
            return None
        d = d.get(key)
    return d


def migrate_v1(d: dict) -> dict:
    """A version-1 document (``ts_s`` in every section) as version 2 (``ts_s`` once, at the top).

    Every copy (:data:`V1_TS_PATHS`) must agree (to 1e-9 relative); two that
    differ are a :class:`SchemaError` naming both.  A file without
    ``preferred`` gets ``arx`` (see :attr:`ModelFile.preferred_section`).
    The pipeline builds its document in this shape too and collapses it here.
    """
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in body(d).items()}
    _need_arx(d)
    if isinstance(d.get("release_disturbance"), dict) and isinstance(d["release_disturbance"].get("model"), dict):
        d["release_disturbance"]["model"] = dict(d["release_disturbance"]["model"])
    found = []
    for path in V1_TS_PATHS:
        sec = _at(d, path)
        name = ".".join(path)
        if isinstance(sec, dict) and path[0] in _V1_TS_REQUIRED:
            # version 1 required a sample time in each model section
            keys = ("p", "c", "k") if path == ("dmc_tuning",) else _ARX_KEYS
            for key in (*keys, "ts_s"):
                need(sec, key, name, f"{', '.join(keys)} and ts_s (schema version 1)")
        if isinstance(sec, dict) and "ts_s" in sec:
            found.append((f"{name}.ts_s", check_sample_time(f"{name}.ts_s", sec["ts_s"])))
            if path != ("source",):
                del sec["ts_s"]
    if not found:
        raise SchemaError("model file (schema version 1) has no ts_s in any section; expected the sample "
                          "time in source.ts_s and arx.ts_s")
    first_where, ts = found[0]
    for where, v in found[1:]:
        if not math.isclose(v, ts, rel_tol=1e-9):
            raise SchemaError(f"model file (schema version 1): {where} = {v!r} but {first_where} = {ts!r}; "
                              "expected one sample time for the whole file")
    if isinstance(d.get("source"), dict):
        d["source"].pop("ts_s", None)
    d.setdefault("preferred", "arx")
    if d["preferred"] is None:
        d["preferred"] = "arx"
    return {"ts_s": ts, **d}


def model_file_from_document(doc: dict) -> ModelFile:
    """A ``logtool.model`` document of version 2, or of version 1 migrated (:func:`migrate_v1`)."""
    version = check_version(doc, SCHEMA, VERSION, MIGRATES_FROM)
    return ModelFile.from_dict(migrate_v1(doc) if version == 1 else doc)


def read_model_file(path: str | Path) -> ModelFile:
    """Read a model file (version 2, or 1 migrated); every refusal names the file and the field."""
    return read_document(path, SCHEMA, (*MIGRATES_FROM, VERSION), model_file_from_document)


def write_model_file(model: ModelFile, path: str | Path) -> Path:
    """Write ``model`` as a version-2 file, atomically."""
    return write_json(path, model.to_dict(), SCHEMA, VERSION)


__all__ = ["SCHEMA", "VERSION", "MIGRATES_FROM", "MAX_ORDER", "MAX_DELAY_SAMPLES", "TS_RANGE_S", "MAX_HORIZON",
           "PREFERRED", "ARX_SECTIONS", "ArxSection", "ModelFile", "check_sample_time", "migrate_v1",
           "model_file_from_document", "read_model_file", "write_model_file"]
