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


# Section 4.1.4 on the seed plants as measured (drop-off, 0.4 kg, the replay's 0.02 m noise, seed 0):
# (E_M m, T_C s) per controller, ``pid`` the row's baseline; None: the run is unstable
# (Table 2.1's PID on the seed FOPTD: closed-loop spectral radius 1.17).  From
# ``logtool evaluate --plant P --scenario S --load 0.4 --controllers autopilot,B,mrac,dmc,admc,admc-smooth``.
MEASURED = {
    ('seed-arx', 'input-step', 'pid'): {
        'autopilot': (0.541, 0.24), 'pid': (0.229, 0.31), 'mrac': (0.228, 0.29), 'dmc': (0.248, 0.29), 'admc': (0.246, 0.29), 'admc-smooth': (0.429, 2.03)},
    ('seed-arx', 'input-step', 'pid-table-2.1'): {
        'autopilot': (0.541, 0.24), 'pid': (0.1, 0.0), 'mrac': (0.099, 0.0), 'dmc': (0.248, 0.29), 'admc': (0.246, 0.29), 'admc-smooth': (0.429, 2.03)},
    ('seed-arx', 'output-step', 'pid'): {
        'autopilot': (0.541, 0.0), 'pid': (0.51, 0.17), 'mrac': (0.51, 0.15), 'dmc': (0.508, 0.39), 'admc': (0.51, 0.39), 'admc-smooth': (0.492, 1.45)},
    ('seed-arx', 'output-step', 'pid-table-2.1'): {
        'autopilot': (0.541, 0.0), 'pid': (0.497, 0.08), 'mrac': (0.497, 0.08), 'dmc': (0.508, 0.39), 'admc': (0.51, 0.39), 'admc-smooth': (0.492, 1.45)},
    ('seed-arx', 'parameter-change', 'pid'): {
        'autopilot': (0.064, 0.0), 'pid': (0.069, 0.0), 'mrac': (0.069, 0.0), 'dmc': (0.069, 0.0), 'admc': (0.071, 0.0), 'admc-smooth': (0.083, 0.0)},
    ('seed-arx', 'parameter-change', 'pid-table-2.1'): {
        'autopilot': (0.064, 0.0), 'pid': (0.09, 0.0), 'mrac': (0.088, 0.0), 'dmc': (0.069, 0.0), 'admc': (0.071, 0.0), 'admc-smooth': (0.083, 0.0)},
    ('seed-foptd', 'input-step', 'pid'): {
        'autopilot': (0.542, 0.23), 'pid': (0.237, 0.26), 'mrac': (0.237, 0.26), 'dmc': (0.224, 0.22), 'admc': (0.224, 0.22), 'admc-smooth': (0.462, 2.08)},
    ('seed-foptd', 'input-step', 'pid-table-2.1'): {
        'autopilot': (0.542, 0.23), 'pid': (None, None), 'mrac': (None, None), 'dmc': (0.224, 0.22), 'admc': (0.224, 0.22), 'admc-smooth': (0.462, 2.08)},
    ('seed-foptd', 'output-step', 'pid'): {
        'autopilot': (0.542, 0.0), 'pid': (0.515, 0.13), 'mrac': (0.515, 0.13), 'dmc': (0.516, 0.11), 'admc': (0.515, 0.1), 'admc-smooth': (0.535, 1.91)},
    ('seed-foptd', 'output-step', 'pid-table-2.1'): {
        'autopilot': (0.542, 0.0), 'pid': (None, None), 'mrac': (None, None), 'dmc': (0.516, 0.11), 'admc': (0.515, 0.1), 'admc-smooth': (0.535, 1.91)},
    ('seed-foptd', 'parameter-change', 'pid'): {
        'autopilot': (0.064, 0.0), 'pid': (0.072, 0.0), 'mrac': (0.072, 0.0), 'dmc': (0.077, 0.0), 'admc': (0.079, 0.0), 'admc-smooth': (0.076, 0.0)},
    ('seed-foptd', 'parameter-change', 'pid-table-2.1'): {
        'autopilot': (0.064, 0.0), 'pid': (None, None), 'mrac': (0.09, 0.0), 'dmc': (0.077, 0.0), 'admc': (0.079, 0.0), 'admc-smooth': (0.076, 0.0)},
}

STATUS = {
    'ADMC < MRAC < PID in E_M and T_C (seed-arx, input-step, PID pid)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-arx, input-step, PID pid-table-2.1)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-arx, output-step, PID pid)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-arx, output-step, PID pid-table-2.1)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-arx, parameter-change, PID pid)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-arx, parameter-change, PID pid-table-2.1)': 'partly',
    'ADMC < MRAC < PID in E_M and T_C (seed-foptd, input-step, PID pid)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-foptd, input-step, PID pid-table-2.1)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-foptd, output-step, PID pid)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-foptd, output-step, PID pid-table-2.1)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-foptd, parameter-change, PID pid)': 'not reproduced',
    'ADMC < MRAC < PID in E_M and T_C (seed-foptd, parameter-change, PID pid-table-2.1)': 'not reproduced',
}


def test_section_4_1_4_as_measured(result):
    got = {}
    for r in result.records:
        name = "pid" if r["controller"] == r["baseline"] else r["controller"]
        got.setdefault((r["plant"], r["scenario"], r["baseline"]), {})[name] = (
            r["max_error_m"] if r["stable"] else None, r["compensation_time_s"] if r["stable"] else None)
    assert set(got) == set(MEASURED)
    for key, want in MEASURED.items():
        for name, (em, tc) in want.items():
            g_em, g_tc = got[key][name]
            if em is None:
                assert g_em is None, (key, name, g_em)
                continue
            assert g_em == pytest.approx(em, abs=0.002), (key, name, g_em)
            assert g_tc == pytest.approx(tc, abs=0.02), (key, name, g_tc)  # 2 samples of 0.01 s
    statuses = {r.claim: r.status for r in result.rows if r.section == "section 4.1.4"}
    assert statuses == STATUS
