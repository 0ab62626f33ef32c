"""The model-kind table: which sections of a model file hold a model of which kind, and what is made of it.

One row (:class:`ModelKind`) per kind of model: its ``name``, the model
file's ``sections`` that hold one, their :class:`~logtool.formats._sections.Section`
dataclass, how a replay plant is made of one (``plant``: ``(section, ts_s)``
-> :class:`logtool.sysid.arx.ArxModel`) and what the report shows of one
(``view``: ``(section, ts_s)`` -> dict).  ``plant`` and ``view`` are named
``"module:function"`` (or given as callables) and imported only when used,
so that this layer imports no numerics.

A new kind is its own module (its Section dataclass, its plant and view
functions) plus one row of :data:`KINDS` (or :func:`register` from a
package or a test): the row's sections not declared by
:class:`~logtool.formats.model.ModelFile` are read, checked and written back
typed (``ModelFile.kind_sections``), :func:`plant_of` builds the replay's
plant and the report lists its view (``logtool.report.data.model_views``).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import LogtoolError, SchemaError
from .model import ARX_SECTIONS, EXTRA_SECTIONS, ArxSection, FoptdSection, ModelFile


@dataclass(frozen=True)
class ModelKind:
    """One row of the model-kind table (module docstring)."""

    name: str
    sections: tuple
    dataclass: type
    plant: str | Callable
    view: str | Callable
    doc: str = ""

    def make_plant(self, section, ts_s: float):
        """The replay plant (an ``ArxModel``) of ``section`` at ``ts_s``."""
        return _resolve(self.plant)(section, ts_s)

    def make_view(self, section, ts_s: float) -> dict:
        """What the report shows of ``section``."""
        return _resolve(self.view)(section, ts_s)


def _resolve(ref: str | Callable) -> Callable:
    if callable(ref):
        return ref
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


#: the table: one row per model kind
KINDS: dict[str, ModelKind] = {k.name: k for k in (
    ModelKind("arx", (*ARX_SECTIONS, "release_disturbance"), ArxSection,
              "logtool.sysid.model:arx_plant", "logtool.report.data:arx_view",
              "A(q) y = B(q) u(t - nk) + offset (ch. 2); release_disturbance: its step-driven model"),
    ModelKind("foptd", ("foptd",), FoptdSection, "logtool.sysid.model:foptd_plant", "logtool.report.data:foptd_view",
              "K e^(-delay s) / (tau s + 1), the preferred model's step response (eq. 3.108-3.109)"),
)}


def _declare(kind: ModelKind) -> None:
    declared = set(ModelFile.__dataclass_fields__)
    for key in kind.sections:
        if key not in declared:
            EXTRA_SECTIONS[key] = kind.dataclass


def register(kind: ModelKind) -> ModelKind:
    """Add ``kind`` to the table (a package's kind, a test's); its undeclared sections become typed."""
    if kind.name in KINDS:
        raise ValueError(f"model kind {kind.name!r} is already in the table")
    _declare(kind)
    KINDS[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove the row ``name`` (and its undeclared sections) from the table."""
    kind = KINDS.pop(name)
    for key in kind.sections:
        if EXTRA_SECTIONS.get(key) is kind.dataclass:
            del EXTRA_SECTIONS[key]


def kind_of(section_key: str) -> ModelKind:
    """The row whose ``sections`` hold ``section_key``."""
    for kind in KINDS.values():
        if section_key in kind.sections:
            return kind
    raise KeyError(section_key)


def plant_of(model: ModelFile, section_key: str) -> Any | None:
    """The replay plant of ``model``'s section ``section_key`` (None when the file has none)."""
    sec = model.section(section_key)
    if sec is None:
        return None
    try:
        return kind_of(section_key).make_plant(sec, model.ts_s)
    except SchemaError:
        raise
    except LogtoolError as exc:  # a plant its kind refuses: the file's, named
        raise SchemaError(f"{section_key}: {exc}") from None


def views_of(model: ModelFile) -> dict:
    """``{section key: view}`` of every model section ``model`` holds, each built by its row."""
    out = {}
    for kind in KINDS.values():
        for key in kind.sections:
            sec = model.section(key)
            if sec is not None:
                out[key] = kind.make_view(sec, model.ts_s)
    return out


for _kind in KINDS.values():
    _declare(_kind)

__all__ = ["ModelKind", "KINDS", "register", "unregister", "kind_of", "plant_of", "views_of"]
