"""The file formats (logtool.formats): round trips, every field checked, required keys, the previous version,
the preferred rule, the model-kind table, the replay record and reproduce.json."""

from __future__ import annotations

import copy
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from logtool._jsonio import write_json
from logtool.errors import SchemaError
from logtool.formats import kinds as K
from logtool.formats import model as M
from logtool.formats import reproduce as P
from logtool.formats import results as R
from logtool.formats import truth as T
from logtool.formats._sections import NUMBER, Section, keyed, req
from logtool.sysid.arx import ArxModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fuzz_json  # noqa: E402  (its seeds' thinning)

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = SAMPLES / "pid_300g_s1.bin"
TRUTH = SAMPLES / "pid_300g_s1.truth.json"


@pytest.fixture(scope="module")
def model_doc(tmp_path_factory) -> dict:
    """The current writer's model file (logtool identify on a bundled flight), as read from disk."""
    from logtool.workflows.identify import identify_file

    out = tmp_path_factory.mktemp("m") / "pid.model.json"
    identify_file([LOG], out)
    return json.loads(out.read_text())


def _results_doc() -> dict:
    rec = {k: None for k in R.RECORD_KEYS}
    rec.update(source="replay", scenario="dropoff", controller="pid", model="m.json", max_error_m=0.12)
    return {"schema": R.SCHEMA, "schema_version": R.VERSION, "logtool_version": "0", "command": ["logtool"],
            "inputs": [{"path": "m.json"}], "config": {"scenario": "dropoff"}, "records": [rec], "flights": [],
            "traces": [], "skipped": [], "failed": []}


def _as_v1(doc: dict) -> dict:
    """``doc`` (version 2) as version 1 wrote it: the sample time in every section that held one."""
    old = copy.deepcopy({k: v for k, v in doc.items() if k != "ts_s"})
    ts = doc["ts_s"]
    for path in M.V1_TS_PATHS:
        sec = old
        for key in path:
            sec = sec.get(key) if isinstance(sec, dict) else None
        if isinstance(sec, dict):
            sec["ts_s"] = ts
    old["schema_version"] = 1
    return old


# --------------------------------------------------------------------------- round trips
def test_model_file_round_trips(model_doc, tmp_path):
    assert model_doc["schema_version"] == M.VERSION == 3
    mf = M.model_file_from_document(model_doc)
    body = {k: v for k, v in model_doc.items() if k not in ("schema", "schema_version")}
    assert mf.to_dict() == body
    p = M.write_model_file(mf, tmp_path / "again.json")
    assert json.loads(p.read_text()) == model_doc
    assert M.read_model_file(p) == mf


def test_ts_s_is_stored_once(model_doc):
    found = []

    def walk(x, where):
        if isinstance(x, dict):
            for k, v in x.items():
                if k == "ts_s":
                    found.append(where + k)
                walk(v, f"{where}{k}.")
        elif isinstance(x, list):
            for v in x:
                walk(v, where)

    # each loop (version 3) has a rate of its own: the highest its two channels are both logged at
    walk({k: v for k, v in model_doc.items() if k not in ("source", "loops")}, "")
    assert found == ["ts_s"], found
    # source.options.ts_s is the --ts option as given (None: chosen from the log), not a sample time
    assert "ts_s" not in model_doc["source"] and model_doc["source"]["options"]["ts_s"] is None


def test_results_file_round_trips(tmp_path):
    doc = _results_doc()
    rf = R.results_file_from_document(doc)
    p = R.write_results_file(rf, tmp_path / "results.json")
    assert json.loads(p.read_text()) == doc
    assert list(json.loads(p.read_text())) == list(doc)  # the writer's key order
    assert R.read_results_file(p) == rf


