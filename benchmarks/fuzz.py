"""Structure-aware mutation fuzzing of the DataFlash reader and everything built on it.

Seed logs: the project's ``sample_logs/*.bin`` and, when present,
``../shared/logs/*.bin`` (real ArduPilot logs; the mutants are only ever kept in
``--work``, never in the project).  Each seed is parsed into messages (it knows
FMT, FMTU, UNIT and MULT records and message boundaries); a case is a compact
log made of the seed's definitions plus a random window of its data messages
(so that a case costs milliseconds, not the whole flight), with one to three
of these operators applied:

bit flips, byte overwrites, truncation; inserted garbage, duplicated and
removed message runs; a splice of two logs; a corrupted FMT length, type,
name, format or column list; corrupted FMTU/UNIT/MULT records; an id
redefined with another format; one name under a second id; a data message's
type byte set to FMT's; field values set to NaN, inf or reversed times.

A ``single-FMT`` case is exactly one corruption of one FMT field of a type the
log has messages of; the summary reports which share of them made the whole
log unreadable (``read_log`` refused it), the number the reader promises to
keep at most 1 %.

Each case runs in a forked worker process (workers are reused from case to
case, a dead or killed one is replaced) with an address-space limit
(``resource.RLIMIT_AS``: the worker's size when the case starts plus
``MEM_BASE_MB`` plus ``MEM_PER_FILE`` times the file) and a timeout
(``TIME_BASE_S`` plus ``TIME_PER_MB_S`` per MB); a hang or memory outcome is
confirmed by running the case again in a fresh worker.  The worker reads the mutant with ``read_log``,
decodes every type with its units, gets every channel, runs the event
extraction and builds the ``inspect`` summary (as JSON).  Outcomes:

* ``ok`` -- returned (damage warnings allowed);
* ``documented error`` -- a :class:`~logtool.errors.LogtoolError`;
* ``other exception`` -- anything else (a bug);
* ``process death`` -- the worker died (signal, exit without a result);
* ``hang`` -- the timeout expired;
* ``memory`` -- ``MemoryError`` under the address-space limit.

Also counted (not outcome classes): cases that left a file open, warnings
from outside logtool (numpy's floating-point warnings) that reached the
caller, and documented errors whose message holds raw Python error text.

For each new failure class (outcome, exception type, where) the first case is
minimised (message runs, then bytes, removed while the failure stays the same)
and written to ``--work`` as ``repro-<n>.bin`` with a ``.json`` description.

The timeline operators (``--timeline-share``, default 0 so that the fixed-seed
run keeps its cases) look for what grows with the log: ``concat`` (two logs
spliced into one file, each with its own definitions, so that time and FMT
records start again mid-file) and ``reboots`` (time stamps stepped back to
near 0 at 2 to 500 places of one log), on windows up to the whole log.

``--mode json`` mutates the JSON files logtool writes (model, results,
sidecar, reproduce) and feeds them to ``evaluate`` and ``report`` through the
CLI entry: :mod:`fuzz_json` (``benchmarks/fuzz_json.py``) describes it; its
summary is ``WORK/summary-json.json``, a failure class's first case
``repro-json-<n>.case`` (a header line, then the file).

Usage::

    python benchmarks/fuzz.py --cases 2000 --seed 1
    python benchmarks/fuzz.py --seconds 600 --workers 2 --summary fuzz.json
    python benchmarks/fuzz.py --timeline-share 1 --case-seconds 10 --cases 10000
    python benchmarks/fuzz.py --mode json --cases 20000 --workers 2

Exit status 1 when any case was an other exception, a process death, a hang
or memory.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import resource
import select
import shutil
import signal
import struct
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_LOGS = ROOT / "sample_logs"
SHARED_LOGS = ROOT.parent / "shared" / "logs"

HEAD = b"\xa3\x95"
FMT_TYPE = 0x80
FMT_LEN = 89
FMT_STRUCT = struct.Struct("<BB4s16s64s")
DEFINITION_NAMES = {"FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG"}

#: per-case limits (the reader's contract, logtool/io/__init__.py)
MEM_BASE_MB = 256
MEM_PER_FILE = 16
TIME_BASE_S = 10.0
TIME_PER_MB_S = 10.0

CLASSES = ("ok", "documented error", "other exception", "process death", "hang", "memory")
BAD_CLASSES = ("other exception", "process death", "hang", "memory")
#: phrases of Python's own error messages, which a documented error must not show
RAW_PHRASES = ("index out of range", "invalid literal", "object has no attribute", "unsupported operand",
               "Traceback", "KeyError", "IndexError", "TypeError", "could not convert", "codec can't")


# ----------------------------------------------------------------------------- seeds
@dataclass
class Seed:
    name: str
    msgs: list  # bytes of each message, in file order
    types: list  # type id of each message
    fmt_of: dict  # type id -> index (in msgs) of its FMT message
    names: dict  # type id -> name


def parse_log(data: bytes, name: str) -> Seed:
    """Split a clean log into its messages (lengths from its FMT records)."""
    lengths = {FMT_TYPE: FMT_LEN}
    msgs, types, fmt_of, names = [], [], {}, {}
    pos = 0
    while pos + 3 <= len(data):
        if data[pos:pos + 2] != HEAD:
            nxt = data.find(HEAD, pos + 1)
            if nxt < 0:
                break
            pos = nxt
            continue
        t = data[pos + 2]
        n = lengths.get(t)
        if n is None or pos + n > len(data):
            pos += 1
            continue
        m = data[pos:pos + n]
        if t == FMT_TYPE:
            ft, fl, fname, _, _ = FMT_STRUCT.unpack(m[3:])
            lengths[ft] = fl
            if ft != FMT_TYPE:
                fmt_of.setdefault(ft, len(msgs))
                names[ft] = fname.rstrip(b"\0").decode("ascii", "replace")
        msgs.append(m)
        types.append(t)
        pos += n
    return Seed(name, msgs, types, fmt_of, names)


def load_seeds(extra_dirs=()) -> list[Seed]:
    paths = sorted(SAMPLE_LOGS.glob("*.bin"))
    for d in [SHARED_LOGS, *map(Path, extra_dirs)]:
        if d.is_dir():
            paths += sorted(d.glob("*.bin"))
    seeds = []
    for p in paths:
        s = parse_log(p.read_bytes(), str(p))
        if s.fmt_of:
            seeds.append(s)
    return seeds


# ----------------------------------------------------------------------------- mutation
def compact(seed: Seed, rng, window_bytes: int) -> tuple[list, list]:
    """The seed's definitions (FMT, FMTU, UNIT, MULT, PARM, MSG) plus a random window of data."""
    keep_names = {t for t, n in seed.names.items() if n in DEFINITION_NAMES or n in ("FMTU", "UNIT", "MULT")}
    keep_names.add(FMT_TYPE)
    n = len(seed.msgs)
    defs = [i for i in range(n) if seed.types[i] in keep_names]
    start = int(rng.integers(0, max(1, n)))
    window, size = [], 0
    i = start
    while i < n and size < window_bytes:
        if seed.types[i] not in keep_names:
            window.append(i)
            size += len(seed.msgs[i])
        i += 1
    idx = sorted(set(defs) | set(window))
    return [seed.msgs[i] for i in idx], [seed.types[i] for i in idx]


