"""Each DataFlash format character's column dtype, at the extremes of its range.

Reference: pymavlink's own decoding (``DFReader_binary.recv_msg().to_dict()``)
of a log written with every format character at its minimum, zero and maximum:
the column has the dtype of :func:`logtool.io.dataflash.column_dtype` (integers
signed and twice their stored width, floats their own), every value equals
pymavlink's (floats bit-exact), and ordinary arithmetic on a raw column (a
constant subtracted, ``diff``) equals the same arithmetic on pymavlink's Python
ints, so nothing wraps or rounds.
"""

from __future__ import annotations

import math
import struct
import warnings
from collections import defaultdict

import numpy as np
import pandas as pd
import pytest
from pymavlink import DFReader

from logtool.errors import LogFormatError
from logtool.io import read_log
from logtool.io.dataflash import column_dtype
from logtool.io.writer import DataFlashWriter
from tests.conftest import real_log

# (format character, expected dtype, the raw extremes [min, 0, max] as stored)
_INT_RANGES = {c: (-(1 << (8 * struct.calcsize(c) - 1)), (1 << (8 * struct.calcsize(c) - 1)) - 1)
               for c in "bhiq"}
_INT_RANGES.update({c: (0, (1 << (8 * struct.calcsize(c))) - 1) for c in "BHIQ"})
_INT_RANGES["M"] = _INT_RANGES["b"]  # pymavlink reads M (flight mode) as a signed byte
EXPECTED = {
    "b": np.int16, "M": np.int16, "B": np.int16, "h": np.int32, "H": np.int32,
    "i": np.int64, "I": np.int64, "q": np.int64, "Q": np.int64,
    "f": np.float32, "g": np.float32, "d": np.float64,
    "c": np.float64, "C": np.float64, "e": np.float64, "E": np.float64, "L": np.float64,
    "n": object, "N": object, "Z": object,
}
F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).smallest_subnormal)
#: (message, format after TimeUS, rows of values after TimeUS)
MESSAGES = [
    ("INTS", "bBhHiIqM", [[_INT_RANGES[c][k] for c in "bBhHiIqM"] for k in (0, 1)] + [[0] * 8]),
    ("BIGU", "Q", [[0], [_INT_RANGES["Q"][1]], [1 << 63]]),  # no int64 holds these: uint64
    ("FLTS", "fdg", [[-F32_MAX, -1.7976931348623157e308, -65504], [F32_MAX, 1.7976931348623157e308, 65504],
                     [F32_TINY, 5e-324, 1], [math.nan, math.inf, 0]]),
    # scaled: physical values whose raw integers are the type's extremes (pymavlink's scale)
    ("SCAL", "cCeEL", [[lo * 0.01 for lo in (-32768, 0, -(1 << 31), 0)] + [-(1 << 31) * 1e-7],
                       [hi * 0.01 for hi in (32767, 65535, (1 << 31) - 1, (1 << 32) - 1)] + [((1 << 31) - 1) * 1e-7],
                       [0.01, 0.01, 0.01, 0.01, 1e-7]]),
    ("STRS", "nNZ", [["abcd", "x" * 16, "y" * 64], ["", "a", "b"]]),
]


@pytest.fixture(scope="module")
def every_char_log(tmp_path_factory):
    w = DataFlashWriter()
    for k, (name, fmt, rows) in enumerate(MESSAGES):
        cols = ",".join(["TimeUS"] + [f"V{j}" for j in range(len(fmt))])
        w.define(200 + k, name, "Q" + fmt, cols)
        for j, row in enumerate(rows):
            w.write(name, 1000 * (j + 1), *row)
    path = tmp_path_factory.mktemp("dtypes") / "every_char.bin"
    w.save(path)
    return path


def _reference(path):
    reader = DFReader.DFReader_binary(str(path), zero_time_base=True)
    out = defaultdict(list)
    while (m := reader.recv_msg()) is not None:
        out[m.fmt.name].append(m.to_dict())
    reader.close()
    return out