def test_truth_file_round_trips_byte_for_byte(tmp_path):
    """The committed sidecar written again through TruthFile gives the same bytes (same keys, same order)."""
    tf = T.read_truth_file(TRUTH)
    assert tf.controller.name == "pid" and tf.load_kg == pytest.approx(0.3) and tf.controller.ts_s > 0
    assert tf.controller.pid_gains() is not None and tf.vehicle_mass_kg > 0
    p = T.write_truth_file(tf, tmp_path / "x.truth.json")
    assert p.read_bytes() == TRUTH.read_bytes()


# --------------------------------------------------------------------------- required keys
@pytest.mark.parametrize("drop, needle", [
    (("ts_s",), "model file has no 'ts_s'"),
    (("arx",), "no 'arx' section"),
    (("preferred",), "model file has no 'preferred'"),
    (("arx", "na"), "arx has no 'na'"),
    (("arx", "b"), "arx has no 'b'"),
    (("dmc_tuning", "p"), "dmc_tuning has no 'p'"),
    (("foptd", "tau_s"), "foptd has no 'tau_s'"),
])
def test_model_missing_key_is_named(model_doc, drop, needle):
    doc = copy.deepcopy(model_doc)
    sec = doc
    for key in drop[:-1]:
        sec = sec[key]
    del sec[drop[-1]]
    with pytest.raises(SchemaError, match=needle):
        M.model_file_from_document(doc)


@pytest.mark.parametrize("drop, needle", [
    (("records",), "no 'records'"),
    (("flights",), "no 'flights'"),
    (("records", 0, "controller"), "records\\[0\\] has no 'controller'"),
    (("records", 0, "source"), "records\\[0\\] has no 'source'"),
])
def test_results_missing_key_is_named(drop, needle):
    doc = _results_doc()
    sec = doc
    for key in drop[:-1]:
        sec = sec[key]
    del sec[drop[-1]]
    with pytest.raises(SchemaError, match=needle):
        R.results_file_from_document(doc)


@pytest.mark.parametrize("drop, needle", [
    (("load_kg",), "sidecar has no 'load_kg'"),
    (("controller",), "sidecar has no 'controller'"),
    (("config",), "sidecar has no 'config'"),
    (("controller", "ts_s"), "controller has no 'ts_s'"),
    (("controller", "params"), "controller has no 'params'"),
])
def test_truth_missing_key_is_named(drop, needle, tmp_path):
    doc = json.loads(TRUTH.read_text())
    sec = doc
    for key in drop[:-1]:
        sec = sec[key]
    del sec[drop[-1]]
    with pytest.raises(SchemaError, match=needle):
        T.truth_file_from_document(doc)
    # the sidecar reader refuses it too, naming the file
    from logtool.io.sidecar import sidecar_labels

    (tmp_path / "f.truth.json").write_text(json.dumps(doc))
    with pytest.raises(SchemaError, match="f.truth.json"):
        sidecar_labels(tmp_path / "f.bin")


def test_arx_model_from_dict_names_a_missing_sample_time():
    """It used to default a missing ts_s to 1.0 s."""
    d = ArxModel(2, 2, 1, a=(-1.8, 0.81), b=(0.0, 0.01), ts_s=0.01).to_dict()
    del d["ts_s"]
    with pytest.raises(SchemaError, match="no 'ts_s'"):
        ArxModel.from_dict(d)


# --------------------------------------------------------------------------- the previous version
def test_model_version_1_is_migrated(model_doc, tmp_path):
    old = _as_v1(model_doc)
    assert old["arx"]["ts_s"] == old["dmc_tuning"]["ts_s"] == old["source"]["ts_s"] == model_doc["ts_s"]
    p = tmp_path / "v1.json"
    p.write_text(json.dumps(old))
    mf = M.read_model_file(p)
    assert mf == M.model_file_from_document(model_doc)
    assert mf.to_dict() == {k: v for k, v in model_doc.items() if k not in ("schema", "schema_version")}


def test_model_version_1_with_disagreeing_sample_times_is_refused(model_doc, tmp_path):
    old = _as_v1(model_doc)
    old["dmc_tuning"]["ts_s"] = 2 * model_doc["ts_s"]
    p = tmp_path / "v1.json"
    p.write_text(json.dumps(old))
    with pytest.raises(SchemaError, match=r"dmc_tuning.ts_s = 0.08 but source.ts_s = 0.04") as info:
        M.read_model_file(p)
    assert str(p) in str(info.value)


