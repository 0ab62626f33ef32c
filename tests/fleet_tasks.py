"""Review tasks for the fleet tests; a module of its own so that Dask workers can import them."""

from __future__ import annotations

import os
from pathlib import Path

from logtool.fleet.review import review_log


def review_killing_worker_once(path, vehicle=None):
    """Kill the worker process the first time a log is reviewed (a marker file beside it remembers)."""
    marker = Path(str(path) + ".killed-once")
    if not marker.exists():
        marker.write_text("the first review of this log killed its worker\n")
        os._exit(17)  # no clean-up, no exception: the process is gone as if killed
    return review_log(path, vehicle)