def _same(mine, ref) -> bool:
    if isinstance(ref, float):
        return isinstance(mine, float) and (mine == ref or (math.isnan(mine) and math.isnan(ref)))
    return type(mine) is type(ref) and mine == ref


def test_every_format_character_is_written():
    chars = set("".join("Q" + fmt for _, fmt, _ in MESSAGES))
    # ``a`` (int16[32]) is an object column of arrays, checked in test_io_equality.py
    assert chars == set(EXPECTED), sorted(set(EXPECTED) ^ chars)


def test_column_dtypes_and_values_equal_pymavlink(every_char_log):
    ref = _reference(every_char_log)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_log(every_char_log)
    for name, fmt, rows in MESSAGES:
        df = log[name]
        assert len(df) == len(rows) == len(ref[name]), name
        for j, ch in enumerate("Q" + fmt):
            col = "TimeUS" if j == 0 else f"V{j - 1}"
            want = np.uint64 if (name, col) == ("BIGU", "V0") else EXPECTED[ch]
            if want is object:  # text: pandas may hold the decoded str in its string dtype
                assert pd.api.types.is_string_dtype(df[col]), f"{name}.{col} ({ch}): dtype {df[col].dtype}"
            else:
                assert df[col].dtype == np.dtype(want), f"{name}.{col} ({ch}): dtype {df[col].dtype}"
            assert column_dtype(ch) == np.dtype(EXPECTED[ch]), ch
            mine = df[col].tolist()
            for k, d in enumerate(ref[name]):
                assert _same(mine[k], d[col]), f"{name}.{col} ({ch}) row {k}: {mine[k]!r}, pymavlink {d[col]!r}"


def test_integer_extremes_do_not_wrap(every_char_log):
    log = read_log(every_char_log)
    for name, fmt, rows in MESSAGES:
        for j, ch in enumerate(fmt):
            if ch not in _INT_RANGES:
                continue
            v = log[name][f"V{j}"].to_numpy()
            lo, hi = _INT_RANGES[ch]
            if name == "INTS":
                assert (int(v.min()), int(v.max())) == (lo, hi), f"{name}.V{j} ({ch})"
            assert all(int(x) == r[j] for x, r in zip(v.tolist(), rows)), f"{name}.V{j} ({ch})"


def test_arithmetic_at_the_extremes_equals_python_ints(every_char_log):
    # a constant of the field's range subtracted, and differences of neighbours, give
    # pymavlink's Python-int results: the 1-, 2- and 4-byte integers are stored wide enough
    ref = _reference(every_char_log)["INTS"]
    df = read_log(every_char_log)["INTS"]
    for j, ch in enumerate("bBhHiIqM"):
        if ch == "q":
            continue  # int64 is the widest: a difference of its extremes would need 65 bits
        col = f"V{j}"
        hi = _INT_RANGES[ch][1]
        py = [d[col] for d in ref]
        assert (df[col] - hi).tolist() == [v - hi for v in py], f"{col} ({ch}) - {hi}"
        assert np.diff(df[col].to_numpy()).tolist() == [b - a for a, b in zip(py, py[1:])], f"{col} ({ch})"
        assert df[col].diff().iloc[1:].tolist() == [b - a for a, b in zip(py, py[1:])], f"{col} ({ch})"


def test_time_stamps_step_back_as_signed_numbers(tmp_path):
    # TimeUS (Q) is int64 while its values allow: a reboot's step back is negative, not 2**64 - x
    w = DataFlashWriter()
    w.define(200, "TST", "QH", "TimeUS,V")
    for t, v in ((5_000_000, 1900), (6_000_000, 1100), (1_000, 900)):
        w.write("TST", t, v)
    path = w.save(tmp_path / "reboot.bin")
    df = read_log(path)["TST"]
    assert df["TimeUS"].dtype == np.int64
    assert df["TimeUS"].diff().iloc[1:].tolist() == [1_000_000, 1_000 - 6_000_000]
    assert df["V"].diff().iloc[1:].tolist() == [-800, -200]  # uint16 would give 64736, 65336


