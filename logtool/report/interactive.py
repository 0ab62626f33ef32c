"""Interactive figures of the report pages: Bokeh, embedded to work offline from ``file://``.

Why Bokeh (not Plotly): it is what PX4's Flight Review draws its per-flight pages
with, linked time axes are one shared ``Range1d`` in Python, and BokehJS is about
1.3 MB (the core bundle, the only one the pages load) against Plotly's 3.5 MB, which keeps
the whole demo report folder under its 10 MB budget.

The convention every page follows:

* BokehJS is copied once into ``<report>/static/`` (:func:`write_static`), and each
  page loads it by a relative ``<script src>`` (:func:`head`), so nothing leaves
  ``file://`` and the folder can be moved or zipped whole.
* A figure is built by a function that takes arrays and returns a Bokeh model; the
  page embeds all its models with one :func:`embed` call (one ``<script>`` and one
  ``<div>`` per model), so linked ranges across a page's panels keep working.
* Every interactive figure keeps a static PNG beside it (matplotlib, ``figures.py``)
  for print and for readers without JavaScript, inside ``<noscript>``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import bokeh
from bokeh.document import Document
from bokeh.embed import components
from bokeh.model import Model

#: The folder, relative to the report folder, that holds BokehJS.
STATIC_DIR = "static"

#: The BokehJS bundles the pages load: the core only.  No page uses Bokeh's widgets or data
#: tables (the fleet dashboard's drift table sorts by a few lines of its own script), and the two
#: bundles would add 0.68 MB to every report folder.
BUNDLES = ("bokeh",)

#: A colour-blind-safe palette (Okabe and Ito, 2008), in a fixed order.
_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
# Bokeh's model ids ("p1006"), counted over the whole process: quoted, in the JSON and the divs.
_MODEL_ID = re.compile(r'(?<=["\'])p\d+(?=["\'])')

OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000")


def _bundle_name(bundle: str) -> str:
    return f"{bundle}-{bokeh.__version__}.min.js"


def _bundle_source(bundle: str) -> Path:
    return Path(bokeh.__file__).parent / "server" / "static" / "js" / f"{bundle}.min.js"


def static_files() -> dict[str, bytes]:
    """The files :func:`write_static` writes: name relative to the report folder, bytes."""
    return {f"{STATIC_DIR}/{_bundle_name(b)}": _bundle_source(b).read_bytes() for b in BUNDLES}


def write_static(out_dir: str | os.PathLike) -> list[str]:
    """Copy BokehJS into ``out_dir/static/`` and return the names written (relative).

    The report's own writer (temporary folder, then swapped in) calls this on the
    temporary folder, so the copies take part in its all-or-nothing write.
    """
    out = Path(out_dir)
    (out / STATIC_DIR).mkdir(parents=True, exist_ok=True)
    names = []
    for name, data in static_files().items():
        (out / name).write_bytes(data)
        names.append(name)
    return names


def head(prefix: str = "") -> str:
    """The ``<script>`` tags a page puts in its ``<head>``; ``prefix`` reaches the report folder.

    A page in the report folder itself uses ``prefix=""``, one in a sub-folder ``"../"``.
    """
    return "\n".join(f'<script src="{prefix}{STATIC_DIR}/{_bundle_name(b)}"></script>' for b in BUNDLES)


def embed(models: Sequence[Model]) -> tuple[str, list[str]]:
    """One ``<script>`` for the page and one ``<div>`` per model, in order.

    Call once per page with all its models, so models that share a range stay linked.
    Bokeh names the page's elements by random UUIDs; they are renumbered in order of
    appearance (``lt-1``, ``lt-2``, ...), and its model ids, counted over the whole
    process, likewise (``m1``, ``m2``, ...), so the same page is the same bytes.
    """
    if not models:
        return "", []
    models = list(models)
    if all(m.document is None for m in models):
        # Bokeh's components() adds each root to a new document, and each addition walks every model
        # of the document again (quadratic in the roots: 3 s of a fleet dashboard's 17 charts); added
        # under one freeze, the walk is done once. components() then takes that document as it is.
        doc = Document()
        with doc.models.freeze():
            for m in models:
                doc.add_root(m)
    script, divs = components(models)
    names: dict[str, str] = {}

    def _rename(m: re.Match) -> str:
        return names.setdefault(m.group(0), f"lt-{len(names) + 1}")

    ids: dict[str, str] = {}

    def _model(m: re.Match) -> str:
        return ids.setdefault(m.group(0), f"m{len(ids) + 1}")

    divs = [_MODEL_ID.sub(_model, _UUID.sub(_rename, d)) for d in divs]
    return _MODEL_ID.sub(_model, _UUID.sub(_rename, script)), divs
