"""``logtool reproduce``: the seed's claims beside logtool's values, pinned to what logtool measures.

These tests pin logtool's values with tolerances and the status each row gets
from them; they assert nothing about whether the seed *should* be reproduced.
Table 4.4's ratio is a timing and is never asserted.
"""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from logtool.cli.app import app
from logtool.replay import reproduce as R

runner = CliRunner()


@pytest.fixture(scope="module")
def result():
    return R.run_reproduction(timing=False)


def _row(result, claim_part: str):
    rows = [r for r in result.rows if claim_part in r.claim]
    assert len(rows) == 1, [r.claim for r in result.rows]
    return rows[0]


def test_table_3_1():
    r = R.table_3_1()
    # eq. 3.105-3.106 on eq. 3.107 at 0.01 s: k = 5 + 1, p = 72 + 6 (Table 3.1)
    assert (r.logtool_value, r.status) == ("p 78, c 5", "reproduced")


def test_eq_3_110_two_point_foptd():
    r = R.eq_3_110()
    # ARX221 at 0.01 s: crossings 0.117 / 0.223 s (the seed reads 0.12 / 0.22), tau 0.151 s, delay 0.057 s
    assert r.logtool_value == "t1 0.117 s, t2 0.223 s: tau 0.151 s, delay 0.057 s"
    assert r.status == "reproduced"  # within one 0.01-s sample of 0.142 / 0.063


def test_table_2_3_refinement():
    r = R.table_2_3()
    # Figure 2.13's 24 samples pull a1, a2 to -1.904 / 0.920; ARX221's own step response keeps -1.800 / 0.810
    assert r.logtool_value == ("Fig. 2.13 data: a1 -1.904, a2 0.920; ARX221 step response: a1 -1.800, a2 0.810")
    assert r.status == "partly"


def test_section_3_2_10_settling():
    r = R.section_3_2_10()
    # unit step, ARX221 at 0.01 s, p 5 c 5 r 0.5 alpha 0.7: inside +/-0.15 m from sample 83, inside 2 % from 160
    assert r.logtool_value == "160 samples (2 % band); 83 samples (+/-0.15 m band)"
    assert r.status == "partly"


def test_table_4_4_without_timing_is_not_measured(result):
    r = _row(result, "ADMC costs")
    assert (r.logtool_value, r.status) == ("not measured", "partly")
    assert all(x["step_time_us"] is None for x in result.records)


def test_rows_round_trip_and_statuses(result):
    d = result.to_dict()
    back = R.Reproduction.from_dict(json.loads(json.dumps(d)))
    assert back.rows == result.rows
    assert {r.status for r in result.rows} <= set(R.STATUSES)
    n_order = len(R.PLANTS) * len(R.LOAD_SCENARIOS) * len(R.BASELINES)
    assert sum(r.section == "section 4.1.4" for r in result.rows) == n_order
    with pytest.raises(ValueError, match="status"):
        R.ClaimRow("c", "s", "1", "2", "maybe", "w")


def test_figure_4_2_traces(result):
    f = result.figure_4_2
    assert f["change_t_s"] == 10.0 and len(f["panels"]) == 2
    for p in f["panels"]:
        assert len(p["t_s"]) == len(p["k"]) == len(p["a1_hat"])
        assert p["a1_true"][0] == pytest.approx(-1.8) and p["a1_true"][1] == pytest.approx(-1.7625, abs=1e-4)


def test_cli_json_and_table(tmp_path):
    r = runner.invoke(app, ["reproduce", "--json", "--no-timing", "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    rows = json.loads(r.stdout)
    assert isinstance(rows, list) and rows
    assert all(set(x) == {"claim", "section", "seed_value", "logtool_value", "status", "why"} for x in rows)
    assert all(x["status"] in ("reproduced", "partly", "not reproduced") for x in rows)
    doc = json.loads((tmp_path / "rep" / "reproduce.json").read_text())
    assert doc["schema"] == "logtool.reproduce" and doc["rows"] == rows
    r = runner.invoke(app, ["reproduce", "--no-timing"])
    assert r.exit_code == 0, r.stderr
    assert "Seed reproduction" in r.stdout and "Table 3.1" in r.stdout


def test_cli_refuses_an_out_that_is_a_file(tmp_path):
    f = tmp_path / "x"
    f.write_text("keep")
    r = runner.invoke(app, ["reproduce", "--out", str(f)])
    assert r.exit_code == 1 and "is a file" in r.stderr
    assert f.read_text() == "keep"


def test_report_has_the_reproduction_section(result, tmp_path):
    from logtool._jsonio import write_json
    from logtool.report import build_report

    path = write_json(tmp_path / "reproduce.json", result.to_dict(), *R.SCHEMA)
    index = build_report([path], tmp_path / "report")
    page = index.read_text()
    assert 'id="reproduce"' in page and "Seed reproduction" in page and "Table 3.1" in page
    assert (tmp_path / "report" / "figures" / "reproduce_k_a1.png").is_file()
    assert (tmp_path / "report" / "reproduce.csv").is_file()
