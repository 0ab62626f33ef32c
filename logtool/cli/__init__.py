"""Command-line interface: one module per command, registered on :data:`app`."""

from __future__ import annotations

import os

# The CLI's matrices are small and its parallelism is in processes (--jobs): one
# BLAS thread per process avoids oversubscribing the cores (measured: identify
# --each --jobs 2 on the 24 sample flights 3.7 s -> 2.5 s, one-hour flight 2.3 -> 2.1 s).
# Set before numpy is first imported; a value the user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .app import app  # noqa: E402

# Each command module (app.COMMANDS) is imported, and registers itself on ``app``,
# only when its command runs: ``logtool --help`` imports no numerics.


def main() -> None:
    """Console-script entry point."""
    try:
        app(prog_name="logtool")
    except KeyboardInterrupt:  # Ctrl-C before a command runs (while importing)
        raise SystemExit(130) from None