def _fmt_indices(types, msgs, with_messages=True):
    """Indices of FMT messages (of types that have messages in the case, when asked)."""
    present = set(types)
    out = []
    for i, t in enumerate(types):
        if t == FMT_TYPE and len(msgs[i]) == FMT_LEN and msgs[i][3] != FMT_TYPE:
            if not with_messages or msgs[i][3] in present:
                out.append(i)
    return out


def _set_fmt(m: bytes, **kw) -> bytes:
    ft, fl, name, fmt, cols = FMT_STRUCT.unpack(m[3:])
    ft = kw.get("type", ft)
    fl = kw.get("length", fl)
    name = kw.get("name", name)
    fmt = kw.get("format", fmt)
    cols = kw.get("columns", cols)
    return m[:3] + FMT_STRUCT.pack(ft & 0xFF, fl & 0xFF, name[:4], fmt[:16], cols[:64])


def _rand_bytes(rng, n):
    return rng.integers(0, 256, n, dtype=np.uint8).tobytes()


def _fmt_field_op(op, m, rng, seed_names):
    ft, fl, name, fmt, cols = FMT_STRUCT.unpack(m[3:])
    fmt_s = fmt.rstrip(b"\0")
    col_l = cols.rstrip(b"\0").split(b",")
    if op == "fmt_length":
        return _set_fmt(m, length=int(rng.choice([fl + 1, fl - 1, int(rng.integers(0, 256)), 0, 255])))
    if op == "fmt_type":
        return _set_fmt(m, type=int(rng.integers(0, 256)))
    if op == "fmt_name":
        k = int(rng.integers(0, 4))
        if k == 0:
            return _set_fmt(m, name=_rand_bytes(rng, 4))
        if k == 1:
            other = list(seed_names.values())
            return _set_fmt(m, name=other[int(rng.integers(0, len(other)))].encode("ascii", "replace")[:4])
        if k == 2:
            return _set_fmt(m, name=bytes([0xC3, 0xA9]) + name[:2])
        b = bytearray(name)
        b[int(rng.integers(0, 4))] ^= 1 << int(rng.integers(0, 8))
        return _set_fmt(m, name=bytes(b))
    if op == "fmt_format":
        b = bytearray(fmt_s or b"B")
        k = int(rng.integers(0, 4))
        j = int(rng.integers(0, len(b)))
        if k == 0:
            b[j] = int(rng.choice(list(b"xyzXYZ!?0789w")))  # unknown characters
        elif k == 1:
            b[j] = int(rng.choice(list(b"bBhHiIfdnNZcCeELqQaM")))  # another known character
        elif k == 2:
            b[j] = int(rng.integers(128, 256))  # not ASCII
        else:
            b = b[:j] + b[j + 1:] if rng.random() < 0.5 else b + b"Z"
        return _set_fmt(m, format=bytes(b))
    if op == "fmt_columns":
        k = int(rng.integers(0, 5))
        cl = list(col_l)
        if k == 0 and cl:
            cl.append(cl[int(rng.integers(0, len(cl)))])  # excess column repeating a name
        elif k == 1 and len(cl) > 1:
            cl[int(rng.integers(1, len(cl)))] = cl[0]  # duplicate name
        elif k == 2 and cl:
            cl.pop(int(rng.integers(0, len(cl))))
        elif k == 3:
            cl.append(b"Extra")
        else:
            return _set_fmt(m, columns=(b",".join(cl) + b"\xff\xfe")[:64])
        return _set_fmt(m, columns=b",".join(cl))
    raise AssertionError(op)


FMT_OPS = ("fmt_length", "fmt_type", "fmt_name", "fmt_format", "fmt_columns")
ALL_OPS = ("bitflip", "overwrite", "truncate", "insert", "duplicate", "remove", "splice",
           *FMT_OPS, "units", "redefine", "two_names", "type_to_fmt", "values")
