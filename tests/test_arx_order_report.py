"""An ARX of another order end to end (identify --na 3 --nb 3, evaluate, report), and report --jobs."""

from __future__ import annotations

import json
import re
from io import StringIO
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from logtool.cli import app

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = SAMPLES / "pid_300g_s1.bin"
runner = CliRunner()


@pytest.fixture(scope="module")
def arx331(tmp_path_factory) -> dict:
    """ARX331 identified on a bundled flight, replayed with PID, and the files' paths."""
    d = tmp_path_factory.mktemp("arx331")
    model = d / "pid.model.json"
    r = runner.invoke(app, ["identify", str(LOG), "--na", "3", "--nb", "3", "--out", str(model)])
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(app, ["evaluate", str(model), "--controllers", "pid", "--no-timing", "--out", str(d / "ev")])
    assert r.exit_code == 0, r.stderr
    return {"dir": d, "model": model, "results": d / "ev" / "results.json"}


def _table(html: str, table_id: str) -> pd.DataFrame:
    m = re.search(rf'<table id="{table_id}">.*?</table>', html, re.S)
    assert m, f"no table {table_id}"
    return pd.read_html(StringIO(m.group(0)))[0]


@pytest.mark.long  # identify, evaluate and report end to end (about 25 s)
def test_arx331_coefficients_reach_the_report_table(arx331):
    doc = json.loads(arx331["model"].read_text())
    assert doc["preferred"] in ("arx", "refined")
    sec = doc[doc["preferred"]]
    assert (sec["na"], sec["nb"], len(sec["a"]), len(sec["b"])) == (3, 3, 3, 3)
    # the RLS section tracks every coefficient of that order
    assert all(k in doc["rls"] for k in ("a1", "a2", "a3", "b1", "b2", "b3"))
    out = arx331["dir"] / "rep"
    r = runner.invoke(app, ["report", str(arx331["results"]), str(arx331["model"]), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    # the coefficients are on the model file's own page (report/model_page.py)
    (page,) = (out / "models").glob("*.html")
    t = _table(page.read_text(), "arx-0")
    cols = ["a1", "a2", "a3", "b1", "b2", "b3"]
    assert all(c in t.columns for c in cols), list(t.columns)
    want = sec["a"] + sec["b"]
    got = [float(t[c].iloc[0]) for c in cols]
    # the table prints 4 decimals (H.fmt(x, 4))
    assert got == pytest.approx(want, abs=5e-5), (got, want)
    assert float(t["Sample time (s)"].iloc[0]) == pytest.approx(doc["ts_s"])


@pytest.mark.long  # the same report built with one and two jobs (about 50 s)
def test_report_jobs_gives_the_same_bytes(arx331):
    """--jobs 2 draws the figures in two processes; every file of the report is the same as with --jobs 1."""
    from logtool.report import build_report

    inputs = [arx331["results"], arx331["model"]]
    command = ["logtool", "report", "fixed"]  # the footer records the command; the same for both
    one = build_report(inputs, arx331["dir"] / "j1", command=command, jobs=1).parent
    two = build_report(inputs, arx331["dir"] / "j2", command=command, jobs=2).parent
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert len([f for f in files if f.suffix == ".png"]) >= 5
    for f in files:
        assert (one / f).read_bytes() == (two / f).read_bytes(), f


def test_report_jobs_refuses_zero(arx331, tmp_path):
    r = runner.invoke(app, ["report", str(arx331["model"]), "--out", str(tmp_path / "r"), "--jobs", "0"])
    assert r.exit_code == 1 and "--jobs 0" in r.stderr, r.stderr
    assert not (tmp_path / "r").exists()
