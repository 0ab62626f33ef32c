"""``fleet ingest``: every log reviewed as one Dask task, each result committed as it arrives.

Scheduling is Dask distributed's, not logtool's:

* default: a :class:`distributed.LocalCluster` of ``workers`` processes (one
  thread each; default the machine's cores, at most one per log);
* ``scheduler="tcp://host:8786"`` (any address :class:`distributed.Client`
  takes): an existing cluster, started by the user (``dask scheduler`` /
  ``dask worker``, dask-jobqueue, dask-kubernetes...).  The workers must see
  the log paths (a shared file system); the dataset is written by this
  process only, so it need not be shared;
* ``scheduler="synchronous"``: no cluster, every review in this process, in
  order (for debugging, and the reference the cluster's rows are tested against).

One task per log (:func:`logtool.fleet.review.review_log` on its path): the
worker reads the log, the client receives only its rows (a few kB).  A worker
that dies mid-task (killed, out of memory) is replaced by its nanny and the
scheduler runs the task again elsewhere (``distributed.scheduler.allowed-failures``,
3 by default); a task that killed workers more often than that becomes a
``failures`` row and the run goes on.  Logs already committed (same path,
size and modification time, or, once hashed, the same content) are skipped.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from ..errors import ConfigError
from .dataset import Dataset, path_key
from .review import Review, review_log, vehicle_identity

LOG_SUFFIXES = (".bin",)


@dataclass(frozen=True)
class IngestResult:
    """What one ingest did: logs found, skipped as committed, committed, failed."""

    dataset: str
    found: int
    skipped: int
    committed: int
    duplicates: int
    failed: int
    workers: int
    scheduler: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def find_logs(inputs: Sequence[str | os.PathLike]) -> list[str]:
    """Log files from files and folders (searched recursively for ``*.bin``), sorted, no repeats."""
    out: list[str] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            out.extend(str(q) for q in sorted(p.rglob("*")) if q.is_file() and q.suffix.lower() in LOG_SUFFIXES)
        elif p.exists():
            out.append(str(p))
        else:
            raise ConfigError(f"{p}: no such file or folder (expected DataFlash logs or folders of them)")
    seen: dict[str, None] = {}
    for p in out:
        seen.setdefault(os.path.abspath(p), None)
    if not seen:
        raise ConfigError("no logs found: expected .bin files or folders holding them")
    return sorted(seen)


def _stat(path: str) -> tuple[int | None, int | None]:
    try:
        st = os.stat(path)
    except OSError:
        return None, None
    return int(st.st_size), int(st.st_mtime_ns)


def _lost(path: str, vehicle: str | None, exc: BaseException) -> Review:
    who = vehicle_identity({}, path, vehicle)
    reason = f"review task lost: {type(exc).__name__}: {' '.join(str(exc).split())}"
    return Review(None, path, who, {"failures": [{"log_hash": None, "log_path": path, "vehicle": who,
                                                  "date": "unknown", "reason": reason}]})


def _client(scheduler: str | None, workers: int | None, n_tasks: int):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="15s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({' '.join(str(exc).split())}); "
                              "expected the address of a running Dask scheduler, e.g. tcp://host:8786") from None
    n = workers or os.cpu_count() or 1
    n = max(1, min(n, n_tasks))
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    return Client(cluster), cluster


def ingest(logs: Sequence[str | os.PathLike], dataset: str | os.PathLike, *, scheduler: str | None = None,
           workers: int | None = None, vehicle: str | None = None,
           progress: Callable[[int, int], None] | None = None,
           review: Callable[..., Review] = review_log) -> IngestResult:
    """Review every log of ``logs`` into ``dataset``; see the module docstring.

    ``review(path, vehicle)`` is the per-log task (default
    :func:`~logtool.fleet.review.review_log`); it must be importable by the workers.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"--workers {workers!r}: expected a positive number of worker processes")
    Dataset.check(dataset, create=True)  # the output is refused before any work
    paths = find_logs(logs)
    remote = None
    if scheduler not in (None, "synchronous"):
        remote = _client(scheduler, None, len(paths))  # an unreachable scheduler fails before anything is written
    try:
        return _ingest(paths, dataset, scheduler, workers, vehicle, progress, review, remote)
    finally:
        if remote is not None:
            remote[0].close()


def _ingest(paths, dataset, scheduler, workers, vehicle, progress, review, remote) -> IngestResult:
    ds = Dataset.open(dataset, create=True)
    ds.clean()
    index = ds.committed_index()
    todo, stats, skipped = [], {}, 0
    for p in paths:
        size, mtime = _stat(p)
        stats[p] = (size, mtime)
        if (p, size, mtime) in index:
            skipped += 1
        else:
            todo.append(p)
    committed = duplicates = failed = 0
    done = 0
    if progress:
        progress(0, len(todo))

    def take(r: Review) -> None:
        nonlocal committed, duplicates, failed, done
        size, mtime = stats.get(r.log_path, (None, None))
        if ds.commit(r, size, mtime):
            committed += 1
            failed += r.failed
        else:
            duplicates += 1
        done += 1
        if progress:
            progress(done, len(todo))

    name = scheduler or "local"
    n_workers = 1
    if not todo:
        pass
    elif scheduler == "synchronous":
        for p in todo:
            take(review(p, vehicle))
    else:
        from distributed import as_completed

        client, cluster = remote or _client(None, workers, len(todo))
        try:
            n_workers = len(client.scheduler_info().get("workers", {})) or 1
            # one task per log; keys from the path so a resubmission is recognisably the same task
            futures = client.map(review, todo, vehicle=vehicle, key=[f"review-{path_key(p)[5:21]}" for p in todo],
                                 pure=False)
            where = dict(zip(futures, todo))
            for fut in as_completed(futures):
                try:
                    r = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker and the like: a failures row
                    r = _lost(where[fut], vehicle, exc)
                take(r)
                fut.release()
        finally:
            if remote is None:
                client.close()
                cluster.close()
        if scheduler is None:
            name = f"local ({n_workers} workers)"
    return IngestResult(str(dataset), len(paths), skipped, committed, duplicates, failed, n_workers, name)