WEIGHTS = np.array([3, 2, 2, 2, 2, 2, 2, 2, 1, 1, 2, 2, 3, 3, 2, 2, 3], dtype=float)
assert len(WEIGHTS) == len(ALL_OPS)


def _float_positions(fmt_s: bytes):
    """(offset in payload, struct char) of each float field of a format."""
    from pymavlink.DFReader import FORMAT_TO_STRUCT

    out, off = [], 0
    for c in fmt_s.decode("ascii", "replace"):
        if c not in FORMAT_TO_STRUCT:
            return []
        s = FORMAT_TO_STRUCT[c][0]
        if s in ("f", "d"):
            out.append((off, s))
        if c in "qQ":
            out.append((off, c))
        off += struct.calcsize("<" + s)
    return out


def mutate(seeds, rng, single_fmt: bool):
    """One mutant: (bytes, list of operators, single_fmt flag)."""
    seed = seeds[int(rng.integers(0, len(seeds)))]
    msgs, types = compact(seed, rng, int(rng.choice([4000, 16000, 48000])))
    msgs, types = list(msgs), list(types)
    ops = []
    if single_fmt:
        idx = _fmt_indices(types, msgs)
        if idx:
            op = str(rng.choice(FMT_OPS))
            i = idx[int(rng.integers(0, len(idx)))]
            msgs[i] = _fmt_field_op(op, msgs[i], rng, seed.names)
            return b"".join(msgs), [op], True
    n_ops = int(rng.choice([1, 1, 2, 3]))
    tail_ops = []
    for _ in range(n_ops):
        op = str(rng.choice(ALL_OPS, p=WEIGHTS / WEIGHTS.sum()))
        ops.append(op)
        n = len(msgs)
        if op in ("bitflip", "overwrite", "truncate"):
            tail_ops.append(op)  # byte-level: applied to the joined bytes
        elif op == "insert":
            at = int(rng.integers(0, n + 1))
            msgs.insert(at, _rand_bytes(rng, int(rng.integers(1, 300))))
            types.insert(at, -1)
        elif op == "duplicate" and n:
            a = int(rng.integers(0, n))
            b = min(n, a + int(rng.integers(1, 20)))
            at = int(rng.integers(0, n + 1))
            msgs[at:at] = msgs[a:b]
            types[at:at] = types[a:b]
        elif op == "remove" and n:
            a = int(rng.integers(0, n))
            b = min(n, a + int(rng.integers(1, 20)))
            del msgs[a:b], types[a:b]
        elif op == "splice":
            other = seeds[int(rng.integers(0, len(seeds)))]
            om, ot = compact(other, rng, 16000)
            a = int(rng.integers(0, n + 1))
            b = int(rng.integers(0, len(om) + 1))
            msgs, types = msgs[:a] + list(om[b:]), types[:a] + list(ot[b:])
        elif op in FMT_OPS:
            idx = _fmt_indices(types, msgs, with_messages=False)
            if idx:
                i = idx[int(rng.integers(0, len(idx)))]
                msgs[i] = _fmt_field_op(op, msgs[i], rng, seed.names)
        elif op == "units":
            want = [t for t, nm in seed.names.items() if nm in ("FMTU", "UNIT", "MULT")]
            idx = [i for i, t in enumerate(types) if t in want]
            if idx:
                i = idx[int(rng.integers(0, len(idx)))]
                b = bytearray(msgs[i])
                k = int(rng.integers(0, 3))
                if k == 0 and len(b) > 12:  # the id / FmtType byte (after TimeUS)
                    b[11] = int(rng.integers(0, 256))
                elif k == 1 and len(b) > 12:  # unit/mult ids, labels, multipliers: garbage or '#'
                    j = int(rng.integers(12, len(b)))
                    b[j] = int(rng.choice([ord("#"), 0xFF, ord("?"), 0, int(rng.integers(0, 256))]))
                elif len(b) >= 20:
                    b[-8:] = struct.pack("<d", float(rng.choice([math.nan, math.inf, -math.inf, 0.0, 1e300])))
                msgs[i] = bytes(b)
        elif op == "redefine":
            idx = _fmt_indices(types, msgs, with_messages=False)
            if idx:
                i = idx[int(rng.integers(0, len(idx)))]
                new = _fmt_field_op(str(rng.choice(["fmt_format", "fmt_length", "fmt_columns"])),
                                    msgs[i], rng, seed.names)
                if rng.random() < 0.1:  # FMT's own definition, redefined with fewer columns
                    new = msgs[0][:3] + FMT_STRUCT.pack(FMT_TYPE, FMT_LEN, b"FMT", b"BBnN", b"Type,Length,Name,Format")
                at = int(rng.integers(i + 1, n + 1))
                msgs.insert(at, new)
                types.insert(at, FMT_TYPE)
        elif op == "two_names":
            idx = _fmt_indices(types, msgs, with_messages=True)
            if idx:
                i = idx[int(rng.integers(0, len(idx)))]
                used = {m[3] for m, t in zip(msgs, types) if t == FMT_TYPE}
                free = [t for t in range(1, 255) if t not in used]
                if free:
                    new = _set_fmt(msgs[i], type=int(rng.choice(free)))
                    at = int(rng.integers(0, n + 1))
                    msgs.insert(at, new)
                    types.insert(at, FMT_TYPE)
        elif op == "type_to_fmt":
            idx = [i for i, t in enumerate(types) if t not in (FMT_TYPE, -1)]
            if idx:
                i = idx[int(rng.integers(0, len(idx)))]
                msgs[i] = msgs[i][:2] + bytes([FMT_TYPE]) + msgs[i][3:]
        elif op == "values":
            fmts = {}
            for m, t in zip(msgs, types):
                if t == FMT_TYPE and len(m) == FMT_LEN:
                    ft, _, _, f, _ = FMT_STRUCT.unpack(m[3:])
                    fmts[ft] = f.rstrip(b"\0")
            idx = [i for i, t in enumerate(types) if t in fmts and t != FMT_TYPE and _float_positions(fmts[t])]
            for _ in range(int(rng.integers(1, 30))):
                if not idx:
                    break
                i = idx[int(rng.integers(0, len(idx)))]
                pos = _float_positions(fmts[types[i]])
                off, kind = pos[int(rng.integers(0, len(pos)))]
                b = bytearray(msgs[i])
                if off + 3 + struct.calcsize("<" + kind) > len(b):
                    continue
                if kind in "fd":
                    v = float(rng.choice([math.nan, math.inf, -math.inf, 3e38, -0.0]))
                    struct.pack_into("<" + kind, b, 3 + off, v)
                else:  # a time stamp: reversed, huge or zero
                    v = int(rng.choice([0, 2**63 - 1, int(rng.integers(0, 10**6))]))
                    struct.pack_into("<" + kind, b, 3 + off, v if kind == "Q" else min(v, 2**63 - 1))
                msgs[i] = bytes(b)
    data = bytearray(b"".join(msgs))
    for op in tail_ops:
        if not data:
            break
        if op == "bitflip":
            for _ in range(int(rng.integers(1, 9))):
                j = int(rng.integers(0, len(data)))
                data[j] ^= 1 << int(rng.integers(0, 8))
        elif op == "overwrite":
            j = int(rng.integers(0, len(data)))
            k = int(rng.integers(1, 17))
            data[j:j + k] = _rand_bytes(rng, k)
        elif op == "truncate":
            data = data[:int(rng.integers(0, len(data)))]
    return bytes(data), ops, False


