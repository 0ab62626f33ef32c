"""The reader's API: tables, time column, units, instances, params, firmware, other formats."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest

from logtool.errors import ChannelError, LogFormatError
from logtool.io import read_log
from tests.conftest import real_log

HEAD = b"\xa3\x95"
# (type id, name, format, columns) of the mini log; FMT (0x80) defines itself.
MINI_TYPES = [
    (0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"),
    (0x81, "PARM", "QNf", "TimeUS,Name,Value"),
    (0x82, "MSG", "QZ", "TimeUS,Message"),
    (0x83, "BARO", "Qfff", "TimeUS,Alt,Press,Temp"),
    (0x84, "CTUN", "Qfffcf", "TimeUS,ThI,ThO,Alt,CRt,DAlt"),
    (0x85, "RCIN", "QHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8"),
    (0x86, "EV", "QB", "TimeUS,Id"),
    (0x87, "CMD", "QHHHffff", "TimeUS,CTot,CNum,CId,Prm1,Prm2,Prm3,Prm4"),
]
_STRUCT = {"B": "B", "n": "4s", "N": "16s", "Z": "64s", "Q": "Q", "f": "f", "c": "h", "H": "H"}


def _struct(fmt: str) -> str:
    return "<" + "".join(_STRUCT[c] for c in fmt)


def mini_message(type_id: int, *values) -> bytes:
    fmt = next(f for t, _, f, _ in MINI_TYPES if t == type_id)
    return HEAD + bytes([type_id]) + struct.pack(_struct(fmt), *values)


def mini_log(n: int = 50, params=None, rc7=None, alt=None, extra=()) -> bytes:
    """A small, valid DataFlash log: FMTs, PARMs, one MSG, then n rounds of BARO/CTUN/RCIN at 10 Hz.

    ``rc7(i)`` and ``alt(i)`` give RCIN.C7 and the altitude of round i (default:
    1100 then 1900 from round n//2; 10 m + a small saw); ``extra`` is a list of
    (round, message bytes) written after that round.
    """
    out = []
    for t, name, fmt, cols in MINI_TYPES:
        length = 3 + struct.calcsize(_struct(fmt))
        out.append(mini_message(0x80, t, length, name.encode(), fmt.encode(), cols.encode()))
    for k, (name, value) in enumerate((params or {"RCMAP_THROTTLE": 3.0, "RC7_OPTION": 19.0}).items()):
        out.append(mini_message(0x81, 1000 + k, name.encode(), value))
    out.append(mini_message(0x82, 2000, b"ArduCopter V4.5.0 (test)"))
    for i in range(n):
        t_us = 1_000_000 + 100_000 * i
        h = alt(i) if alt else 10.0 + 0.01 * (i % 7)
        pwm7 = rc7(i) if rc7 else (1100 if i < n // 2 else 1900)
        out.append(mini_message(0x83, t_us, h, 101325.0 - i, 25.0))
        out.append(mini_message(0x84, t_us + 10, 0.4, 0.45, h, -12 + i, 10.0))
        out.append(mini_message(0x85, t_us + 20, 1500, 1500, 1400 + i, 1500, 1000, 1000, pwm7, 1000))
        out.extend(m for k, m in extra if k == i)
    return b"".join(out)


@pytest.fixture
def mini(tmp_path):
    p = tmp_path / "mini.bin"
    p.write_bytes(mini_log())
    return p


def test_mini_log_tables(mini):
    log = read_log(mini)
    assert log.firmware == "ArduCopter V4.5.0 (test)"
    assert log.params == {"RCMAP_THROTTLE": 3.0, "RC7_OPTION": 19.0}
    assert log.counts["BARO"] == 50 and log.types == ["BARO", "CTUN", "FMT", "MSG", "PARM", "RCIN"]
    baro = log["BARO"]
    assert baro["t"].dtype == np.float64
    np.testing.assert_array_equal(baro["t"], (1_000_000 + 100_000 * np.arange(50)) / 1e6)
    # 'c' is int16 scaled by 0.01 the way pymavlink does it: raw / (1/0.01)
    np.testing.assert_array_equal(log["CTUN"]["CRt"], (-12 + np.arange(50)) / (1 / 0.01))
    assert log["RCIN"]["C3"].tolist() == [1400 + i for i in range(50)]
    assert "BARO" in log and "GPS" not in log
    # first stamp: PARM at 1000 us; last: the final RCIN at 5.9 s + 20 us
    assert log.duration_s == pytest.approx(5.90002 - 0.001, abs=1e-9)
    log.close()


def test_only_requested_types_are_decoded(mini):
    log = read_log(mini, types=["CTUN"])
    assert "CTUN" in log._tables and "BARO" not in log._tables and "RCIN" not in log._tables
    log["RCIN"]  # decoded when first asked for
    assert "RCIN" in log._tables
    log.close()


def test_unknown_type_names_what_the_log_has(mini):
    log = read_log(mini)
    with pytest.raises(ChannelError, match="it has: BARO, CTUN"):
        log["GPS"]
    log.close()


def test_units_from_fmtu_with_multiplier():
    # copter-3.6.4: FMTU gives CTUN.CRt unit 'n' (m/s) with multiplier 'B' (1e-2) -> pymavlink says cm/s
    log = read_log(real_log("copter-3.6.4-auto-mission.bin"))
    u = log.units("CTUN")
    assert u["CRt"] == "cm/s" and u["Alt"] == "m" and u["t"] == "s"
    log.close()


def test_old_log_time_ms_and_untimed_messages():
    # copter-3.3 (README of ../shared/logs): TimeMS, not TimeUS; MODE has no time field
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(real_log("copter-3.3-althold.bin"))
    ctun = log["CTUN"]
    np.testing.assert_array_equal(ctun["t"], ctun["TimeMS"] / 1e3)
    mode = log["MODE"]
    assert len(mode) == 4 and np.isfinite(mode["t"]).all() and (np.diff(mode["t"]) >= 0).all()
    assert "ThrIn" in ctun and log.params["RCMAP_THROTTLE"] == 3
    log.close()


def test_instances():
    # copter-4.6.2: BARO has instance field I (FMTU '#')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(real_log("copter-4.6.2-short.bin"))
    baro = log["BARO"]
    b0 = log["BARO[0]"]
    assert (b0["I"] == 0).all() and len(b0) == int((baro["I"] == 0).sum())
    with pytest.raises(ChannelError, match="instances are"):
        log["BARO[7]"]
    assert log.firmware == "ArduCopter V4.6.2 (1ebd4d99)" and len(log.params) == 1077
    log.close()


def test_no_instance_field_cannot_select(mini):
    log = read_log(mini)
    with pytest.raises(ChannelError, match="no instance field"):
        log["BARO[0]"]
    log.close()


def test_progress_reaches_one(mini):
    seen = []
    log = read_log(mini, types=["BARO"], progress=seen.append)
    assert seen and seen[-1] == 1.0 and all(0 <= f <= 1 for f in seen)
    log.close()


def test_text_log(tmp_path):
    lines = [
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns",
        "FMT, 129, 23, PARM, QNf, TimeUS,Name,Value",
        "FMT, 130, 23, BARO, Qff, TimeUS,Alt,Press",
        "PARM, 1000, RCMAP_THROTTLE, 3",
    ] + [f"BARO, {1000000 + 100000 * i}, {10 + 0.5 * i}, 101325" for i in range(5)]
    p = tmp_path / "flight.log"
    p.write_text("\n".join(lines) + "\n")
    log = read_log(p)
    assert log["BARO"]["Alt"].tolist() == [10.0, 10.5, 11.0, 11.5, 12.0]
    np.testing.assert_allclose(log["BARO"]["t"], 1.0 + 0.1 * np.arange(5))
    assert log.params["RCMAP_THROTTLE"] == 3.0


def test_tlog(tmp_path):
    from pymavlink.dialects.v20 import common as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    blob = b""
    for i in range(5):
        msg = mav.MAVLink_attitude_message(1000 * i, 0.1 * i, 0.0, 0.0, 0.0, 0.0, 0.0)
        blob += struct.pack(">Q", 1_700_000_000_000_000 + 1000 * i) + msg.pack(m)
    p = tmp_path / "flight.tlog"
    p.write_bytes(blob)
    log = read_log(p)
    att = log["ATTITUDE"]
    assert len(att) == 5
    np.testing.assert_allclose(att["t"], np.arange(5) * 1.0)
    np.testing.assert_allclose(att["roll"], 0.1 * np.arange(5), rtol=1e-6)


def test_tlog_that_is_not_one(tmp_path):
    p = tmp_path / "noise.tlog"
    p.write_bytes(np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8).tobytes().replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00"))
    with pytest.raises(LogFormatError, match="no MAVLink messages"):
        read_log(p)


def test_text_and_tlog_readers_close_their_files(tmp_path):
    # pymavlink's readers open the file; left open, its ResourceWarning surfaced
    # later as a stray 'logtool: warning: unclosed file' line of another command
    import gc

    from pymavlink.dialects.v20 import common as mav

    text = tmp_path / "flight.log"
    text.write_text("FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n"
                    "FMT, 130, 23, BARO, Qff, TimeUS,Alt,Press\nBARO, 1000000, 10.0, 101325\n")
    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    tlog = tmp_path / "flight.tlog"
    tlog.write_bytes(struct.pack(">Q", 1_700_000_000_000_000)
                     + mav.MAVLink_attitude_message(0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0).pack(m))
    for p in (text, tlog):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            read_log(p)
            gc.collect()
        leaks = [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)]
        assert leaks == [], (p.name, leaks)


def test_tlog_params_and_firmware(tmp_path):
    from pymavlink.dialects.v20 import common as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [mav.MAVLink_statustext_message(6, b"ArduCopter V4.5.0 (test)"),
            mav.MAVLink_param_value_message(b"RCMAP_THROTTLE", 3.0, 9, 2, 0),
            mav.MAVLink_param_value_message(b"RC7_OPTION", 19.0, 9, 2, 1)]
    p = tmp_path / "flight.tlog"
    p.write_bytes(b"".join(struct.pack(">Q", 1_700_000_000_000_000 + 1000 * i) + x.pack(m)
                           for i, x in enumerate(msgs)))
    log = read_log(p)
    assert log.params == {"RCMAP_THROTTLE": 3.0, "RC7_OPTION": 19.0}
    assert log.firmware == "ArduCopter V4.5.0 (test)"


def test_text_log_types_not_asked_for_are_there_too(tmp_path):
    # read_log's promise: types not in ``types`` are decoded when asked for; a text
    # log is read once, so all of it is kept
    lines = [
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns",
        "FMT, 130, 23, BARO, Qff, TimeUS,Alt,Press",
        "FMT, 131, 19, CTUN, Qf, TimeUS,DAlt",
        "BARO, 1000000, 10.0, 101325",
        "CTUN, 1000010, 10.5",
    ]
    p = tmp_path / "flight.log"
    p.write_text("\n".join(lines) + "\n")
    log = read_log(p, types=["BARO"])
    assert log["CTUN"]["DAlt"].tolist() == [10.5]
    assert log.units("CTUN")["DAlt"] == ""


def test_tlog_path_is_only_ever_a_file(tmp_path):
    """pymavlink's mavlink_connection() runs a path with '/bin/' in it and reads 'udp:x' as an address:
    the tlog reader opens the file itself (a file that would run prints; it must not run)."""
    from pymavlink.dialects.v20 import common as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mav.MAVLink_attitude_message(1000, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    blob = struct.pack(">Q", 1_700_000_000_000_000) + msg.pack(m)
    folder = tmp_path / "bin"
    folder.mkdir()
    marker = tmp_path / "ran"
    p = folder / "udp:1234.tlog"
    p.write_bytes(b"#!/bin/sh\ntouch " + str(marker).encode() + b"\n" + blob)
    p.chmod(0o755)
    try:
        log = read_log(p)
        log.close()
    except LogFormatError:
        pass
    assert not marker.exists()


def test_binary_logs_are_read_without_pymavlink(mini):
    # the .bin reader's walker and formats are logtool's own (pymavlink is the tests' reference,
    # and reads text logs and tlogs): a fresh process reads a .bin log, its units and instances
    # without importing it
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys; from logtool.io import read_log; log = read_log(sys.argv[1]); "
            "assert len(log['RCIN']) == 50 and log.units('BARO')['t'] == 's'; log.close(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pymavlink'))")
    root = str(Path(__file__).resolve().parents[1])
    res = subprocess.run([sys.executable, "-c", code, str(mini)], capture_output=True, text=True,
                         cwd=root, env={"PYTHONPATH": root, "PATH": "/usr/bin:/bin"}, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
