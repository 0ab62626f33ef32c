"""Every value logtool decodes equals pymavlink's own ``to_dict()`` (the reference).

Reference: the installed pymavlink (``PYMAVLINK``, pinned in pyproject.toml) ``DFReader_binary.recv_msg()`` over the whole
file, message by message, grouped by type; NaN equals NaN, arrays compare
element-wise, everything else with ``==`` (floats bit-exact, no tolerance).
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
from tests.conftest import REAL_LOGS, real_log, sample_log_paths


PYMAVLINK = importlib.metadata.version("pymavlink")


def test_reference_is_the_pinned_pymavlink():
    # The reader drives pymavlink's private index internals: the equality below is
    # evidence only for the release pyproject.toml pins.
    deps = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["dependencies"]
    pin = next(d for d in deps if d.startswith("pymavlink"))
    assert re.fullmatch(r"pymavlink==([\d.]+)", pin), f"pymavlink is not pinned to one release: {pin!r}"
    assert pin.split("==")[1] == PYMAVLINK, f"installed pymavlink {PYMAVLINK}, pyproject pins {pin!r}"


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


@pytest.mark.parametrize("name", REAL_LOGS)
def test_values_equal_pymavlink_real(name):
    assert _check(real_log(name)) > 0


@pytest.mark.parametrize("path", sample_log_paths(), ids=lambda p: p.name)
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
