"""One log's review as dataset rows: what a fleet ingest task computes on its worker.

:func:`review_log` reads a log once and reviews each of its boots
(:func:`logtool.io.timeline.boots`; times of different boots never mix):
what ``logtool inspect`` summarises (from the same functions of
:mod:`logtool.events` and :mod:`logtool.io.timeline`: modes, arming, airborne
intervals, load releases, EV/ERR with their names, failsafes, logging gaps),
the maintenance figures (:func:`logtool.fleet.metrics.flight_figures`), and the
identification (:func:`logtool.sysid.pipeline.identify_logs`, its verdict and
warnings); the seed's indices at each load release come from
:func:`logtool.replay.flight.score_flight`.  It returns
a :class:`Review`: the rows of every table of :mod:`logtool.fleet.dataset`
for this log, never raising for a bad log (a log that cannot be read is one
``failures`` row).

Vehicle identity (:func:`logtool.io.vehicle.identify_vehicle`), in order: the
``vehicle`` override; ``BRD_SERIAL_NUM`` when not 0; the flight controller's
unique id from the boot ``MSG`` records; ``SYSID_THISMAV`` when not its
default 1; the name of the folder holding the log.  Each flight's row records
the rule (``vehicle_rule``) and what it read (``vehicle_evidence``).

UTC start (:func:`utc_start`): from the ``GPS`` rows with a 3D fix
(``Status`` >= 3) and a week number (``GWk``/``GMS``, older firmware
``Week``/``TimeMS``): the median offset of GPS time from time since boot,
added to the boot's first time stamp; source
``"gps"``.  A log without GPS time gets its file's modification time, source
``"file_mtime"`` (said in the ``start_utc_source`` column, so a trend can
leave such flights out).

The maintenance figures are the ``flights`` rows of the fleet metric table
(:data:`logtool.fleet.metrics.FLEET_METRICS`), each computed by its row's
function (:func:`logtool.fleet.metrics.flight_figures`).
"""

from __future__ import annotations

import datetime as _dt
import errno
import os
import stat
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._jsonio import sha256_file
from ..errors import LogtoolError
from ..formats.model import VERDICTS
from .dataset import path_key
from .metrics import flight_figures
from .metrics import num as _num

MODEL_VERDICTS = VERDICTS
#: the release indices' dataset columns (units in their names) and the score record's keys
_UNIT_NAMES = {"iae_m_s": "iae", "ise_m2_s": "ise", "itae_m_s2": "itae", "control_effort_m": "control_effort"}


@dataclass(frozen=True)
class Review:
    """The rows of one log: ``tables[name]`` is a list of row dicts (see :mod:`logtool.fleet.dataset`)."""

    log_hash: str | None
    log_path: str
    vehicle: str
    tables: dict = field(default_factory=dict)

    @property
    def failed(self) -> bool:
        return bool(self.tables.get("failures"))

    def to_dict(self) -> dict:
        return {"log_hash": self.log_hash, "log_path": self.log_path, "vehicle": self.vehicle,
                "tables": self.tables}

    @classmethod
    def from_dict(cls, d: dict) -> "Review":
        return cls(d["log_hash"], d["log_path"], d["vehicle"], dict(d["tables"]))


def vehicle_identity(params: dict, path: str | os.PathLike, override: str | None = None, messages=()) -> str:
    """The vehicle id by the documented rule (:func:`logtool.io.vehicle.identify_vehicle`)."""
    from ..io.vehicle import identify_vehicle

    return identify_vehicle(params, messages, path, override).vehicle


def utc_start(log, t_start_s: float, path) -> tuple[_dt.datetime | None, str]:
    """``(UTC time of t_start_s, source)``; see the module docstring.

    The offset between GPS time and time since boot is the median over every
    row with a 3D fix, so that a stray row (a boot's boundary, a bad week
    number) does not move it.
    """
    from ..gpstime import GPS_EPOCH, GPS_LEAP_S, WEEK_S

    if "GPS" in log:
        gps = log["GPS"]
        week_col = "GWk" if "GWk" in gps else ("Week" if "Week" in gps else None)
        ms_col = "GMS" if "GMS" in gps else ("TimeMS" if "TimeMS" in gps else None)
        if week_col and ms_col and len(gps):
            status = gps["Status"].to_numpy(float) if "Status" in gps else np.full(len(gps), 3.0)
            week = gps[week_col].to_numpy(float)
            ok = (status >= 3) & (week > 0)
            if ok.any():
                gps_s = week[ok] * WEEK_S + gps[ms_col].to_numpy(float)[ok] / 1000.0 - GPS_LEAP_S
                offset = float(np.median(gps_s - gps["t"].to_numpy(float)[ok]))
                return GPS_EPOCH + _dt.timedelta(seconds=offset + t_start_s), "gps"
    try:
        mtime = os.stat(path).st_mtime
    except OSError:
        return None, "none"
    return _dt.datetime.fromtimestamp(mtime, _dt.timezone.utc), "file_mtime"


