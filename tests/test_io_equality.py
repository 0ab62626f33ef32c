"""Every value logtool decodes equals pymavlink's own ``to_dict()`` (the reference).

Reference: the installed pymavlink (``PYMAVLINK``, in the range pyproject.toml
allows) ``DFReader_binary.recv_msg()`` over the whole file, message by message,
grouped by type; NaN equals NaN, arrays compare element-wise, everything else
with ``==`` (floats bit-exact, no tolerance; integers as Python ints, whatever
the column's dtype).  logtool's reader shares no code with pymavlink's: its
walker and formats are its own (logtool/io/_index.py).
"""

from __future__ import annotations

import array
import math
import warnings
from collections import defaultdict

import importlib.metadata
import re
import tomllib
from pathlib import Path

import pytest
from pymavlink import DFReader

from logtool.io import read_log
from tests.conftest import SHARED_LOGS, one_fast, real_log, sample_params


PYMAVLINK = importlib.metadata.version("pymavlink")
#: every log of ../shared/logs (test_every_shared_log_is_compared keeps the list whole)
SHARED = [
    "copter-3.3-althold.bin",
    "copter-3.4.4-rc1.bin",
    "copter-3.6.4-auto-mission.bin",
    "copter-4.1.3-althold-loiter-auto.bin",
    "copter-4.3.6-loiter-rtl.bin",
    "copter-4.5.7-althold-poshold-a.bin",
    "copter-4.5.7-althold-poshold-b.bin",
    "copter-4.6.2-short.bin",
]


def _release(text: str) -> tuple:
    return tuple(int(x) for x in text.split("."))


def test_reference_is_in_the_allowed_range():
    # The reference is whichever release pyproject.toml's range lets pip install: the
    # equality below is evidence for the installed one, and the range is what CI runs.
    deps = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["dependencies"]
    pin = next(d for d in deps if d.startswith("pymavlink"))
    m = re.fullmatch(r"pymavlink>=([\d.]+),<([\d.]+)", pin)
    assert m, f"pymavlink is not given as a range of releases: {pin!r}"
    assert _release(m.group(1)) <= _release(PYMAVLINK) < _release(m.group(2)), (
        f"installed pymavlink {PYMAVLINK} is outside {pin!r}")


def test_every_shared_log_is_compared():
    if not SHARED_LOGS.is_dir():
        pytest.skip(f"{SHARED_LOGS} is absent (it is not part of a user's clone)")
    assert sorted(p.name for p in SHARED_LOGS.glob("*.bin")) == SHARED


def _same(mine, ref) -> bool:
    if isinstance(ref, array.array):
        return list(mine) == list(ref)
    if isinstance(ref, float):
        return isinstance(mine, float) and (mine == ref or (math.isnan(mine) and math.isnan(ref)))
    return type(mine) is type(ref) and mine == ref


def test_comparison_is_strict():
    assert _same(float("nan"), float("nan"))
    assert not _same(1.0, 1.0 + 2**-52)
    assert not _same(1, 1.0) and not _same(1.0, 1)
    assert not _same("a", "b") and _same("ab", "ab")


def _pymavlink_messages(path):
    reader = DFReader.DFReader_binary(str(path), zero_time_base=True)
    by_type = defaultdict(list)
    while True:
        m = reader.recv_msg()
        if m is None:
            break
        by_type[m.fmt.name].append(m.to_dict())
    reader.close()
    return by_type


def _check(path):
    ref = _pymavlink_messages(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a cut-off end is reported, and expected here
        log = read_log(path)
    assert set(ref) == set(log.types), f"{path.name}: types differ"
    checked = 0
    for name, msgs in ref.items():
        df = log[name]
        assert len(df) == len(msgs), f"{path.name} {name}: {len(df)} rows, pymavlink {PYMAVLINK} {len(msgs)}"
        for col in msgs[0]:
            if col == "mavpackettype":
                continue
            mine = df[col].tolist()
            for k, d in enumerate(msgs):
                assert _same(mine[k], d[col]), (
                    f"{path.name} {name}[{k}].{col}: logtool {mine[k]!r}, pymavlink {PYMAVLINK} {d[col]!r}"
                )
                checked += 1
    log.close()
    return checked


@pytest.mark.parametrize("name", one_fast(SHARED))  # pymavlink's loop, 5-14 s a log: all in test-long
def test_values_equal_pymavlink_real(name):
    assert _check(real_log(name)) > 0


@pytest.mark.parametrize("path", sample_params())  # pymavlink's loop, about 1 s a log: 4 of 24 in make test
def test_values_equal_pymavlink_samples(path):
    assert _check(path) > 0


def test_values_and_units_equal_pymavlink_on_repeated_definitions(tmp_path):
    # A log whose FMT/FMTU/UNIT/MULT records repeat (two copies of a modern log
    # back to back): logtool hands pymavlink each distinct definition once, which
    # must leave every value and every unit as pymavlink's own full pass has them.
    src = real_log("copter-4.6.2-short.bin")
    data = src.read_bytes()
    path = tmp_path / "twice.bin"
    path.write_bytes(data + data)
    assert _check(path) > 0
    ref = DFReader.DFReader_binary(str(path), zero_time_base=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(path, types=["BARO", "CTUN"])
    for name in ("BARO", "CTUN"):
        fmt = ref.formats[ref.name_to_id[name]]
        units = log.units(name)
        for col in fmt.columns:
            assert units.get(col, "") == fmt.get_unit(col), f"{name}.{col}: {units.get(col)!r} vs {fmt.get_unit(col)!r}"
    ref.close()
    log.close()
