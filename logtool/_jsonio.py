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
import hmac
import json
import math
import os
import re
import secrets
import shutil
import stat
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import LogFormatError, LogtoolWarning, OutputError, SchemaError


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


def finite_floats(values) -> bool:
    """Whether every item of the list or tuple ``values`` is a finite ``float`` (not a bool, an int, a
    numpy scalar): the long series of a model file (half a million samples in a one-hour flight's)
    checked at C speed (the item types by ``map``, the finiteness by numpy), not item by item."""
    return None not in values and finite_floats_or_none(values)


def finite_floats_or_none(values, bound: float | None = None) -> bool:
    """Whether every item of ``values`` is None or a finite ``float`` (within ``+-bound`` when given),
    at C speed as :func:`finite_floats` (a None is the one non-finite value allowed)."""
    if not values:
        return True
    if not set(map(type, values)) <= _FLOAT_OR_NONE:
        return False
    arr = np.array(values, dtype=float)  # None becomes NaN
    finite = np.isfinite(arr)
    if int(np.count_nonzero(~finite)) != values.count(None):
        return False
    return bound is None or not finite.any() or float(np.abs(arr[finite]).max()) <= bound


_FLOAT_OR_NONE = {float, type(None)}


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths and non-finite floats for ``json``.

    NaN and infinities become ``None`` (JSON has no NaN).
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        if finite_floats(obj):
            return list(obj)  # a long series of finite floats (500k in a one-hour flight's model file)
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


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def public_mode(path: str | os.PathLike, folder: bool = False) -> None:
    """Give ``path`` the mode a new file (or folder) gets under the umask.

    :func:`tempfile.mkstemp` and :func:`tempfile.mkdtemp` make private files
    (0600, 0700); an output is the user's, with the permissions they chose.
    """
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def _replace(src: Path, dst: Path) -> None:
    """``os.replace(src, dst)``, a failure one :class:`OutputError` naming ``dst`` (not the temporary)."""
    try:
        os.replace(src, dst)
    except OSError as exc:
        what = "it is a folder" if dst.is_dir() and not dst.is_symlink() else (exc.strerror or str(exc))
        raise OutputError(f"cannot write {dst}: {what}") from None


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched.
    The file gets the umask's mode (:func:`public_mode`).
    """
    with atomic_paths(path, suffix=suffix) as (tmp,):
        yield tmp


def _temporary_beside(path: Path, suffix: str) -> Path:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"cannot write {path}: folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix + ".tmp", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    return Path(tmp)


def _refuse_non_file(path: Path) -> None:
    """A destination that is a folder (or a FIFO, a device) is refused before any rename."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"cannot write {path}: it is a folder, expected a file")
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
        raise OutputError(f"cannot write {path}: it is not a regular file")


@contextlib.contextmanager
def atomic_paths(*paths: str | os.PathLike, suffix: str = "") -> Iterator[tuple[Path, ...]]:
    """Yield one temporary path beside each of ``paths``; rename them onto ``paths`` when all are written.

    Every temporary is written, and every destination checked (none may be a
    folder), before the first rename, so a failure leaves each of ``paths`` as
    it was.  The files get the umask's mode.
    """
    dests = [Path(p) for p in paths]
    tmps: list[Path] = []
    try:
        for p in dests:
            tmps.append(_temporary_beside(p, suffix))
        yield tuple(tmps)
        for p, t in zip(dests, tmps):
            _refuse_non_file(p)
            public_mode(t)
        for p, t in zip(dests, tmps):
            _replace(t, p)
    finally:
        for t in tmps:
            with contextlib.suppress(OSError):
                t.unlink()