def _model_row(mf) -> dict:
    """The ``models`` row of an identification (a :class:`~logtool.formats.model.ModelFile`; None: an empty row)."""
    best = mf.preferred_section.to_dict() if mf is not None else {}
    fo = mf.foptd if mf is not None else None
    dmc = mf.dmc_tuning if mf is not None else None
    src = mf.source if mf is not None else None
    opts = (src.options if src is not None else None) or {}
    fits = mf.fit_percent if mf is not None else None
    return {
        "input": src.input if src else None, "output": src.output if src else None,
        "ts_s": mf.ts_s if mf is not None else None,
        "na": opts.get("na"), "nb": opts.get("nb"), "nk": opts.get("nk"),
        "preferred": mf.preferred if mf is not None else None,
        "a": [float(x) for x in best.get("a", [])], "b": [float(x) for x in best.get("b", [])],
        "stable": bool(best.get("stable")), "dc_gain": best.get("dc_gain"),
        "dominant_time_constant_s": best.get("dominant_time_constant_s"), "t63_s": best.get("t63_s"),
        "fit_validation_pct": mf.preferred_validation_fit if mf is not None else None,
        "fit_static_baseline_pct": fits.get("validation_static_baseline") if fits else None,
        "beats_static_baseline": mf.beats_static_baseline if mf is not None else None,
        # the verdict word where identification gives one (one of formats.model.VERDICTS)
        "verdict": mf.verdict if mf is not None else None,
        "verdict_reasons": list(mf.verdict_reasons) if mf is not None and mf.verdict_reasons is not None else None,
        "foptd_k": fo.K if fo else None, "foptd_tau_s": fo.tau_s if fo else None,
        "foptd_delay_s": fo.delay_s if fo else None,
        "dmc_p": dmc.p if dmc else None, "dmc_c": dmc.c if dmc else None, "dmc_k": dmc.k if dmc else None,
        "error": None,
    }


def _empty_model_row(error: str) -> dict:
    row = _model_row(None)
    row.update(stable=None, error=error, a=[], b=[])
    return row


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def review_log(path: str | os.PathLike, vehicle: str | None = None) -> Review:
    """Review one log into dataset rows; a log that cannot be read is one ``failures`` row."""
    from ..io import read_log
    from ..replay.flight import score_flight
    from ..sysid.pipeline import identify_logs

    path = str(path)
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # a FIFO or a device would block the read or never end
            raise OSError(errno.EINVAL, "not a regular file")
        digest = sha256_file(path)
    except OSError as exc:
        who = vehicle_identity({}, path, vehicle)
        key = path_key(path)  # no content to hash: keyed by its path, reviewed again by the next run
        return Review(key, path, who, {"failures": [_failure(key, path, who, f"cannot read: {exc.strerror or exc}")]})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            log = read_log(path)
        except LogtoolError as exc:
            who = vehicle_identity({}, path, vehicle)
            return Review(digest, path, who, {"failures": [_failure(digest, path, who, _one_line(exc))]})
        except Exception as exc:  # noqa: BLE001 - one unreadable log must not stop the fleet
            who = vehicle_identity({}, path, vehicle)
            return Review(digest, path, who, {"failures": [
                _failure(digest, path, who, f"internal error reading the log: {type(exc).__name__}: {_one_line(exc)}")]})
        try:
            return _review(log, path, digest, vehicle, identify_logs, score_flight, caught)
        except Exception as exc:  # noqa: BLE001
            who = vehicle_identity(getattr(log, "params", {}) or {}, path, vehicle)
            detail = _one_line(exc) if isinstance(exc, LogtoolError) else \
                f"internal error: {type(exc).__name__}: {_one_line(exc)} ({traceback.extract_tb(exc.__traceback__)[-1].name})"
            return Review(digest, path, who, {"failures": [_failure(digest, path, who, detail)]})
        finally:
            log.close()


def _failure(digest, path, vehicle, reason) -> dict:  # no boot: the log could not be read
    return {"log_hash": digest, "log_path": path, "vehicle": vehicle, "date": None, "reason": reason}


