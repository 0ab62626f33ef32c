"""Command-line interface: one module per command, each its own Typer, found lazily by :data:`app`."""

from __future__ import annotations

import atexit
import os
import signal
import sys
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
    """The command line, for a caller that goes on afterwards; Ctrl-C exits quietly with status 130."""
    try:
        app(prog_name="logtool")
    except KeyboardInterrupt:  # between the commands' own handling (app.py) and here
        raise SystemExit(130) from None


def run() -> None:
    """The ``logtool`` program (console script, ``python -m logtool``): :func:`main`, then out of the
    process without the interpreter's teardown (:func:`_leave`)."""
    try:
        main()
    except SystemExit as exc:
        _leave(exc.code)
        raise


def _leave(code) -> None:
    """End the process now with ``code`` once the exit functions have run and the output is flushed.

    The interpreter's teardown (freeing every module and object) takes 0.3-0.6 s after
    ``identify`` of a one-hour flight, scipy's and pandas' modules most of it, and does
    nothing a user can see.  The exit functions (``atexit``: temporary folders, logging,
    multiprocessing) run as at a normal exit.  Returns (a normal exit follows) when another
    thread is running (a normal exit waits for it), when the code is not a number (Python
    prints it), when flushing fails (a closed pipe: Python reports it), or with
    ``LOGTOOL_FULL_EXIT`` set.
    """
    if code is None:
        code = 0
    if (not isinstance(code, int) or isinstance(code, bool) or threading.active_count() > 1
            or os.environ.get("LOGTOOL_FULL_EXIT") or not hasattr(atexit, "_run_exitfuncs")):
        return
    try:
        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except Exception:  # noqa: BLE001 -- the normal exit reports what went wrong
        return
    os._exit(code & 0xFF)  # as a normal exit: the status modulo 256