@contextlib.contextmanager
def atomic_files_into(folder: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder inside ``folder``; move the files written there into ``folder`` at the end.

    For a command that adds named files to a folder that is not its own
    (``identify --each``): every file is written before the first rename,
    and every destination checked first (a folder, a FIFO where a file goes:
    refused, nothing moved).  A failure moves nothing.  Other files of
    ``folder`` are never touched.
    """
    folder = Path(folder)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=".logtool-", suffix=".tmp", dir=folder))
    except OSError as exc:
        raise OutputError(f"cannot write into {folder}: {exc.strerror or exc}") from None
    try:
        yield tmp
        names = sorted(p.name for p in tmp.iterdir() if p.is_file() and not p.is_symlink())
        for name in names:
            _refuse_non_file(folder / name)
        for name in names:
            public_mode(tmp / name)
            _replace(tmp / name, folder / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


#: The file logtool leaves in a folder it wrote as a whole (``report --out``, ``evaluate --out``):
#: what it wrote there, each file with its SHA-256.
MARKER_NAME = ".logtool-output.json"
MARKER_SCHEMA, MARKER_VERSION = "logtool.output", 2
_MARKER_MAX_BYTES = 4 << 20  # a marker lists a report's files; anything larger is not ours
# what ``*`` stands for in a name of OUTPUT_KINDS: one plain name (ASCII, no leading dot, no ``/``)
_STAR = "[A-Za-z0-9_][A-Za-z0-9_.+-]*"


@dataclass(frozen=True)
class OutputKind:
    """The names a command writes into its output folder: the only ones its marker can ever prove.

    ``files`` and ``folders`` are relative names in which ``*`` stands for one
    plain name (letters, digits, ``_ . + -``, not starting with a dot, no
    ``/``), matched case for case.  A marker listing any other name (a user's
    ``notes.txt``, ``thesis.pdf``) proves nothing, whatever hash it records.
    """

    what: str
    files: tuple[str, ...]
    folders: tuple[str, ...] = ()

    def _match(self, patterns: tuple[str, ...], rel: str) -> bool:
        return any(re.fullmatch("/".join(_STAR.join(map(re.escape, part.split("*"))) for part in p.split("/")), rel)
                   for p in patterns)

    def file(self, rel: str) -> bool:
        """Whether ``rel`` is a file name this command writes."""
        return self._match(self.files, rel)

    def folder(self, rel: str) -> bool:
        """Whether ``rel`` is a folder name this command writes."""
        return self._match(self.folders, rel)


#: Every kind of folder logtool writes as a whole (:func:`atomic_dir`'s ``kind``), the names it writes
#: there.  A command that writes a new name adds it here first (:func:`atomic_dir` refuses to write a name
#: that is not listed, so that every file it writes can be proven its own the next time).
OUTPUT_KINDS = {
    "report": OutputKind("a report folder (logtool report)",
                         files=("*.html", "*.csv", "figures/*.png", "figures/*.svg", "static/*.js", "static/*.css",
                                "flights/*.html", "models/*.html"),
                         folders=("figures", "static", "flights", "models")),
    "results": OutputKind("a results folder (logtool evaluate)", files=("results.json", "results.csv")),
    "fleet-report": OutputKind("a fleet report folder (logtool fleet report)",
                               files=("index.html", "drift.json", "figures/*.png", "flights/*.html", "flights/*.css", "static/*.js",
                                      "static/*.css"),
                               folders=("figures", "flights", "static")),
    "fleet": OutputKind("a simulated fleet folder (logtool simulate --fleet)",
                        files=("fleet.json", "sn*/sn*.bin", "sn*/sn*.truth.json"), folders=("sn*",)),
}


def output_kind(kind: str) -> OutputKind:
    """The row of :data:`OUTPUT_KINDS` named ``kind`` (a programming error if there is none)."""
    try:
        return OUTPUT_KINDS[kind]
    except KeyError:
        raise ValueError(f"no output kind {kind!r}; one of {', '.join(OUTPUT_KINDS)}") from None


def _folder_entries(path: Path) -> dict[str, str]:
    """Every entry under ``path`` (relative, "a/b.png") and its kind: "dir", "file", "link" or "other".

    Read with ``lstat``: a symbolic link is an entry of its own and is never followed.
    """
    out: dict[str, str] = {}
    stack = [("", path)]
    while stack:
        prefix, folder = stack.pop()
        try:
            items = list(os.scandir(folder))
        except OSError as exc:
            raise OutputError(f"cannot read {folder}: {exc.strerror or exc}") from None
        for e in items:
            rel = prefix + e.name
            if e.is_symlink():
                out[rel] = "link"
            elif e.is_dir(follow_symlinks=False):
                out[rel] = "dir"
                stack.append((rel + "/", Path(e.path)))
            else:
                out[rel] = "file" if e.is_file(follow_symlinks=False) else "other"
    return out


def _safe_name(rel: object) -> bool:
    """A marker's name is a plain relative path inside the folder: no ``..``, ``.``, absolute or odd parts."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel or rel.startswith("/"):
        return False
    parts = rel.split("/")
    return all(p not in ("", ".", "..") for p in parts)


def _read_marker(path: Path) -> tuple[dict[str, str], list[str]] | None:
    """The marker's ``(files -> sha256, folders)``, or None when there is no marker of logtool's."""
    marker = path / MARKER_NAME
    try:
        st = os.lstat(marker)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MARKER_MAX_BYTES:
            return None
        doc = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(doc, dict) or doc.get("schema") != MARKER_SCHEMA or doc.get("schema_version") != MARKER_VERSION:
        return None
    files, folders = doc.get("files"), doc.get("folders", [])
    if not isinstance(files, dict) or not isinstance(folders, list):
        return None
    hexdigits = set("0123456789abcdef")
    return ({k: v for k, v in files.items() if isinstance(v, str) and len(v) == 64 and set(v) <= hexdigits},
            [f for f in folders if isinstance(f, str)])


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _inside(rel: str, entries: dict[str, str]) -> bool:
    """Whether every folder on the way to ``rel`` is a real folder (no link, no file)."""
    parts = rel.split("/")
    return all(entries.get("/".join(parts[:i])) == "dir" for i in range(1, len(parts)))


def _is_as_written(path: Path, digest: str) -> bool:
    """``path`` is a regular file with one link (logtool never makes a hard link) and the SHA-256 ``digest``.

    Opened without following a link, so that what is hashed is what would be removed.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return False
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            return False
        h = hashlib.sha256()
        for block in iter(lambda: os.read(fd, 1 << 20), b""):
            h.update(block)
    except OSError:
        return False
    finally:
        os.close(fd)
    return hmac.compare_digest(h.hexdigest(), digest)


def _proven_entries(path: Path, entries: dict[str, str], kind: OutputKind) -> tuple[set[str], list[str]]:
    """What in ``path`` logtool can prove it wrote, and what its marker lists but cannot be proven.

    The second list holds the names outside the folder (or not plain) and the
    entries that are there (or behind a link) but are not as logtool wrote
    them, or are not names ``kind``'s command writes; a listed file that is
    gone is in neither.

    A file is proven when the marker names it by a safe relative name that
    ``kind``'s command writes (:data:`OUTPUT_KINDS`), it is a regular file with
    one link reached through real folders (no link on the way) and its
    SHA-256 is the one recorded; a folder when the marker names it, it is one
    of ``kind``'s folders and it is a real folder.  The marker itself counts as
    logtool's when it is one.
    """
    marked = _read_marker(path)
    if marked is None:
        return set(), []
    files, folders = marked
    proven, unproven = {MARKER_NAME}, []
    for rel, digest in files.items():
        safe = _safe_name(rel)
        if (safe and rel != MARKER_NAME and kind.file(rel) and entries.get(rel) == "file" and _inside(rel, entries)
                and _is_as_written(path / rel, digest)):
            proven.add(rel)
        elif not safe or rel in entries or any(  # a name that is gone is nothing to leave
                entries.get("/".join(rel.split("/")[:i])) not in (None, "dir") for i in range(1, rel.count("/") + 1)):
            unproven.append(rel)
    for rel in folders:
        if _safe_name(rel) and kind.folder(rel) and entries.get(rel) == "dir" and _inside(rel, entries):
            proven.add(rel)
        elif rel in entries:
            unproven.append(rel)
    return proven, sorted(set(unproven))


def _user_entries(path: Path, kind: OutputKind) -> list[str]:
    """What in the existing folder ``path`` logtool cannot prove it wrote (empty: it may be replaced)."""
    entries = _folder_entries(path)
    proven, _ = _proven_entries(path, entries, kind)
    return sorted(e for e in entries if e not in proven)


def _shown(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def check_output_dir(path: str | os.PathLike, overwrite: bool = False, *, kind: str) -> None:
    """Refuse now what :func:`atomic_dir` would refuse at the end (a link, a file, a folder of the user's).

    ``kind``: the row of :data:`OUTPUT_KINDS` naming what the command writes there.
    """
    path = Path(path)
    names = output_kind(kind)
    if path.is_symlink():
        raise OutputError(f"--out {path}: is a symbolic link (to {os.readlink(path)}); logtool does not write "
                          "through links: give the folder itself or a new name")
    if path.exists() and not path.is_dir():
        raise OutputError(f"cannot write {path}: it is a file, expected a folder")
    user = _user_entries(path, names) if path.is_dir() else []
    if user and not overwrite:
        raise OutputError(
            f"--out {path}: the folder holds files logtool cannot prove it wrote ({_shown(user)}); "
            "choose a new or empty folder, or pass --overwrite to write logtool's files "
            "into it and keep the others")


def _write_marker(tmp: Path, kind: OutputKind) -> None:
    """Record in ``tmp``'s marker every file (with its SHA-256) and folder written there.

    A name that ``kind`` does not list is logtool's own mistake (the next run
    could not prove it wrote it): refused, as an internal error.
    """
    entries = _folder_entries(tmp)
    odd = sorted(e for e, k in entries.items() if k not in ("file", "dir"))
    if odd:
        raise OutputError(f"cannot write {tmp}: {_shown(odd)} is not a regular file")
    unlisted = sorted(e for e, k in entries.items() if not (kind.file(e) if k == "file" else kind.folder(e)))
    if unlisted:
        raise RuntimeError(f"logtool wrote {_shown(unlisted)} into {kind.what}, which "
                           "logtool._jsonio.OUTPUT_KINDS does not list: add the name there")
    doc = {"schema": MARKER_SCHEMA, "schema_version": MARKER_VERSION,
           "files": {e: _sha256(tmp / e) for e in sorted(entries) if entries[e] == "file"},
           "folders": sorted(e for e in entries if entries[e] == "dir")}
    (tmp / MARKER_NAME).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    public_mode(tmp / MARKER_NAME)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, overwrite: bool = False, *, kind: str) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; put it in place on success.

    The folder is replaced as a whole (one rename) when it does not exist, is
    empty, or holds only what logtool can prove it wrote there (the files its
    marker :data:`MARKER_NAME` lists with their SHA-256, matched now; the
    marker is written here).  A folder that holds anything else is the user's:
    it is refused with an :class:`OutputError` naming what it holds, unless
    ``overwrite``, in which case only logtool's files are put into it
    (:func:`_merge_into`) and everything else is left as it was.  A path that
    is a symbolic link is refused.  The folder and its files get the umask's
    mode.

    ``kind`` names the row of :data:`OUTPUT_KINDS` that lists what the command
    writes there: only names of that row are ever proven, replaced or
    removed, and the command may write no other.
    """
    path = Path(path)
    names = output_kind(kind)
    parent = path.parent if str(path.parent) else Path(".")
    check_output_dir(path, overwrite, kind=kind)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
        public_mode(tmp, folder=True)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        yield tmp
        _write_marker(tmp, names)
        check_output_dir(path, overwrite, kind=kind)  # again: the folder may have changed during the work
        _warn_unproven(path, names)
        if path.is_dir() and _user_entries(path, names):
            _merge_into(tmp, path, names)
        else:
            _swap_in(tmp, path, parent)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _swap_in(tmp: Path, path: Path, parent: Path) -> None:
    """Put ``tmp`` in place of ``path`` (absent, empty or all logtool's) with renames.

    The previous folder is moved aside first and removed only once the new
    one is in place; a failed rename puts it back.
    """
    try:
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old.", dir=parent)) if path.exists() else None
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        if old is not None:
            os.replace(path, old / "previous")
        os.replace(tmp, path)
    except OSError as exc:
        if old is not None and (old / "previous").exists():
            with contextlib.suppress(OSError):
                os.replace(old / "previous", path)  # put the previous output back
        if old is not None and (old / "previous").exists():
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}; the previous output "
                              f"is in {old / 'previous'}") from None
        if old is not None:
            with contextlib.suppress(OSError):
                old.rmdir()
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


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


