"""The files logtool writes and reads back, one module per format.

:mod:`~logtool.formats.model` (``logtool.model``, the model file of
``logtool identify``), :mod:`~logtool.formats.results` (``logtool.results``,
``logtool evaluate``'s ``results.json``) and :mod:`~logtool.formats.truth`
(``logtool.truth``, the simulator's ``<log>.truth.json`` sidecar): each a
frozen dataclass with ``to_dict`` / ``from_dict``, its schema name and
version declared once there, its reader and its (atomic) writer.  A missing
required key is a :class:`~logtool.errors.SchemaError` naming it.

The layer sits just above ``_jsonio`` (below ``io``, ``sysid`` and everything
that reads the files) and holds plain fields: it imports no numerics.
docs/formats.md documents every field with its unit.  Which sections hold
a model of which kind is the model-kind table, :mod:`~logtool.formats.kinds`
(imported here so that its rows' sections are typed wherever a model file
is read).
"""

from . import kinds as kinds  # noqa: F401 - the table's rows register their sections