# ----------------------------------------------------------------------------- timeline operators
TIMELINE_OPS = ("concat", "reboots")
#: the timeline operators' windows are larger: the hangs they look for grow with the log
TIMELINE_WINDOWS = (48000, 400000, 2000000, 10 ** 9)  # the last: the whole log


def _time_types(msgs, types) -> set:
    """Types whose first field is ``TimeUS`` (a ``Q``), from the case's FMT messages."""
    out = set()
    for m, t in zip(msgs, types):
        if t == FMT_TYPE and len(m) == FMT_LEN:
            ft, _, _, f, cols = FMT_STRUCT.unpack(m[3:])
            if f[:1] == b"Q" and cols.split(b",")[0].rstrip(b"\0") == b"TimeUS":
                out.add(ft)
    return out


def reboots(msgs, types, rng) -> list:
    """Time stamps stepped back (a reboot) at many places: after each cut, TimeUS restarts near 0."""
    timed = _time_types(msgs, types)
    idx = [i for i, t in enumerate(types) if t in timed and len(msgs[i]) >= 11]
    if len(idx) < 2:
        return msgs
    cuts = set(int(c) for c in rng.integers(1, len(idx), int(rng.choice([2, 5, 20, 100, 500]))))
    out, offset = list(msgs), 0
    for n, i in enumerate(idx):
        t = struct.unpack_from("<Q", out[i], 3)[0]
        if n in cuts:
            offset = t - int(rng.integers(0, 2_000_000))  # the new boot's clock starts within 2 s
        b = bytearray(out[i])
        struct.pack_into("<Q", b, 3, max(0, t - offset))
        out[i] = bytes(b)
    return out


def mutate_timeline(seeds, rng):
    """A timeline mutant: two logs spliced into one file (each with its definitions), time stepped back."""
    a = seeds[int(rng.integers(0, len(seeds)))]
    msgs, types = compact(a, rng, int(rng.choice(TIMELINE_WINDOWS)))
    msgs, types = list(msgs), list(types)
    ops = [str(o) for o in rng.choice(TIMELINE_OPS, size=int(rng.integers(1, 3)), replace=False)]
    if "concat" in ops:
        b = seeds[int(rng.integers(0, len(seeds)))]
        bm, bt = compact(b, rng, int(rng.choice(TIMELINE_WINDOWS)))
        msgs, types = msgs + list(bm), types + list(bt)
    if "reboots" in ops:
        msgs = reboots(msgs, types, rng)
    return b"".join(msgs), ops, False


# ----------------------------------------------------------------------------- one case
STAGE = ["start"]  # where the running case is (read_log, or after it)

def exercise(path: str) -> dict:
    """What the reader promises for any bytes: read, decode, units, channels, events, summary."""
    from logtool import channels
    from logtool import events
    from logtool.summary import summarize
    from logtool.errors import ChannelError
    from logtool.io import read_log

    STAGE[0] = "read_log"
    info: dict = {}
    log = read_log(path)
    STAGE[0] = "after read_log"
    try:
        info["types"] = len(log.types)
        for name in log.types:
            STAGE[0] = f"log[{name!r}]"
            df = log[name]
            if len(df) != log.counts[name]:
                raise AssertionError(f"{name}: counts says {log.counts[name]}, table has {len(df)} rows")
            STAGE[0] = f"units({name!r})"
            log.units(name)
        for name, src in channels.available(log).items():
            STAGE[0] = f"channel {name}"
            try:
                channels.get(log, name)
            except ChannelError:
                if src is not None:
                    raise
        STAGE[0] = "events"
        events.mode_changes(log)
        events.armed_intervals(log)
        events.airborne_intervals(log)
        try:
            events.load_releases(log)
        except ChannelError:
            pass
        STAGE[0] = "summary"
        json.dumps(summarize(log), allow_nan=False)
    finally:
        log.close()
    info["stage"] = "done"
    return info