def test_model_version_1_without_preferred_means_arx(model_doc):
    old = _as_v1(model_doc)
    old.pop("preferred")
    assert old.get("refined") is not None
    assert M.model_file_from_document(old).preferred == "arx"


@pytest.mark.parametrize("fmt, doc", [
    (R, _results_doc()),
    (T, json.loads(TRUTH.read_text())),
])
@pytest.mark.parametrize("version", [0, 2])
def test_results_and_truth_of_another_version_are_refused(fmt, doc, version, tmp_path):
    """Version 1 is the only one of these two formats: any other is refused, saying which it reads."""
    p = tmp_path / "x.json"
    write_json(p, {k: v for k, v in doc.items() if k not in ("schema", "schema_version")}, fmt.SCHEMA, version)
    reader = R.read_results_file if fmt is R else T.read_truth_file
    with pytest.raises(SchemaError, match=f"{fmt.SCHEMA} schema version {version}, this logtool reads version 1"):
        reader(p)


def test_model_of_an_unknown_version_is_refused(model_doc, tmp_path):
    p = tmp_path / "v9.json"
    p.write_text(json.dumps(dict(model_doc, schema_version=9)))
    with pytest.raises(SchemaError, match="logtool.model schema version 9, this logtool reads version 1 or 2 or 3"):
        M.read_model_file(p)


# --------------------------------------------------------------------------- the preferred rule
@pytest.mark.parametrize("preferred", ["arx", "refined"])
def test_every_reader_uses_the_preferred_section(model_doc, preferred, tmp_path):
    from logtool.report.data import model_views
    from logtool.sysid.model import IdentifiedModel
    from logtool.workflows.models import load_replay_models

    doc = copy.deepcopy(model_doc)
    doc["preferred"] = preferred
    # make the two sections tell apart
    doc["refined"]["a"] = [doc["arx"]["a"][0] * 0.99, doc["arx"]["a"][1]]
    mf = M.model_file_from_document(doc)
    want = getattr(mf, preferred)
    assert mf.preferred_section == want
    p = tmp_path / "m.json"
    p.write_text(json.dumps(doc))
    assert load_replay_models(p).nominal.a == want.a
    assert IdentifiedModel(mf).best.a == want.a
    v = model_views(mf.to_dict())
    assert v["preferred"] == preferred and tuple(v["arx"]["a"]) == want.a


def test_preferred_refined_without_refined_is_refused(model_doc):
    doc = copy.deepcopy(model_doc)
    doc["preferred"], doc["refined"] = "refined", None
    with pytest.raises(SchemaError, match="preferred = 'refined' but the file has no 'refined' model"):
        M.model_file_from_document(doc)


# --------------------------------------------------------------------------- every section typed
#: sections the bundled flight's file does not hold (a failed offset mode, the untrimmed interval,
#: a failed FOPTD alternative), added so that every declared section is exercised
_MORE = {
    "whole_interval": {"segments": [[10.0, 80.0]], "validation": 91.5, "validation_static_baseline": 20.0,
                       "validation_identity_baseline": -40.0, "dc_gain": 1.01, "stable": True, "error": "x"},
    "offset_study": {"segment": {"validation": 97.0, "dc_gain": 0.99, "static_offset_m": -0.02},
                     "none": {"error": "singular"}},
}


@pytest.fixture(scope="module")
def full_doc(model_doc) -> dict:
    doc = copy.deepcopy(model_doc)
    doc.update(copy.deepcopy(_MORE))
    doc["foptd_alternatives"].append({"method": "least-squares", "error": "did not converge"})
    doc["source"]["logs"][0].update(role="validation", boot=1)
    return doc


