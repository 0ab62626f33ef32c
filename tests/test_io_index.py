"""The offset index: logtool's vectorised walker against pymavlink's indexer and a message-by-message walk.

References: pymavlink's own indexer (``pymavlink.dfindexer.build_offsets``, what
``DFReader_binary`` reads a log with) on every shared log, and
:func:`_one_by_one`, the walker's documented rule (logtool/io/_index.py) written
as a plain loop over candidate headers, on damaged logs; pieces of any size
give the offsets of one pass.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from pymavlink import dfindexer

from logtool.io import _index
from tests.conftest import real_log
from tests.test_io_equality import SHARED
from tests.test_io_reader import mini_log, mini_message


def _as_lists(index):
    return {t: list(map(int, o)) for t, o in enumerate(index.offsets) if len(o)}


def _one_by_one(data: bytes):
    """(offsets by type, dropped bytes) by the rule, one candidate at a time.

    A candidate is an ``A3 95`` pair with a type byte; a message's length is that
    of the latest FMT of its type before it whose next header follows it (FMT is
    89 bytes); the walk starts at the first candidate whose next header follows
    it (or that ends the file), goes on to the candidate where a message ends
    when that one is whole, and else resumes at the next such candidate.
    """
    size = len(data)
    cands = [i for i in range(size - 2) if data[i] == 0xA3 and data[i + 1] == 0x95]
    at = set(cands)
    fmts = [(c, data[c + 3], data[c + 4]) for c in cands
            if data[c + 2] == 0x80 and c + 89 <= size and (c + 89 == size or c + 89 in at)
            and data[c + 3] != 0x80 and data[c + 4] >= 3]

    def length(c):
        t = data[c + 2]
        if t == 0x80:
            return 89
        return max(((p, n) for p, tt, n in fmts if tt == t and p < c), default=(0, 0))[1]

    def whole(c):
        return length(c) >= 3 and c + length(c) <= size

    def chained(c):
        return whole(c) and (c + length(c) == size or c + length(c) in at)

    def first_chained(pos):
        return next((c for c in cands if c >= pos and chained(c)), None)

    offsets, pos, dropped = {}, 0, 0
    c = first_chained(0)
    while c is not None:
        dropped += c - pos
        offsets.setdefault(data[c + 2], []).append(c)
        pos = c + length(c)
        c = pos if pos in at and whole(pos) else first_chained(pos)
    return offsets, dropped + size - pos


def _damaged_logs():
    data = mini_log(120)
    third = data.index(b"\xa3\x95\x83", len(data) // 3)
    half = data.index(b"\xa3\x95\x84", len(data) // 2)
    rcin_fmt = data.index(b"\xa3\x95\x80\x85")
    # BARO redefined mid-log with one more float (a second log of other firmware joined)
    baro2 = mini_message(0x80, 0x83, 3 + 8 + 16, b"BARO", b"Qffff", b"TimeUS,Alt,Press,Temp,X")
    long_baro = b"\xa3\x95\x83" + struct.pack("<Qffff", 5, 1.0, 2.0, 3.0, 4.0)
    rng = np.random.default_rng(7)
    return {
        "garbage": data[:third] + rng.integers(0, 256, 300, dtype=np.uint8).tobytes() + data[third:],
        "headers in garbage": data[:third] + b"\xa3\x95\x83\xa3\x95" * 9 + data[third:],
        "unknown id": data[:half] + b"\xa3\x95\x09" + bytes(40) + data[half:],
        "cut end": data[:-17],
        "garbage start": b"\x00\xa3\x95" + bytes(50) + data,
        "cut FMT": data[:rcin_fmt + 40] + data[rcin_fmt + 89:],
        "redefined": data[:half] + baro2 + long_baro * 3 + data[half:],
    }


@pytest.mark.parametrize("name", SHARED)
def test_offsets_equal_pymavlink_indexer(name):
    data = real_log(name).read_bytes()
    index = _index.build_index(memoryview(data))
    with _index.quiet_stdio():  # the compiled indexer prints per byte it cannot place
        ref = dfindexer.build_offsets(memoryview(data), 0x80, 89, 3, 4, 0xA3, 0x95)
    # pymavlink's indexer also lists a message cut off at the end; the walker drops it
    mine = _as_lists(index)
    ref = {t: list(o) for t, o in enumerate(ref) if len(o)}
    cut = [t for t, o in ref.items() if o[-1] + index.lengths[t] > len(data)]
    for t in cut:
        ref[t] = ref[t][:-1]
    assert mine == {t: o for t, o in ref.items() if o}, name
    assert index.dropped_bytes == (len(data) - max(o[-1] + index.lengths[t] for t, o in mine.items()))
    assert index.covered_bytes == sum(index.lengths[t] * len(o) for t, o in mine.items())


@pytest.mark.parametrize("chunk", [4096, 65_536])
@pytest.mark.parametrize("name", ["copter-3.6.4-auto-mission.bin", "copter-3.3-althold.bin"])
def test_pieces_equal_one_pass(name, chunk, monkeypatch):
    data = real_log(name).read_bytes()
    whole = _index.build_index(memoryview(data))
    released = []
    monkeypatch.setattr(_index, "CHUNK_BYTES", chunk)
    pieces = _index.build_index(memoryview(data), release=lambda a, b: released.append((a, b)))
    assert _as_lists(pieces) == _as_lists(whole)
    assert (pieces.dropped_bytes, pieces.covered_bytes) == (whole.dropped_bytes, whole.covered_bytes)
    assert len(released) >= len(data) // chunk - 1
    # the released ranges tile the log from its start, in order
    assert released[0][0] == 0 and released[-1][1] == len(data)
    assert all(b == c for (_, b), (c, _) in zip(released, released[1:]))


@pytest.mark.parametrize("chunk", [512, 4096, None])
@pytest.mark.parametrize("case", sorted(_damaged_logs()))
def test_damaged_logs_follow_the_rule(case, chunk, monkeypatch):
    data = _damaged_logs()[case]
    if chunk is not None:
        monkeypatch.setattr(_index, "CHUNK_BYTES", chunk)
    index = _index.build_index(memoryview(data))
    offsets, dropped = _one_by_one(data)
    assert _as_lists(index) == offsets, case
    assert index.dropped_bytes == dropped, case
    assert index.covered_bytes == len(data) - dropped, case


def test_damage_in_a_later_piece_is_repaired(monkeypatch):
    data = mini_log(400)
    cut = data.index(b"\xa3\x95\x83", len(data) * 3 // 4)
    bad = data[:cut] + b"\xa3\x95\x09" + bytes(20) + data[cut:]
    monkeypatch.setattr(_index, "CHUNK_BYTES", 4096)
    index = _index.build_index(memoryview(bad))
    clean = _index.build_index(memoryview(data))
    assert index.dropped_bytes == 23
    assert index.notes == [f"23 bytes at offset {cut}", "message ids without FMT: 9"]
    shifted = {t: [o + 23 if o >= cut else o for o in offs] for t, offs in _as_lists(clean).items()}
    assert _as_lists(index) == shifted


def test_many_gaps_are_counted_not_listed():
    data = mini_log(60)
    cuts = [m for m in range(len(data)) if data[m:m + 3] == b"\xa3\x95\x83"][:20]
    bad = b"".join(data[a:b] + b"\x01" for a, b in zip([0] + cuts, cuts + [len(data)]))[:-1]
    index = _index.build_index(memoryview(bad))
    assert index.dropped_bytes == len(cuts)
    assert len(index.notes) == _index.MAX_GAP_NOTES + 1
    assert index.notes[-1] == f"{len(cuts) - _index.MAX_GAP_NOTES} more stretches"


def test_nothing_but_headers_is_walked_without_a_message():
    # every byte pair a header of an id without FMT: the walk finds nothing, in bounded time
    data = b"\xa3\x95" * 50_000
    index = _index.build_index(memoryview(data))
    assert _as_lists(index) == {} and index.dropped_bytes == len(data) and index.covered_bytes == 0


def test_quiet_stdio_silences_file_descriptors(capfd):
    import os

    with _index.quiet_stdio():
        os.write(1, b"out")
        os.write(2, b"err")
        print("python")
    assert capfd.readouterr() == ("", "")
