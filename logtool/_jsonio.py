"""JSON files with a schema version, written atomically.

Results are frozen dataclasses with ``to_dict()`` / ``from_dict()``; this module
puts them on disk as JSON (never pickle) with ``{"schema": NAME, "schema_version":
N}`` at the top, and reads them back refusing another schema or version.
Writes go to a temporary file in the same folder, renamed into place, so a
failed write never leaves a half file over a good one.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import LogFormatError, OutputError, SchemaError


_SPECIAL = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
            (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def input_file(path: str | os.PathLike, expected: str) -> Path:
    """``path`` as a regular, readable file, or one :class:`LogFormatError` line saying what it is.

    Checked with ``stat`` before anything opens it, so that a FIFO without a
    writer, a device such as ``/dev/zero`` or a socket never blocks a read.
    ``expected`` names what the file should have been ("a DataFlash .bin log").
    """
    p = Path(os.fspath(path))
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise LogFormatError(f"{p}: no such file (expected {expected})") from None
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read ({exc.strerror or exc}); expected {expected}") from None
    if stat.S_ISDIR(st.st_mode):
        raise LogFormatError(f"{p}: is a directory, expected {expected}")
    for test, kind in _SPECIAL:
        if test(st.st_mode):
            raise LogFormatError(f"{p}: is {kind}, expected {expected} (a regular file)")
    if not os.access(p, os.R_OK):
        raise LogFormatError(f"{p}: cannot read (permission denied); expected {expected}")
    return p


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks (inputs are traced by it)."""
    input_file(path, "a regular file")
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def dataclass_from_json(cls, d: dict):
    """Build dataclass ``cls`` from ``d``, turning JSON ``null`` back into NaN for float fields.

    :func:`to_jsonable` writes NaN as ``null``; this is its inverse for flat
    records of floats (indices, events).
    """
    import dataclasses

    out = {}
    for f in dataclasses.fields(cls):
        v = d.get(f.name)
        out[f.name] = math.nan if v is None and f.type in (float, "float") else v
    return cls(**out)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths and non-finite floats for ``json``.

    NaN and infinities become ``None`` (JSON has no NaN).
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"cannot write {path}: folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix + ".tmp", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


#: The file logtool leaves in a folder it wrote as a whole (``report --out``): what it wrote.
MARKER_NAME = ".logtool-output.json"


def _folder_entries(path: Path) -> set[str]:
    """Every file and folder under ``path``, as paths relative to it ("a", "a/b.png")."""
    return {p.relative_to(path).as_posix() for p in path.rglob("*")}