def test_scaled_extremes_keep_pymavlink_values(every_char_log):
    # c/C/e/E/L keep float64: float32 would round 21474836.47 (e's maximum)
    scal = read_log(every_char_log)["SCAL"]
    np.testing.assert_array_equal(scal["V2"].to_numpy(), [-(1 << 31) / 100, (1 << 31) / 100 - 0.01, 0.01],
                                  err_msg="e: int32 / 100 as pymavlink divides")
    assert float(np.float32(scal["V2"].iloc[1])) != scal["V2"].iloc[1]


def test_unknown_format_character_is_a_format_error():
    with pytest.raises(LogFormatError, match="'x'"):
        column_dtype("x")


def test_pwm_arithmetic_on_a_real_log_equals_pymavlink():
    # Reference: pymavlink's Python ints for the same messages.  RCOU.C1 of this flight
    # goes below 1500 and RCIN.C9 steps down, where a uint16 column gave 65536 - x.
    path = real_log("copter-3.4.4-rc1.bin")
    reader = DFReader.DFReader_binary(str(path), zero_time_base=True)
    ref = defaultdict(list)
    while (m := reader.recv_match(type=["RCOU", "RCIN"])) is not None:
        ref[m.get_type()].append(m.to_dict())
    reader.close()
    log = read_log(path, types=["RCOU", "RCIN"])
    c1 = [d["C1"] for d in ref["RCOU"]]
    c9 = [d["C9"] for d in ref["RCIN"]]
    assert min(c1) < 1500 and min(b - a for a, b in zip(c9, c9[1:])) < 0  # the cases that wrapped
    assert (log["RCOU"]["C1"] - 1500).tolist() == [v - 1500 for v in c1]
    assert log["RCIN"]["C9"].diff().iloc[1:].tolist() == [b - a for a, b in zip(c9, c9[1:])]
    log.close()


def test_a_signalling_nan_is_read_as_a_quiet_nan_and_the_rest_unchanged(tmp_path):
    """A float32 field holding a signalling NaN (0x7f800001) reads as NaN that casts to float64 without a
    warning, as pymavlink's conversion to a Python float quiets it; -0.0, the infinities and ordinary
    values beside it are read bit for bit."""
    w = DataFlashWriter()
    w.define(200, "TSTF", "Qf", "TimeUS,V", "s-", "F-")
    values = [1.5, -0.0, math.inf, -math.inf, 3.25e-39, 12.75]
    for k, v in enumerate(values):
        w.write("TSTF", 1000 * (k + 1), v)
    raw = bytearray(w.getvalue())
    at = raw.index(struct.pack("<f", 1.5))
    raw[at:at + 4] = struct.pack("<I", 0x7F800001)
    path = tmp_path / "snan.bin"
    path.write_bytes(bytes(raw))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a signalling NaN left in the column warns in the cast
        col = read_log(path)["TSTF"]["V"].to_numpy()
        as64 = col.astype(np.float64)
    assert col.dtype == np.float32 and math.isnan(as64[0])
    expected = np.array(values[1:], dtype=np.float32)
    assert col[1:].tobytes() == expected.tobytes(), (col[1:], expected)
    ref = [m.to_dict()["V"] for m in _pymavlink_messages(path, "TSTF")]
    assert math.isnan(ref[0]) and [struct.pack("<d", x) for x in ref[1:]] == [struct.pack("<d", float(x)) for x in as64[1:]]


def _pymavlink_messages(path, name):
    reader = DFReader.DFReader_binary(str(path))
    out = []
    while (m := reader.recv_match(type=[name])) is not None:
        out.append(m)
    return out
