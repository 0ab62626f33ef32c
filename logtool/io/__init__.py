"""Reading flight logs: DataFlash binary (fast path), DataFlash text, MAVLink tlog.

:func:`read_log` is the entry point; it returns a :class:`Log`.  Every problem
with the file itself is a :class:`~logtool.errors.LogFormatError` whose
message is the one line the CLI prints; damage that can be read around
(a cut-off end, garbage, a message id without FMT) is a
:class:`~logtool.errors.LogDamageWarning` saying how many bytes were dropped.

The reader's contract, for any bytes at all (tested by ``benchmarks/fuzz.py``,
a short run of which is in the test suite, and by ``tests/corpus/``):

* :func:`read_log`, ``log[t]`` for every ``t`` in ``log.types``,
  ``log.units(t)``, every channel of :mod:`logtool.channels`, the event
  extraction of :mod:`logtool.events` and the ``inspect`` summary either
  return or raise :class:`~logtool.errors.LogFormatError`
  (:class:`~logtool.errors.ChannelError` for a type or channel the log does
  not have), whose message names the problem in the log's terms (bytes,
  message types, FMT fields), never a Python error text.  Nothing else is
  raised; the file is closed on every path that raises.
* A malformed or conflicting FMT drops that type (and only it), with a
  ``LogDamageWarning`` naming it, and the rest of the log is read: a length
  that disagrees with the format, an unknown format character, a name or
  columns that are not ASCII identifiers, repeated or excess columns, a type
  redefined with another format or length, one name under two ids (the id
  with messages is kept), a ``TimeUS``/``TimeMS`` field that is not an
  integer.  FMT's own layout is DataFlash's, whatever the log says.
* ``log.counts``, ``log.types`` and the decoded tables agree (a table has
  ``counts[t]`` rows).
* A binary log's column holds its format character's values exactly, in a
  dtype that does not wrap in ordinary arithmetic
  (:func:`logtool.io.dataflash.column_dtype`): integers are signed and twice
  the width they are stored in (``B`` int16, ``H`` int32, ``I`` int64; the
  8-byte ``q``/``Q`` int64, ``Q`` uint64 only when a value is 2**63 or more),
  so ``RCOU.C1 - 1500`` and ``RCIN.C9.diff()`` are pymavlink's Python-int
  arithmetic.  The narrow storage is kept where it costs nothing in
  correctness: floats keep their width (``f`` float32; the scaled
  ``c/C/e/E/L`` float64, as pymavlink scales them), the messages are gathered
  in their stored layout and widened column by column, and the offsets are the
  only per-message index; a table takes at most about twice the room of its
  messages (the channels of :mod:`logtool.channels` are float64).
* The DataFlash walker and formats are logtool's own
  (:mod:`logtool.io._index`): a message's length is that of its type's latest
  FMT before it, as pymavlink reads a log; where the chain of lengths breaks
  (garbage, an id without FMT, a message cut off) the walk resumes at the next
  message that ends where another header starts, and the bytes skipped are
  the ones the warning counts.  pymavlink reads text logs and tlogs, and its
  binary reader is the reference the reader is tested against value for value
  (``tests/test_io_equality.py``, every shared log).
* numpy's floating-point warnings (a damaged float becoming NaN or inf) do not
  reach the caller.
* Bounded work: a case stays within 256 MB plus 16 times the file size of
  address space beyond the process's own, and within 10 s plus 10 s per MB
  (the fuzzer's limits; measured typical cost is far lower: a few tens of
  ms for a 50 kB log, about 0.3 s for a 1.7 MB one).
* A FIFO, a device, a socket or an unreadable file is refused with one line
  before anything opens it (:func:`logtool._jsonio.input_file`).
"""

from __future__ import annotations


from .._jsonio import input_file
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
        Missing file, directory, special file (FIFO, device, socket), no read
        permission, empty file, or not a log of a known kind (the module
        docstring states the whole contract).
    """
    p = input_file(path, "a DataFlash .bin log")  # a FIFO or a device never blocks here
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
