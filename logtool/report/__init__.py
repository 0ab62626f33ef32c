"""The post-flight review report: figures (the only place logtool draws) and the HTML page.

* :mod:`logtool.report.figures`: one function per figure of the seed, taking arrays.
* :mod:`logtool.report.data`: reads results/model files, gathers rows and arrays.
* :mod:`logtool.report.html`: the self-contained page.
* :func:`build_report`: all of it into a folder (``logtool report``).
"""

from .build import build_report, render
from .data import load_inputs

__all__ = ["build_report", "render", "load_inputs"]
