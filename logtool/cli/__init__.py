"""Command-line interface: one module per command, registered on :data:`app`."""

from __future__ import annotations

import os

# The CLI's matrices are small and its parallelism is in processes (--jobs): one
# BLAS thread per process avoids oversubscribing the cores (measured: identify
# --each --jobs 2 on the 24 sample flights 3.7 s -> 2.5 s, one-hour flight 2.3 -> 2.1 s).
# Set before numpy is first imported; a value the user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .app import app

# Each command module registers itself on ``app`` when imported.
from . import inspect as _inspect  # noqa: F401,E402
from . import report  # noqa: E402,F401
from . import identify as _identify  # noqa: E402,F401
from . import evaluate as _evaluate  # noqa: E402,F401
from . import simulate as _simulate  # noqa: E402,F401
from . import fleet as _fleet  # noqa: E402,F401


def main() -> None:
    """Console-script entry point."""
    app(prog_name="logtool")