def _fd_count() -> int:
    try:
        return len(os.listdir("/proc/self/fd"))
    except OSError:
        return -1


def run_case(data: bytes, workdir: str) -> dict:
    """One case inside a worker: its address-space limit, the run, the outcome as a dict."""
    from logtool.errors import LogtoolError, LogtoolWarning

    size = len(data)
    limit = _vm_bytes() + (MEM_BASE_MB << 20) + MEM_PER_FILE * size
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    fd, path = tempfile.mkstemp(suffix=".bin", dir=workdir)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        fds = _fd_count()
        out = {"cls": "ok"}
        STAGE[0] = "start"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                out.update(exercise(path))
            except LogtoolError as exc:
                out = {"cls": "documented error", "exc": type(exc).__name__, "msg": str(exc)[:300],
                       "stage": STAGE[0]}
                if any(p in str(exc) for p in RAW_PHRASES):
                    out["raw_message"] = True
            except MemoryError:
                out = {"cls": "memory", "exc": "MemoryError"}
            except BaseException as exc:  # noqa: BLE001 - that is what is being counted
                tb = traceback.extract_tb(exc.__traceback__)
                where = next((f"{Path(fr.filename).name}:{fr.name}" for fr in reversed(tb)
                              if "logtool" in fr.filename), f"{Path(tb[-1].filename).name}:{tb[-1].name}"
                             if tb else "?")
                out = {"cls": "other exception", "exc": type(exc).__name__, "where": where,
                       "msg": str(exc)[:300], "stage": STAGE[0]}
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        import gc

        gc.collect()  # a Log no one holds closes its file when collected
        out["leaked_fds"] = max(0, _fd_count() - fds)
        foreign = [f"{w.category.__name__}: {w.message} ({Path(w.filename).name}:{w.lineno})" for w in caught
                   if not issubclass(w.category, LogtoolWarning)]
        out["foreign_warnings"] = foreign[:3]
        return out
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        with __import__("contextlib").suppress(OSError):
            os.unlink(path)



def _worker(rfd: int, wfd: int, workdir: str, runner=None) -> None:
    """A forked worker: read cases (8-byte length, bytes) from ``rfd``, write one JSON line each.

    ``runner(data, workdir) -> outcome`` runs a case (default :func:`run_case`, the log mode).
    """
    runner = runner or run_case
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver stops the workers
    code = 0
    try:
        while True:
            head = _read_exact(rfd, 8)
            if head is None:
                break
            data = _read_exact(rfd, struct.unpack("<Q", head)[0]) or b""
            try:
                out = runner(data, workdir)
            except MemoryError:
                out = {"cls": "memory", "exc": "MemoryError"}
            os.write(wfd, (json.dumps(out) + "\n").encode())
    except BaseException:  # noqa: BLE001 - a worker that cannot go on is a process death
        code = 4
    os._exit(code)


def _read_exact(fd: int, n: int) -> bytes | None:
    parts, got = [], 0
    while got < n:
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            return None
        parts.append(chunk)
        got += len(chunk)
    return b"".join(parts)


def _vm_bytes() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 2 << 30