def _merge_into(tmp: Path, path: Path, kind: OutputKind) -> None:
    """Move logtool's files from ``tmp`` into the user's folder ``path``, file by file.

    Every destination is checked before the first rename (a folder where a
    file goes, a file or a link where a folder goes: refused, nothing written).
    A file of the same name is replaced (the user passed ``--overwrite``);
    files of the previous run that logtool can prove it wrote (the marker's
    SHA-256 matched) and did not write again are removed; nothing else of the
    folder is touched.  The marker is renamed last.
    """
    entries = _folder_entries(path)
    proven, _ = _proven_entries(path, entries, kind)
    new = _folder_entries(tmp)
    kinds = {"file": "a file", "dir": "a folder", "link": "a symbolic link", "other": "not a regular file"}
    clash = [f"{rel} is {kinds[entries[rel]]}, expected {kinds[kind]}" for rel, kind in sorted(new.items())
             if rel in entries and entries[rel] != kind]
    if clash:
        raise OutputError(f"cannot write into {path}: {_shown(clash)}; nothing was written")
    try:
        for rel in sorted(r for r, kind in new.items() if kind == "dir"):
            (path / rel).mkdir(exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write into {path}: {exc.strerror or exc}") from None
    for rel in sorted(r for r, kind in new.items() if kind == "file" and r != MARKER_NAME):
        _replace(tmp / rel, path / rel)
    _replace(tmp / MARKER_NAME, path / MARKER_NAME)
    for rel in sorted(proven - set(new), reverse=True):  # files first, then their (empty) folders
        stale = path / rel
        with contextlib.suppress(OSError):
            stale.rmdir() if entries.get(rel) == "dir" else stale.unlink()


def _warn_unproven(path: Path, kind: OutputKind) -> None:
    """Name what the marker in ``path`` lists but logtool cannot prove it wrote: it is left as it is."""
    if not path.is_dir() or path.is_symlink():
        return
    _, unproven = _proven_entries(path, _folder_entries(path), kind)
    if unproven:
        warnings.warn(f"{path / MARKER_NAME} lists {_shown(unproven)}, which logtool cannot prove it wrote "
                      f"there (outside the folder, changed, linked, or not a name logtool writes in {kind.what}): "
                      "left as it is", LogtoolWarning, stacklevel=3)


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


#: a list of more numbers than this is written on one line (:func:`_dumps`)
_LONG_LIST = 16


def _dumps(doc: dict) -> str:
    """``json.dumps(doc, indent=2)``, but each list of more than :data:`_LONG_LIST` numbers (or nulls) on one
    line, encoded by json's C encoder: the indented encoder is pure Python, 1.5 s for the 550k samples of a
    one-hour flight's model file, one number a line (the same values: only the layout differs)."""
    long: list = []
    token = secrets.token_hex(8)  # no string of the document can be taken for a stub

    def stub(o):
        if isinstance(o, dict):
            return {k: stub(v) for k, v in o.items()}
        if isinstance(o, list):
            if len(o) > _LONG_LIST and set(map(type, o)) <= _NUMBER_TYPES:
                long.append(o)
                return f"\x00{token}:{len(long) - 1}\x00"
            return [stub(v) for v in o]
        return o

    text = json.dumps(stub(doc), indent=2, allow_nan=False)
    if not long:
        return text
    stubs = re.compile('"\\\\u0000' + token + ':(\\d+)\\\\u0000"')
    return stubs.sub(lambda m: json.dumps(long[int(m.group(1))], allow_nan=False), text)


_NUMBER_TYPES = {float, int, type(None)}


def write_json(path: str | os.PathLike, payload: dict, schema: str, version: int) -> Path:
    """Write ``payload`` as JSON with its schema name and version, atomically."""
    doc = {"schema": schema, "schema_version": version, **to_jsonable(payload)}
    text = _dumps(doc)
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
    except RecursionError:
        raise SchemaError(f"{path}: not a {schema} file (JSON nested too deeply)") from None
    except (UnicodeDecodeError, ValueError) as exc:  # ValueError: also an integer of over 4,300 digits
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
