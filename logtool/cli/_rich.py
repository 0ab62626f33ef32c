"""rich's classes the commands print with, imported when first called.

rich takes about as long to import as typer (``rich.console`` and ``rich.progress``);
a command's ``--help`` and usage errors need neither, so a command module takes
``Console``, ``Table`` and the progress bar's parts from here: each name makes the
rich object it stands for, importing rich then (``benchmarks/cli_startup.py``).
"""

from __future__ import annotations

import importlib


def _lazy(module: str, name: str):
    def make(*args, **kwargs):
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    make.__name__ = make.__qualname__ = name
    make.__doc__ = f"``{module}.{name}(...)``, rich imported on the first call."
    return make


Console = _lazy("rich.console", "Console")
Table = _lazy("rich.table", "Table")
Progress = _lazy("rich.progress", "Progress")
BarColumn = _lazy("rich.progress", "BarColumn")
MofNCompleteColumn = _lazy("rich.progress", "MofNCompleteColumn")
TextColumn = _lazy("rich.progress", "TextColumn")
TimeElapsedColumn = _lazy("rich.progress", "TimeElapsedColumn")