class Pool:
    """Cases in forked worker processes, one case per worker at a time.

    A worker runs case after case (forking per case would cost more than the
    case); a worker that dies is a ``process death`` for its case, one that
    overruns its case's timeout is killed (``hang``); either way a fresh
    worker takes its place.
    """

    def __init__(self, workers: int, workdir: str, fresh: bool = False, runner=None, timeout_s=None):
        self.runner = runner  # None: the log mode's run_case
        self.timeout_s = timeout_s  # None: the log mode's limit by the case's size
        self.workers = workers
        self.workdir = workdir
        self.fresh = fresh  # one worker per case (minimising: no state carried over)
        self.idle = []  # [pid, to_fd, from_fd]
        self.running = {}  # pid -> [to_fd, from_fd, deadline, key, buffer]

    def _spawn(self):
        c_r, p_w = os.pipe()
        p_r, c_w = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(p_w)
            os.close(p_r)
            _worker(c_r, c_w, self.workdir, self.runner)
        os.close(c_r)
        os.close(c_w)
        return [pid, p_w, p_r]

    def start(self, key, data: bytes):
        w = self.idle.pop() if self.idle else self._spawn()
        pid, to_fd, from_fd = w
        timeout = self.timeout_s or TIME_BASE_S + TIME_PER_MB_S * len(data) / 1e6
        try:
            _write_all(to_fd, struct.pack("<Q", len(data)) + data)
        except OSError:
            pass  # a dead worker: its EOF is seen by reap
        self.running[pid] = [to_fd, from_fd, time.monotonic() + timeout, key, b""]

    def _retire(self, pid, v, kill: bool):
        to_fd, from_fd = v[0], v[1]
        if kill:
            with __import__("contextlib").suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        os.close(to_fd)
        _, status = os.waitpid(pid, 0)
        os.close(from_fd)
        return status

    def reap(self):
        """Finished cases as (key, outcome dict); waits for at least one."""
        done = []
        while self.running and not done:
            now = time.monotonic()
            fds = {v[1]: pid for pid, v in self.running.items()}
            wait = max(0.0, min(v[2] for v in self.running.values()) - now)
            ready, _, _ = select.select(list(fds), [], [], wait)
            for pid, v in list(self.running.items()):
                if v[1] in ready:
                    chunk = os.read(v[1], 65536)
                    if chunk:
                        v[4] += chunk
                        if v[4].endswith(b"\n"):
                            del self.running[pid]
                            done.append((v[3], _outcome(v[4], None)))
                            if self.fresh:
                                self._retire(pid, v, kill=False)
                            else:
                                self.idle.append([pid, v[0], v[1]])
                        continue
                    del self.running[pid]
                    status = self._retire(pid, v, kill=False)
                    done.append((v[3], _outcome(v[4], status)))
                elif time.monotonic() > v[2]:
                    del self.running[pid]
                    self._retire(pid, v, kill=True)
                    done.append((v[3], {"cls": "hang"}))
        return done

    def close(self):
        # a worker forked later holds copies of the earlier workers' pipe ends, so an idle
        # worker sees EOF only once every input pipe is closed: close them all, then wait
        for pid in list(self.running):
            with __import__("contextlib").suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        workers = [(pid, to_fd, from_fd) for pid, to_fd, from_fd in self.idle]
        workers += [(pid, v[0], v[1]) for pid, v in self.running.items()]
        for _, to_fd, _ in workers:
            os.close(to_fd)
        for pid, _, from_fd in workers:
            os.waitpid(pid, 0)
            os.close(from_fd)
        self.idle, self.running = [], {}


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _outcome(buf: bytes, status) -> dict:
    line = buf.decode(errors="replace").strip().splitlines()
    if line:
        try:
            return json.loads(line[-1])
        except json.JSONDecodeError:
            pass
    if status is None:
        return {"cls": "process death", "exc": "garbled result"}
    if os.WIFSIGNALED(status):
        return {"cls": "process death", "exc": f"signal {os.WTERMSIG(status)}"}
    return {"cls": "process death", "exc": f"exit {os.WEXITSTATUS(status) if os.WIFEXITED(status) else status}"}


def signature(out: dict) -> tuple:
    return (out["cls"], out.get("exc", ""), out.get("where", ""))


def run_one(pool_dir: str, data: bytes, runner=None, timeout_s=None) -> dict:
    """One case in a fresh worker."""
    pool = Pool(1, pool_dir, fresh=True, runner=runner, timeout_s=timeout_s)
    pool.start(0, data)
    try:
        while True:
            got = pool.reap()
            if got:
                return got[0][1]
    finally:
        pool.close()


