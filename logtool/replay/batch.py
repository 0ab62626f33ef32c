"""What the ``logtool evaluate`` batch is made of: its settings, its records, their table.

:class:`Settings` (what every run of a batch shares) and :func:`table_rows`
(the seed's Table 4.3 layout) of the records (each a
:class:`~logtool.formats.results.ReplayRecord`, or its dictionary as the
results file holds it: the record's keys, :data:`~logtool.formats.results.RECORD_KEYS`,
and the results file's rules are :mod:`logtool.formats.results`').  Running the batch and writing its files is
:mod:`logtool.workflows.evaluate`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..control import registry
from ..formats.results import RECORD_KEYS
from .scenarios import ReplayConfig

__all__ = ["RECORD_KEYS", "Settings", "table_rows"]

@dataclass(frozen=True)
class Settings:
    controllers: tuple
    scenario: str
    loads: tuple
    params: dict
    rcfg: ReplayConfig
    controller_label: str | None = None
    load_label: float | None = None
    load_channel: str | None = None
    #: replay a model whose verdict is ``rejected`` all the same
    force: bool = False
    #: the boot of flight logs that hold several
    boot: int | None = None
    #: the flight (from 1, over the file, as logtool inspect lists them) of flight logs
    flight: int | None = None
    #: named seed plants replayed beside the model files (logtool.replay.plants)
    plants: tuple = ()
    #: their sample time (None: the seed's 0.01 s)
    plant_ts_s: float | None = None


def table_rows(records: Sequence[dict]) -> list[dict]:
    """Table 4.3 layout: mean E_M, E_SS, T_C, O_V per (source, plant, scenario, controller, load).

    Flight records are grouped per signal (``flight (measured)``, ``flight (filtered)``); replays
    per plant (``identified`` model files, or a seed plant).  The means are over the *stable*
    runs only (``n``); ``unstable`` counts the others, which are listed apart, never averaged.
    """
    order = {n: i for i, n in enumerate(registry.names())}
    groups: dict = {}
    for r in records:
        src = r["source"] if r["source"] == "replay" else f"flight ({r.get('signal')})"
        plant = r.get("plant") or ("identified" if r["source"] == "replay" else None)
        key = (src, r["scenario"], r["controller"], r.get("load_kg"), plant)
        groups.setdefault(key, []).append(r)
    rows = []
    rank = {"flight (measured)": 0, "flight (filtered)": 1, "replay": 2}
    for key in sorted(groups, key=lambda k: (rank.get(k[0], 3), str(k[4]), k[1], order.get(k[2], 99), k[2],
                                             -1 if k[3] is None else k[3])):
        recs = groups[key]
        stable = [r for r in recs if r.get("stable", True)]
        row = {"source": key[0], "plant": key[4], "scenario": key[1], "controller": key[2], "load_kg": key[3],
               "n": len(stable), "unstable": len(recs) - len(stable)}
        for m in ("max_error_m", "steady_state_error_m", "compensation_time_s", "overshoot_pct", "step_time_us"):
            vals = [r[m] for r in stable if isinstance(r.get(m), (int, float)) and math.isfinite(r[m])]
            row[m] = sum(vals) / len(vals) if vals else None
        rows.append(row)
    return rows
