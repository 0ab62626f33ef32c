"""The data model: the files logtool writes and reads back, one module per format.

:mod:`~logtool.formats.model` (``logtool.model``, the model file of
``logtool identify``), :mod:`~logtool.formats.results` (``logtool.results``,
``logtool evaluate``'s ``results.json``, and its records, :class:`ReplayRecord`),
:mod:`~logtool.formats.truth` (``logtool.truth``, the simulator's
``<log>.truth.json`` sidecar) and :mod:`~logtool.formats.reproduce`
(``logtool.reproduce``, ``reproduce.json``): each frozen dataclasses with
``to_dict`` / ``from_dict``, its schema name and version declared once there,
its reader and its (atomic) writer.  Sections are declared field by field
(:mod:`~logtool.formats._sections`): a missing required key, a wrong type, a NaN
where a finite number is needed, is a :class:`~logtool.errors.SchemaError`
naming it.

The layer sits just above ``_jsonio`` (below ``io``, ``sysid`` and everything
that reads the files) and holds plain fields: it imports no numerics.
docs/formats.md documents every field with its unit.  Which sections hold
a model of which kind is the model-kind table, :mod:`~logtool.formats.kinds`
(imported here so that its rows' sections are typed wherever a model file
is read).
"""

from . import kinds as kinds  # noqa: F401 - the table's rows register their sections
