"""Write a simulated flight: the DataFlash ``.bin`` and its ``.truth.json`` sidecar."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from .. import __version__
from .._jsonio import atomic_paths
from ..errors import OutputError
from ..formats.truth import SCHEMA as TRUTH_SCHEMA
from ..formats.truth import VERSION as TRUTH_VERSION
from ..formats.truth import TruthFile, read_truth_file, write_truth_file
from ..io.writer import DataFlashWriter, _public_mode
from .flight import (DATA_MESSAGES, MAINTENANCE_FORMATS, MAINTENANCE_MESSAGES, MESSAGE_FORMATS, SimulatedFlight,
                     flight_accel_ff, truth_model)
from .truth import model_summary

__all__ = ["TRUTH_SCHEMA", "TRUTH_VERSION", "build_log", "truth_dict", "write_flight", "read_truth"]


def build_log(flight: SimulatedFlight, keep: bool = False) -> DataFlashWriter:
    """The flight as a :class:`~logtool.io.writer.DataFlashWriter` (messages in time order).

    ``keep`` keeps every written message in the writer (for round-trip tests).
    """
    w = DataFlashWriter(keep=keep)
    for type_id, name, fmt, cols, units, mults in MESSAGE_FORMATS[:3]:
        w.define(type_id, name, fmt, cols, units, mults)
    w.write_units(1000)
    extra = flight.config.maintenance_messages
    for type_id, name, fmt, cols, units, mults in MESSAGE_FORMATS[3:] + (MAINTENANCE_FORMATS if extra else []):
        w.define(type_id, name, fmt, cols, units, mults)
    t_parm = 20_000
    for k, (name, (value, default)) in enumerate(sorted(flight.params.items())):
        w.write("PARM", t_parm + 10 * k, name, float(value), float(default))
    names = DATA_MESSAGES + (MAINTENANCE_MESSAGES if extra else ())
    merged = []
    for name in names:
        for row in flight.rows[name]:
            merged.append((row[0], name, row))
    merged.sort(key=lambda x: (x[0], names.index(x[1])))
    for _, name, row in merged:
        w.write(name, *row)
    return w


def truth_dict(flight: SimulatedFlight, log_name: str | None = None) -> dict:
    """The sidecar's content: configuration, controller, events, truth models, figures."""
    c = flight.config
    loaded = truth_model(c, loaded=True)
    bare = truth_model(c, loaded=False)
    ff = flight_accel_ff(c)
    s = flight.summary
    return {
        "log": log_name,
        "logtool_version": __version__,
        "generator": "logtool.sim",
        "seed": c.seed,
        "load_kg": c.load_kg,
        "release_t_s": s.get("release_t_s"),
        "load_leaves_t_s": s.get("load_leaves_t_s"),
        "reference_m": s.get("reference_m"),
        "controller": {"name": c.controller, "params": dict(c.controller_params), "ts_s": c.outer_ts_s},
        "config": c.to_dict(),
        "rates_hz": {"integration": 1.0 / c.dt_s, "outer_loop": 1.0 / c.outer_ts_s, "CTUN": c.ctun_hz,
                     "BARO": c.ctun_hz, "RCIN": c.rc_hz, "RCOU": c.rc_hz, "RFND": c.rfnd_hz},
        "integration_step_s": c.dt_s,
        "channels": {"load_pwm": "RCOU.C9", "release_switch": "RCIN.C8", "pilot_throttle_pwm": "RCIN.C3",
                     "command": "CTUN.DAlt", "altitude": "CTUN.Alt"},
        "truth_model": {
            "description": "linearised command (CTUN.DAlt) -> altitude closed loop of the inner loop, "
                           "zero-order hold at the outer-loop sample time",
            "before_release": model_summary(loaded, c.vehicle, c.inner, c.vehicle.mass_kg + c.load_kg, ff),
            "after_release": model_summary(bare, c.vehicle, c.inner, c.vehicle.mass_kg, ff),
        },
        "flight": dict(s),
        "params": {k: v[0] for k, v in flight.params.items()},
    }


def write_flight(flight: SimulatedFlight, path: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``<path>`` (``.bin``) and ``<stem>.truth.json``; both atomically.

    The log is written first to a temporary file, renamed into place only once
    the sidecar is written: a failed call leaves no new file and the previous
    pair, if any, untouched.
    """
    path = Path(path)
    if path.suffix.lower() != ".bin":
        path = path.with_suffix(path.suffix + ".bin") if path.suffix else path.with_suffix(".bin")
    truth_path = path.with_name(path.stem + ".truth.json")
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a directory")
    writer = build_log(flight)
    payload = TruthFile.of(truth_dict(flight, path.name))
    with atomic_paths(path, truth_path) as (tmp, tmp_truth):  # both written before either is renamed
        writer.save(tmp)
        write_truth_file(payload, tmp_truth)
    with contextlib.suppress(OSError):
        _public_mode(truth_path)
    return path, truth_path


def read_truth(path: str | os.PathLike) -> TruthFile:
    """Read a ``.truth.json`` sidecar (or the sidecar of a ``.bin``)."""
    path = Path(path)
    if path.suffix.lower() == ".bin":
        path = path.with_name(path.stem + ".truth.json")
    return read_truth_file(path)
