"""Run independent jobs (one per log or model) in processes, results in input order."""

from __future__ import annotations

import signal
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Callable, Sequence

from .errors import ConfigError


def check_jobs(jobs) -> int:
    """``jobs`` as a positive int, or :class:`ConfigError` naming the value."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"--jobs {jobs!r}: expected a positive number of processes")
    return jobs


def _ignore_sigint() -> None:
    """Worker start-up: Ctrl-C is the parent's to handle (no traceback from each worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_jobs(fn: Callable, items: Sequence, jobs: int = 1,
             progress: Callable[[int, int], None] | None = None,
             weights: Sequence[int] | None = None) -> list:
    """``[fn(item) for item in items]``, in ``jobs`` processes when ``jobs > 1``.

    ``fn`` must be a module-level function (it is pickled to the workers).
    ``progress(done, total)`` is called at the start and after each item, an
    item counting ``weights[i]`` (default 1) towards ``total``.
    """
    check_jobs(jobs)
    weights = list(weights) if weights is not None else [1] * len(items)
    total = sum(weights)
    results: list = [None] * len(items)
    done = 0
    if progress:
        progress(0, total)
    if jobs > 1 and len(items) > 1:
        pool = ProcessPoolExecutor(max_workers=min(jobs, len(items)), initializer=_ignore_sigint)
        try:
            futs = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for f in as_completed(futs):
                i = futs[f]
                results[i] = f.result()
                done += weights[i]
                if progress:
                    progress(done, total)
        except BaseException:
            # Ctrl-C or a failure: stop the workers now rather than finish their jobs
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    else:
        for i, item in enumerate(items):
            results[i] = fn(item)
            done += weights[i]
            if progress:
                progress(done, total)
    return results
