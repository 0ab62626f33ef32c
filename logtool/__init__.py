"""logtool: post-flight review of ArduPilot delivery-quadrotor flights.

The pipeline, one subpackage per layer: :mod:`logtool.io` (DataFlash logs),
:mod:`logtool.channels` and :mod:`logtool.events` (signals and what happened),
:mod:`logtool.sysid` (ARX221, FOPTD, RLS), :mod:`logtool.control` (PID, MRAC,
DMC, ADMC), :mod:`logtool.replay` (closed loop on the identified model),
:mod:`logtool.metrics` (the seed's indices), :mod:`logtool.report` (figures and
HTML), and :mod:`logtool.cli` (the ``logtool`` command).
"""

import _signal  # the C module: ``signal`` imports enum, too slow for the first moments
import os as _os
import sys as _sys


def _interrupted_while_starting(signum, frame):  # nothing to clean up yet: leave quietly
    _os._exit(130)


# The ``logtool`` command: Ctrl-C while the imports run exits quietly with 130
# (logtool.cli puts Python's handler back once they are done).  Importing the
# library from a program of another name leaves its handlers alone.
if (_os.path.basename(_sys.argv[0]) if _sys.argv and _sys.argv[0] else "") == "logtool":
    try:
        _signal.signal(_signal.SIGINT, _interrupted_while_starting)
    except ValueError:  # not the main thread
        pass


def __getattr__(name: str):
    # importlib.metadata costs ~45 ms: only ``--version`` and the report's footer ask
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("logtool")
        except PackageNotFoundError:  # running from a source tree without install
            return "0.0.0+unknown"
    raise AttributeError(f"module 'logtool' has no attribute {name!r}")


def read_log(path, types=None, progress=None):
    """Read a DataFlash log; see :func:`logtool.io.read_log`."""
    from .io import read_log as _read_log

    return _read_log(path, types=types, progress=progress)


__all__ = ["read_log", "__version__"]
