"""``logtool fleet check``: what :mod:`logtool.fleet.check` finds, and its repair by a new ingest.

Above both :mod:`~logtool.fleet.check` (the scan, the quarantine) and
:mod:`~logtool.fleet.ingest` (which heals through the scan before it writes),
so that neither imports the other back.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

from ..errors import LogtoolWarning
from .check import QUARANTINE, _rel, heal, scan
from .dataset import Dataset


@dataclass(frozen=True)
class CheckResult:
    """What ``fleet check`` found and, with ``repair``, did: files moved aside, logs reviewed again, logs gone."""

    dataset: str
    damaged: tuple
    missing: tuple
    repaired: bool = False
    quarantined: tuple = ()
    reingested: int = 0
    gone: tuple = ()

    @property
    def clean(self) -> bool:
        return not self.damaged and not self.missing

    def to_dict(self) -> dict:
        return {"dataset": self.dataset, "clean": self.clean, "damaged": list(self.damaged),
                "missing": list(self.missing), "repaired": self.repaired, "quarantined": list(self.quarantined),
                "reingested": self.reingested, "gone": list(self.gone)}


def check(dataset: str | os.PathLike, repair: bool = False, scheduler: str | None = "synchronous",
          wait: bool = False) -> CheckResult:
    """List what is damaged, foreign or missing in ``dataset``; with ``repair``, mend it (module docstring).

    The repair quarantines and forgets under the dataset's lock, then ingests
    the missing logs again from their committed paths (``scheduler`` as
    :func:`logtool.fleet.ingest.ingest`'s); a path that is no longer there is
    listed in ``gone``.  A log first ingested with ``--vehicle`` is named by
    the rule again (the override is not recorded per log).
    """
    from .ingest import ingest
    from .lock import dataset_lock

    ds = Dataset.open(dataset)
    found = scan(ds)
    doc = found.to_dict(ds.root)
    result = CheckResult(str(ds.root), tuple(doc["damaged"]), tuple(doc["missing"]))
    if not repair or found.clean:
        return result
    with dataset_lock(ds.root, "fleet check --repair", wait=wait):
        ds.recover()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogtoolWarning)  # the result lists them
            healed = heal(ds)
    paths = sorted(set(healed.missing.values()))
    there = [p for p in paths if os.path.isfile(p)]
    n = 0
    if there:
        n = ingest(there, ds.root, scheduler=scheduler, wait=wait).committed
    moved = tuple(_rel(ds.root / QUARANTINE / _rel(p, ds.root), ds.root) for p, _ in healed.damaged)
    return CheckResult(result.dataset, result.damaged, result.missing, True, moved, n,
                       tuple(p for p in paths if p not in there))
