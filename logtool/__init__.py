"""logtool: post-flight review of ArduPilot delivery-quadrotor flights.

The pipeline, one subpackage per layer: :mod:`logtool.io` (DataFlash logs),
:mod:`logtool.channels` and :mod:`logtool.events` (signals and what happened),
:mod:`logtool.sysid` (ARX221, FOPTD, RLS), :mod:`logtool.control` (PID, MRAC,
DMC, ADMC), :mod:`logtool.replay` (closed loop on the identified model),
:mod:`logtool.metrics` (the seed's indices), :mod:`logtool.report` (figures and
HTML), and :mod:`logtool.cli` (the ``logtool`` command).
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("logtool")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"


def read_log(path, types=None, progress=None):
    """Read a DataFlash log; see :func:`logtool.io.read_log`."""
    from .io import read_log as _read_log

    return _read_log(path, types=types, progress=progress)


__all__ = ["read_log", "__version__"]
