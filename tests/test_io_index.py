"""The offset index: pymavlink's indexer in pieces, and the repair walk, agree."""

from __future__ import annotations

import pytest

from logtool.io import _index
from tests.conftest import real_log
from tests.test_io_reader import mini_log


def _as_lists(index):
    return {t: list(map(int, o)) for t, o in enumerate(index.offsets) if len(o)}


@pytest.mark.parametrize("name", ["copter-3.6.4-auto-mission.bin", "copter-3.3-althold.bin"])
def test_pieces_equal_one_pass(name, monkeypatch):
    data = real_log(name).read_bytes()
    whole = _index.build_index(memoryview(data))
    released = []
    monkeypatch.setattr(_index, "CHUNK_BYTES", 65_536)

    def no_walk(_):
        raise AssertionError("a clean log must not need the repair walk")

    monkeypatch.setattr(_index, "walk_offsets", no_walk)
    pieces = _index.build_index(memoryview(data), release=lambda a, b: released.append((a, b)))
    assert _as_lists(pieces) == _as_lists(whole)
    assert pieces.dropped_bytes == whole.dropped_bytes
    assert len(released) >= len(data) // 65_536 - 1
    # the released ranges tile the log from its start, in order
    assert released[0][0] == 0 and all(b == c for (_, b), (c, _) in zip(released, released[1:]))


def test_walk_equals_indexer_on_a_clean_log():
    data = real_log("copter-3.6.4-auto-mission.bin").read_bytes()
    assert _as_lists(_index.walk_offsets(memoryview(data))) == _as_lists(_index.build_index(memoryview(data)))


def test_damage_in_a_later_piece_is_repaired(monkeypatch):
    data = mini_log(400)
    cut = data.index(b"\xa3\x95\x83", len(data) * 3 // 4)
    bad = data[:cut] + b"\xa3\x95\x09" + bytes(20) + data[cut:]
    monkeypatch.setattr(_index, "CHUNK_BYTES", 4096)
    index = _index.build_index(memoryview(bad))
    clean = _index.build_index(memoryview(data))
    assert index.dropped_bytes == 23
    shifted = {t: [o + 23 if o >= cut else o for o in offs] for t, offs in _as_lists(clean).items()}
    assert _as_lists(index) == shifted


def test_quiet_stdio_silences_file_descriptors(capfd):
    import os

    with _index.quiet_stdio():
        os.write(1, b"out")
        os.write(2, b"err")
        print("python")
    assert capfd.readouterr() == ("", "")
