"""``logtool reproduce``: the seed's claims beside logtool's values, pinned to what logtool measures.

These tests pin logtool's values with tolerances and the status each row gets
from them; they assert nothing about whether the seed *should* be reproduced.
Table 4.4's ratio is a timing and is never asserted.
"""

from __future__ import annotations

import json
import re

import numpy as np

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


def test_table_2_3_from_zero_on_the_printed_data():
    r = R.table_2_3()
    # Figure 2.13's 24 samples only, from Table 2.3's initial values (0): far from -1.801 / 0.811; from the
    # identified model they pull a1, a2 to -1.904 / 0.920.  No refinement on ARX221's own output (circular).
    assert r.logtool_value == ("from 0: a1 -0.316, a2 -0.617, b1 0.0010, b2 0.0011; "
                               "from eq. 2.54-2.55: a1 -1.904, a2 0.920")
    assert r.status == "not reproduced"
    assert "contradicts eq. 2.55 (b1 0, b2 0.01)" in r.why and "own" not in r.why


def test_eq_3_72_is_another_plant():
    r = R.eq_3_72()
    # 0.01 / (1 - 1.8 + 0.86) = 0.167 against 0.01 / (1 - 1.8 + 0.81) = 1
    assert "DC gain 1.000" in r.logtool_value and "DC gain 0.167" in r.logtool_value
    assert r.status == "not reproduced"


def test_section_3_2_10_from_rest():
    r = R.section_3_2_10()
    # unit step at sample 1, DMC and ARX221 at rest at 0 before it (no hidden move in the reset):
    # inside 2 % from sample 140, inside +/-0.15 m from 64; the peak 1.415 m
    assert r.logtool_value == "140 samples (2 % band), 64 samples (+/-0.15 m band); overshoot 41.5 %"
    assert r.status == "not reproduced"


def test_dmc_trends_and_tracking():
    a = R.alpha_trend()
    assert a.status == "reproduced" and "alpha 0.9: overshoot 4.9 %, rise 22 samples" in a.logtool_value
    u = R.p65_undershoot()
    assert u.status == "not reproduced" and u.logtool_value == "undershoot 0.0000 m (c 5), 0.0000 m (c 10)"
    ramp, sine = R.tracking()
    # noise-free RMS tracking errors over 20 s: the SIMC PID tracks both closer than DMC p 5 c 5
    assert ramp.logtool_value == "RMS error DMC 0.0132 m, PID 0.0025 m" and ramp.status == "not reproduced"
    assert sine.logtool_value == "RMS error DMC 0.0207 m, PID 0.0044 m" and sine.status == "not reproduced"


def test_rls_and_mrac_tuning():
    r = R.section_3_1_9()
    assert r.logtool_value == ("samples to 1 %: from 0 123 (rho 1: 464); after the change 31 (lambda 0.95: 22, "
                               "lambda 1: 558)")
    assert r.status == "reproduced"
    m = R.mrac_c_tuning()
    # overshoot of a unit step falls as C grows (39.3 / 37.6 / 19.4 / 13.3 %): adaptation shrinks the PID's push
    assert "C 0.1: overshoot 37.6 %" in m.logtool_value and "C 10: overshoot 13.3 %" in m.logtool_value
    assert m.status == "not reproduced"


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_table_4_4_is_not_comparable(result):
    r = _row(result, "ADMC costs")
    assert (r.logtool_value, r.status) == ("not measured", "not comparable")
    assert all(x["step_time_us"] is None for x in result.records)
    with_ratio = R.table_4_4([{"controller": "admc", "step_time_us": 40.0}, {"controller": "pid",
                                                                            "step_time_us": 10.0}], True)
    assert with_ratio.status == "not comparable" and with_ratio.logtool_value == "40.0 / 10.0 us = 4.0"


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_rows_round_trip_statuses_and_numbers(result):
    d = result.to_dict()
    back = R.Reproduction.from_dict(json.loads(json.dumps(d)))
    assert back.rows == result.rows
    assert {r.status for r in result.rows} <= set(R.STATUSES)
    n_order = len(R.PLANTS) * len(R.SAMPLE_TIMES) * (len(R.LOAD_SCENARIOS) * len(R.BASELINES) + 1)
    assert sum(r.section == "section 4.1.4" for r in result.rows) == n_order
    for r in result.rows:  # every row's why gives its numbers
        assert re.search(r"\d\.\d", r.why), r
    sections = " ".join(r.section for r in result.rows)
    for s in ("3.1.9", "3.2.10", "3.2.11", "4.1.2", "4.1.3", "Table 4.3", "Fig. 4.48", "5.1", "eq. 3.72",
              "Table 2.3", "Table 4.4"):
        assert s in sections, s
    with pytest.raises(ValueError, match="status"):
        R.ClaimRow("c", "s", "1", "2", "maybe", "w")


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_figure_4_2_traces(result):
    f = result.figure_4_2
    assert f["change_t_s"] == 10.0 and len(f["panels"]) == 2
    for p in f["panels"]:
        assert len(p["t_s"]) == len(p["k"]) == len(p["a1_hat"])
        assert p["a1_true"][0] == pytest.approx(-1.8) and p["a1_true"][1] == pytest.approx(-1.7625, abs=1e-4)


