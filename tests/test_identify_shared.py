"""``logtool identify --json`` on every shared real log (../shared/logs, skipped when absent), issue 18:
the contract keys of every loop, a verdict or a refusal naming its physical cause for every loop, no
accepted model that breaks the rules, and remedies that lead somewhere: each remedy the output gives,
followed, ends in a model ``evaluate`` replays or in a refusal with no further remedy, in a few steps and
without a cycle.

Every log is identified once (a module fixture); a remedy with ``args`` is followed by identifying again
with them (tests/remedy_chains.py)."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.formats.model import LOOP_VERDICTS
from tests.remedy_chains import PHYSICAL, follow_remedies, identify_json

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "logs"
SHARED_LOGS = sorted(p.name for p in SHARED.glob("copter-*.bin")) if SHARED.is_dir() else []
#: the one shared log with no airborne stretch (0.4 s of data, ../shared/logs/README.md)
NOT_AIRBORNE = "copter-4.6.2-short.bin"
#: the contract of `identify --json` (issue 18, "The contract bars and users rely on"), per loop
LOOP_KEYS = ("loop", "input", "output", "ts_s", "verdict", "verdict_reasons", "dc_gain", "dc_gain_ci95", "t63_s",
             "delay_s", "fit_validation_pct", "fit_static_baseline_pct", "coherent_band_hz")

pytestmark = pytest.mark.skipif(not SHARED_LOGS, reason=f"{SHARED} is absent (real logs are not part of a "
                                                        "user's clone)")


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> dict:
    """Each shared log identified with the defaults: ``{name: (exit code, JSON, model path)}``."""
    d = tmp_path_factory.mktemp("shared-identify")
    return {name: identify_json(SHARED / name, (), d) for name in SHARED_LOGS}


def _airborne(identified):
    return {k: v for k, v in identified.items() if k != NOT_AIRBORNE}


def test_every_loop_has_the_contract_keys(identified):
    for name, (_code, doc, _) in identified.items():
        assert "preferred_loop" in doc, name
        assert [lp["loop"] for lp in doc["loops"]] == ["position", "velocity", "thrust"], name
        for lp in doc["loops"]:
            missing = [k for k in LOOP_KEYS if k not in lp]
            assert not missing, (name, lp["loop"], missing)
            for k in ("dc_gain_ci95", "coherent_band_hz"):
                assert lp[k] is None or (len(lp[k]) == 2 and lp[k][0] <= lp[k][1]), (name, lp["loop"], k, lp[k])


def test_the_copter_logs_with_an_airborne_stretch_are_identified(identified):
    # issue 18, "Done when", first bullet: the seven shared copter logs with an airborne stretch
    assert len(_airborne(identified)) == 7 or len(SHARED_LOGS) != 8
    for name, (code, doc, _) in _airborne(identified).items():
        assert code == 0, (name, doc.get("error"))
        for lp in doc["loops"]:
            where = (name, lp["loop"], lp["verdict_reasons"])
            assert lp["verdict"] in LOOP_VERDICTS and lp["verdict_reasons"], where
            if lp["verdict"] == "refused":
                assert PHYSICAL.search(lp["verdict_reasons"][0]), where
            if lp["verdict"] == "tracks":
                assert lp["tracking_error_rms"] is not None and lp["lag_bound_s"] is not None, where
            if lp["verdict"] == "accepted":
                # none accepted with a negative DC gain, a real pole below -0.5, or losing to a baseline
                assert lp["dc_gain"] > 0, where
                assert not any(abs(im) < 1e-9 and re_ < -0.5 for re_, im in lp["poles"]), where
                assert lp["fit_validation_pct"] > max(lp["fit_static_baseline_pct"],
                                                      lp["fit_delay_baseline_pct"]), where
                assert lp["margin_static"] > 0 and lp["margin_delay"] > 0, where


def test_an_old_log_names_its_throttle_throut(identified):
    # ArduCopter 3.3 logs the throttle out as CTUN.ThrOut, 0..1 (../shared/logs/README.md, "CTUN fields")
    name = "copter-3.3-althold.bin"
    if name not in identified:
        pytest.skip(f"{name} is absent")
    thrust = identified[name][1]["loops"][2]
    assert thrust["input"] == "CTUN.ThrOut" and thrust["verdict"] != "refused", thrust["verdict_reasons"]
    assert 0.3 < thrust["u_offset"] + (thrust["hover_thrust"] or 0) < 0.8, thrust  # hover throttle, 0..1


def test_each_loop_is_taken_on_its_stretch(identified):
    # copter-3.4.4-rc1: STABILIZE 233-309 s, then ALT_HOLD 311-370 s (its candidate segments); in STABILIZE the
    # altitude command does not move, so the position and velocity loops are taken on the ALT_HOLD stretch
    # (59 s after its margins), the thrust loop on the longer STABILIZE one (the pilot's throttle, 76 s)
    name = "copter-3.4.4-rc1.bin"
    if name not in identified:
        pytest.skip(f"{name} is absent")
    pos, vel, thrust = identified[name][1]["loops"]
    for lp in (pos, vel):
        assert 55 < lp["airborne_s"] < 62 and lp["command_std"] > 0.05, lp["verdict_reasons"]
    assert 72 < thrust["airborne_s"] < 80, thrust["airborne_s"]


def test_a_remedy_names_the_stretch_where_the_command_moves(identified):
    # copter-3.3-althold: the altitude command is still for most of its first 150 s, then stepped
    name = "copter-3.3-althold.bin"
    if name not in identified:
        pytest.skip(f"{name} is absent")
    pos = identified[name][1]["loops"][0]
    assert pos["verdict"] == "refused" and pos["excited_window_s"] is not None, pos["verdict_reasons"]
    lo, hi = pos["excited_window_s"]
    assert pos["remedy"]["args"] == ["--from", f"{lo:.2f}", "--to", f"{hi:.2f}"], pos["remedy"]
    assert "--from" in pos["verdict_reasons"][0], pos["verdict_reasons"]


def test_a_log_without_an_airborne_stretch_still_reports_its_loops(identified):
    if NOT_AIRBORNE not in identified:
        pytest.skip(f"{NOT_AIRBORNE} is absent")
    code, doc, out = identified[NOT_AIRBORNE]
    assert code == 1 and doc["model_file"] is None and not out.exists()
    assert "0.4 s of data" in doc["error"] and "no remedy in this log" in doc["error"], doc["error"]
    assert doc["remedy"] is None and doc["preferred_loop"] is None
    for lp in doc["loops"]:
        assert lp["verdict"] == "refused" and "airborne time 0.0 s" in lp["verdict_reasons"][0], lp
        assert lp["remedy"] is None


@pytest.mark.parametrize("log", SHARED_LOGS)
def test_every_remedy_leads_to_a_replay_or_a_final_refusal(log, identified, tmp_path):
    chains = follow_remedies(SHARED / log, identified[log], tmp_path)
    assert chains, log
    for chain in chains:
        end = chain[-1]
        assert end.startswith(("evaluate replays", "evaluate refuses", "identify refuses")), chain


def test_each_keeps_the_loops_of_a_log_without_an_altitude_model(tmp_path):
    logs = [SHARED / NOT_AIRBORNE, SHARED / "copter-3.6.4-auto-mission.bin"]
    if not all(p.exists() for p in logs):
        pytest.skip("the two shared logs are absent")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = CliRunner().invoke(app, ["identify", *map(str, logs), "--each", "--out", str(tmp_path / "m")])
    assert r.exit_code == 1 and "1 of 2 logs identified" in r.stdout, r.output
    assert "no remedy in this log" in r.stderr, r.stderr
    # both flights' verdicts are in the consistency table, the 0.4-s log's refusals first
    rows = {ln.split("│")[1].strip(): ln for ln in r.stdout.splitlines() if ln.startswith("│") and
            ln.split("│")[1].strip() in ("position", "velocity", "thrust")}
    assert set(rows) == {"position", "velocity", "thrust"}, r.stdout
    assert all("refused," in ln for ln in rows.values()), rows