def _marked_entries(path: Path) -> set[str] | None:
    """What logtool's marker file in ``path`` says it wrote there, or None without a readable marker."""
    try:
        doc = json.loads((path / MARKER_NAME).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return set(files) | {MARKER_NAME}


def _user_entries(path: Path) -> list[str]:
    """What in the existing folder ``path`` logtool did not write (empty: it may be replaced)."""
    entries = _folder_entries(path)
    if not entries:
        return []
    ours = _marked_entries(path) or set()
    # a folder of ours counts as ours when all it holds is ours
    return sorted(e for e in entries if e not in ours)


def check_output_dir(path: str | os.PathLike, overwrite: bool = False) -> None:
    """Refuse now what :func:`atomic_dir` would refuse at the end (a folder of the user's)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"cannot write {path}: it is a file, expected a folder")
    user = _user_entries(path) if path.is_dir() else []
    if user and not overwrite:
        shown = ", ".join(user[:3]) + (f" and {len(user) - 3} more" if len(user) > 3 else "")
        raise OutputError(
            f"--out {path}: the folder holds files logtool did not write ({shown}); "
            "choose a new or empty folder, or pass --overwrite to write logtool's files "
            "into it and keep the others")


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; put it in place on success.

    The folder is replaced as a whole (one rename) when it does not exist, is
    empty, or holds only what logtool wrote there (the files its marker file
    :data:`MARKER_NAME` lists; the marker is written here).  A folder that
    holds anything else is the user's: it is refused with an
    :class:`OutputError` naming what it holds, unless ``overwrite``, in which
    case only logtool's own files are put into it (replacing those of the same
    names, and those its previous marker lists) and everything else is left
    as it was.  Nothing of the user's is ever deleted.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    check_output_dir(path, overwrite)
    user = _user_entries(path) if path.is_dir() else []
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        yield tmp
        written = sorted(_folder_entries(tmp))
        (tmp / MARKER_NAME).write_text(
            json.dumps({"schema": "logtool.output", "schema_version": 1, "files": written}, indent=1)
            + "\n", encoding="utf-8")
        if not user:
            old = None
            if path.exists():
                old = parent / f".{path.name}.old.{os.getpid()}"
                os.replace(path, old)
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        else:
            _merge_into(tmp, path)
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def check_writable(path: str | os.PathLike, what: str = "--out", folder: bool = False) -> Path:
    """Refuse, before any work is done, an output ``path`` that cannot be written.

    A file's folder must exist; a folder (``folder=True``) may be created, so
    its nearest existing ancestor must be a folder.  Writability is probed
    with a temporary file there (removed at once): permission bits do not say
    what a read-only mount or ``/proc`` refuses, and the process may be root.
    """
    p = Path(path)
    if folder:
        if p.exists() and not p.is_dir():
            raise OutputError(f"{what} {p}: is a file, not a folder")
        target = p
        while not target.exists() and target != target.parent:
            target = target.parent
    else:
        if p.is_dir():
            raise OutputError(f"{what} {p}: is a folder, expected a file name")
        target = p.parent if str(p.parent) else Path(".")
        if not target.exists():
            raise OutputError(f"cannot write {p}: folder {target} does not exist")
    if not target.is_dir():
        raise OutputError(f"cannot write {p}: {target} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".logtool-probe.", dir=target)
    except OSError as exc:
        raise OutputError(f"cannot write {p}: cannot create files in {target} ({exc.strerror or exc})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)
    return p


def _merge_into(tmp: Path, path: Path) -> None:
    """Move logtool's files from ``tmp`` into the user's folder ``path``, file by file.

    Files of the previous run (its marker's list) that this run did not write
    again are removed; nothing else of the folder is touched.
    """
    before = (_marked_entries(path) or set()) - {MARKER_NAME}
    new = _folder_entries(tmp)
    for rel in sorted(new):
        src, dst = tmp / rel, path / rel
        if src.is_dir():
            if dst.exists() and not dst.is_dir():
                raise OutputError(f"cannot write {dst}: it is a file, expected a folder")
            dst.mkdir(parents=True, exist_ok=True)
        else:
            if dst.is_dir():
                raise OutputError(f"cannot write {dst}: it is a folder, expected a file")
            os.replace(src, dst)
    for rel in sorted(before - new, reverse=True):  # files first, then their (empty) folders
        stale = path / rel
        with contextlib.suppress(OSError):
            stale.rmdir() if stale.is_dir() else stale.unlink()


def output_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """Create the output folder ``path`` if needed; refuse a path that is a file.

    Every command treats a missing output folder the same way: it is created,
    with its parents (``mkdir -p``).  Commands write only their own named files
    into an existing folder (atomically, :func:`atomic_path`).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {out}: {exc.strerror or exc}") from None
    return out


def write_json(path: str | os.PathLike, payload: dict, schema: str, version: int) -> Path:
    """Write ``payload`` as JSON with its schema name and version, atomically."""
    doc = {"schema": schema, "schema_version": version, **to_jsonable(payload)}
    text = json.dumps(doc, indent=2, allow_nan=False)
    path = Path(path)
    with atomic_path(path) as tmp:
        try:
            tmp.write_text(text + "\n", encoding="utf-8")
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def read_json(path: str | os.PathLike, schema: str, version: int | tuple) -> dict:
    """Read a file written by :func:`write_json`, refusing another schema or version.

    ``version`` may be a tuple of the versions the caller reads (it migrates the older ones).
    """
    versions = (version,) if isinstance(version, int) else tuple(version)
    path = input_file(path, f"a {schema} JSON file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SchemaError(f"{path}: not a JSON {schema} file ({exc})") from None
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        got = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise SchemaError(f"{path}: schema is {got!r}, expected {schema!r}")
    if doc.get("schema_version") not in versions:
        raise SchemaError(
            f"{path}: {schema} schema version {doc.get('schema_version')!r}, "
            f"this logtool reads version {' or '.join(str(v) for v in versions)}"
        )
    return doc