@pytest.fixture()
def one_seed(monkeypatch):
    """The CLI runs with one seed (the rows' logic is tested on three above), and its second run in a
    test reuses the first's reproduction (each takes half a minute; the CLI's printing is under test)."""
    monkeypatch.setattr(R, "SEEDS", (0,))
    made = []
    real = R.run_reproduction

    def once(**kw):
        if not made:
            made.append((kw, real(**kw)))
        assert made[0][0] == kw, (made[0][0], kw)
        return made[0][1]

    monkeypatch.setattr(R, "run_reproduction", once)


@pytest.mark.long  # the reproduction with one seed through the CLI (about 13 s); the rows' own tests above are its fast form
def test_cli_json_and_table(tmp_path, one_seed):
    r = runner.invoke(app, ["reproduce", "--json", "--no-timing", "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    rows = json.loads(r.stdout)
    assert isinstance(rows, list) and rows
    assert all(set(x) == {"claim", "section", "seed_value", "logtool_value", "status", "why"} for x in rows)
    assert all(x["status"] in R.STATUSES for x in rows)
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


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_report_has_the_reproduction_section(result, tmp_path):
    from logtool._jsonio import write_json
    from logtool.report import build_report

    path = write_json(tmp_path / "reproduce.json", result.to_dict(), *R.SCHEMA)
    index = build_report([path], tmp_path / "report")
    page = (index.parent / "replay.html").read_text()  # the replays' and the reproduction's own page
    assert 'id="reproduce"' in page and "Seed reproduction" in page and "Table 3.1" in page
    assert 'href="replay.html"' in index.read_text()
    assert (tmp_path / "report" / "figures" / "reproduce_k_a1.png").is_file()
    assert (tmp_path / "report" / "reproduce.csv").is_file()


# Section 4.1.4 on the seed plants as measured (drop-off, 0.4 kg, the replay's 0.02 m noise, seeds 0-2):
# means over the seeds of the measured E_M (m) per controller, ``pid`` the row's baseline.
MEASURED_EM = {
    ("seed-arx", "input-step", 0.01, "pid"): {"admc": 0.255, "mrac": 0.234, "pid": 0.235},
    ("seed-arx", "parameter-change", 0.01, "pid"): {"admc": 0.258, "mrac": 0.232, "pid": 0.234},
    ("seed-foptd", "input-step", 0.01, "pid"): {"admc": 0.216, "mrac": 0.232, "pid": 0.232},
    ("seed-arx", "input-step", 0.025, "pid-zn"): {"admc": 0.237, "mrac": 0.126},
}
#: the rows whose status is not "not reproduced" (every other section 4.1.4 row is)
PARTLY = {"ADMC < MRAC < PID in E_M and T_C (seed-arx, input-step, 0.025 s, PID pid-table-2.1)"}


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_section_4_1_4_as_measured(result):
    recs = [r for r in result.records if not r.get("fed_forward") and r.get("load_kg") == R.LOAD_KG]
    assert {r["ts_s"] for r in recs} == {0.01, 0.025} and {r["seed"] for r in recs} == set(R.SEEDS)
    assert {r["baseline"] for r in recs} == {None, "pid", "pid-zn", "pid-table-2.1"}
    for (plant, scen, ts, base), want in MEASURED_EM.items():
        sel = [r for r in recs if r["plant"] == plant and r["scenario"] == scen and r["ts_s"] == ts]
        by = R._by_controller(sel, base)
        for name, em in want.items():
            got = np.mean([r["max_error_m"] for r in by[name] if r["stable"]])
            assert got == pytest.approx(em, abs=0.002), (plant, scen, ts, base, name, got)
    statuses = {r.claim: r.status for r in result.rows if r.section == "section 4.1.4"}
    assert {c for c, s in statuses.items() if s != "not reproduced"} == PARTLY, statuses
    # the combined load: 0.3 and 0.4 kg differ, and the unstable Table 2.1 PID on the FOPTD is no order
    row = _row(result, "(seed-foptd, input-step, 0.01 s, PID pid-table-2.1)")
    assert "pid-table-2.1 in 3 of 3 seeds (limit_cycle from 0.24 s), so no order" in row.why
    tie = _row(result, "(seed-arx, output-step, 0.01 s, PID pid)")
    assert "E_M ADMC ~ MRAC ~ PID" in tie.why  # the output step's E_M is the step: ties are ties


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_feed_forward_rows(result):
    # the release fed forward (eq. 3.87): ADMC well below MRAC and PID, which tie
    row = _row(result, "(seed-arx, input-step, 0.01 s, PID pid, release fed forward)")
    assert "E_M ADMC < MRAC ~ PID (0.171 / 0.234 / 0.235 m)" in row.why, row.why


@pytest.mark.long  # the whole reproduction, every seed (about a minute); test_cli_json_and_table is its fast form
def test_supervisor_in_noise(result):
    row = _row(result, "The RLS supervisor sees the load")
    # noise-free: right-signed k in every seed (after the force's wrong-way transient), no false alarm;
    # with noise the equation-error RLS raises false alarms and never finds the drop-off
    assert "noise 0 m: false alarms 0.0 % of the hover, right-signed k after 4.59 s (3 of 3 seeds)" in \
        row.logtool_value
    assert "usable (every seed detects, false alarms under 1 %) at noise 0 m;" in row.why
    assert row.status == "partly"