def minimise(data: bytes, sig: tuple, workdir: str, budget_s: float = 60.0) -> bytes:
    """Remove message runs, then byte runs, while the outcome keeps signature ``sig``."""
    t_end = time.monotonic() + budget_s

    def same(candidate: bytes) -> bool:
        return time.monotonic() < t_end and signature(run_one(workdir, candidate)) == sig

    chunk = max(1, len(data) // 2)
    while chunk >= 1 and time.monotonic() < t_end:
        i, changed = 0, False
        while i < len(data) and time.monotonic() < t_end:
            cand = data[:i] + data[i + chunk:]
            if cand and same(cand):
                data, changed = cand, True
            else:
                i += chunk
        if not changed:
            chunk //= 2
    return data


# ----------------------------------------------------------------------------- driver
def _warm_up(seeds) -> None:
    """Run one clean case in this process, so that every lazy import is done before the forks."""
    import gc

    with tempfile.TemporaryDirectory() as d, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = Path(d) / "warm.bin"
        p.write_bytes(b"".join(seeds[0].msgs[:4000]))
        with __import__("contextlib").suppress(Exception):
            exercise(str(p))
    gc.collect()
    gc.freeze()  # the forked workers need not scan (and so copy) the parent's objects


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=2000, help="number of cases (default 2000)")
    ap.add_argument("--seconds", type=float, default=None, help="stop after this many seconds")
    ap.add_argument("--seed", type=int, default=1, help="random seed: the same seed gives the same cases")
    ap.add_argument("--workers", type=int, default=1, help="cases run at the same time")
    ap.add_argument("--single-fmt-share", type=float, default=0.2,
                    help="share of cases that are one corruption of one FMT field (default 0.2)")
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "_work" / "fuzz",
                    help="folder for the summary and reproducers (never inside sample_logs/)")
    ap.add_argument("--summary", type=Path, default=None, help="summary JSON (default WORK/summary.json)")
    ap.add_argument("--no-minimise", action="store_true", help="do not minimise reproducers")
    ap.add_argument("--minimise-seconds", type=float, default=60.0, help="time per reproducer")
    ap.add_argument("--shared", action=argparse.BooleanOptionalAction, default=True,
                    help="also mutate ../shared/logs/*.bin when present (default yes)")
    ap.add_argument("--mode", choices=("log", "json"), default="log",
                    help="log: mutants of DataFlash logs read by inspect's path (default); json: mutants of the "
                         "files logtool writes fed to evaluate and report (benchmarks/fuzz_json.py)")
    ap.add_argument("--timeline-share", type=float, default=0.0,
                    help="log mode: share of cases that are two logs spliced into one file or time stepped back "
                         "at many places (default 0: the fixed-seed run's cases stay as they were)")
    ap.add_argument("--case-seconds", type=float, default=None,
                    help="time limit of one case (default: log mode 10 s + 10 s per MB, json mode 60 s)")
    args = ap.parse_args(argv)
    if args.mode == "json":
        return main_json(args)

    global SHARED_LOGS
    if not args.shared:
        SHARED_LOGS = Path("/nonexistent")
    # the library and its dependencies are imported once, before the workers fork
    import logtool.cli.inspect  # noqa: F401
    import logtool.io  # noqa: F401
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    seeds = load_seeds()
    args.work.mkdir(parents=True, exist_ok=True)
    _warm_up(seeds)
    summary_path = args.summary or args.work / "summary.json"
    tmpdir = tempfile.mkdtemp(prefix="fuzz.", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
    counts = {c: 0 for c in CLASSES}
    ops_bad: dict = {}
    single = {"cases": 0, "unreadable": 0}
    extras = {"leaked_fds": 0, "foreign_warnings": 0, "raw_messages": 0}
    examples = {"foreign_warnings": [], "raw_messages": []}
    classes: dict = {}  # signature -> first case
    pending = {}  # case -> (data, ops, single)
    t0 = time.monotonic()
    pool = Pool(max(1, args.workers), tmpdir, timeout_s=args.case_seconds)
    done = 0
    next_case = 0
    interrupted = False

    def record(case, out):
        nonlocal done
        data, ops, is_single = pending.pop(case)
        done += 1
        cls = out["cls"]
        counts[cls] += 1
        if is_single:
            single["cases"] += 1
            if cls != "ok" and out.get("stage", "read_log") == "read_log":
                single["unreadable"] += 1  # the whole log refused, not one type or channel
        extras["leaked_fds"] += 1 if out.get("leaked_fds") else 0
        if out.get("foreign_warnings"):
            extras["foreign_warnings"] += 1
            if len(examples["foreign_warnings"]) < 10:
                examples["foreign_warnings"].append(f"case {case}: {out['foreign_warnings'][0]}")
        if out.get("raw_message"):
            extras["raw_messages"] += 1
            if len(examples["raw_messages"]) < 10:
                examples["raw_messages"].append(f"case {case}: {out.get('msg')}")
        if cls in BAD_CLASSES:
            for op in ops:
                ops_bad[op] = ops_bad.get(op, 0) + 1
            sig = signature(out)
            if sig not in classes:
                classes[sig] = {"case": case, "ops": ops, "outcome": out, "data": data, "count": 0}
            classes[sig]["count"] += 1

    try:
        while True:
            out_of_time = args.seconds is not None and time.monotonic() - t0 > args.seconds
            while (len(pool.running) < pool.workers and next_case < args.cases and not out_of_time):
                rng = np.random.default_rng([args.seed, next_case])
                is_single = rng.random() < args.single_fmt_share
                if args.timeline_share > 0 and not is_single and rng.random() < args.timeline_share:
                    data, ops, is_single = mutate_timeline(seeds, rng)
                else:
                    data, ops, is_single = mutate(seeds, rng, is_single)
                pending[next_case] = (data, ops, is_single)
                pool.start(next_case, data)
                next_case += 1
            if not pool.running:
                break
            for case, out in pool.reap():
                if out["cls"] in ("hang", "memory"):
                    # confirmed in a fresh worker: not the state a long-lived one carried over,
                    # nor a moment of a busy machine
                    out = run_one(tmpdir, pending[case][0], timeout_s=args.case_seconds)
                record(case, out)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        pool.close()
    elapsed = time.monotonic() - t0

    repros = []
    for k, (sig, c) in enumerate(sorted(classes.items(), key=lambda kv: -kv[1]["count"])):
        data = c["data"]
        if not args.no_minimise and not interrupted:
            data = minimise(data, sig, tmpdir, args.minimise_seconds)
        p = args.work / f"repro-{k}.bin"
        p.write_bytes(data)
        desc = {"class": sig[0], "exception": sig[1], "where": sig[2], "cases": c["count"],
                "first_case": c["case"], "operators": c["ops"], "outcome": c["outcome"],
                "bytes": len(data), "seed": args.seed}
        (args.work / f"repro-{k}.json").write_text(json.dumps(desc, indent=1) + "\n")
        repros.append({"file": str(p), **{k2: desc[k2] for k2 in ("class", "exception", "where", "cases")}})
    with __import__("contextlib").suppress(OSError):
        os.rmdir(tmpdir)
    share = single["unreadable"] / single["cases"] if single["cases"] else None
    summary = {
        "cases": done, "seed": args.seed, "workers": pool.workers, "seconds": round(elapsed, 1),
        "cases_per_s": round(done / elapsed, 1) if elapsed > 0 else None,
        "seeds": [s.name for s in seeds],
        "classes": counts,
        "single_fmt": {**single, "unreadable_share": None if share is None else round(share, 4)},
        "leaked_file_cases": extras["leaked_fds"],
        "foreign_warning_cases": extras["foreign_warnings"],
        "raw_message_cases": extras["raw_messages"],
        "examples": examples,
        "failure_classes": repros,
        "operators_in_failures": ops_bad,
        "interrupted": interrupted,
        "limits": {"memory": f"{MEM_BASE_MB} MB + {MEM_PER_FILE} x file size over the worker's size",
                   "time": f"{TIME_BASE_S:g} s + {TIME_PER_MB_S:g} s per MB"},
    }
    summary_path.write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps({k: summary[k] for k in ("cases", "cases_per_s", "classes", "single_fmt",
                                               "leaked_file_cases", "foreign_warning_cases",
                                               "raw_message_cases")}, indent=1))
    for r in repros:
        print(f"{r['class']}: {r['exception']} at {r['where']} ({r['cases']} cases) -> {r['file']}")
    print(f"summary: {summary_path}")
    bad = sum(counts[c] for c in BAD_CLASSES)
    return 1 if bad or interrupted else 0


