"""``fleet check``: what is damaged, foreign or missing in a dataset, and its repair.

A dataset's files are checked against what its manifests committed
(:func:`scan`):

- **damaged**: a Parquet file that cannot be read (truncated, not Parquet), or
  whose schema is not its table's (a column of another type, a column the
  table does not have, a key column missing);
- **foreign**: a data file holding a row whose log is not committed (a file
  copied in from elsewhere: 19 flights for 12), or filed under the wrong
  vehicle or month folder, or a copy of a fragment beside it (rows of a log
  beyond its manifest's count, in a file not named by its content's hash);
- **missing**: a committed log whose rows are gone: fewer rows of a table
  than its manifest row counted (:data:`~logtool.fleet.dataset.ROW_COUNTS`: a
  deleted or damaged fragment of any table, ``events`` and ``releases``
  included); for a manifest written before the counts were recorded, no
  ``flights`` or ``models`` row of a reviewed log, no ``failures`` row of a
  failed one.

Readers (``fleet query``, ``fleet report``) leave damaged and foreign files out
with a warning; writers (``fleet ingest``, ``fleet compact``, ``fleet check
--repair``) quarantine them (:func:`heal`: moved into ``_quarantine/``, at
their path relative to the dataset) and forget the missing logs (their
remaining rows and manifest rows removed), so that the next ingest of their
paths reviews them again; ``fleet check --repair`` does that ingest itself,
from the paths in the manifests.  Nothing is ever deleted: a quarantined file
can be looked at and put back.  A damaged manifest is moved aside too: the
rows of its logs are then foreign (moved aside in turn) and those logs are
reviewed again only when ingested again (their paths were in it).
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ..errors import LogtoolWarning
from .dataset import (COMMIT_COLUMNS, NO_DATE, ROW_COUNTS, SEP, TABLES, Dataset, arrow_schema, content_name,
                      folder_value, parquet_bytes)

QUARANTINE = "_quarantine"
#: A committed log's rows must be in these tables (a log always has a flight and a model row per boot).
REQUIRED = {"reviewed": ("flights", "models"), "failed": ("failures",)}


@dataclass
class Scan:
    """What :func:`scan` found: ``damaged`` ``[(path, reason)]``, ``missing`` ``{key: log path}``, the good files."""

    damaged: list = field(default_factory=list)
    missing: dict = field(default_factory=dict)
    lost: dict = field(default_factory=dict)  # key -> what of its rows is gone ("events: 0 of 14 rows")
    files: dict = field(default_factory=dict)  # table -> readable files (schema.parquet first)
    manifests: list = field(default_factory=list)

    @property
    def clean(self) -> bool:
        return not self.damaged and not self.missing

    def to_dict(self, root: Path) -> dict:
        return {"damaged": [{"file": _rel(p, root), "reason": r} for p, r in self.damaged],
                "missing": [{"log_hash": k, "log_path": p, "lost": self.lost.get(k, "")}
                            for k, p in sorted(self.missing.items())]}


def _rel(path: Path, root: Path) -> str:
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return str(path)


def _open(path: Path) -> tuple[pq.ParquetFile | None, str | None]:
    try:
        return pq.ParquetFile(path), None
    except (OSError, pa.ArrowException) as exc:
        return None, f"not a readable Parquet file ({' '.join(str(exc).split())})"


def _schema_problem(got: pa.Schema, expected: pa.Schema, keys) -> str | None:
    want = {f.name: f.type for f in expected}
    for f in got:
        if f.name not in want:
            return f"column {f.name!r} is not one of the table's"
        if f.type != want[f.name]:
            return f"column {f.name!r} is {f.type}, expected {want[f.name]}"
    absent = [k for k in keys if k not in got.names]
    return f"no {absent[0]!r} column" if absent else None


def schema_problem(path: Path, expected: pa.Schema, keys=("log_hash",)) -> str | None:
    """Why ``path`` is not a readable file of schema ``expected`` (None: it is)."""
    return _read(path, expected, keys, ())[1]


def _read(path: Path, expected: pa.Schema, keys, cols) -> tuple[pa.Table | None, str | None]:
    """``(columns cols of path, None)``, or ``(None, why)`` when it is not a readable file of ``expected``
    (one open of the file: its footer, then the columns)."""
    f, why = _open(path)
    if f is None:
        return None, why
    try:
        why = _schema_problem(f.schema_arrow, expected, keys)
        return (None, why) if why else (f.read(columns=list(cols)) if cols else None, None)
    except (OSError, pa.ArrowException) as exc:
        return None, f"cannot be read ({' '.join(str(exc).split())})"
    finally:
        f.close()


def _keys(path: Path, cols: list) -> pa.Table | None:
    try:
        return pq.read_table(path, columns=cols)
    except (OSError, pa.ArrowException):
        return None


def _legacy_folder(vehicle) -> str:
    """The folder of a vehicle in a dataset written before the names were percent-encoded (other
    characters as ``_``): such a dataset's files are where they belong."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(vehicle)).strip("._") or "unknown"


