"""Copy the bundled flights (and their sidecars) for the demo's fleet dashboard, with fixed file times.

The simulated flights carry no GPS time, so ``fleet ingest`` dates each by its file's
modification time (``start_utc_source = "file_mtime"``), which a clone sets to the time
of the clone: the dashboard would differ from one clone to the next.  The copies are
dated 2026-12-01 from 08:00 UTC, ten minutes apart in name order, so ``make demo`` gives
the same bytes (and leaves ``git status`` clean).  The folder keeps the name
``sample_logs``: the vehicle is named after it, as for the originals.

Usage: ``python scripts/demo_fleet_logs.py SOURCE_FOLDER OUT_PARENT`` (writes ``OUT_PARENT/sample_logs``).
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
import sys
from pathlib import Path

#: the first copy's time; each next one ten minutes later
T0 = dt.datetime(2026, 12, 1, 8, 0, tzinfo=dt.timezone.utc).timestamp()
STEP_S = 600.0


def main(source: str, out_parent: str) -> int:
    out = Path(out_parent) / "sample_logs"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for i, log in enumerate(sorted(Path(source).glob("*.bin"))):
        shutil.copyfile(log, out / log.name)
        sidecar = log.with_name(log.stem + ".truth.json")
        if sidecar.exists():
            shutil.copyfile(sidecar, out / sidecar.name)
        t = T0 + STEP_S * i
        os.utime(out / log.name, (t, t))
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