# ----------------------------------------------------------------------------- the JSON mode
#: the JSON mode's memory allowance over the worker's size (a report draws; a 10^7-number array parses)
JSON_MEM_MB = 2048


def _json_runner(seeds_dir: Path):
    """The JSON mode's case runner for the workers: :func:`fuzz_json.run_case` under a memory limit."""
    import fuzz_json

    def runner(data: bytes, workdir: str) -> dict:
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = _vm_bytes() + (JSON_MEM_MB << 20) + MEM_PER_FILE * len(data)
        resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return fuzz_json.run_case(data, workdir, seeds_dir)
        except MemoryError:
            return {"cls": "memory", "exc": "MemoryError"}
        finally:
            resource.setrlimit(resource.RLIMIT_AS, (soft, hard))

    return runner


def _json_record(summary: dict, classes: dict, case: int, ops: list, out: dict, data: bytes) -> None:
    cls = out["cls"]
    summary["classes"][cls] += 1
    kind = ops[0]
    per = summary["by_input"].setdefault(kind, {c: 0 for c in CLASSES})
    per[cls] += 1
    if cls in BAD_CLASSES:
        sig = signature(out)
        if sig not in classes:
            classes[sig] = {"case": case, "ops": ops, "outcome": out, "data": data, "count": 0}
        classes[sig]["count"] += 1


def main_json(args) -> int:
    """``--mode json``: the driver of :mod:`fuzz_json` (its docstring), on the same worker pool."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import fuzz_json

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    args.work.mkdir(parents=True, exist_ok=True)
    seeds = fuzz_json.make_seeds(args.work)
    seed_bytes = {k: p.read_bytes() for k, p in seeds.items()}
    tmpdir = tempfile.mkdtemp(prefix="fuzz-json.", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
    fuzz_json.warm_up(seeds, tmpdir)
    runner, timeout = _json_runner(seeds["sidecar"].parent), args.case_seconds or 60.0
    summary = {"mode": "json", "seed": args.seed, "classes": {c: 0 for c in CLASSES}, "by_input": {}, "repeats": 0}
    classes: dict = {}
    pending: dict = {}
    seen: dict = {}  # sha256 of a case -> its outcome
    pool = Pool(max(1, args.workers), tmpdir, runner=runner, timeout_s=timeout)
    t0, next_case, done, interrupted = time.monotonic(), 0, 0, False
    try:
        while True:
            out_of_time = args.seconds is not None and time.monotonic() - t0 > args.seconds
            while len(pool.running) < pool.workers and next_case < args.cases and not out_of_time:
                data, ops = fuzz_json.make_case(seed_bytes, np.random.default_rng([args.seed, next_case]))
                digest = hashlib.sha256(data).digest()
                if digest in seen:  # a byte-identical mutant (an "empty", a repeated schema_version): its outcome
                    _json_record(summary, classes, next_case, ops, seen[digest], data)
                    summary["repeats"] += 1
                    done += 1
                else:
                    pending[next_case] = (data, ops, digest)
                    pool.start(next_case, data)
                next_case += 1
            if not pool.running:
                break
            for case, out in pool.reap():
                if out["cls"] in ("hang", "memory"):  # confirmed in a fresh worker
                    out = run_one(tmpdir, pending[case][0], runner=runner, timeout_s=timeout)
                data, ops, digest = pending.pop(case)
                seen[digest] = out
                _json_record(summary, classes, case, ops, out, data)
                done += 1
    except KeyboardInterrupt:
        interrupted = True
    finally:
        pool.close()
        shutil.rmtree(tmpdir, ignore_errors=True)
    return _json_summary(args, summary, classes, done, time.monotonic() - t0, interrupted)


def _json_summary(args, summary, classes, done, elapsed, interrupted) -> int:
    """Write the JSON mode's summary and one description (and the file, when small) per failure class."""
    repros = []
    for k, (sig, c) in enumerate(sorted(classes.items(), key=lambda kv: -kv[1]["count"])):
        desc = {"class": sig[0], "exception": sig[1], "where": sig[2], "cases": c["count"], "first_case": c["case"],
                "operators": c["ops"], "outcome": c["outcome"], "seed": args.seed, "bytes": len(c["data"])}
        if len(c["data"]) <= 1 << 20:
            (args.work / f"repro-json-{k}.case").write_bytes(c["data"])  # header line, then the file
        (args.work / f"repro-json-{k}.json").write_text(json.dumps(desc, indent=1) + "\n")
        repros.append({k2: desc[k2] for k2 in ("class", "exception", "where", "cases", "operators")})
    summary.update({"cases": done, "seconds": round(elapsed, 1), "workers": max(1, args.workers),
                    "cases_per_s": round(done / elapsed, 2) if elapsed > 0 else None,
                    "failure_classes": repros, "interrupted": interrupted})
    path = args.summary or args.work / "summary-json.json"
    path.write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps({k: summary[k] for k in ("cases", "cases_per_s", "repeats", "classes", "by_input")}, indent=1))
    for r in repros:
        print(f"{r['class']}: {r['exception']} at {r['where']} ({r['cases']} cases; first: {r['operators']})")
    print(f"summary: {path}")
    bad = sum(summary["classes"][c] for c in BAD_CLASSES)
    return 1 if bad or interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
