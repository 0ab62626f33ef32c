"""The three file formats (logtool.formats): round trips, required keys, the previous version, the preferred rule."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from logtool._jsonio import write_json
from logtool.errors import SchemaError
from logtool.formats import model as M
from logtool.formats import results as R
from logtool.formats import truth as T
from logtool.sysid.arx import ArxModel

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
    assert model_doc["schema_version"] == M.VERSION == 2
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

    walk({k: v for k, v in model_doc.items() if k != "source"}, "")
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
    with pytest.raises(SchemaError, match="logtool.model schema version 9, this logtool reads version 1 or 2"):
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
