"""Every reader strict, bounded and typed (issue 21, part 3).

Each mutated field of each format logtool reads back (model, results, sidecar,
reproduce), generated over every key of a full document: wrong type, missing,
NaN, a huge number, a deep nesting; each is read or refused with one
LogtoolError, never another exception.  Bounds before parsing: the file's size
(a 160 MB file refused unread), the nesting depth, an array's length (a
coefficient array of 1e7 points refused at once), an integer's digits.  A
sample of the mutants through the CLI: exit 1 and one stderr line, never 70.
"""

from __future__ import annotations

import copy
import json
import math
import pathlib
import re
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from conftest import SAMPLE_LOGS
from logtool.cli import app
from logtool.errors import LogtoolError, LogtoolWarning, SchemaError
from logtool.formats import _fields as F
from logtool.formats import model as M
from logtool.formats import reproduce as P
from logtool.formats import results as R
from logtool.formats import truth as T
from logtool.io.sidecar import read_sidecar

from test_formats import _reproduce_doc
from test_report import make_results

runner = CliRunner()
LOG = SAMPLE_LOGS / "pid_300g_s1.bin"
TRUTH = SAMPLE_LOGS / "pid_300g_s1.truth.json"
#: each format: its reader of a document (the file's reading without the disk, :func:`_read`)
DOCUMENT_READERS = {"model": M.model_file_from_document, "results": R.results_file_from_document,
                    "truth": T.truth_file_from_document, "reproduce": P.reproduce_file_from_document}
FILE_READERS = {"model": M.read_model_file, "results": R.read_results_file, "truth": T.read_truth_file,
                "reproduce": P.read_reproduce_file}
_HUGE_INT, _NESTED = "\x00huge-int\x00", "\x00nested\x00"
_MUTATIONS = ("missing", "wrong type", "nan", "huge", "huge int", "nested")


def _short(doc, n: int = 20):
    """``doc`` with every list cut to its first ``n`` values (lists of one length stay of one length)."""
    if isinstance(doc, dict):
        return {k: _short(v, n) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_short(v, n) for v in doc[:n]]
    return doc


@pytest.fixture(scope="module")
def documents(tmp_path_factory) -> dict:
    """A full document of each format, as logtool writes it (lists shortened: the mutants stay small)."""
    from logtool.workflows.identify import identify_file

    tmp = tmp_path_factory.mktemp("docs")
    model = tmp / "pid.model.json"
    identify_file([LOG], model)
    results = make_results(tmp, n_per_group=1)
    rep = P.write_reproduce_file(P.ReproduceFile.from_dict(_reproduce_doc()), tmp / "reproduce.json")
    docs = {"model": json.loads(model.read_text()), "results": json.loads(results.read_text()),
            "truth": json.loads(TRUTH.read_text()), "reproduce": json.loads(rep.read_text())}
    docs = {k: _short(v) for k, v in docs.items()}
    for fmt, doc in docs.items():
        DOCUMENT_READERS[fmt](copy.deepcopy(doc))  # each full document reads as it is
    return docs


