"""``fleet ingest``: logs reviewed in batches where they are, each batch committed by its manifest.

Scheduling is Dask distributed's, not logtool's:

* default: a :class:`distributed.LocalCluster` of ``workers`` processes (one
  thread each; default the machine's cores, at most one per batch), started
  once per run;
* ``scheduler="tcp://host:8786"`` (any address :class:`distributed.Client`
  takes): an existing cluster, started by the user (``dask scheduler`` /
  ``dask worker``, dask-jobqueue, dask-kubernetes...).  The workers must see
  the log paths (a shared file system);
* ``scheduler="synchronous"``: no cluster, every batch in this process, in
  order (for debugging, and the reference the cluster's rows are tested against).

One task per batch of logs (:func:`review_batch`; ``batch_size`` logs, by
default enough for about four batches per worker and at most
:data:`MAX_BATCH`): the worker reviews each log
(:func:`logtool.fleet.review.review_log`), writes the batch's Parquet
fragments and manifest into the dataset's ``_staging/`` itself, and
returns a few counts; where it cannot see the dataset (no shared file
system: it finds no probe file the client left in ``_staging``) it returns
the fragments' bytes instead and the client writes them.  The client only
commits: one rename of the manifest and one per fragment
(:meth:`logtool.fleet.dataset.Dataset.commit_batch`), so its work per log is
a small fraction of a review and a cluster of many workers is not held at
its pace.  A log already committed (same path, size and modification time,
or, once hashed, the same content) is skipped; the committed hashes are sent
to the workers once.  A worker that dies mid-task (killed, out of memory) is
replaced by its nanny and the scheduler runs the batch again elsewhere
(``distributed.scheduler.allowed-failures``, 3 by default); a batch that
killed workers more often than that becomes ``failures`` rows, one per log,
keyed by path (:func:`retryable`: reviewed again by the next run), and one
warning; a task never raises (a review that raises is its log's failure), so
Dask prints no traceback.  The run holds the dataset's lock
(:mod:`logtool.fleet.lock`) and first moves aside what is damaged
(:func:`logtool.fleet.check.heal`).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import time
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import ConfigError, LogtoolWarning
from .check import forget, heal
from .dataset import (ROW_COUNTS, SEP, TABLES, Dataset, content_name, fragments, manifest_bytes, parquet_bytes,
                      path_key, stage, staged_name)
from .lock import dataset_lock
from .review import Review, review_log, vehicle_identity

LOG_SUFFIXES = (".bin",)


#: Most logs in one task: the progress bar and a lost task's cost stay small.
MAX_BATCH = 8


@dataclass(frozen=True)
class IngestResult:
    """What one ingest did (logs found, skipped as committed, committed, failed) and where the time went.

    ``review_s``: the tasks' own time (summed over workers); ``commit_s``: the
    client's time committing; ``startup_s``: starting the local cluster;
    ``wall_s``: the whole run; ``client_cpu_s``: the CPU time of this process
    once the cluster is up (its commits, the Dask client and, for a local
    cluster, the scheduler: what a larger cluster would ask of it per batch);
    ``lost_tasks``: tasks whose workers died (their logs are failures rows).
    """

    dataset: str
    found: int
    skipped: int
    committed: int
    duplicates: int
    failed: int
    workers: int
    scheduler: str
    batches: int = 0
    review_s: float = 0.0
    commit_s: float = 0.0
    startup_s: float = 0.0
    wall_s: float = 0.0
    client_cpu_s: float = 0.0
    lost_tasks: int = 0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class BatchResult:
    """What a batch task returns: its id, the keys it staged, counts, the staged files' names, or
    ``payload`` ``(fragments, manifest)`` as bytes when the worker could not see the dataset."""

    batch: str
    logs: int
    keys: tuple
    duplicates: int
    failed: int
    review_s: float
    staged: tuple = ()
    payload: tuple | None = None
    key_paths: tuple = ()  # (key, path) of every log reviewed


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
    """A log whose review was lost (its task's worker died, an exception): a failures row keyed by its path,
    so that the next run reviews it again."""
    try:
        who = vehicle_identity({}, path, vehicle)
    except Exception:  # noqa: BLE001 - a path whose folder cannot be resolved
        who = vehicle or "unknown"
    reason = f"review task lost: {type(exc).__name__}: {' '.join(str(exc).split())}"
    return Review(None, path, who, {"failures": [{"log_hash": path_key(path), "log_path": path, "vehicle": who,
                                                  "date": None, "reason": reason}]})


def _first_sentence(exc: BaseException) -> str:
    """``Type: first sentence`` of an exception, on one line (Dask's KilledWorker says a paragraph)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text.split('. ')[0][:160]}" if text else type(exc).__name__


def retryable(key: str | None) -> bool:
    """Whether a committed failure is reviewed again by the next run: one keyed by its path (unreadable,
    lost task), not by its content (the same bytes fail the same way)."""
    return bool(key) and key.startswith("path-")


def _review_one(review, path, vehicle) -> Review:
    try:
        return review(path, vehicle)
    except Exception as exc:  # noqa: BLE001 - the task never raises: Dask would print its traceback
        return _lost(path, vehicle, exc)


def review_batch(paths: Sequence[str], stats: dict | None, vehicle: str | None, staging: str, probe: str,
                 known=frozenset(), review: Callable[..., Review] = review_log) -> BatchResult:
    """Review ``paths`` and stage their rows as one batch (a worker's task; module docstring).

    ``known``: keys already committed (skipped, counted as duplicates);
    ``stats``: ``path -> (size, mtime_ns)`` as the client saw them.  It never
    raises (Dask would print the traceback): a batch whose rows cannot be
    written becomes its logs' failures rows.
    """
    try:
        return _review_batch(paths, stats, vehicle, staging, probe, known, review)
    except Exception as exc:  # noqa: BLE001 - rows that cannot be written: failures, retried next run
        return _review_batch(paths, stats, vehicle, staging, probe, known, functools.partial(_lost_review, exc=exc))


def _review_batch(paths, stats, vehicle, staging, probe, known, review) -> BatchResult:
    t0 = time.perf_counter()
    batch = uuid.uuid4().hex
    rows: dict[str, list] = {t: [] for t in TABLES}
    manifest, seen, duplicates, failed = [], [], 0, 0
    key_paths = []
    for path in paths:
        r = _review_one(review, path, vehicle)
        key = r.log_hash or path_key(r.log_path)
        key_paths.append((key, r.log_path))  # committed by now (here or before) unless it is new and lost
        if key in known or key in seen:
            if retryable(key):  # failed again, as committed already
                failed += 1
            else:
                duplicates += 1
            continue
        seen.append(key)
        for t in TABLES:
            rows[t].extend(r.tables.get(t) or [])
        size, mtime = (stats or {}).get(path) or _stat(path)
        manifest.append({"log_hash": key, "log_path": r.log_path, "size_bytes": size, "mtime_ns": mtime,
                         "vehicle": r.vehicle, "status": "failed" if r.failed else "reviewed", "batch": batch,
                         **{col: len(r.tables.get(t) or []) for t, col in ROW_COUNTS.items()}})
        failed += r.failed
    payload, staged = None, []
    if seen:
        files, mark = fragments(rows), manifest_bytes(manifest)
        try:
            staged = stage(Path(staging), batch, files, mark) if os.path.exists(probe) else None
        except OSError:  # cannot write there after all: the client writes them
            staged = None
        if staged is None:
            staged, payload = [], (files, mark)
    return BatchResult(batch, len(paths), tuple(seen), duplicates, failed, time.perf_counter() - t0, tuple(staged),
                       payload, tuple(key_paths))


def _lost_review(path, vehicle, exc):
    return _lost(path, vehicle, exc)


def _client(scheduler: str | None, workers: int | None, n_tasks: int):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="15s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({' '.join(str(exc).split())}); "
                              "expected the address of a running Dask scheduler, e.g. tcp://host:8786") from None
    import dask

    n = workers or os.cpu_count() or 1
    n = max(1, min(n, n_tasks))
    # the workers' time is the reviews': no stack sampling (every 10 ms by default), and the memory and
    # system monitors of every process (nannies, workers, the scheduler here) at 1 s, not 0.1 s and 0.5 s
    with dask.config.set({"distributed.worker.profile.enabled": False,
                          "distributed.worker.memory.monitor-interval": "1s",
                          "distributed.admin.system-monitor.interval": "1s"}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.CRITICAL)
    return Client(cluster), cluster


def batch_size_for(n_logs: int, n_workers: int) -> int:
    """About four batches per worker, at most :data:`MAX_BATCH` logs each."""
    return max(1, min(MAX_BATCH, math.ceil(n_logs / (4 * max(1, n_workers)))))


def ingest(logs: Sequence[str | os.PathLike], dataset: str | os.PathLike, *, scheduler: str | None = None,
           workers: int | None = None, vehicle: str | None = None,
           progress: Callable[[int, int], None] | None = None,
           review: Callable[..., Review] = review_log, batch_size: int | None = None,
           wait: bool = False) -> IngestResult:
    """Review every log of ``logs`` into ``dataset``; see the module docstring.

    ``review(path, vehicle)`` is the per-log review (default
    :func:`~logtool.fleet.review.review_log`); it must be importable by the
    workers.  ``progress(done, total)`` is called after each batch's commit.
    The run holds the dataset's lock (:func:`logtool.fleet.lock.dataset_lock`:
    another ingest refuses, or waits with ``wait``) and first heals what it
    finds damaged (:func:`logtool.fleet.check.heal`).
    """
    for name, v in (("--workers", workers), ("batch_size", batch_size)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ConfigError(f"{name} {v!r}: expected a positive number" +
                              (" of worker processes" if name == "--workers" else " of logs per task"))
    t0 = time.perf_counter()
    Dataset.check(dataset, create=True)  # the output is refused before any work
    paths = find_logs(logs)
    remote = None
    if scheduler not in (None, "synchronous"):
        remote = _client(scheduler, None, len(paths))  # an unreachable scheduler fails before anything is written
    try:
        ds = Dataset.open(dataset, create=True)
        with dataset_lock(ds.root, "fleet ingest", wait=wait), _quiet_dask():
            ds.recover()
            heal(ds)
            return _Run(ds, vehicle, progress, review).go(paths, scheduler, workers, batch_size, remote, t0)
    finally:
        if remote is not None:
            remote[0].close()


@contextlib.contextmanager
def _quiet_dask():
    """Dask's own log lines (a lost worker, a failed task's traceback) kept off stderr while the run goes:
    each lost task is one warning of logtool's and its logs are failures rows."""
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        log.setLevel(level)


class _Run:
    """One ingest's state on the client: what is committed, the counts, the commits."""

    def __init__(self, ds: Dataset, vehicle, progress, review) -> None:
        self.ds, self.vehicle, self.progress, self.review = ds, vehicle, progress, review
        self.committed = self.duplicates = self.failed = self.done = self.batches = self.lost_tasks = 0
        self.review_s = self.commit_s = self.client_cpu_s = 0.0
        self.total = 0

    def go(self, paths, scheduler, workers, batch_size, remote, t0) -> IngestResult:
        ds = self.ds
        index = ds.committed_index()
        self.keys = ds.committed()
        # failures keyed by their path are reviewed again (and forgotten once the log is committed)
        self.retry = {}
        for (p, _, _), key in index.items():
            if retryable(key):
                self.retry.setdefault(p, set()).add(key)
        done = {p for (p, _, _), key in index.items() if not retryable(key)}
        settled = {k for p in set(self.retry) & done for k in self.retry.pop(p)}
        if settled:  # reviewed by a run killed before it forgot the earlier failure
            forget(ds, settled)
            self.keys -= settled
        stats = {p: _stat(p) for p in paths}
        todo = [p for p in paths if p in self.retry or (p, *stats[p]) not in index]
        self.total = len(todo)
        self.probe = ds.staging / f"probe-{uuid.uuid4().hex}"
        self.probe.write_bytes(b"")  # a worker that sees it writes into _staging itself
        if self.progress:
            self.progress(0, self.total)
        name, n_workers, startup = scheduler or "local", 1, 0.0
        try:
            if todo and scheduler == "synchronous":
                size = batch_size or batch_size_for(len(todo), 1)
                for chunk in _chunks(todo, size):
                    self.take(review_batch(chunk, {p: stats[p] for p in chunk}, self.vehicle, str(ds.staging),
                                           str(self.probe), self.keys, self.review))
            elif todo:
                n_workers, startup = self.on_cluster(todo, stats, workers, batch_size, remote)
                if scheduler is None:
                    name = f"local ({n_workers} workers)"
        finally:
            self.probe.unlink(missing_ok=True)
        return IngestResult(str(ds.root), len(paths), len(paths) - len(todo), self.committed, self.duplicates,
                            self.failed, n_workers, name, self.batches, self.review_s, self.commit_s, startup,
                            time.perf_counter() - t0, self.client_cpu_s, self.lost_tasks)

    def on_cluster(self, todo, stats, workers, batch_size, remote) -> tuple[int, float]:
        from distributed import as_completed

        t0 = time.perf_counter()
        client, cluster = remote or _client(None, workers, len(todo))
        startup = time.perf_counter() - t0
        cpu0 = time.process_time()
        try:
            n_workers = len(client.scheduler_info().get("workers", {})) or 1
            chunks = _chunks(todo, batch_size or batch_size_for(len(todo), n_workers))
            known = client.scatter(frozenset(self.keys), broadcast=True) if self.keys else frozenset()
            staging = str(self.ds.staging)
            futures = client.map(review_batch, chunks, [{p: stats[p] for p in c} for c in chunks],
                                 vehicle=self.vehicle, staging=staging, probe=str(self.probe), known=known,
                                 review=self.review,
                                 key=[f"review-batch-{path_key(c[0])[5:21]}-{len(c)}" for c in chunks], pure=False)
            where = dict(zip(futures, chunks))
            for fut in as_completed(futures):
                chunk = where[fut]
                try:
                    r = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker and the like: failures rows
                    self.lost_tasks += 1
                    warnings.warn(LogtoolWarning(f"review task {fut.key} lost ({_first_sentence(exc)}): its "
                                                 f"{len(chunk)} log(s) are failures rows, reviewed again by the next "
                                                 "run"), stacklevel=2)
                    r = review_batch(chunk, None, self.vehicle, staging, str(self.probe), self.keys,
                                     functools.partial(_lost_review, exc=exc))
                self.take(r)
                fut.release()
            self.client_cpu_s = time.process_time() - cpu0
        finally:
            if remote is None:
                client.close()
                cluster.close()
        return n_workers, startup

    def take(self, r: BatchResult) -> None:
        """Commit one batch's result (the client's only per-batch work)."""
        t0 = time.perf_counter()
        names = list(r.staged) if r.payload is None else stage(self.ds.staging, r.batch, *r.payload)
        clash = set(r.keys) & self.keys  # committed by another batch of this run (the same bytes twice)
        failed = r.failed
        if clash:
            names, failed = _restage_without(self.ds.staging, r.batch, names, clash)
        kept = len(r.keys) - len(clash)
        if kept:
            self.ds.commit_batch(r.batch, names)
        self._forget_retried(r)
        self.keys |= set(r.keys)
        self.committed += kept
        self.duplicates += r.duplicates + len(clash)
        self.failed += failed
        self.done += r.logs
        self.batches += 1
        self.review_s += r.review_s
        self.commit_s += time.perf_counter() - t0
        if self.progress:
            self.progress(self.done, self.total)


    def _forget_retried(self, r: BatchResult) -> None:
        """The earlier failures (keyed by path) of the logs this batch reviewed at last: their content is
        committed, by this batch or before."""
        old = set()
        for key, path in r.key_paths:
            if not retryable(key):
                old |= set(self.retry.pop(path, ()))
        if old:
            forget(self.ds, old)
            self.keys -= old


def _chunks(items: list, size: int) -> list[list]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def _restage_without(staging: Path, batch: str, names: list[str], keys: set) -> tuple[list[str], int]:
    """Rewrite a staged batch without the rows of ``keys`` (logs another batch of this run committed).

    Rare (the same bytes twice in one run): the client reads and rewrites the
    batch.  Returns the new fragments' names and the failed logs left.
    """
    def keep(t: pa.Table) -> pa.Table:
        return t.filter(pa.array([h not in keys for h in t["log_hash"].to_pylist()], type=pa.bool_()))

    out = []
    for name in names:
        t = keep(pq.read_table(staging / name))
        (staging / name).unlink()
        if t.num_rows:
            data = parquet_bytes(t)
            out.append(staged_name(batch, "/".join(name.split(SEP)[1:4] + [content_name(data)])))
            (staging / out[-1]).write_bytes(data)
    mark_path = staging / f"{batch}{SEP}manifest.parquet"
    mark = keep(pq.read_table(mark_path))
    mark_path.write_bytes(parquet_bytes(mark))
    return out, int(sum(s == "failed" for s in mark["status"].to_pylist()))
