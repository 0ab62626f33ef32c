"""Command-line interface: one module per command, each its own Typer, found lazily by :data:`app`."""

from __future__ import annotations

import os
import signal
import threading

from .. import _interrupted_while_starting

# Ctrl-C while the (slow) imports below run must not print a traceback.
_start_handler = None
if threading.current_thread() is threading.main_thread():
    _start_handler = signal.signal(signal.SIGINT, _interrupted_while_starting)
    if _start_handler is _interrupted_while_starting:  # set by logtool/__init__ for the command
        _start_handler = signal.default_int_handler

# The CLI's matrices are small and its parallelism is in processes (--jobs): one
# BLAS thread per process avoids oversubscribing the cores (measured: identify
# --each --jobs 2 on the 24 sample flights 3.7 s -> 2.5 s, one-hour flight 2.3 -> 2.1 s).
# Set before numpy is first imported; a value the user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .app import app  # noqa: E402

# Each command module (app.COMMANDS) is imported only when its command is parsed
# (app.LazyGroup), and imports its numerics only when it runs: ``logtool --help``,
# ``logtool CMD --help`` and a usage error import none.

if _start_handler is not None:
    signal.signal(signal.SIGINT, _start_handler)


def main() -> None:
    """Console-script entry point; Ctrl-C exits quietly with status 130."""
    try:
        app(prog_name="logtool")
    except KeyboardInterrupt:  # between the commands' own handling (app.py) and here
        raise SystemExit(130) from None