def _paths(doc, path=()):
    """Every key path of ``doc``: each key of each object, the first value of each list."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*path, k)
            yield from _paths(v, (*path, k))
    elif isinstance(doc, list) and doc:
        yield (*path, 0)
        yield from _paths(doc[0], (*path, 0))


def _wrong_type(v):
    """A value of another JSON type than ``v`` (for a null: a list of an empty list, which no kind takes)."""
    return [[]] if v is None else "x" if not isinstance(v, str) else 1


def _mutant(doc: dict, path: tuple, mutation: str) -> bytes:
    """The file text of ``doc`` with the value at ``path`` mutated."""
    doc = copy.deepcopy(doc)
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    if mutation == "missing":
        del parent[key]
    else:
        parent[key] = {"wrong type": _wrong_type(parent[key]), "nan": math.nan, "huge": -1e308,
                       "huge int": _HUGE_INT, "nested": _NESTED}[mutation]
    text = json.dumps(doc)  # NaN written as Python's json writes it: NaN
    text = text.replace(json.dumps(_HUGE_INT), "9" * 5000).replace(json.dumps(_NESTED), "[" * 1000 + "]" * 1000)
    return text.encode()


def _read(fmt: str, raw: bytes):
    """What the file reader does with the text ``raw``, without the disk: bounds, parse, check, type."""
    F.check_structure(raw)
    doc = json.loads(raw.decode(), parse_int=F.int_literal, parse_constant=F._constant)
    return DOCUMENT_READERS[fmt](doc)


def _outcomes(fmt: str, doc: dict) -> dict:
    """``{(path, mutation): "read" | "refused"}`` over every path and mutation; another exception fails."""
    out, other = {}, []
    for path in _paths(doc):
        for mutation in _MUTATIONS:
            if mutation == "missing" and isinstance(path[-1], int):
                continue
            raw = _mutant(doc, path, mutation)
            try:
                _read(fmt, raw)
                out[path, mutation] = "read"
            except LogtoolError:
                out[path, mutation] = "refused"
            except Exception as exc:  # noqa: BLE001 - the test's point: no other exception
                other.append((path, mutation, f"{type(exc).__name__}: {exc}"[:200]))
    assert not other, other[:10]
    return out


# the model file's (about 17 s: every key of a model file with its loops) in make test-long; test_formats.py's
# test_every_field_of_every_section_is_checked is its fast form
@pytest.mark.parametrize("fmt", [pytest.param(f, marks=pytest.mark.long) if f == "model" else f for f in DOCUMENT_READERS])
def test_each_mutated_field_of_each_format_is_read_or_refused(documents, fmt):
    """Generated over every key of the format's full document: wrong type, missing, NaN, -1e308, a 5,000-digit
    integer, 1,000 levels of nesting.  Never another exception; NaN, the huge integer and the nesting always
    refused; a wrong type refused everywhere but in the keys carried as written (any plain JSON)."""
    outcome = _outcomes(fmt, documents[fmt])
    assert len(outcome) > 60, len(outcome)
    for (path, mutation), what in outcome.items():
        if mutation in ("nan", "huge int", "nested"):
            assert what == "refused", (path, mutation)
    read = [path for (path, mutation), what in outcome.items() if mutation == "wrong type" and what == "read"]
    assert [p for p in read if not any(p[:len(c)] == c for c in _carried(fmt, documents[fmt]))] == []


def _carried(fmt: str, doc: dict) -> list:
    """The paths of each format whose values are carried as written (any plain JSON): the identify options,
    the evaluation's configuration, the simulator's configuration, parameters and models."""
    if fmt == "truth":
        return [("config",), ("controller", "params"), ("truth_model",),
                *((k,) for k in doc if k not in (*T._TYPED, "schema", "schema_version"))]
    return {"model": [("source", "options")], "results": [("config",)], "reproduce": [("records", 0, "baseline")]}[fmt]


def test_required_keys_missing_are_refused(documents):
    """A few of the generated cases, named: the required keys of each format, dropped, are refused."""
    for fmt, path in (("model", ("arx", "na")), ("model", ("ts_s",)), ("results", ("flights", 0, "log")),
                      ("results", ("inputs", 0, "path")), ("truth", ("load_kg",)),
                      ("truth", ("controller", "ts_s")), ("reproduce", ("rows", 0, "status"))):
        with pytest.raises(SchemaError, match=repr(path[-1])):
            _read(fmt, _mutant(documents[fmt], path, "missing"))


@pytest.mark.parametrize("path, value, needle", [
    (("flights", 0, "release_events"), "x", "release_events = 'x'"),
    (("flights", 0, "release_events", 0, "t_s"), "x", "flights[0].release_events[0].t_s = 'x'"),
    (("records", 0, "max_error_m"), -1e308, "records[0].max_error_m = -1e+308"),
    (("records", 0, "iae"), math.nan, "records[0].iae = nan"),
    (("traces", 0, "output_m", 3), math.inf, "traces[0].output_m[3] = inf"),
    (("assumptions",), [1], "assumptions[0] = 1"),
    (("inputs", 0, "path"), 123, "inputs[0].path = 123"),
    (("skipped",), "x", "skipped = 'x'"),
    (("command",), ["logtool", math.nan], "command[1] = nan: expected a string"),
    (("a_newer_key",), {"v": math.nan}, "expected a JSON object"),  # carried as written, never a NaN
])
def test_results_parts_are_typed(documents, path, value, needle):
    doc = copy.deepcopy(documents["results"])
    if path == ("assumptions",):
        doc["assumptions"] = []
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    parent[path[-1]] = value
    with pytest.raises(SchemaError) as info:
        _read("results", json.dumps(doc).encode())
    assert needle in str(info.value)


@pytest.mark.parametrize("fmt", list(DOCUMENT_READERS))
@pytest.mark.parametrize("version", [True, 1.0, 2.0, "1", None])
def test_schema_version_is_an_integer(documents, fmt, version, tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({**documents[fmt], "schema_version": version}))
    with pytest.raises(SchemaError, match=f"schema version {version!r}, this logtool reads version"):
        FILE_READERS[fmt](p)


@pytest.mark.parametrize("load, needle", [(-1, "load_kg = -1"), (1e308, "load_kg = 1e+308"),
                                          (math.nan, "load_kg = nan")])
def test_sidecar_load_is_a_load(documents, load, needle, tmp_path):
    p = tmp_path / "f.truth.json"
    p.write_text(json.dumps({**documents["truth"], "load_kg": load}))
    with pytest.raises(SchemaError, match=re.escape(needle)):
        T.read_truth_file(p)


@pytest.mark.parametrize("text, needle", [("[" * 5000, "nested 5000 deep"), ("[" + "0," * 2_000_001 + "0]", "2,000,002"),
                                          ('{"load_kg": ' + "9" * 5000 + "}", "5000 digits")])
def test_a_sidecar_over_the_bounds_is_no_sidecar_with_a_warning(text, needle, tmp_path):
    """As a damaged sidecar (tests/test_output_safety.py): no labels, a warning naming the file and the bound."""
    (tmp_path / "f.bin").write_bytes(b"")
    (tmp_path / "f.truth.json").write_text(text)
    with pytest.warns(LogtoolWarning, match=needle):
        assert read_sidecar(tmp_path / "f.bin") is None


# --------------------------------------------------------------------------- bounds before parsing
def _big_model_text(documents, n: int) -> bytes:
    """The model file with ``arx.a`` a list of ``n`` zeros (the text made directly: 4 bytes a value)."""
    doc = copy.deepcopy(documents["model"])
    doc["arx"]["a"] = "\x00big\x00"
    return json.dumps(doc).replace(json.dumps("\x00big\x00"), "[" + "0.0," * (n - 1) + "0.0]").encode()


def _never_parsed(monkeypatch):
    """The readers' JSON parser replaced by a failure: a refusal then proves the text was never parsed (its
    bounds checked first, by a scan of its size or brackets), which is what makes it quick; no timing asserted."""
    def parse(*args, **kwargs):
        pytest.fail("the file was parsed before its bounds refused it")

    monkeypatch.setattr(F, "json", SimpleNamespace(loads=parse, JSONDecodeError=json.JSONDecodeError))


def test_a_coefficient_array_of_1e7_points_is_refused_at_once(documents, tmp_path, monkeypatch):
    """The review's 1e7-point coefficient array hung evaluate: refused by the scan before parsing
    (the limit per field, 64 coefficients, refuses the shorter ones unread)."""
    p = tmp_path / "big.model.json"
    p.write_bytes(_big_model_text(documents, 10_000_000))
    _never_parsed(monkeypatch)
    with pytest.raises(SchemaError, match="an array of 10,000,000 values; at most 2,000,000"):
        M.read_model_file(p)
    r = runner.invoke(app, ["evaluate", str(p), "--controllers", "pid", "--out", str(tmp_path / "out")])
    _one_error(r, "10,000,000 values", str(p))
    assert not (tmp_path / "out").exists()
    monkeypatch.undo()
    p.write_bytes(_big_model_text(documents, 100_000))
    with pytest.raises(SchemaError, match="arx.a has 100,000 values; expected at most 64"):
        M.read_model_file(p)


def test_a_160_mb_file_is_refused_by_its_size_unread(tmp_path, monkeypatch):
    p = tmp_path / "results.json"
    with open(p, "wb") as f:
        f.truncate(160 * 1024 * 1024)  # sparse: nothing written, nothing to read
    monkeypatch.setattr(pathlib.Path, "read_bytes", lambda self: pytest.fail("the file was read"))
    _never_parsed(monkeypatch)
    with pytest.raises(SchemaError, match=r"167,772,160 bytes, larger than the 67,108,864 bytes logtool reads"):
        R.read_results_file(p)
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    _one_error(r, "167,772,160 bytes", str(p))


@pytest.mark.parametrize("depth, refused", [(64, False), (65, True), (1000, True), (100_000, True)])
def test_nesting_is_bounded_before_parsing(depth, refused):
    raw = ('{"a": ' + "[" * (depth - 1) + "]" * (depth - 1) + "}").encode()
    if refused:
        with pytest.raises(SchemaError, match=f"nested {depth} deep; at most 64 levels"):
            F.check_structure(raw)
    else:
        F.check_structure(raw)


def test_brackets_inside_strings_are_not_structure():
    F.check_structure(json.dumps({"s": "[" * 1000 + '\\"[{' * 100, "t": [["]]]]"] * 3]}).encode())
    with pytest.raises(SchemaError, match="an array of 2,000,001 values"):
        F.check_structure(("[" + "[1]," * 2_000_000 + '"]]]"]').encode())


@pytest.mark.parametrize("digits, refused", [(30, False), (31, True), (5000, True)])
def test_integer_digits_are_bounded(documents, digits, refused, tmp_path):
    p = tmp_path / "m.json"
    doc = {**documents["model"], "extra_count": "\x00n\x00"}
    p.write_text(json.dumps(doc).replace(json.dumps("\x00n\x00"), "9" * digits))
    if refused:
        with pytest.raises(SchemaError, match=f"an integer of {digits} digits; at most 30"):
            M.read_model_file(p)
    else:
        assert M.read_model_file(p).extra["extra_count"] == int("9" * digits)


# --------------------------------------------------------------------------- through the CLI
def _one_error(r, *needles):
    assert r.exit_code == 1, (r.exit_code, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("logtool: error: "), r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


@pytest.mark.parametrize("path, mutation, needle", [
    (("flights", 0, "release_events"), "wrong type", "release_events = 'x'"),
    (("records", 0, "max_error_m"), "huge", "max_error_m = -1e+308"),
    (("records", 0, "max_error_m"), "nan", "max_error_m = nan"),
    (("traces", 0, "t_s"), "nested", "deep; at most 64 levels"),
    (("flights", 0, "duration_s"), "huge int", "5000 digits"),
    (("flights", 0, "log"), "missing", "has no 'log'"),
    (("schema_version",), "nan", "schema version nan"),
])
def test_report_refuses_mutated_results_with_one_line(documents, path, mutation, needle, tmp_path):
    p = tmp_path / "results.json"
    p.write_bytes(_mutant(documents["results"], path, mutation))
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    _one_error(r, needle, str(p))
    assert not (tmp_path / "rep").exists()


@pytest.mark.parametrize("path, mutation, needle", [
    (("rls",), "wrong type", "rls = 'x'"),
    (("validation_data",), "nested", "deep; at most 64 levels"),
    (("residuals", "autocorrelation", "lags", 0), "huge int", "5000 digits"),
    (("source", "logs", 0, "path"), "wrong type", "source.logs[0].path = 1: expected a string"),
    (("arx", "b", 0), "nan", "arx.b[0] = nan"),
    (("verdict_reasons", 0), "wrong type", "verdict_reasons[0] = 1"),
    (("schema_version",), "wrong type", "schema version 'x'"),
])
def test_evaluate_refuses_mutated_models_with_one_line(documents, path, mutation, needle, tmp_path):
    p = tmp_path / "m.model.json"
    p.write_bytes(_mutant(documents["model"], path, mutation))
    r = runner.invoke(app, ["evaluate", str(p), "--controllers", "pid", "--out", str(tmp_path / "out")])
    _one_error(r, needle, str(p))
