"""``logtool report`` on results, model and reproduce files made hostile: one error line, exit 1, never 70.

Each case is one the JSON fuzz (``benchmarks/fuzz.py --mode json``) found reaching an
internal error in the report's readers or figures (issue 21): a document nested too deeply
or holding a 5,000-digit integer, a Figure 4.2 without its change time or with panels
whose arrays do not match, a replay trace one sample short, an index the axes cannot hold.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from logtool.cli import app

from test_report import make_model, make_results

runner = CliRunner()


def _report(tmp_path: Path, f: Path, *needles: str) -> str:
    """Exit 1 and exactly one stderr line, an error naming the file and each of ``needles``."""
    r = runner.invoke(app, ["report", str(f), "--out", str(tmp_path / "rep"), "--dpi", "30"])
    assert r.exit_code == 1, (r.exit_code, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("logtool: error: "), r.stderr
    for n in (f.name, *needles):
        assert n in lines[0], (n, lines[0])
    assert not (tmp_path / "rep").exists()
    return lines[0]


def _reproduce(tmp_path: Path, change=None, **panel_changes) -> Path:
    """A reproduce.json with one claim row and a Figure 4.2 of one panel, ``panel_changes`` applied."""
    t = np.arange(0, 10, 0.1)
    panel = {"label": "ADMC", "t_s": t.tolist(), "k": [1.0] * t.size, "a1_hat": [-1.8] * t.size,
             "a1_true": [-1.8, -1.7]}
    for key, value in panel_changes.items():
        if value is None:
            del panel[key]
        else:
            panel[key] = value
    fig = {"change_t_s": 5.0, "panels": [panel], "title": "k and a1"}
    if change == "missing":
        del fig["change_t_s"]
    row = {"claim": "c", "section": "4.2", "seed_value": "1", "logtool_value": "1", "status": "reproduced",
           "why": "same"}
    doc = {"schema": "logtool.reproduce", "schema_version": 1, "rows": [row], "figure_4_2": fig}
    p = tmp_path / "reproduce.json"
    p.write_text(json.dumps(doc))
    return p


def _edit_results(tmp_path: Path, edit) -> Path:
    p = make_results(tmp_path)
    doc = json.loads(p.read_text())
    edit(doc)
    p.write_text(json.dumps(doc))
    return p


def test_a_clean_reproduce_file_draws_figure_4_2(tmp_path):
    # the cases below differ from this one by one field
    r = runner.invoke(app, ["report", str(_reproduce(tmp_path)), "--out", str(tmp_path / "rep"), "--dpi", "30"])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "rep" / "figures" / "reproduce_k_a1.png").is_file()


@pytest.mark.parametrize("schema_at_head", [True, False])
def test_json_nested_too_deeply(tmp_path, schema_at_head):
    deep = "[" * 100_000 + "]" * 100_000
    head, tail = '"schema": "logtool.results", "schema_version": 1', f'"x": {deep}'
    p = tmp_path / "results.json"
    p.write_text("{" + (f"{head}, {tail}" if schema_at_head else f"{tail}, {head}") + "}")
    _report(tmp_path, p, "nested too deeply")


@pytest.mark.parametrize("schema_at_head", [True, False])
def test_an_integer_of_5000_digits(tmp_path, schema_at_head):
    head, tail = '"schema": "logtool.model", "schema_version": 2', '"ts_s": ' + "9" * 5000
    p = tmp_path / "m.model.json"
    p.write_text("{" + (f"{head}, {tail}" if schema_at_head else f"{tail}, {head}") + "}")
    _report(tmp_path, p, "an integer of 5000 digits")  # the bounded reader names the bound


def test_figure_4_2_without_its_change_time(tmp_path):
    _report(tmp_path, _reproduce(tmp_path, change="missing"), "figure_4_2.change_t_s")


@pytest.mark.parametrize("changes, needle", [
    ({"k": [1.0] * 99}, "figure_4_2.panels[0].k has 99 values, expected one per t_s (100)"),
    ({"a1_hat": [-1.8]}, "figure_4_2.panels[0].a1_hat has 1 values"),
    ({"a1_true": None}, "figure_4_2.panels[0].a1_true"),
    ({"a1_true": [1e308, -1e308]}, "figure_4_2.panels[0].a1_true"),
    ({"t_s": [1.0]}, "figure_4_2.panels[0].t_s"),
    ({"t_s": [0.0, 1e308]}, "figure_4_2.panels[0].t_s"),
])
def test_figure_4_2_panels_that_do_not_match(tmp_path, changes, needle):
    _report(tmp_path, _reproduce(tmp_path, **changes), needle)


@pytest.mark.parametrize("name", ["command_m", "reference_m", "output_m"])
def test_a_replay_trace_one_sample_short(tmp_path, name):
    def edit(doc):
        doc["traces"][0][name] = doc["traces"][0][name][:-1]

    _report(tmp_path, _edit_results(tmp_path, edit), f"traces[0].{name} has 199 values, expected one per t_s (200)")


def test_a_replay_trace_of_the_wrong_type(tmp_path):
    def edit(doc):
        doc["traces"][1]["command_m"] = "x"

    _report(tmp_path, _edit_results(tmp_path, edit), "traces[1].command_m = 'x': expected a list")


@pytest.mark.parametrize("value", [-1e308, 1e308, 1e101])
def test_an_index_beyond_what_an_axis_holds(tmp_path, value):
    def edit(doc):
        doc["records"][0]["max_error_m"] = value

    _report(tmp_path, _edit_results(tmp_path, edit), f"records[0].max_error_m = {value!r}")


def test_a_nan_index_is_refused(tmp_path):
    def edit(doc):
        doc["records"][0]["steady_state_error_m"] = float("nan")

    _report(tmp_path, _edit_results(tmp_path, edit), "records[0].steady_state_error_m = nan")


@pytest.mark.parametrize("section, value, needle", [
    ("validation_data", [], "validation_data = []"),
    ("residuals", "x", "residuals = 'x'"),
])
def test_a_model_section_of_the_wrong_type(tmp_path, section, value, needle):
    p = make_model(tmp_path, "m.model.json")
    doc = json.loads(p.read_text())
    doc[section] = value
    p.write_text(json.dumps(doc))
    _report(tmp_path, p, needle)


def test_model_residuals_of_the_wrong_length(tmp_path):
    p = make_model(tmp_path, "m.model.json")
    doc = json.loads(p.read_text())
    doc["residuals"]["autocorrelation"]["values"] = doc["residuals"]["autocorrelation"]["values"][:-1]
    p.write_text(json.dumps(doc))
    _report(tmp_path, p, "residuals.autocorrelation.values has 25 values")


@pytest.mark.parametrize("part, field, value", [
    ("traces", "scenario", [1, 2]),
    ("traces", "load_kg", "x"),
    ("flights", "release_events", [1]),
    ("flights", "release_events", "x"),
    ("flights", "duration_s", 1e308),
    ("flights", "firmware", {"a": 1}),
])
def test_a_results_part_carried_as_written_of_the_wrong_type(tmp_path, part, field, value):
    def edit(doc):
        doc[part][0][field] = value

    _report(tmp_path, _edit_results(tmp_path, edit), f"{part}[0].{field}")  # the field, or its element, named


def test_assumptions_not_a_list_of_strings(tmp_path):
    def edit(doc):
        doc["assumptions"] = [["a"]]

    _report(tmp_path, _edit_results(tmp_path, edit), "assumptions[0] = ['a']")


@pytest.mark.parametrize("replay", [[1.0, 2.0], pytest.param("x", marks=pytest.mark.long),  # a report each (about 8 s)
                                    pytest.param(3, marks=pytest.mark.long)])
def test_a_results_config_whose_replay_is_not_a_table_is_reported(tmp_path, replay):
    # found by the JSON fuzz (benchmarks/fuzz.py --mode json --seed 23, 2026-12-22): config.replay a long
    # array made the replay section call .get on a list (an internal error); config is free-form settings,
    # so a replay that is not a table gives no given values and the report is written
    def edit(doc):
        doc.setdefault("config", {})["replay"] = replay

    r = runner.invoke(app, ["report", str(_edit_results(tmp_path, edit)), "--out", str(tmp_path / "rep"),
                            "--dpi", "30"])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "rep" / "replay.html").is_file()
