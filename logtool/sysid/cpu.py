"""How identification uses the machine's cores.

:func:`one_blas_thread`: the products in identification are small (N x 20 at
most); OpenBLAS's own threads on a loaded machine cost more than they give (a
dot product of 30k samples was 60 times slower on a busy 2-core machine).
Without ``threadpoolctl`` (an environment made before it was a dependency) the
numbers are the same, on BLAS's own threads.

:func:`beside`: a computation run in a forked child process while the caller
goes on (``identify`` runs the loops beside the command-to-altitude model: 1 s
of a one-hour flight's 5), its result brought back by a pipe.  Only where a
fork is safe and a second core is there; anything else, and any failure of
the child, runs the same function in the caller, so the result (its warnings
included, in order) is always the serial one.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import warnings
from typing import Any, Callable

_CONTROLLER: list = []


def _controller():
    """The process's ``threadpoolctl.ThreadpoolController``, made once (finding the libraries takes 50 ms);
    None where threadpoolctl is not installed."""
    if not _CONTROLLER:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:
            _CONTROLLER.append(None)
        else:
            _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0]


@contextlib.contextmanager
def one_blas_thread():
    """Run the block with BLAS limited to one thread (nested uses cost nothing more)."""
    ctl = _controller()
    if ctl is None:
        yield
        return
    with ctl.limit(limits=1, user_api="blas"):
        yield


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def can_fork() -> bool:
    """A child can be forked safely and run on its own core: Linux, two cores or more for this
    process, the main process (a pool's worker already shares the cores) and no other Python thread
    (a fork copies no thread, but may copy a lock one of them holds)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and _cores() >= 2
            and multiprocessing.parent_process() is None and threading.active_count() == 1
            and os.environ.get("LOGTOOL_NO_FORK") is None)


@contextlib.contextmanager
def beside(fn: Callable[[], Any]):
    """Start ``fn()`` in a forked child; yield ``join``, which gives ``fn()``'s result.

    ``join()`` re-raises nothing of the child's: when the child failed (an exception, a
    signal, a result that cannot be pickled), ``fn()`` runs again in the caller and its own
    exception goes on.  The child's warnings are re-issued by ``join()``, in their order.
    Without a safe fork (:func:`can_fork`) ``fn()`` runs in ``join()``; set ``LOGTOOL_NO_FORK``
    to run everything in the caller.  A block left without ``join()`` (an exception) kills the child.
    """
    if not can_fork():
        yield fn
        return
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: nothing of the caller's (atexit, buffers) runs on its way out
        code = 1
        try:
            os.close(r)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                out = fn()
            blob = pickle.dumps((out, [(c.message, c.category) for c in caught]), pickle.HIGHEST_PROTOCOL)
            with os.fdopen(w, "wb") as f:
                f.write(blob)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    state = {"done": False}

    def join():
        try:
            with os.fdopen(r, "rb") as f:
                blob = f.read()
        finally:
            _, status = os.waitpid(pid, 0)
            state["done"] = True
        if status != 0 or not blob:
            return fn()
        try:
            out, caught = pickle.loads(blob)  # noqa: S301 -- our own child's bytes, through our own pipe
        except Exception:  # noqa: BLE001 -- a result that does not come back is computed here
            return fn()
        for message, category in caught:
            warnings.warn(message, category, stacklevel=2)
        return out

    try:
        yield join
    finally:
        if not state["done"]:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                os.close(r)
            with contextlib.suppress(OSError):
                os.waitpid(pid, 0)
