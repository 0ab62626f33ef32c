"""Real flights scored at their load releases: the log and its sidecar read, then
:func:`logtool.replay.flight.score_flight`.

Labels: ``controller`` and ``load_kg`` from the log's simulator sidecar
(:mod:`logtool.io.sidecar`) when it has them, overridden by the caller's
(``--controller`` / ``--load``); else ``"unknown"`` and None.
"""

from __future__ import annotations

from pathlib import Path

from .._jsonio import sha256_file
from ..io.sidecar import sidecar_labels
from ..replay.flight import CUTOFF_HZ, POST_S, score_flight


def evaluate_log(path, controller: str | None = None, load_kg: float | None = None,
                 load_channel: str | None = None, post_s: float = POST_S,
                 cutoff_hz: float = CUTOFF_HZ, sha256: str | None = None,
                 boot: int | None = None, flight: int | None = None) -> tuple[dict, list[dict], str | None]:
    """Flight entry, records and a skip reason (None when evaluated) for the log at ``path``.

    ``sha256``: the file's hash when the caller has it already (else computed).
    ``boot``: which boot of a log that holds several (they are never mixed);
    ``flight``: which flight (:func:`logtool.events.select_flight`, numbered over the file);
    a log of a known non-copter vehicle is refused.
    """
    from ..io import read_log
    from ..io.timeline import one_boot
    from ..io.vehicle import require_multicopter

    path = Path(path)
    if flight is not None:
        from ..events import select_flight

        log = select_flight(read_log(path), flight, boot)
    else:
        log = one_boot(read_log(path), boot)
    require_multicopter(log)
    labels = sidecar_labels(path)
    ctrl = controller or labels.get("controller") or "unknown"
    load = load_kg if load_kg is not None else labels.get("load_kg")
    return score_flight(log, str(path), sha256 or sha256_file(path), ctrl, load, load_channel, post_s, cutoff_hz)
