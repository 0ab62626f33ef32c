"""Damaged and odd logs for the tests, built with logtool's own simulator and DataFlash writer.

One simulated ALT_HOLD flight (120 s, take-off at 5 s, a load release at 60 s,
landing from 106 s) is changed one way per log: a 30-s logging gap, two boots
in one file, ``CTUN.DAlt`` a copy of ``CTUN.Alt``, land-detector chatter, a
plane firmware, STABILIZE as the only mode, ERR messages.  Each function
writes ``<folder>/<name>.bin`` and returns its path.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

from logtool.io.writer import DataFlashWriter
from logtool.sim.flight import FlightConfig, simulate
from logtool.sim.write import build_log

GAP_S = (50.0, 80.0)
DATA = ("BARO", "CTUN", "RCIN", "RCOU", "RFND")
#: ERR (LogErrorSubsystem, LogErrorCode): battery failsafe at 70 s (then LAND, reason
#: BATTERY_FAILSAFE), EKF variance bad at 75 s and cleared at 76 s, crash check at 90 s
ERRORS = ((70.0, 6, 1), (75.0, 16, 2), (76.0, 16, 0), (90.0, 12, 1))
LAND_MODE, BATTERY_FAILSAFE_REASON = 9, 4


def minimal_writer(firmware: str | None = "ArduCopter V4.5.0 (test)", keep: bool = False) -> DataFlashWriter:
    """A writer with UNIT, FMTU, MULT, PARM and MSG defined, the unit tables and (unless None) a firmware
    string written; ``keep`` as :class:`~logtool.io.writer.DataFlashWriter`'s."""
    w = DataFlashWriter(keep=keep)
    w.define(119, "UNIT", "QbZ", "TimeUS,Id,Label", "s--", "F--")
    w.define(118, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds", "s---", "F---")
    w.define(120, "MULT", "Qbd", "TimeUS,Id,Mult", "s--", "F--")
    w.define(32, "PARM", "QNff", "TimeUS,Name,Value,Default", "s---", "F---")
    w.define(59, "MSG", "QZ", "TimeUS,Message", "s-", "F-")
    w.write_units(1000)
    if firmware is not None:
        w.write("MSG", 2000, firmware)
    return w


@functools.lru_cache(maxsize=1)
def base_flight():
    return simulate(FlightConfig(duration_s=120.0, release_t_s=60.0, seed=3))


def _us(t_s: float) -> int:
    return int(round(t_s * 1e6))


def _save(rows: dict, path: Path, extra=None) -> Path:
    flight = dataclasses.replace(base_flight(), rows=rows)
    w = build_log(flight)
    if extra is not None:
        extra(w)
    return w.save(path)


def _rows() -> dict:
    return {k: list(v) for k, v in base_flight().rows.items()}


def normal(folder: Path) -> Path:
    return _save(_rows(), Path(folder) / "normal.bin")


def with_gap(folder: Path) -> Path:
    """Nothing logged from 50 to 80 s (a 30-s gap inside the ALT_HOLD hover)."""
    rows = _rows()
    a, b = _us(GAP_S[0]), _us(GAP_S[1])
    for name in DATA:
        rows[name] = [r for r in rows[name] if not a < r[0] < b]
    return _save(rows, Path(folder) / "gap30.bin")


def two_boots(folder: Path) -> Path:
    """The flight's bytes twice: the time since boot restarts half-way through the file."""
    flight = dataclasses.replace(base_flight(), rows=_rows())
    data = build_log(flight).getvalue()
    path = Path(folder) / "twoboots.bin"
    path.write_bytes(data + data)
    return path


def dalt_is_alt(folder: Path) -> Path:
    """CTUN.DAlt a copy of CTUN.Alt (as some firmware logged it)."""
    rows = _rows()
    rows["CTUN"] = [r[:5] + (r[6],) + r[6:] for r in rows["CTUN"]]
    return _save(rows, Path(folder) / "daltalt.bin")


def chatter(folder: Path, n: int = 30) -> Path:
    """Land-detector chatter: ``n`` LAND_COMPLETE / NOT_LANDED pairs 10 ms apart after take-off
    and before touch-down (each 'landed' lasting 10 ms)."""
    rows = _rows()
    ev = list(rows["EV"])
    t_up = next(r[0] for r in ev if r[1] == 28) / 1e6
    t_down = next(r[0] for r in ev if r[1] == 18) / 1e6
    for k in range(n):
        for t0 in (t_up + 0.2 + 0.05 * k, t_down - 3.0 + 0.05 * k):
            ev.append((_us(t0), 18))
            ev.append((_us(t0 + 0.01), 28))
    rows["EV"] = sorted(ev)
    return _save(rows, Path(folder) / "chatter.bin")


def plane(folder: Path) -> Path:
    """The same data under an ArduPlane firmware string."""
    rows = _rows()
    rows["MSG"] = [(t, "ArduPlane V4.5.0 (logtool-test)" if "ArduCopter" in m else m) for t, m in rows["MSG"]]
    return _save(rows, Path(folder) / "plane.bin")


def stabilize_only(folder: Path) -> Path:
    """Every MODE message STABILIZE: the only airborne stretch is manual throttle."""
    rows = _rows()
    rows["MODE"] = [(t, 0, 0, r) for t, _, _, r in rows["MODE"]]
    return _save(rows, Path(folder) / "stabilize.bin")


def with_errors(folder: Path) -> Path:
    """ERR messages (:data:`ERRORS`) and the battery failsafe's LAND."""
    rows = _rows()
    rows["MODE"] = sorted(rows["MODE"] + [(_us(ERRORS[0][0]) + 50, LAND_MODE, LAND_MODE, BATTERY_FAILSAFE_REASON)])

    def add(w):
        w.define(13, "ERR", "QBB", "TimeUS,Subsys,ECode", "s--", "F--")
        for t, sub, code in ERRORS:
            w.write("ERR", _us(t), sub, code)

    return _save(rows, Path(folder) / "errors.bin", add)


def short_holds(folder: Path) -> Path:
    """ALT_HOLD only for 1.5 s and 2.1 s, STABILIZE the rest of the flight."""
    rows = _rows()
    rows["MODE"] = [(_us(0.1), 0, 0, 1), (_us(30.0), 2, 2, 1), (_us(31.5), 0, 0, 1), (_us(50.0), 2, 2, 1),
                    (_us(52.1), 0, 0, 1)]
    return _save(rows, Path(folder) / "shortholds.bin")


def flat_command(folder: Path) -> Path:
    """CTUN.DAlt held at 3 m all flight: nothing excites the altitude loop."""
    rows = _rows()
    rows["CTUN"] = [r[:5] + (3.0,) + r[6:] for r in rows["CTUN"]]
    return _save(rows, Path(folder) / "flat.bin")


def mode_flips(folder: Path) -> Path:
    """ALT_HOLD, 0.4 s of LOITER at 40 s, ALT_HOLD again: two holding modes, one stretch."""
    rows = _rows()
    rows["MODE"] = sorted(rows["MODE"] + [(_us(40.0), 5, 5, 1), (_us(40.4), 2, 2, 1)])
    return _save(rows, Path(folder) / "flips.bin")


def with_pscd(folder: Path) -> Path:
    """ArduCopter 4.x's position controller message PSCD beside CTUN: TPD = -DAlt, PD = -Alt (down)."""
    rows = _rows()

    def add(w):
        w.define(140, "PSCD", "Qff", "TimeUS,TPD,PD", "smm", "F00")
        for r in rows["CTUN"]:
            w.write("PSCD", r[0] + 5, -float(r[5]), -float(r[6]))

    return _save(rows, Path(folder) / "pscd.bin", add)
