"""DataFlash writer: every written message read back by pymavlink's DFReader_binary."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import DFReader

from logtool.errors import ConfigError, OutputError
from logtool.io.writer import MULTIPLIERS, UNITS
from tests.oddlogs import minimal_writer


def _read_all(path):
    r = DFReader.DFReader_binary(str(path))
    out = []
    while True:
        m = r.recv_msg()
        if m is None:
            r.close()  # a reader left open warns when collected, inside some later test
            return r, out
        out.append(m)


def _same(written, read, name, col):
    if isinstance(written, float):
        if math.isnan(written):
            return isinstance(read, float) and math.isnan(read)
        return read == pytest.approx(written, rel=1e-12, abs=1e-12)
    return read == written


def _writer():
    w = minimal_writer(firmware=None, keep=True)
    w.define(0, "CTUN", "Qffffffefffhh", "TimeUS,ThI,ABst,ThO,ThH,DAlt,Alt,BAlt,DSAlt,SAlt,TAlt,DCRt,CRt",
             "s----mmmmmmnn", "F----00B000BB")
    w.define(116, "RFND", "QBCBBb", "TimeUS,Instance,Dist,Stat,Orient,Quality", "s#m--%", "F-B---")
    w.define(122, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn", "s---", "F---")
    w.define(60, "RCIN", "QHHHHHHHHHHHHHH", "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)),
             "s" + "Y" * 14, "F" + "-" * 14)
    return w


def test_round_trip_every_message(tmp_path):
    w = _writer()
    rng = np.random.default_rng(1)
    w.write("PARM", 2000, "RCMAP_THROTTLE", 3.0, 3.0)
    w.write("MSG", 2100, "ArduCopter V4.5.0 (logtool-sim)")
    w.write("MODE", 2200, 2, 2, 1)
    for k in range(200):
        t = 10_000 + 40_000 * k
        w.write("CTUN", t, *[float(x) for x in rng.normal(size=4)], 3.0 + 0.1 * k, 2.9 + 0.1 * k,
                round(float(rng.normal()) * 100) / 100, 0.0, 2.95, 0.0, int(rng.integers(-300, 300)),
                int(rng.integers(-300, 300)))
        w.write("RFND", t + 100, 0, round(3.0 + 0.01 * k, 2), 4, 25, 100)
        w.write("RCIN", t + 200, *[int(x) for x in rng.integers(1000, 2001, size=14)])
    path = w.save(tmp_path / "rt.bin")
    reader, read = _read_all(path)
    assert len(read) == len(w.messages), "pymavlink read a different number of messages"
    for i, (m, (name, values)) in enumerate(zip(read, w.messages)):
        assert m.get_type() == name, f"message {i}: type {m.get_type()} read, {name} written"
        cols = m.get_fieldnames()
        assert len(cols) == len(values)
        for col, v in zip(cols, values):
            got = getattr(m, col)
            assert _same(v, got, name, col), f"message {i} {name}.{col}: wrote {v!r}, read {got!r}"
    # units attached through FMTU
    fmt = reader.name_to_id["CTUN"]
    assert reader.formats[fmt].units is not None


def test_unit_and_mult_tables_are_ardupilots(tmp_path):
    w = _writer()
    path = w.save(tmp_path / "u.bin")
    _, read = _read_all(path)
    units = {chr(m.Id): m.Label for m in read if m.get_type() == "UNIT"}
    mults = {chr(m.Id): m.Mult for m in read if m.get_type() == "MULT"}
    assert units == UNITS
    assert mults == MULTIPLIERS
    # LogStructure.h: 'm' is metres, 'Y' microseconds, 'B' 1e-2, 'F' 1e-6
    assert units["m"] == "m" and units["Y"] == "us" and mults["B"] == 1e-2 and mults["F"] == 1e-6


def test_scaled_fields_store_rounded_physical_values(tmp_path):
    w = _writer()
    w.write("RFND", 5, 0, 1.234567, 4, 25, 100)
    _, read = _read_all(w.save(tmp_path / "s.bin"))
    (rf,) = [m for m in read if m.get_type() == "RFND"]
    assert rf.Dist == pytest.approx(1.23, abs=1e-9)


def test_bad_definitions_and_values_raise():
    w = _writer()
    with pytest.raises(ConfigError, match="already defined"):
        w.define(0, "CTUN", "Qf", "TimeUS,X")
    with pytest.raises(ConfigError, match="columns"):
        w.define(200, "XX", "Qf", "TimeUS")
    with pytest.raises(ConfigError, match="not defined"):
        w.write("NOPE", 1)
    with pytest.raises(ConfigError, match="out of range"):
        w.write("MODE", 1, 2, 300, 1)
    with pytest.raises(ConfigError, match="longer than"):
        w.write("MSG", 1, "x" * 65)


def test_save_to_missing_folder_leaves_nothing(tmp_path):
    w = _writer()
    with pytest.raises(OutputError):
        w.save(tmp_path / "nope" / "x.bin")
    assert not (tmp_path / "nope").exists()


def test_fmt_of_fmt_comes_first(tmp_path):
    w = _writer()
    data = w.getvalue()
    # header A3 95, type 128 (FMT), then Type 128, Length 89, Name "FMT"
    assert data[:5] == b"\xa3\x95\x80\x80\x59" and data[5:8] == b"FMT"


def test_round_trip_of_a_simulated_flight(tmp_path):
    """Every message of a (short) simulated flight, as pymavlink reads it back."""
    from logtool.sim import FlightConfig, simulate
    from logtool.sim.write import build_log

    flight = simulate(FlightConfig(duration_s=45.0, release_t_s=20.0, seed=2))
    w = build_log(flight, keep=True)
    path = w.save(tmp_path / "sim.bin")
    _, read = _read_all(path)
    assert len(read) == len(w.messages)
    for i, (m, (name, values)) in enumerate(zip(read, w.messages)):
        assert m.get_type() == name, f"message {i}: {m.get_type()} read, {name} written"
        for col, v in zip(m.get_fieldnames(), values):
            got = getattr(m, col)
            assert _same(v, got, name, col), f"message {i} {name}.{col}: wrote {v!r}, read {got!r}"
