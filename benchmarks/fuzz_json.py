"""The JSON mode of ``benchmarks/fuzz.py``: mutants of the files logtool writes, fed to its commands.

Seed files are made once per run (in ``--work``, by logtool itself, from the
project's own sample flight): a model file (``identify``), a results file
(``evaluate`` of the model and the flight), the flight's sidecar
(``<log>.truth.json``, written by the simulator) and a ``reproduce.json``
(``reproduce --no-timing``).  A case is one seed file with one to three
structure-aware mutations at random places of its JSON tree:

``wrong_type`` (a value replaced by another type), ``missing`` (a key or an
element removed), ``nonfinite`` (NaN, Infinity, -Infinity), ``huge``
(1e308, -1e308, 2**63, a 5,000-digit integer, -1), ``deep`` (a value nested
1,000 to 100,000 levels), ``long_array`` (10^4 to 10^7 numbers),
``long_string``, ``schema_version`` (true, 1.0, 2.0, "1", 99), and on the
whole file ``truncate``, ``empty`` and ``not_utf8``.

Each case runs one command through the CLI entry, in-process with typer's
``CliRunner`` (``LOGTOOL_DEBUG=1``, so that an internal error arrives as its
exception): a model file goes to ``evaluate`` (PID replay) or ``report``, a
results or reproduce file to ``report``, a sidecar (beside a copy of the
flight) to ``evaluate``.  Outcomes are those of the log mode: ``ok`` (exit 0),
``documented error`` (a :class:`~logtool.errors.LogtoolError` or an
``OSError``: one line, exit 1), ``other exception`` (what the CLI turns into
exit 70), ``process death``, ``hang`` (the case's time limit), ``memory``.

Speed (20,000 cases in about 20 minutes on 2 workers, nothing tested less): the seeds
are small (their long lists thinned to :data:`THIN_TO` elements, same-length lists
alike, so a section's arrays still match; every ``evaluate`` replays PID alone on the
short windows of :data:`SHORT_REPLAY`); cases run in-process in forked workers that
start warm; a report's figure whose inputs equal an earlier one's is not drawn again
(:func:`memo_figures`: drawing is deterministic); and the driver does not re-run a
mutant byte-identical to an earlier case (it counts the earlier outcome, ``repeats``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_LOG = ROOT / "sample_logs" / "pid_300g_s1.bin"
KINDS = ("model", "results", "sidecar", "reproduce")
#: the commands each kind of file is fed to (one is drawn per case)
COMMANDS = {"model": ("evaluate", "report"), "results": ("report",), "sidecar": ("evaluate",),
            "reproduce": ("report",)}
TREE_OPS = ("wrong_type", "missing", "nonfinite", "huge", "deep", "long_array", "long_string", "schema_version")
FILE_OPS = ("truncate", "empty", "not_utf8")
WEIGHTS = np.array([5, 4, 4, 4, 1, 1, 1, 1, 1, 0.5, 0.5])
assert len(WEIGHTS) == len(TREE_OPS) + len(FILE_OPS)


# ----------------------------------------------------------------------------- seeds
def _cli(*args: str) -> None:
    from typer.testing import CliRunner

    from logtool.cli import app

    r = CliRunner().invoke(app, list(args))
    if r.exit_code != 0:
        raise SystemExit(f"fuzz json: making a seed file failed: logtool {' '.join(args)}: {r.stderr}")


#: the replay of every evaluate: short windows and traces, so that a valid mutant costs a fraction of a second
SHORT_REPLAY = {"replay": {"pre_s": 2.0, "post_s": 6.0, "hold_s": 2.0, "trace_points": 60}}
#: a seed's number lists are thinned to this many elements (same-length lists stay the same length)
THIN_TO = 48


def _thin(doc, n: int = THIN_TO):
    """``doc`` with every list longer than ``n`` cut to ``n`` evenly spaced elements.

    Lists of the same length keep the same indices, so a section's arrays still match
    (one ``y`` per ``t_s``); the structure, keys and types are those logtool wrote.
    """
    if isinstance(doc, dict):
        return {k: _thin(v, n) for k, v in doc.items()}
    if isinstance(doc, list):
        if len(doc) > n:
            doc = [doc[i] for i in np.linspace(0, len(doc) - 1, n).round().astype(int)]
        return [_thin(v, n) for v in doc]
    return doc


def _thin_file(path: Path) -> None:
    path.write_text(json.dumps(_thin(json.loads(path.read_text())), indent=1) + "\n")


def make_seeds(work: Path) -> dict[str, Path]:
    """The four seed files, made by logtool in ``work/seeds-small`` (reused when already there).

    Small on purpose (fast cases, the same fields): the model file's and the
    reproduce file's long arrays thinned (:func:`_thin`), the replays short
    (:data:`SHORT_REPLAY`, also given to every ``evaluate`` case).
    """
    d = work / "seeds-small"
    d.mkdir(parents=True, exist_ok=True)
    log = d / "flight.bin"
    if not log.exists():
        shutil.copy(SAMPLE_LOG, log)
        shutil.copy(SAMPLE_LOG.with_suffix(".truth.json"), d / "flight.truth.json")
    config = d / "short-replay.json"
    config.write_text(json.dumps(SHORT_REPLAY) + "\n")
    seeds = {"model": d / "flight.model.json", "results": d / "ev" / "results.json",
             "sidecar": d / "flight.truth.json", "reproduce": d / "rep" / "reproduce.json"}
    if not seeds["model"].exists():
        _cli("identify", str(log), "--out", str(seeds["model"]))
        _thin_file(seeds["model"])
    if not seeds["results"].exists():
        _cli("evaluate", str(seeds["model"]), str(log), "--controllers", "pid", "--no-timing", "--config", str(config),
             "--out", str(d / "ev"))
    if not seeds["reproduce"].exists():
        _cli("reproduce", "--no-timing", "--out", str(d / "rep"))
        _thin_file(seeds["reproduce"])
    return seeds


# ----------------------------------------------------------------------------- mutation
def _paths(doc, prefix=(), out=None, limit=20000):
    """Every path (tuple of keys and indices) in ``doc``'s tree, up to ``limit`` of them."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(doc, dict):
        if "__deep__" in doc or "__long__" in doc:
            return out  # an earlier operator's placeholder (expanded by _render): one value, not a tree
        for k, v in doc.items():
            out.append(prefix + (k,))
            _paths(v, prefix + (k,), out, limit)
    elif isinstance(doc, list):
        # long arrays: a few elements stand for all
        idx = range(len(doc)) if len(doc) <= 8 else (0, 1, len(doc) // 2, len(doc) - 1)
        for i in idx:
            out.append(prefix + (i,))
            _paths(doc[i], prefix + (i,), out, limit)
    return out


class _Big:
    """A number that ``json.dumps`` cannot write as such (a 5,000-digit integer), put in as text."""

    TOKEN = "__FUZZ_BIG__"


def _value(op: str, rng):
    if op == "wrong_type":
        return [None, "x", "", 1, -1, 1.5, True, False, [], {}, [1, 2], {"a": 1}, [None], ["x"]][int(rng.integers(0, 14))]
    if op == "nonfinite":
        return float(rng.choice([math.nan, math.inf, -math.inf]))
    if op == "huge":
        return [1e308, -1e308, 2 ** 63, -(2 ** 63) - 1, _Big.TOKEN, -1, 0, 1e-320][int(rng.integers(0, 8))]
    if op == "deep":
        depth = int(rng.choice([1000, 5000, 100000]))
        return {"__deep__": depth, "__kind__": "[" if rng.random() < 0.5 else "{"}
    if op == "long_array":
        n = int(rng.choice([10 ** 4, 10 ** 5, 10 ** 6, 10 ** 7], p=[0.4, 0.3, 0.2, 0.1]))
        return {"__long__": n}
    if op == "long_string":
        return "x" * int(rng.choice([10 ** 4, 10 ** 6]))
    raise AssertionError(op)


def _set(doc, path, value, delete=False):
    cur = doc
    for k in path[:-1]:
        cur = cur[k]
    if delete:
        del cur[path[-1]]
    else:
        cur[path[-1]] = value


def _render(doc) -> bytes:
    """The document as JSON text, with the placeholders (deep, long, big) expanded in the text."""
    text = json.dumps(doc, allow_nan=True)
    out = []
    pos = 0
    while True:
        j = text.find('{"__', pos)
        k = text.find(f'"{_Big.TOKEN}"', pos)
        if j < 0 and k < 0:
            out.append(text[pos:])
            break
        if k >= 0 and (j < 0 or k < j):
            out.append(text[pos:k] + "9" * 5000)
            pos = k + len(_Big.TOKEN) + 2
            continue
        end = text.index("}", j) + 1
        spec = json.loads(text[j:end])
        if "__deep__" in spec:
            n, kind = spec["__deep__"], spec["__kind__"]
            out.append(text[pos:j] + ("[" * n + "1" + "]" * n if kind == "[" else '{"a":' * n + "1" + "}" * n))
        elif "__long__" in spec:
            out.append(text[pos:j] + "[" + ",".join(["0.5"] * spec["__long__"]) + "]")
        else:
            out.append(text[pos:end])
        pos = end
    return "".join(out).encode()


def mutate(seed_text: bytes, rng) -> tuple[bytes, list[str]]:
    """One mutant of a seed file: its bytes and the operators applied (with the paths they hit)."""
    doc = json.loads(seed_text)
    ops, file_ops = [], []
    for _ in range(int(rng.choice([1, 1, 2, 3]))):
        op = str(rng.choice(TREE_OPS + FILE_OPS, p=WEIGHTS / WEIGHTS.sum()))
        if op in FILE_OPS:
            file_ops.append(op)
            ops.append(op)
            continue
        if op == "schema_version":
            doc["schema_version"] = [True, 1.0, 2.0, "1", 99, None, -1][int(rng.integers(0, 7))]
            ops.append(f"schema_version={doc['schema_version']!r}")
            continue
        paths = [p for p in _paths(doc) if p and p[0] not in ("schema",)]
        if not paths:
            continue
        path = paths[int(rng.integers(0, len(paths)))]
        where = "/".join(map(str, path))
        try:
            if op == "missing":
                _set(doc, path, None, delete=True)
            else:
                _set(doc, path, _value(op, rng))
        except (KeyError, IndexError, TypeError):
            continue  # an earlier operator removed the path's parent
        ops.append(f"{op}@{where}")
    data = _render(doc)
    for op in file_ops:
        if op == "truncate":
            data = data[:int(rng.integers(0, max(1, len(data))))]
        elif op == "empty":
            data = b""
        else:
            data = b"\xff\xfe" + data[: len(data) // 2]
    return data, ops


def make_case(seeds: dict[str, bytes], rng) -> tuple[bytes, list[str]]:
    """A case: a header line (kind, command) and the mutated file; the operators for the summary."""
    kind = KINDS[int(rng.integers(0, len(KINDS)))]
    command = COMMANDS[kind][int(rng.integers(0, len(COMMANDS[kind])))]
    data, ops = mutate(seeds[kind], rng)
    head = json.dumps({"kind": kind, "command": command}).encode()
    return head + b"\n" + data, [f"{kind}:{command}", *ops]


# ----------------------------------------------------------------------------- one case
def _args(kind: str, command: str, f: Path, seeds_dir: Path, d: Path) -> list[str]:
    if command == "report":
        return ["report", str(f), "--out", str(d / "rep"), "--dpi", "30"]
    if kind == "sidecar":
        log = d / "flight.bin"
        os.symlink(seeds_dir / "flight.bin", log)
        os.replace(f, d / "flight.truth.json")
        return ["evaluate", str(log), "--out", str(d / "ev")]
    return ["evaluate", str(f), "--controllers", "pid", "--no-timing", "--config", str(seeds_dir / "short-replay.json"),
            "--out", str(d / "ev")]


def _where(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    frames = [fr for fr in tb if "logtool" in fr.filename] or tb
    fr = frames[-1] if frames else None
    return f"{Path(fr.filename).name}:{fr.name}" if fr else "?"


def run_case(data: bytes, workdir: str, seeds_dir: Path) -> dict:
    """One case inside a worker: the command through the CLI entry, the outcome as a dict."""
    from typer.testing import CliRunner

    from logtool.cli import app
    from logtool.errors import LogtoolError

    head, _, body = data.partition(b"\n")
    spec = json.loads(head)
    d = Path(tempfile.mkdtemp(prefix="case.", dir=workdir))
    try:
        f = d / ("flight.truth.json" if spec["kind"] == "sidecar" else f"{spec['kind']}.json")
        if spec["kind"] == "reproduce":
            f = d / "reproduce.json"
        f.write_bytes(body)
        args = _args(spec["kind"], spec["command"], f, seeds_dir, d)
        r = CliRunner().invoke(app, args, env={"LOGTOOL_DEBUG": "1"})
        exc = r.exception
        if exc is None or isinstance(exc, SystemExit):
            code = r.exit_code
            if code in (0, 1):
                return {"cls": "ok" if code == 0 else "documented error", "exit": code}
            return {"cls": "other exception", "exc": f"exit {code}", "where": spec["command"],
                    "msg": r.stderr[-300:]}
        if isinstance(exc, (LogtoolError, OSError)):
            return {"cls": "documented error", "exc": type(exc).__name__, "msg": str(exc)[:300]}
        if isinstance(exc, MemoryError):
            return {"cls": "memory", "exc": "MemoryError"}
        return {"cls": "other exception", "exc": type(exc).__name__, "where": _where(exc),
                "msg": str(exc)[:300], "command": spec["command"], "kind": spec["kind"]}
    finally:
        shutil.rmtree(d, ignore_errors=True)


def warm_up(seeds: dict[str, Path], workdir: str) -> None:
    """Run each command once on its clean seed in this process, so that the forks import nothing."""
    import gc

    seeds_dir = seeds["sidecar"].parent
    memo_figures()
    for kind, path in seeds.items():
        for command in COMMANDS[kind]:
            head = json.dumps({"kind": kind, "command": command}).encode()
            out = run_case(head + b"\n" + path.read_bytes(), workdir, seeds_dir)
            if out["cls"] != "ok":
                raise SystemExit(f"fuzz json: the clean {kind} file fails {command}: {out}")
    gc.collect()
    gc.freeze()


# ----------------------------------------------------------------------------- figures drawn once
#: the report's figure functions (each returns a matplotlib Figure)
FIGURES = ("box_plot", "flight_panels", "release_zoom", "release_grid", "validation_fit", "residual_correlations",
           "foptd_step", "rls_trajectories", "supervisor_trajectories", "replay_responses")
MEMO_SIZE = 2000


class _Drawn:
    """A figure whose inputs were drawn before: its PNG stands in for it (or it is built again)."""

    def __init__(self, key: bytes, build):
        self.key, self.build = key, build


def memo_figures() -> None:
    """Draw a figure once per distinct input: a figure function called with inputs equal (pickled)
    to an earlier call's gives the PNG that call rendered.

    Most mutants change one field, so most of a report's figures are those of the clean
    seed; drawing is deterministic (the report's PNGs are byte-stable, tested), so a figure
    drawn from the same inputs cannot fail where it did not.  A call that raises, or whose
    inputs cannot be pickled, is run as it is.  Installed before the workers fork, so
    each starts with the seeds' figures.
    """
    import hashlib
    import pickle
    from collections import OrderedDict

    from logtool.report import figures as F

    if getattr(F, "_fuzz_memo", None) is not None:
        return
    pngs: OrderedDict = OrderedDict()  # (inputs' hash, dpi) -> PNG
    F._fuzz_memo = pngs
    to_png = F.to_png

    def memo(name, fn):
        def call(*args, **kwargs):
            try:
                key = hashlib.sha1(pickle.dumps((name, args, kwargs), protocol=5)).digest()
            except Exception:  # noqa: BLE001 - not picklable: drawn as it is
                return fn(*args, **kwargs)
            return _Drawn(key, lambda: fn(*args, **kwargs))
        return call

    def png(fig, dpi: int = 80) -> bytes:
        if not isinstance(fig, _Drawn):
            return to_png(fig, dpi=dpi)
        if (fig.key, dpi) in pngs:
            pngs.move_to_end((fig.key, dpi))
            return pngs[(fig.key, dpi)]
        out = to_png(fig.build(), dpi=dpi)
        pngs[(fig.key, dpi)] = out
        while len(pngs) > MEMO_SIZE:
            pngs.popitem(last=False)
        return out

    for name in FIGURES:
        setattr(F, name, memo(name, getattr(F, name)))
    F.to_png = png
