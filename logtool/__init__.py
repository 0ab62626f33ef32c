"""logtool: post-flight review of ArduPilot delivery-quadrotor flights.

The pipeline, one subpackage per layer: :mod:`logtool.io` (DataFlash logs),
:mod:`logtool.channels` and :mod:`logtool.events` (signals and what happened),
:mod:`logtool.sysid` (ARX221, FOPTD, RLS), :mod:`logtool.control` (PID, MRAC,
DMC, ADMC), :mod:`logtool.replay` (closed loop on the identified model),
:mod:`logtool.metrics` (the seed's indices), :mod:`logtool.report` (figures and
HTML), and :mod:`logtool.cli` (the ``logtool`` command).
"""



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
