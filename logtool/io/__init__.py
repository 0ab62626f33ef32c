"""Reading flight logs: DataFlash binary (fast path), DataFlash text, MAVLink tlog.

:func:`read_log` is the entry point; it returns a :class:`Log`.  Every problem
with the file itself is a :class:`~logtool.errors.LogFormatError` whose
message is the one line the CLI prints; damage that can be read around
(a cut-off end, garbage, a message id without FMT) is a
:class:`~logtool.errors.LogDamageWarning` saying how many bytes were dropped.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import LogFormatError
from .dataflash import Log, read_binary

__all__ = ["Log", "read_log"]


def read_log(path, types=None, progress=None) -> Log:
    """Read a flight log.

    Parameters
    ----------
    path : str or path-like
        A DataFlash binary log (``.bin``, any name whose bytes start like
        one), a DataFlash text log (``.log``) or a MAVLink telemetry log
        (``.tlog``).
    types : iterable of str, optional
        Message types to decode now; others are decoded when first asked for
        (``log["X"]``).  Parameters, MSG and FMTU are always read.
    progress : callable, optional
        Called with the fraction done (0..1) while reading.

    Raises
    ------
    LogFormatError
        Missing file, directory, empty file, or not a log of a known kind.
    """
    p = Path(os.fspath(path))
    if not p.exists():
        raise LogFormatError(f"{p}: no such file (expected a DataFlash .bin log)")
    if p.is_dir():
        raise LogFormatError(f"{p}: is a directory, expected a DataFlash .bin log file")
    try:
        size = p.stat().st_size
        with open(p, "rb") as f:
            head = f.read(8000)
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if size == 0:
        raise LogFormatError(f"{p}: empty file, expected a DataFlash .bin log")
    types = None if types is None else list(types)
    suffix = p.suffix.lower()
    if head[:2] == b"\xa3\x95":
        return read_binary(p, types, progress)
    # a tlog is (8-byte time stamp, MAVLink packet)*; the packet's magic is 0xFD or 0xFE
    if suffix == ".tlog" or (suffix != ".bin" and head[8:9] in (b"\xfd", b"\xfe")):
        from ._slow import read_tlog

        return read_tlog(p, types, progress)
    if b"FMT," in head:
        from ._slow import read_text

        return read_text(p, types, progress)
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        raise LogFormatError(f"{p}: is a PNG image, expected a DataFlash .bin log")
    try:
        head.decode("utf-8")
        looks_text = all(b >= 9 for b in head[:512])
    except UnicodeDecodeError:
        looks_text = False
    if looks_text:
        raise LogFormatError(
            f"{p}: is a text file without DataFlash 'FMT,' lines, expected a DataFlash .bin log"
        )
    # Not a clean start: the binary reader resynchronises on the first valid
    # header, and refuses files where too little looks like messages.
    return read_binary(p, types, progress)