def _folder_problem(t: pa.Table, path: Path) -> str | None:
    """Why the rows of ``t`` do not belong in ``path``'s folder (vehicle, month)."""
    vehicle, month = path.parent.parent.name, path.parent.name
    for v in pc.unique(t["vehicle"]).to_pylist():
        if vehicle not in (folder_value(v), _legacy_folder(v)):
            return f"a row of vehicle {v!r} filed under {vehicle}/{month}"
    for d in pc.unique(t["date"]).to_pylist():
        if (f"{d:%Y-%m}" if d is not None else NO_DATE) != month:
            return f"a row of date {d} filed under {vehicle}/{month}"
    return None


def _manifests(ds: Dataset, out: Scan) -> pa.Table:
    """Every readable manifest's rows (a column an older manifest does not have, its row counts: null)."""
    schema = pa.schema(COMMIT_COLUMNS)
    parts = []
    for f in ds.manifests():
        _, why = _read(f, schema, ("log_hash", "log_path", "status", "batch"), ())
        t = None
        if why is None:
            try:
                t = pq.read_table(f, schema=schema)
            except (OSError, pa.ArrowException) as exc:
                why = f"cannot be read ({' '.join(str(exc).split())})"
        if t is None:
            out.damaged.append((f, why))
            continue
        out.manifests.append(f)
        parts.append(t.select(schema.names))
    return pa.concat_tables(parts) if parts else schema.empty_table()


def _short(mark: pa.Table, present: dict[str, dict]) -> dict[str, str]:
    """``key -> what is gone`` of the committed logs with fewer rows in a table than their manifest counted."""
    out: dict[str, list] = {}
    keys = mark["log_hash"].to_pylist()
    for table, col in ROW_COUNTS.items():
        for key, want in zip(keys, mark[col].to_pylist()):
            have = present[table].get(key, 0)
            if want is not None and have < want:
                out.setdefault(key, []).append(f"{table}: {have} of {want} rows")
    return {k: ", ".join(v) for k, v in out.items()}


def _table_files(dataset: Dataset, table: str, status: dict, out: Scan) -> dict[Path, dict]:
    """The readable files of ``table`` into ``out.files``, the others into ``out.damaged``; ``file -> {log key:
    rows}`` of the readable ones."""
    schema = arrow_schema(table)
    files, holds = [], {}
    sch = dataset.root / table / "schema.parquet"
    if sch.is_file():
        why = schema_problem(sch, schema, keys=schema.names)
        if why:
            out.damaged.append((sch, why))
        else:
            files.append(sch)
    for f in dataset.data_files(table):
        t, why = _read(f, schema, ("log_hash", "vehicle", "date"), ("log_hash", "vehicle", "date"))
        if t is None:
            out.damaged.append((f, why))
            continue
        keys = pc.unique(t["log_hash"]).to_pylist()
        stray = next((k for k in keys if k not in status), None)
        why = (f"foreign: holds log {stray} that no manifest committed" if stray is not None
               else _folder_problem(t, f))
        if why:
            out.damaged.append((f, why))
            continue
        files.append(f)
        holds[f] = {item["values"]: item["counts"] for item in pc.value_counts(t["log_hash"]).to_pylist()}
    out.files[table] = files
    return holds


def _copies(table: str, want: dict, holds: dict[Path, dict], out: Scan) -> None:
    """Move from ``out.files`` into ``out.damaged`` the copies of a fragment: a file holding rows of a log
    that has more rows in ``table`` than its manifest counted, and whose name is not its content's hash
    (every file logtool writes is named by it).  Only those few files are read whole."""
    have: dict = {}
    for rows in holds.values():
        for k, n in rows.items():
            have[k] = have.get(k, 0) + n
    over = {k for k, n in have.items() if want.get(k) is not None and n > want[k]}
    for f in [f for f, rows in holds.items() if over & set(rows)]:
        try:
            named = f.name == content_name(f.read_bytes())
        except OSError:
            named = True  # gone meanwhile: nothing to leave out
        if not named:
            out.damaged.append((f, f"a copy: holds rows of log {sorted(over & set(holds[f]))[0]} that another "
                                   "file holds (its name is not its content's hash)"))
            out.files[table].remove(f)
            del holds[f]