def _review(log, path, digest, vehicle, identify_logs, score_flight, caught) -> Review:
    from ..io.sidecar import sidecar_labels
    from ..io.timeline import boots, gaps, select_boot
    from ..io.vehicle import identify_vehicle, log_messages, vehicle_type

    ident = identify_vehicle(log.params, log_messages(log), path, vehicle)
    who = ident.vehicle
    labels = sidecar_labels(Path(path))  # load and controller of a simulated flight, else {}
    kind = vehicle_type(log)[0]
    found = boots(log)
    start_log, source = utc_start(log, found[0].t_start_s, path)
    tables: dict = {"flights": [], "releases": [], "models": [], "events": [], "failures": []}
    for b in found:
        sub = select_boot(log, b.boot)
        # a boot without GPS time of its own: the log's first boot's time is no use to it
        start, src = utc_start(sub, b.t_start_s, path) if len(found) > 1 else (start_log, source)
        many = len(found) > 1
        _review_boot(sub, b, many, path, digest, ident, start, src, kind, labels, gaps, identify_logs, score_flight,
                     tables)
    n_warn = len({str(w.message) for w in caught})
    for row in tables["flights"]:
        row["n_warnings"] = n_warn
    return Review(digest, path, who, tables)


def _review_boot(log, boot, many, path, digest, ident, start, source, kind, labels, gaps, identify_logs,
                 score_flight, tables) -> None:
    """The rows of one boot of a log into ``tables``."""
    from ..events import (airborne_intervals, armed_intervals, failsafes, load_releases, log_errors, log_events,
                          mode_changes)

    # what `logtool inspect` summarises, from the same functions
    modes = mode_changes(log)
    released = load_releases(log)
    airborne = airborne_intervals(log)
    armed = armed_intervals(log)
    evs = log_events(log)
    errs = log_errors(log)
    date = start.date() if start is not None else None
    key = {"log_hash": digest, "vehicle": ident.vehicle, "date": date, "boot": boot.boot}
    found_gaps, _ = gaps(log, boot.boot)
    row = dict(key, log_path=path, log_name=Path(path).name, vehicle_rule=ident.rule,
               vehicle_evidence=ident.evidence, start_utc=start, start_utc_source=source,
               t_start_s=boot.t_start_s, t_end_s=boot.t_end_s, duration_s=boot.duration_s, firmware=log.firmware,
               vehicle_type=kind, modes=list(dict.fromkeys(m.mode for m in modes)), n_mode_changes=len(modes),
               n_errors=len(errs), n_failsafes=sum(1 for f in failsafes(log, errs, modes) if f.state == "occurred"),
               n_events=len(evs), n_gaps=sum(1 for g in found_gaps if g.message == "*"),
               n_load_releases=len(released), airborne_s=float(sum(s.duration_s for s in airborne)),
               load_kg=_num(labels.get("load_kg")), controller=labels.get("controller"))
    row.update(flight_figures(log, airborne, armed))
    tables["flights"].append(row)
    ev_key = dict(key)
    events = tables["events"]
    events.extend(dict(ev_key, t_s=float(m.t_s), kind="mode", name=m.mode, value=int(m.mode_num)) for m in modes)
    events.extend(dict(ev_key, t_s=float(e.t_s), kind="ev", name=e.name, value=int(e.id)) for e in evs)
    events.extend(dict(ev_key, t_s=float(e.t_s), kind="err", name=e.name, value=int(e.code)) for e in errs)
    events.extend(dict(ev_key, t_s=float(e.t_s), kind="release", name=e.source, value=None) for e in released)
    # identification of this boot (the log is read once; identify_logs takes the Log)
    mkey = dict(key, start_utc=start)
    with warnings.catch_warnings(record=True) as id_warnings:
        warnings.simplefilter("always")
        try:
            model = identify_logs([log])
            mrow = dict(mkey, **_model_row(model.file))
            said = list(model.doc.get("warnings") or [])
        except LogtoolError as exc:
            mrow = dict(mkey, **_empty_model_row(_one_line(exc)))
            said = []
    mrow["warnings"] = list(dict.fromkeys([_one_line(w) for w in said] +
                                          [_one_line(w.message) for w in id_warnings]))
    tables["models"].append(mrow)
    # the seed's indices at each release (section 4.5.2), on this boot of the log read once
    from ..io.vehicle import require_multicopter

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            require_multicopter(log)
            _, records, _ = score_flight(log, path, digest, labels.get("controller") or "unknown",
                                         labels.get("load_kg"))
    except LogtoolError:
        records = []
    order = sorted({r["release_t_s"] for r in records})
    for r in records:
        tables["releases"].append(dict(
            mkey, release_index=order.index(r["release_t_s"]), release_t_s=_num(r["release_t_s"]),
            signal=r["signal"], reference_m=_num(r.get("reference_m")),
            **{k: _num(r.get(k)) for k in ("max_error_m", "steady_state_error_m", "compensation_time_s",
                                            "overshoot_pct")},
            **{col: _num(r.get(k)) for col, k in _UNIT_NAMES.items()},
            note=r.get("note") or None))


