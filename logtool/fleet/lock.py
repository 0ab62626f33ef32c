"""The dataset's writer lock: one ``fleet ingest``, ``compact`` or ``check --repair`` at a time.

The lock is the file ``DATASET/_lock.json``, created with ``O_CREAT | O_EXCL``
(atomic on a local and on an NFSv3+ file system) and holding the holder's pid,
host, command and start time.  A second writer refuses with one line naming
the holder, or, with ``wait``, polls until the lock is free.  A lock whose
holder is a dead process on this host (a killed run) is stale: it is taken
over with a warning.  A lock held from another host is never taken over (its
process cannot be checked from here): remove the file by hand once that run is
known to be gone.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import socket
import time
import warnings
from pathlib import Path

from ..errors import LogtoolWarning, OutputError

LOCK_NAME = "_lock.json"
#: Seconds between two looks at a held lock (``wait``).
POLL_S = 0.2


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _holder(path: Path) -> dict | None:
    """The lock's content, ``{}`` when it cannot be read (being written, damaged), None when there is none."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError:
        return {}
    try:
        doc = json.loads(text)
    except ValueError:
        return {}
    return doc if isinstance(doc, dict) else {}


def describe(doc: dict) -> str:
    """``pid 123 on host h (fleet ingest since 2026-...)`` of a lock's content."""
    return (f"pid {doc.get('pid', '?')} on host {doc.get('host', '?')} "
            f"({doc.get('command', '?')} since {doc.get('started_utc', '?')})")


def _stale(doc: dict) -> bool:
    pid = doc.get("pid")
    return (doc.get("host") == socket.gethostname() and isinstance(pid, int) and not isinstance(pid, bool)
            and pid > 0 and pid != os.getpid() and not _alive(pid))


def _try_create(path: Path, command: str) -> bool:
    doc = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
           "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(json.dumps(doc))
    return True


@contextlib.contextmanager
def dataset_lock(root: str | os.PathLike, command: str, wait: bool = False):
    """Hold the writer lock of the dataset ``root`` for the ``with`` block (module docstring)."""
    path = Path(root) / LOCK_NAME
    while not _try_create(path, command):
        doc = _holder(path)
        if doc is None:  # released between the two looks
            continue
        if _stale(doc):
            warnings.warn(LogtoolWarning(f"{root}: taking over the lock of a run that is gone ({describe(doc)})"),
                          stacklevel=3)
            path.unlink(missing_ok=True)
            continue
        if not wait:
            raise OutputError(f"{root}: the dataset is in use by {describe(doc)}; wait for it to end "
                              f"(or run with --wait), or remove {path} if that run is known to be gone")
        time.sleep(POLL_S)
    try:
        yield path
    finally:
        doc = _holder(path)
        if doc is not None and doc.get("pid") == os.getpid() and doc.get("host") == socket.gethostname():
            path.unlink(missing_ok=True)
