"""``logtool evaluate`` on a model file whose position loop (the replay's) ``tracks`` its command or is
``refused`` (issue 18, item 2): the model is not replayed, with the reason (the tracking error RMS and the
lag bound; the refusal's physical cause), the flights are still scored, ``--force`` replays the
command-to-altitude ARX labelled so."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app

ROOT = Path(__file__).resolve().parents[1]
FLIGHT = ROOT / "sample_logs" / "pid_300g_s1.bin"


def _run(*args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return CliRunner().invoke(app, [*map(str, args)])


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tracks") / "pid.model.json"
    r = _run("identify", FLIGHT, "--out", out)
    assert r.exit_code == 0, r.output
    return out


def _with_position(model: Path, tmp_path: Path, **loop) -> Path:
    """``model`` with its position loop's entries replaced by ``loop``."""
    doc = json.loads(model.read_text())
    pos = next(lp for lp in doc["loops"] if lp["loop"] == "position")
    pos.update(loop)
    p = tmp_path / f"{loop['verdict']}.model.json"
    p.write_text(json.dumps(doc))
    return p


TRACKS = dict(verdict="tracks", tracking_error_rms=0.0585, lag_bound_s=0.1,
              verdict_reasons=["the output tracks the command: error RMS 0.0585 m, lag at most 0.1 s"])
REFUSED = dict(verdict="refused", command_std=0.0288, remedy={"args": None, "why": "a new flight: fly steps"},
               verdict_reasons=["the command CTUN.DAlt moves too little to excite the position loop: std 0.0288 m "
                                "< 0.1 m over 221 s airborne; remedy: fly steps of the command"])


def test_the_sample_model_is_replayed(model):
    from logtool.formats.model import read_model_file
    from logtool.workflows.evaluate import replay_refusal

    # the control: the simulator's flight has an identified position loop, which evaluate replays
    pos = next(lp for lp in read_model_file(model).loops if lp.loop == "position")
    assert pos.verdict in ("accepted", "caution")
    assert replay_refusal(read_model_file(model)) is None


def test_a_tracking_position_loop_is_not_replayed_and_the_flight_is_scored(model, tmp_path):
    m = _with_position(model, tmp_path, **TRACKS)
    r = _run("evaluate", m, FLIGHT, "--controllers", "pid", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output
    said = [ln for ln in r.stderr.splitlines() if "not replayed" in ln]
    assert len(said) == 1 and "tracks its command" in said[0], r.stderr
    assert "error RMS 0.0585 m" in said[0] and "lag at most 0.1 s" in said[0] and "--force" in said[0], said[0]
    doc = json.loads((tmp_path / "ev" / "results.json").read_text())
    sources = {x["source"] for x in doc["records"]}
    assert "replay" not in sources and any(s.startswith("flight") for s in sources), sources
    assert doc["records"] and any("not replayed" in s for s in doc["skipped"])


def test_a_tracking_position_loop_alone_is_one_error_line(model, tmp_path):
    m = _with_position(model, tmp_path, **TRACKS)
    r = _run("evaluate", m, "--controllers", "pid", "--out", tmp_path / "ev")
    assert r.exit_code == 1
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("logtool: error:")]
    assert len(line) == 1 and "nothing to evaluate" in line[0] and "tracks its command" in line[0], r.stderr
    assert not (tmp_path / "ev").exists()


def test_force_replays_the_altitude_model_labelled(model, tmp_path):
    m = _with_position(model, tmp_path, **TRACKS)
    r = _run("evaluate", m, "--controllers", "pid", "--load", "0.3", "--force", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output
    assert "replayed with --force" in r.stderr, r.stderr
    recs = [x for x in json.loads((tmp_path / "ev" / "results.json").read_text())["records"]
            if x["source"] == "replay"]
    assert recs and all(x["note"].startswith("forced (--force): the position loop tracks its command") for x in recs)


def test_a_refused_position_loop_names_its_cause_and_remedy(model, tmp_path):
    from logtool.formats.model import read_model_file
    from logtool.workflows.evaluate import replay_refusal

    m = _with_position(model, tmp_path, **REFUSED)
    refusal = replay_refusal(read_model_file(m))
    assert "std 0.0288 m < 0.1 m" in refusal["reason"] and refusal["remedy"]["args"] is None, refusal
    r = _run("evaluate", m, FLIGHT, "--controllers", "pid", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output
    assert "the position loop, the replay's, is refused" in r.stderr and "0.0288 m" in r.stderr, r.stderr
