"""The report's seed-reproduction section (logtool.report.reproduce_section): status and summary first, the
detail folded in ``<details>``."""

from __future__ import annotations

import json
import re
from io import StringIO

import pandas as pd

from logtool.report import data as D
from logtool.report import reproduce_section as RP
from logtool.report.build import _Figures

ROWS = [
    {"claim": "The ARX(2,2,1) fit of the altitude loop exceeds 85 %", "section": "2.4.3", "seed_value": "88.1 %",
     "logtool_value": "87.6 %", "status": "reproduced", "why": "within the stated tolerance"},
    {"claim": "ADMC halves the steady-state error after a 0.3 kg drop", "section": "4.4.1", "seed_value": "0.15 m",
     "logtool_value": "0.21 m", "status": "partly", "why": "the trend holds, the size does not"},
    {"claim": "MRAC settles within 5 s", "section": "4.5.3", "seed_value": "4.2 s", "logtool_value": "7.9 s",
     "status": "not reproduced", "why": "slower on the identified plant"},
    {"claim": "Flight-test compute cost on the Pixhawk", "section": "4.6", "seed_value": "38 us",
     "logtool_value": "n/a", "status": "not comparable", "why": "measured on another machine"},
    {"claim": "DMC's horizon p = 78 from eq. 3.103", "section": "3.2.10", "seed_value": "78",
     "logtool_value": "78", "status": "reproduced", "why": "same formula"},
]


def _inputs(tmp_path, n_files: int = 1) -> D.ReportInputs:
    paths = []
    for i in range(n_files):
        p = tmp_path / f"reproduce{i}.json"
        p.write_text(json.dumps({"schema": "logtool.reproduce", "schema_version": 1, "rows": ROWS}))
        paths.append(p)
    return D.load_inputs(paths)


def test_the_summary_and_status_come_first_and_the_detail_is_folded(tmp_path):
    html = RP.reproduce_section(_inputs(tmp_path), _Figures(dpi=30))
    # the counts of ROWS above, by hand: 2 reproduced, 1 partly, 1 not reproduced, 1 not comparable
    summary = "reproduce0.json:</b> 2 reproduced, 1 partly, 1 not reproduced, 1 not comparable (5 claims)."
    status_at, details_at = html.index('id="reproduce-status-0"'), html.index("<details>")
    assert html.index(summary) < status_at < details_at
    # the status table: status first, the claim, the section; none of the detail's values
    (status_table,) = pd.read_html(StringIO(html[:details_at]))
    assert list(status_table.columns) == ["Status", "Claim", "Section"]
    assert status_table["Status"].tolist() == [r["status"] for r in ROWS]
    before = html[:details_at]
    assert all(r["why"] not in before and r["seed_value"] not in before for r in ROWS[:3])
    # the detail: inside <details>, its status column first too, every value there
    detail = re.search(r"<details><summary>(.*?)</summary>(.*?)</details>", html, re.S)
    assert detail is not None and "(5 claims)" in detail.group(1)
    (table,) = pd.read_html(StringIO(detail.group(2)))
    assert list(table.columns) == ["Status", "Claim", "Section", "Seed", "logtool", "Why"]
    assert table["Why"].tolist() == [r["why"] for r in ROWS]


def test_each_status_has_its_colour_class_and_never_wraps(tmp_path):
    html = RP.reproduce_section(_inputs(tmp_path), _Figures(dpi=30))
    for status, cls in (("reproduced", "status pass"), ("partly", "status warn"),
                        ("not reproduced", "status fail"), ("not comparable", "status")):
        assert f'<span class="{cls}">{status}</span>' in html, status
    # nothing scrolls sideways: the section's cells wrap, its tables take the window's width, the status does not
    assert ".reproduce td, .reproduce td.wrap { white-space: normal;" in html
    assert ".reproduce span.status { white-space: nowrap; }" in html and ".reproduce .wide { overflow-x: visible; }" in html


def test_two_reproduce_files_have_tables_of_their_own(tmp_path):
    html = RP.reproduce_section(_inputs(tmp_path, 2), _Figures(dpi=30))
    ids = re.findall(r'<table id="([^"]+)"', html)
    assert ids == ["reproduce-status-0", "reproduce-detail-0", "reproduce-status-1", "reproduce-detail-1"]
    assert html.count("<details>") == 2


def test_the_summary_line_counts_every_status():
    assert RP.summary_line([]) == "0 reproduced, 0 partly, 0 not reproduced, 0 not comparable (0 claims)."
    assert RP.summary_line(ROWS[:2]) == "1 reproduced, 1 partly, 0 not reproduced, 0 not comparable (2 claims)."
