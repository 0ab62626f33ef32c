"""``fleet compact``: each vehicle and month's fragments merged into one file, the manifests into one.

Ingest writes one fragment per batch, table, vehicle and month (the price of
committing a batch at a time); compaction rewrites each folder holding more
than one into a single file named by its content hash, and the manifests of
``_committed`` into one.  The rows are the same, in the same order within a
folder (fragments by name, rows as written).

Each folder's merge is atomic through a plan in ``_staging/compact-<id>/``
(``plan.json``: the folder, the new file, the files it replaces; the merged
file beside it): the rename of the merged file into its folder is the commit
point, after which the old files are deleted.  A run killed before that
point leaves the folder as it was; one killed after it leaves old files that
the next ``ingest`` or ``compact`` deletes (:meth:`Dataset.recover_plan`).  It holds
the dataset's lock, so no ingest runs at the same time (a reader that lists a
folder in the instant between the rename and the deletions may see its rows
twice).
"""

from __future__ import annotations

import json
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .check import heal
from .dataset import COMMIT_COLUMNS, TABLES, Dataset, arrow_schema, content_name, parquet_bytes
from .lock import dataset_lock


@dataclass(frozen=True)
class CompactResult:
    """Files and bytes of the dataset before and after, and the folders merged."""

    dataset: str
    files_before: int
    files_after: int
    bytes_before: int
    bytes_after: int
    folders_merged: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _size(ds: Dataset) -> tuple[int, int]:
    files = [p for t in TABLES for p in (ds.root / t).rglob("*.parquet")] + ds.manifests()
    return len(files), sum(p.stat().st_size for p in files)


def _merge(ds: Dataset, folder: Path, files: list[Path], schema: pa.Schema) -> None:
    """Replace ``files`` (one folder's) by one file, atomically through a plan (module docstring)."""
    merged = pa.concat_tables([pq.read_table(f, schema=schema) for f in files])
    data = parquet_bytes(merged.replace_schema_metadata(schema.metadata))
    new = content_name(data)
    work = ds.staging / f"compact-{uuid.uuid4().hex[:12]}"
    work.mkdir(parents=True)
    (work / new).write_bytes(data)
    plan = {"folder": folder.relative_to(ds.root).as_posix(), "new": new, "old": [f.name for f in files]}
    (work / "plan.json").write_text(json.dumps(plan))
    os.replace(work / new, folder / new)  # the commit point
    ds.recover_plan(work)


def compact(dataset: str | os.PathLike, wait: bool = False) -> CompactResult:
    """Merge every folder's fragments and the manifests (module docstring); sizes before and after.

    Under the dataset's lock (:func:`logtool.fleet.lock.dataset_lock`), after
    what is damaged is moved aside (:func:`logtool.fleet.check.heal`).
    """
    ds = Dataset.open(dataset)
    with dataset_lock(ds.root, "fleet compact", wait=wait):
        ds.recover()
        heal(ds)
        return _compact(ds)


def _compact(ds: Dataset) -> CompactResult:
    n_before, b_before = _size(ds)
    merged = 0
    for table in TABLES:
        schema = arrow_schema(table)
        by_folder: dict[Path, list[Path]] = {}
        for f in ds.data_files(table):
            by_folder.setdefault(f.parent, []).append(f)
        for folder, files in sorted(by_folder.items()):
            if len(files) > 1:
                _merge(ds, folder, sorted(files), schema)
                merged += 1
    marks = ds.manifests()
    if len(marks) > 1:
        _merge(ds, ds.committed_dir, marks, pa.schema(COMMIT_COLUMNS))
    n_after, b_after = _size(ds)
    return CompactResult(str(ds.root), n_before, n_after, b_before, b_after, merged)
