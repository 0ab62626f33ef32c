"""`logtool identify` on the real ALT_HOLD flight (../shared/logs, skipped when absent).

copter-3.3-althold.bin: ALT_HOLD from 16.41 s to 244.93 s (MODE messages;
../shared/logs/README.md).  The summary must give the ARX221 validation fit
beside its static baseline.
"""

from __future__ import annotations

import json
import re

from typer.testing import CliRunner

from logtool.cli import app

from tests.conftest import real_log


def test_real_althold(tmp_path):
    log = real_log("copter-3.3-althold.bin")
    out = tmp_path / "m.json"
    r = CliRunner().invoke(app, ["identify", str(log), "--output", "CTUN.Alt", "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    doc = json.loads(out.read_text())
    for a, b in doc["source"]["segments"]:
        assert 16.3 <= a < b <= 244.9, doc["source"]["segments"]
    assert "ALT_HOLD" in doc["source"]["segment_choice"]
    f = doc["fit_percent"]
    assert "validation_static_baseline" in f and "validation" in f
    # the summary shows both figures, side by side
    row = next(ln for ln in r.stdout.splitlines() if "ARX, free-run" in ln)
    assert f"{f['validation']:.1f}%" in row
    row = next(ln for ln in r.stdout.splitlines() if "static baseline" in ln)
    assert f"{f['validation_static_baseline']:.1f}%" in row
    assert re.search(r"baseline: the dynamic model .* (beats|does NOT beat) the static baseline", r.stdout)
    assert re.search(r"verdict: (ACCEPTED|CAUTION|REJECTED)", r.stdout)
    # command -> altitude: the static relation is kept (DC gain near 1, seed eq. 2.54-2.55 style)
    assert 0.8 < doc["arx"]["dc_gain"] < 1.2
    assert set(doc["offset_study"]) == {"segment", "constant", "common", "means", "none"}


def test_real_untrimmed_interval_shown(tmp_path):
    log = real_log("copter-3.3-althold.bin")
    out = tmp_path / "m.json"
    r = CliRunner().invoke(app, ["identify", str(log), "--output", "CTUN.Alt", "--no-trim", "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    doc = json.loads(out.read_text())
    assert len(doc["source"]["segments"]) == 1
    a, b = doc["source"]["segments"][0]
    assert 16.3 <= a < b <= 244.9
