"""The commands' orchestration, between :mod:`logtool.cli` and the numerics.

Here, and not in the numeric packages, files are read and written: logs and
sidecars read, model files, results files and CSV written (atomically,
:mod:`logtool._jsonio`), batches run with one bad input isolated from the
others, and user options checked under the names of the CLI's flags
(:mod:`.flags`).  ``cli/`` parses arguments and prints; the numerics below
(``sysid``, ``control``, ``replay``, ``metrics``) take arrays and read logs
and do no file I/O.

Modules: :mod:`.flags` (parameter names -> flags in messages),
:mod:`.identify` (``logtool identify``, ``--each``), :mod:`.flight` (scoring
real flights at their load releases), :mod:`.evaluate` (the ``logtool
evaluate`` batch and its results files).
"""