def _sections(obj, path=()):
    """``(path, section)`` of every section instance in ``obj`` (the first of each list or mapping)."""
    yield path, obj
    for key, f, _kind, *_ in keyed(type(obj)):
        v = getattr(obj, f.name)
        if isinstance(v, Section):
            yield from _sections(v, (*path, key))
        elif isinstance(v, tuple) and v and isinstance(v[0], Section):
            yield from _sections(v[0], (*path, key, 0))
        elif isinstance(v, dict) and v and isinstance(next(iter(v.values())), Section):
            first = next(iter(v))
            yield from _sections(v[first], (*path, key, first))


def _where(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _at(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def _all_section_classes(cls, seen=None) -> set:
    seen = set() if seen is None else seen
    for *_, kind, _req, _null in keyed(cls):
        if kind.section is not None and kind.section not in seen:
            seen.add(kind.section)
            _all_section_classes(kind.section, seen)
    return seen


def test_every_section_is_a_frozen_dataclass_and_round_trips(full_doc):
    """Each section of the file is typed (no section carried as a plain dict) and written back as read."""
    import dataclasses

    mf = M.model_file_from_document(full_doc)
    assert mf.extra == {}, f"sections carried as written: {sorted(mf.extra)}"
    found = {type(s) for _, s in _sections(mf)}
    declared = _all_section_classes(M.ModelFile)
    assert declared <= found, f"not exercised: {declared - found}"
    for path, sec in _sections(mf):
        assert dataclasses.is_dataclass(sec) and type(sec).__dataclass_params__.frozen, type(sec)
        if path:
            raw = _at(full_doc, path)
            assert type(sec).from_dict(raw, _where(path)).to_dict() == raw, path
            assert sec.extra == {}, (path, sec.extra)
    assert mf.to_dict() == {k: v for k, v in full_doc.items() if k not in ("schema", "schema_version")}


def _cases(doc: dict):
    """``(path, key, value or DROP, needle)``: every declared field of every section, each bad value its kind
    refuses (wrong type, NaN, infinity) and, when required, the key missing."""
    mf = M.model_file_from_document(doc)
    for path, sec in _sections(mf):
        if isinstance(sec, (M.FitPercent,)):
            continue  # its keys are the data sets' names: tested below
        for key, f, kind, required, _ in keyed(type(sec)):
            if f.name == "trajectories":
                continue  # rls.a1..b<nb>: tested below
            where = _where((*path, key))
            if required:
                yield path, key, _DROP, f"{_where(path) or 'model file'} has no {key!r}"
            for bad in kind.bad:
                yield path, key, bad, where


_DROP = object()


def test_every_field_of_every_section_is_checked(full_doc):
    """Generated over the declarations: a wrong type, a NaN, a missing required key is one SchemaError
    naming the key (never another exception, never accepted).

    On the document with its long series thinned (the fuzz's seeds' thinning: the same keys, types and
    matching lengths), so that each of the 400-odd cases parses in about a millisecond, not 15."""
    full_doc = fuzz_json._thin(full_doc)
    M.model_file_from_document(full_doc)  # the thinned document is a valid one
    cases = list(_cases(full_doc))
    assert len(cases) > 400, len(cases)
    for path, key, bad, needle in cases:
        doc = copy.deepcopy(full_doc) if not path else {**full_doc}
        if path:  # copy only the branch that changes
            doc[path[0]] = copy.deepcopy(full_doc[path[0]])
        sec = _at(doc, path)
        if bad is _DROP:
            del sec[key]
        else:
            sec[key] = bad
        with pytest.raises(SchemaError) as info:
            M.model_file_from_document(doc)
        assert needle in str(info.value), (path, key, bad, str(info.value))
        if bad is not _DROP:
            assert "expected" in str(info.value)


def test_fits_and_rls_trajectories_are_checked(model_doc):
    for where, change in (("fit_percent.validation", {"validation": "97"}),
                          ("fit_percent.validation", {"validation": math.nan}),
                          ("fit_percent.labels", {"labels": ["x"]}),
                          ("fit_percent.labels.validation", {"labels": {"validation": 1}})):
        doc = copy.deepcopy(model_doc)
        doc["fit_percent"].update(change)
        with pytest.raises(SchemaError, match=re.escape(where)):
            M.model_file_from_document(doc)
    doc = copy.deepcopy(model_doc)
    doc["rls"]["b2"] = doc["rls"]["b2"][:-1]
    with pytest.raises(SchemaError, match=r"rls.b2 has \d+ values, expected one per t_s"):
        M.model_file_from_document(doc)
    doc["rls"]["b2"] = ["x"] * len(doc["rls"]["t_s"])
    with pytest.raises(SchemaError, match=r"rls.b2\[0\] = 'x': expected a finite number or null"):
        M.model_file_from_document(doc)


def test_typed_sections_are_read_as_attributes(model_doc):
    """The rules the readers share live on the model file (the preferred fit, the verdict words)."""
    mf = M.model_file_from_document(model_doc)
    assert mf.preferred_validation_fit == mf.fit_percent.validation_of(mf.preferred)
    assert mf.preferred_validation_fit == model_doc["fit_percent"][
        "refined_validation" if mf.preferred == "refined" else "validation"]
    assert mf.verdict in M.VERDICTS == ("accepted", "caution", "rejected")
    assert mf.residuals.autocorrelation.passed is model_doc["residuals"]["autocorrelation"]["pass"]
    assert mf.source_log == model_doc["source"]["logs"][0]["path"]
    assert mf.release_disturbance.model.na == model_doc["release_disturbance"]["model"]["na"]


def test_model_file_round_trips_byte_for_byte(tmp_path):
    """identify's file read and written again gives the same bytes (every section, the keys' order)."""
    from logtool.workflows.identify import identify_file

    out = identify_file([LOG], tmp_path / "m.json")
    p = M.write_model_file(M.read_model_file(tmp_path / "m.json"), tmp_path / "again.json")
    assert p.read_bytes() == (tmp_path / "m.json").read_bytes()
    assert out.file == M.read_model_file(p)


def test_identify_writes_the_current_version_parsing_once(monkeypatch):
    """The pipeline builds version 2 (no section holds a ts_s) and reads it once: no migration."""
    from logtool.sysid import pipeline

    calls = []
    real = M.ModelFile.from_dict.__func__

    def counting(cls, d, where="model file"):
        calls.append(1)
        return real(cls, d, where)

    def no_migration(d):
        raise AssertionError("the pipeline migrated a version-1 document")

    monkeypatch.setattr(M.ModelFile, "from_dict", classmethod(counting))
    monkeypatch.setattr(M, "migrate_v1", no_migration)
    from logtool.io import read_log

    model = pipeline.identify_logs([read_log(LOG)])
    assert len(calls) == 1 and model.file.ts_s == model.doc["ts_s"] > 0


# --------------------------------------------------------------------------- the model-kind table
@dataclass(frozen=True)
class _StaticGain(Section):
    """A test's own model kind: a static gain ``K``, replayed as a first-order lag of that DC gain."""

    K: float = req(NUMBER)


def _gain_plant(section, ts_s):
    return ArxModel(1, 1, 1, a=(-0.5,), b=(0.5 * section.K,), ts_s=ts_s)


def _gain_view(section, ts_s):
    return {"K": section.K, "ts_s": ts_s}


@pytest.fixture
def gain_kind():
    kind = K.register(K.ModelKind("static-gain", ("static_gain",), _StaticGain, _gain_plant, _gain_view,
                                  "a test's kind"))
    yield kind
    K.unregister("static-gain")
    assert "static_gain" not in M.EXTRA_SECTIONS


def test_the_table_has_a_row_per_kind():
    assert set(K.KINDS) == {"arx", "foptd"}
    assert K.kind_of("refined").dataclass is M.ArxSection and K.kind_of("foptd").dataclass is M.FoptdSection


def test_a_kind_registered_in_a_test_flows_through(gain_kind, model_doc, tmp_path):
    """A new kind is one Section dataclass and one row: read typed, checked, written back, replayed, viewed."""
    from logtool.report.data import model_views

    doc = dict(copy.deepcopy(model_doc), static_gain={"K": 2.0})
    p = tmp_path / "g.json"
    p.write_text(json.dumps(doc))
    mf = M.read_model_file(p)
    assert mf.kind_sections["static_gain"] == _StaticGain(2.0) and "static_gain" not in mf.extra
    assert M.read_model_file(M.write_model_file(mf, tmp_path / "again.json")) == mf
    plant = K.plant_of(mf, "static_gain")
    assert plant.dc_gain == pytest.approx(2.0, rel=1e-12)  # b / (1 + a) = 1.0 / 0.5
    assert model_views(mf.to_dict())["models"]["static_gain"] == {"K": 2.0, "ts_s": mf.ts_s}
    # the built-in kinds' views are there too, each by its row
    assert model_views(mf.to_dict())["models"]["foptd"]["K"] == mf.foptd.K
    assert K.plant_of(mf, "foptd").ts_s == mf.ts_s
    doc["static_gain"] = {"K": math.nan}
    with pytest.raises(SchemaError, match="static_gain.K = nan: expected a finite number"):
        M.model_file_from_document(doc)


# --------------------------------------------------------------------------- replay records
def test_record_keys_are_the_record_dataclass_fields():
    import dataclasses

    names = [f.name for f in dataclasses.fields(R.ReplayRecord) if f.name not in ("extra", "nulls", "order")]
    assert list(R.RECORD_KEYS) == names and len(names) == 48  # results.csv's 48 columns, as before
    assert "seed_horizon_replaced" in R.RECORD_KEYS and "max_error_m" in R.RECORD_NUMBERS


def test_record_is_typed_and_written_whole():
    import numpy as np

    r = R.ReplayRecord.make(source="replay", scenario="dropoff", controller="pid", max_error_m=np.float64(0.1),
                            iae=math.nan, p=np.int64(5), seed_horizon_replaced=True)
    assert r.max_error_m == 0.1 and r.iae is None and r.p == 5 and r["seed_horizon_replaced"] is True
    d = r.to_dict()
    assert list(d) == list(R.RECORD_KEYS) and d["log"] is None
    assert R.ReplayRecord.from_dict(d, "r") == r and r.get("nope", 3) == 3 and "note" in r
    for key, bad, needle in (("p", 1.5, "record.p = 1.5: expected an integer"),
                             ("seed_horizon_replaced", "yes", "expected true or false"),
                             ("model_verdict", "usable", "expected one of accepted, caution, rejected"),
                             ("source", "sim", "record.source = 'sim'"),
                             ("max_error_m", "0.1", "record.max_error_m = '0.1'")):
        with pytest.raises(SchemaError, match=re.escape(needle)):
            R.ReplayRecord.make(**{"source": "replay", "scenario": "s", "controller": "pid", key: bad})
    labelled = r.with_labels(baseline="pid")
    assert labelled["baseline"] == "pid" and labelled.to_dict()["baseline"] == "pid"


def test_replay_returns_records_with_the_horizon_flag_and_admc_fields():
    from logtool.replay.run import plant_models, replay
    from logtool.replay.scenarios import ReplayConfig

    recs, _ = replay(plant_models("seed-arx"), ["pid", "admc"], "dropoff", 0.4,
                     rcfg=ReplayConfig(noise_m=0.0, timing=False))
    assert all(isinstance(r, R.ReplayRecord) for r in recs)
    pid, admc = recs
    assert pid.excitation_m is None and pid.k_gain is None and admc.excitation_m is not None
    assert isinstance(admc.seed_horizon_replaced, bool) and pid.seed_horizon_replaced is False


# --------------------------------------------------------------------------- reproduce.json
def _reproduce_doc() -> dict:
    rec = R.ReplayRecord.make(source="replay", scenario="input-step", controller="pid").with_labels(baseline="pid")
    return {"rows": [{"claim": "c", "section": "s", "seed_value": "1", "logtool_value": "1", "status": "reproduced",
                      "why": "w"}], "records": [rec.to_dict()],
            "figure_4_2": {"change_t_s": 5.0, "panels": [{"label": "l", "t_s": [0.0, 0.01], "k": [1.0, 1.1],
                                                          "a1_hat": [-1.8, -1.7], "a1_true": [-1.8, -1.7]}],
                           "title": "t", "caption": "c"}}


def test_reproduce_file_round_trips_and_is_checked(tmp_path):
    doc = _reproduce_doc()
    f = P.ReproduceFile.from_dict(doc)
    p = P.write_reproduce_file(f, tmp_path / "reproduce.json")
    assert json.loads(p.read_text()) == {"schema": P.SCHEMA, "schema_version": P.VERSION, **doc}
    assert P.read_reproduce_file(p) == f and f.records[0]["baseline"] == "pid"
    for path, bad, needle in ((("rows", 0, "status"), "x", "expected one of reproduced, partly, not reproduced"),
                              (("figure_4_2", "panels", 0, "k", 1), "x", "figure_4_2.panels[0].k[1] = 'x'"),
                              (("records", 0, "controller"), 1, "records[0].controller = 1: expected a string")):
        changed = copy.deepcopy(doc)
        _at(changed, path[:-1])[path[-1]] = bad
        with pytest.raises(SchemaError, match=re.escape(needle)):
            P.ReproduceFile.from_dict(changed)
    with pytest.raises(SchemaError, match="has no 'rows'"):
        P.ReproduceFile.from_dict({})


def test_every_record_field_is_checked():
    """Generated over ReplayRecord's declarations, as the model file's: each bad value one SchemaError naming it."""
    base = {"source": "replay", "scenario": "s", "controller": "pid"}
    n = 0
    for key, _f, kind, required, _ in keyed(R.ReplayRecord):
        for bad in kind.bad:
            with pytest.raises(SchemaError, match=re.escape(f"records[2].{key}")):
                R.ReplayRecord.from_dict({**base, key: bad}, "records[2]")
            n += 1
        if required:
            with pytest.raises(SchemaError, match=re.escape(f"records[2] has no {key!r}")):
                R.ReplayRecord.from_dict({k: v for k, v in base.items() if k != key}, "records[2]")
    assert n > 150


def test_evaluate_writes_every_key_of_its_records(tmp_path):
    """A key a record adds is kept in results.json and is a column of results.csv (never dropped)."""
    import csv

    from logtool.workflows.evaluate import write_results

    rec = R.ReplayRecord.make(source="replay", scenario="dropoff", controller="pid", max_error_m=0.1)
    doc = dict(_results_doc(), records=[rec.with_labels(baseline="pid").to_dict()])
    jpath, cpath = write_results(doc, tmp_path / "out")
    assert json.loads(jpath.read_text())["records"][0]["baseline"] == "pid"
    with open(cpath, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[: len(R.RECORD_KEYS)] == list(R.RECORD_KEYS) and rows[0]["baseline"] == "pid"
    assert rows[0]["max_error_m"] == "0.1"


def test_sysid_control_replay_and_metrics_do_no_file_io():
    """DEVELOPERS.md: they take read logs and arrays; files are read and written in io, formats, workflows..."""
    import ast

    root = Path(__file__).resolve().parent.parent / "logtool"
    io_names = {"open", "read_text", "write_text", "read_bytes", "write_bytes", "sha256_file", "read_json",
                "write_json", "read_log", "exists", "is_file", "load_model", "write_model", "read_model_file",
                "write_model_file", "atomic_path"}
    found = []
    for path in [*(root / "sysid").glob("*.py"), *(root / "control").glob("*.py"), *(root / "replay").glob("*.py"),
                 root / "metrics.py"]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
                if name in io_names:
                    found.append(f"{path.relative_to(root)}:{node.lineno} {name}()")
    assert not found, found
