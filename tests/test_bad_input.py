"""Bad input: one clear line on stderr, non-zero exit, no traceback; damage read around."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool import channels
from logtool.cli import app
from logtool.errors import ChannelError, LogDamageWarning, LogFormatError
from logtool.io import read_log
from tests.conftest import real_log
from tests.test_io_reader import mini_log, mini_message


def _run(*args):
    return CliRunner().invoke(app, ["inspect", *map(str, args)])


def _one_error_line(result, *needles):
    assert result.exit_code == 1, (result.exit_code, result.output)
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("logtool: error: "), result.stderr
    assert "Traceback" not in result.output
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def _noise(n: int, seed: int) -> bytes:
    """Random bytes without the header byte 0xA3 (so they cannot start a message)."""
    b = np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8)
    b[b == 0xA3] = 0x11
    return b.tobytes()


def test_missing_file(tmp_path):
    _one_error_line(_run(tmp_path / "nope.bin"), "nope.bin", "no such file")


def test_directory(tmp_path):
    _one_error_line(_run(tmp_path), "is a directory")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.bin"
    p.write_bytes(b"")
    _one_error_line(_run(p), "empty file")


def test_random_bytes(tmp_path):
    p = tmp_path / "random.bin"
    p.write_bytes(np.random.default_rng(1).integers(0, 256, 50_000, dtype=np.uint8).tobytes())
    _one_error_line(_run(p), "not a DataFlash log")


def test_png(tmp_path):
    p = tmp_path / "picture.bin"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + _noise(2000, 2))
    _one_error_line(_run(p), "PNG")


def test_text_file(tmp_path):
    p = tmp_path / "notes.bin"
    p.write_text("this is a flight report, not a log\n" * 20)
    _one_error_line(_run(p), "text file")


def test_unknown_channel_names_the_ones_it_has(tmp_path):
    p = tmp_path / "mini.bin"
    p.write_bytes(mini_log(params={"RCMAP_THROTTLE": 3.0}))  # no gripper parameter
    line = _one_error_line(_run(p, "--load-channel", "RCIN.C12"), "RCIN.C12", "C7")
    assert "its fields are" in line
    log = read_log(p)
    with pytest.raises(ChannelError, match="channels it has: altitude"):
        channels.get(log, "hover_throttle")
    log.close()


def test_malformed_load_channel(tmp_path):
    p = tmp_path / "mini.bin"
    p.write_bytes(mini_log())
    _one_error_line(_run(p, "--load-channel", "RCIN"), "MESSAGE.Field")


def _assert_quiet_damaged(path, capfd, dropped, match=None):
    with pytest.warns(LogDamageWarning, match=match or rf"dropped {dropped} bytes"):
        log = read_log(path)
    out, err = capfd.readouterr()
    assert out == "" and err == "", "pymavlink printed"
    return log


def test_cut_off_in_a_message(tmp_path, capfd):
    data = mini_log(50)
    p = tmp_path / "cut.bin"
    p.write_bytes(data[:-7])  # the last RCIN (3 + 24 bytes) loses 7
    # a cut-off tail is sized as such (issue 19), not "dropped 20 bytes" of damage
    log = _assert_quiet_damaged(p, capfd, 27 - 7, match=r"cut off: the last message is 7 bytes short \(20 of its 27")
    assert log.counts["RCIN"] == 49 and log.counts["BARO"] == 50
    result = _run(p)
    assert result.exit_code == 0
    # inspect lists it once among its notes, not again as a warning (issue 19)
    assert "cut off: the last message is 7 bytes short" in result.stdout and "cut off" not in result.stderr
    log.close()


def test_garbage_in_the_middle(tmp_path, capfd):
    data = mini_log(50)
    cut = data.index(mini_message(0x83, 1_000_000 + 100_000 * 25, 10.0 + 0.01 * 4, 101325.0 - 25, 25.0))
    p = tmp_path / "garbage.bin"
    p.write_bytes(data[:cut] + _noise(300, 4) + data[cut:])
    log = _assert_quiet_damaged(p, capfd, 300)
    ref = tmp_path / "clean.bin"
    ref.write_bytes(data)
    clean = read_log(ref)
    for name in ("BARO", "CTUN", "RCIN"):
        assert log[name].equals(clean[name]), name
    log.close()
    clean.close()


def test_message_id_without_fmt(tmp_path, capfd):
    data = mini_log(50)
    cut = data.index(mini_message(0x83, 1_000_000 + 100_000 * 10, 10.0 + 0.01 * 3, 101325.0 - 10, 25.0))
    stranger = b"\xa3\x95\x07" + bytes(range(40))  # id 7 has no FMT
    p = tmp_path / "unknown.bin"
    p.write_bytes(data[:cut] + stranger + data[cut:])
    with pytest.warns(LogDamageWarning, match="message ids without FMT: 7"):
        log = read_log(p)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert log.counts["BARO"] == 50 and log.counts["RCIN"] == 50
    assert "dropped 43 bytes" in str(_warning_text(p))
    log.close()


def _warning_text(path):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        read_log(path).close()
    return " ".join(str(x.message) for x in w)


def test_real_log_with_garbage_and_unknown_id(tmp_path, capfd):
    # The damaged copy must decode to exactly the clean log's values (pymavlink's
    # own indexer prints per byte here and, reading on, would misplace nothing
    # only by luck).
    src = real_log("copter-3.6.4-auto-mission.bin")
    data = src.read_bytes()
    a = data.index(b"\xa3\x95", len(data) // 3)
    b = data.index(b"\xa3\x95", 2 * len(data) // 3)
    p = tmp_path / "damaged.bin"
    clean = read_log(src)
    free = next(t for t in range(1, 128) if t not in clean._file.formats)
    p.write_bytes(data[:a] + _noise(500, 5) + data[a:b] + bytes([0xA3, 0x95, free]) + bytes(30) + data[b:])
    log = _assert_quiet_damaged(p, capfd, 533)
    for name in ("BARO", "CTUN", "RCIN", "RCOU", "MODE", "PARM"):
        assert log[name].equals(clean[name]), name
    log.close()
    clean.close()


def test_library_raises_one_documented_type(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00" * 1000)
    with pytest.raises(LogFormatError):
        read_log(p)
    with pytest.raises(LogFormatError):
        read_log(tmp_path / "missing.bin")


def test_fmt_length_disagreeing_with_its_format(tmp_path):
    # XBAD's FMT says 24 bytes, its format 'Qff' holds 19: that type is skipped
    # with a warning, the rest of the log is read (was an IndexError at open)
    import struct

    head = b"\xa3\x95"
    fmt = head + bytes([0x80]) + struct.pack("<BB4s16s64s", 0x90, 24, b"XBAD", b"Qff", b"TimeUS,A,B")
    bad = b"".join(head + bytes([0x90]) + struct.pack("<Qff", 1_000_000 + i, 1.0, 2.0) + bytes(5)
                   for i in range(3))
    p = tmp_path / "badlen.bin"
    p.write_bytes(fmt + mini_log(20) + bad)
    with pytest.warns(LogDamageWarning, match="XBAD left out .*its length 24 bytes is not the 19"):
        log = read_log(p)
    assert "XBAD" not in log and log.counts["BARO"] == 20
    assert log["BARO"]["Alt"].size == 20
    log.close()
    result = _run(p)
    assert result.exit_code == 0, result.output
    assert "logtool: warning:" in result.stderr and "XBAD" in result.stderr