def scan(dataset: Dataset) -> Scan:
    """Every file of the dataset checked (module docstring); nothing is changed."""
    out = Scan()
    mark = _manifests(dataset, out)
    keys = mark["log_hash"].to_pylist()
    status = dict(zip(keys, mark["status"].to_pylist()))
    paths = dict(zip(keys, mark["log_path"].to_pylist()))
    batch = dict(zip(keys, mark["batch"].to_pylist()))
    # a batch an ingest is committing now: its manifest is in place and its fragments not yet
    moving = {p.name.split(SEP)[0] for p in dataset.staging.iterdir()} if dataset.staging.is_dir() else set()
    present: dict[str, dict] = {}  # table -> log key -> rows in the readable files
    for table, col in ROW_COUNTS.items():
        holds = _table_files(dataset, table, status, out)
        _copies(table, dict(zip(keys, mark[col].to_pylist())), holds, out)
        seen = present.setdefault(table, {})
        for rows in holds.values():
            for k, n in rows.items():
                seen[k] = seen.get(k, 0) + n
    counted = dict(zip(keys, mark[ROW_COUNTS["flights"]].is_valid().to_pylist()))
    short = _short(mark, present)
    for key, st in status.items():
        if batch[key] in moving:
            continue
        if counted[key]:
            if key in short:
                out.missing[key], out.lost[key] = paths[key], short[key]
        elif any(key not in present[t] for t in REQUIRED.get(st, ())):
            out.missing[key], out.lost[key] = paths[key], "no " + " or ".join(REQUIRED[st]) + " rows"
    return out


def warn_unread(dataset: Dataset, found: Scan) -> None:
    """One warning per file a reader leaves out, and one for the missing logs."""
    for path, why in found.damaged:
        warnings.warn(LogtoolWarning(f"{_rel(path, dataset.root)}: left out ({why}); "
                                     f"'logtool fleet check {dataset.root} --repair' moves it aside"), stacklevel=2)
    if found.missing:
        warnings.warn(LogtoolWarning(f"{dataset.root}: {len(found.missing)} committed log(s) have lost their rows "
                                     f"(a data file deleted or damaged); 'logtool fleet check {dataset.root} "
                                     "--repair' reviews them again"), stacklevel=2)


def quarantine(dataset: Dataset, path: Path, why: str) -> Path:
    """Move ``path`` into ``_quarantine/`` at its place relative to the dataset, with a warning; the new path."""
    rel = _rel(path, dataset.root)
    dest = dataset.root / QUARANTINE / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    n = 1
    while dest.exists():
        dest = dest.with_name(f"{path.name}.{n}")
        n += 1
    os.replace(path, dest)
    warnings.warn(LogtoolWarning(f"{rel}: {why}; moved to {_rel(dest, dataset.root)}"), stacklevel=2)
    return dest


def forget(dataset: Dataset, keys: set) -> int:
    """Remove every row of the logs ``keys`` from the tables and the manifests; the files rewritten.

    The tables first, the manifests last: a run killed in between leaves rows
    whose logs are no more committed, which the next :func:`heal` finds
    foreign and moves aside (their logs reviewed again either way).
    """
    n = 0
    for table in TABLES:
        for f in dataset.data_files(table):
            t = _keys(f, ["log_hash"])
            if t is None or not set(t["log_hash"].to_pylist()) & keys:
                continue
            full = pq.read_table(f)
            kept = full.filter(pa.array([h not in keys for h in full["log_hash"].to_pylist()], pa.bool_()))
            new = None
            if kept.num_rows:
                data = parquet_bytes(kept)
                new = content_name(data)
                tmp = f.parent / f".{new}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, f.parent / new)
            if new != f.name:
                f.unlink(missing_ok=True)
            n += 1
    for f in dataset.manifests():
        t = pq.read_table(f, schema=pa.schema(COMMIT_COLUMNS))
        if set(t["log_hash"].to_pylist()) & keys:
            kept = t.filter(pa.array([h not in keys for h in t["log_hash"].to_pylist()], pa.bool_()))
            tmp = f.with_name(f".{f.name}.tmp")
            tmp.write_bytes(parquet_bytes(kept))
            os.replace(tmp, f)
            n += 1
    return n


def heal(dataset: Dataset) -> Scan:
    """Quarantine what is damaged or foreign, rewrite a damaged ``schema.parquet``, forget the missing logs.

    A writer's part, under the dataset's lock; returns the scan it acted on
    (its ``missing``: the logs to review again).
    """
    found = scan(dataset)
    for path, why in found.damaged:
        if path.exists():
            quarantine(dataset, path, why)
    for table in TABLES:
        sch = dataset.root / table / "schema.parquet"
        if not sch.is_file():
            sch.parent.mkdir(parents=True, exist_ok=True)
            sch.write_bytes(parquet_bytes(arrow_schema(table).empty_table()))
    if found.damaged:  # rows of a quarantined file are missing now
        again = scan(dataset)
        found = Scan(damaged=found.damaged, missing=again.missing, lost=again.lost)
    if found.missing:
        forget(dataset, set(found.missing))
        warnings.warn(LogtoolWarning(f"{dataset.root}: {len(found.missing)} committed log(s) had lost their rows; "
                                     "they are reviewed again when ingested"), stacklevel=2)
    return found
