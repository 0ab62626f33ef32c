"""``logtool identify`` / ``evaluate`` on damaged and odd logs: the candidate segments and the reason
each is used or rejected, one-line refusals that name the cause, boots, non-copter logs, verdicts."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from tests import oddlogs
from test_report import report_text


def _run(*args):
    return CliRunner().invoke(app, [*map(str, args)])


def _error(r) -> str:
    assert r.exit_code == 1, (r.exit_code, r.output)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("logtool: error:")]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.output and "internal error" not in r.stderr
    return lines[0]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("odd-id")
    return {name: getattr(oddlogs, name)(d) for name in
            ("normal", "with_gap", "two_boots", "dalt_is_alt", "chatter", "plane", "stabilize_only",
             "short_holds", "flat_command", "mode_flips", "with_pscd")}


@pytest.fixture(scope="module")
def normal_model(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("normal-model") / "normal.model.json"
    r = _run("identify", logs["normal"], "--out", out)
    assert r.exit_code == 0, r.output
    return out


def test_gap_rejects_the_stretch_and_uses_a_part(logs, tmp_path):
    out = tmp_path / "m.json"
    r = _run("identify", logs["with_gap"], "--out", out)
    assert r.exit_code == 0, r.output
    assert "candidate segments" in r.stdout and "logging gap" in r.stdout
    seg = json.loads(out.read_text())["segments"]
    whole = [c for c in seg if "logging gap" in c["reason"]]
    assert len(whole) == 1 and whole[0]["status"] == "rejected"
    assert "30.0-s logging gap at 50.0 s" in whole[0]["reason"], whole[0]["reason"]
    used = [c for c in seg if c["status"] == "used"]
    assert len(used) == 1 and used[0]["t_end_s"] <= oddlogs.GAP_S[0] + 0.05
    assert [c["status"] for c in seg].count("usable") == 1  # the part after the gap, shorter


def test_dalt_copy_of_alt_refused(logs, tmp_path):
    r = _run("identify", logs["dalt_is_alt"], "--out", tmp_path / "m.json")
    line = _error(r)
    assert "the input copies the output" in line and "CTUN.DAlt" in line, line
    # the log has no other altitude command (no PSCD): no input or stretch given by hand mends it (issue 18, item 8)
    assert "no other is logged (PSCD)" in line and "no remedy in this log" in line and "--from" not in line, line
    assert "candidate segments" in r.stdout and "rejected" in r.stdout
    assert not (tmp_path / "m.json").exists()


def test_stabilize_only_refused_then_identified_as_throttle_plant(logs, tmp_path):
    r = _run("identify", logs["stabilize_only"], "--out", tmp_path / "m.json")
    line = _error(r)
    # no altitude-holding flight: no remedy that would lead to a model the replay takes (issue 18, item 8)
    assert "manual throttle (STABILIZE)" in line and "no remedy in this log" in line, line
    assert "throttle_out" not in line and "--from/--to" not in line, line
    # the loops are reported all the same, the thrust loop among them (issue 18, loops when the altitude fails)
    assert "the loops identified all the same" in r.stdout and "thrust: CTUN.ThO" in r.stdout, r.stdout
    rj = _run("identify", logs["stabilize_only"], "--out", tmp_path / "m.json", "--json")
    assert rj.exit_code == 1
    doc = json.loads(rj.stdout)
    assert doc["model_file"] is None and doc["remedy"] is None and "manual throttle" in doc["error"]
    assert [lp["loop"] for lp in doc["loops"]] == ["position", "velocity", "thrust"]
    assert not (tmp_path / "m.json").exists()
    # a user who asks for the throttle plant anyway gets it; evaluate refuses it with a remedy leading back
    out = tmp_path / "t.json"
    r = _run("identify", logs["stabilize_only"], "--input", "throttle_out", "--output", "climb_rate", "--out", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert "integrat" in doc["plant"] and doc["source"]["input"] == "CTUN.ThO"
    assert [c["status"] for c in doc["segments"]] == ["used"]
    # the replay closes an altitude loop: a throttle plant is refused with one line
    line = _error(_run("evaluate", out, "--controllers", "pid", "--out", tmp_path / "ev"))
    assert "manual-throttle plant" in line, line
    # its remedy, followed, ends in a refusal with no further remedy: no cycle back to the throttle plant
    from logtool.formats.model import read_model_file
    from logtool.workflows.evaluate import replay_refusal

    rem = replay_refusal(read_model_file(out))["remedy"]
    assert rem["args"] == ["--input", "CTUN.DAlt", "--output", "altitude"], rem
    rj = _run("identify", logs["stabilize_only"], *rem["args"], "--json", "--out", tmp_path / "back.json")
    assert rj.exit_code == 1 and json.loads(rj.stdout)["remedy"] is None, rj.stdout


def test_short_holds_are_too_short(logs, tmp_path):
    r = _run("identify", logs["short_holds"], "--out", tmp_path / "m.json")
    line = _error(r)
    assert "no usable segment" in line and "no remedy in this log" in line, line
    holds = [ln for ln in r.stdout.splitlines() if "ALT_HOLD" in ln]
    assert len(holds) == 2 and all("too short" in ln for ln in holds), r.stdout


def test_flat_command_has_no_excitation(logs, tmp_path):
    r = _run("identify", logs["flat_command"], "--out", tmp_path / "m.json")
    line = _error(r)
    # the command never moves: no stretch given by hand has more (issue 18, item 8: no dead-end remedy)
    assert "no command movement" in line and "no remedy in this log" in line and "--from" not in line, line


def test_mode_flips_merged_into_one_stretch(logs, tmp_path):
    out = tmp_path / "m.json"
    assert _run("identify", logs["mode_flips"], "--out", out).exit_code == 0
    seg = json.loads(out.read_text())["segments"]
    assert len(seg) == 1 and seg[0]["modes"] == "ALT_HOLD+LOITER" and seg[0]["status"] == "used", seg


def test_pscd_offered_and_identifies_the_same_loop(logs, tmp_path):
    ctun, pscd = tmp_path / "c.json", tmp_path / "p.json"
    r = _run("identify", logs["with_pscd"], "--out", ctun)
    assert r.exit_code == 0 and "PSCD.TPD -> PSCD.PD" in r.stdout, r.output
    assert "PSCD.TPD -> PSCD.PD" in json.loads(ctun.read_text())["segments"][0]["offers"]
    r = _run("identify", logs["with_pscd"], "--input", "PSCD.TPD", "--output", "PSCD.PD", "--out", pscd)
    assert r.exit_code == 0, r.output
    c, p = json.loads(ctun.read_text()), json.loads(pscd.read_text())
    # down = -up on both sides: the same poles, zeros and DC gain (the offset changes sign)
    assert p["arx"]["a"] == pytest.approx(c["arx"]["a"], abs=1e-6)
    assert p["arx"]["b"] == pytest.approx(c["arx"]["b"], abs=1e-6)
    assert p["arx"]["dc_gain"] == pytest.approx(c["arx"]["dc_gain"], abs=1e-6)


def test_chatter_gives_one_candidate(logs, tmp_path):
    out = tmp_path / "m.json"
    assert _run("identify", logs["chatter"], "--out", out).exit_code == 0
    assert [c["status"] for c in json.loads(out.read_text())["segments"]] == ["used"]


def test_two_boots_take_one_by_number(logs, tmp_path):
    line = _error(_run("identify", logs["two_boots"], "--out", tmp_path / "m.json"))
    assert "holds 2 boots" in line and "--boot 1..2" in line, line
    out = tmp_path / "b2.json"
    r = _run("identify", logs["two_boots"], "--boot", 2, "--out", out)
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    assert doc["source"]["logs"][0]["boot"] == 2
    ref = tmp_path / "n.json"
    assert _run("identify", logs["normal"], "--out", ref).exit_code == 0
    # boot 2 is the same flight as the one-boot log: the same model (seeded simulation, same bytes)
    assert doc["arx"]["a"] == pytest.approx(json.loads(ref.read_text())["arx"]["a"], abs=1e-12)
    assert "--boot 3" in _error(_run("identify", logs["two_boots"], "--boot", 3, "--out", out))
    # evaluate scores one boot's release; without --boot the log is skipped with the reason
    r = _run("evaluate", logs["two_boots"], "--out", tmp_path / "ev")
    assert "holds 2 boots" in _error(r)
    r = _run("evaluate", logs["two_boots"], "--boot", 1, "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output


def test_plane_refused_by_identify_and_evaluate(logs, tmp_path):
    line = _error(_run("identify", logs["plane"], "--out", tmp_path / "m.json"))
    assert "a plane log" in line and "multicopter" in line, line
    line = _error(_run("evaluate", logs["plane"], "--out", tmp_path / "ev"))
    assert "a plane log" in line and line.count("plane.bin") == 1, line


def test_model_file_keeps_verdict_segments_and_warnings(normal_model):
    doc = json.loads(normal_model.read_text())
    assert doc["verdict"] in ("accepted", "caution", "rejected")
    assert doc["verdict_reasons"] and all(r.split(":")[0] in ("ok", "caution", "rejected")
                                          for r in doc["verdict_reasons"])
    assert doc["segments"][0]["status"] == "used" and isinstance(doc["warnings"], list)
    assert "baseline_verdict" in doc and "plant" in doc


def test_warnings_printed_are_stored(logs, tmp_path):
    # --ts 0.2 on a 25-Hz log: coarser than the FOPTD delay allows (eq. 3.103), so identify warns
    out = tmp_path / "m.json"
    r = _run("identify", logs["normal"], "--ts", 0.2, "--out", out)
    assert r.exit_code == 0, r.output
    printed = [ln.removeprefix("logtool: warning: ") for ln in r.stderr.splitlines() if ln.startswith("logtool: warning:")]
    assert printed, r.stderr
    stored = json.loads(out.read_text())["warnings"]
    assert [" ".join(w.split()) for w in stored] == printed


def _with_verdict(model, tmp_path, verdict, reason):
    doc = json.loads(model.read_text())
    doc["warnings"] = ["sample time 0.04 s exceeds 0.5 x delay (a test warning)"]
    doc["verdict"], doc["verdict_reasons"] = verdict, [f"{'rejected' if verdict == 'rejected' else 'caution'}: "
                                                       f"{reason}", "ok: the rest"]
    p = tmp_path / f"{verdict}.model.json"
    p.write_text(json.dumps(doc))
    return p


def test_evaluate_refuses_a_rejected_model_unless_forced(normal_model, tmp_path):
    bad = _with_verdict(normal_model, tmp_path, "rejected", "ARX validation fit 20.0% does not beat 30.0%")
    line = _error(_run("evaluate", bad, "--controllers", "pid", "--out", tmp_path / "ev"))
    assert "rejected this model" in line and "--force" in line and "20.0%" in line, line
    assert not (tmp_path / "ev").exists()
    r = _run("evaluate", bad, "--controllers", "pid", "--force", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output
    recs = json.loads((tmp_path / "ev" / "results.json").read_text())["records"]
    assert recs and all(x["model_verdict"] == "rejected" for x in recs)


@pytest.mark.long  # identify, evaluate and report end to end (about 35 s)
def test_evaluate_labels_a_caution_model_in_records_and_report(normal_model, logs, tmp_path):
    warn = _with_verdict(normal_model, tmp_path, "caution", "DC gain 1.400 outside 0.8-1.25")
    # the flight too: a report needs one
    r = _run("evaluate", warn, logs["normal"], "--controllers", "pid", "--out", tmp_path / "ev")
    assert r.exit_code == 0, r.output
    assert "model verdict caution" in r.stderr
    recs = [x for x in json.loads((tmp_path / "ev" / "results.json").read_text())["records"]
            if x["source"] == "replay"]
    assert recs and all(x["model_verdict"] == "caution" for x in recs)
    r = _run("report", tmp_path / "ev", warn, "--out", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    page = report_text(tmp_path / "rep")  # the index and the model's own page
    assert "caution.model.json (caution)" in page and "(caution model)" in page
    assert "DC gain 1.400 outside 0.8-1.25" in page and "Candidate segments" in page
    assert "Warnings during identification" in page and "(a test warning)" in page


def test_an_error_remedy_is_machine_readable_and_followed_gives_a_model_evaluate_takes(logs, tmp_path):
    # a throttle input on an altitude-holding flight: the remedy is the altitude-command model's options
    args = ("--input", "throttle_out", "--output", "climb_rate")
    r = _run("identify", logs["normal"], *args, "--json", "--out", tmp_path / "t.json")
    assert r.exit_code == 1 and not (tmp_path / "t.json").exists()
    doc = json.loads(r.stdout)
    assert doc["remedy"]["args"] == ["--input", "CTUN.DAlt", "--output", "altitude"], doc["remedy"]
    assert doc["model_file"] is None and [lp["loop"] for lp in doc["loops"]] == ["position", "velocity", "thrust"]
    out = tmp_path / "m.json"
    r = _run("identify", logs["normal"], *doc["remedy"]["args"], "--out", out)
    assert r.exit_code == 0, r.output
    from logtool.formats.model import read_model_file
    from logtool.workflows.evaluate import replay_refusal

    assert replay_refusal(read_model_file(out)) is None  # the chain ends in a model evaluate replays
    # a remedy the message names no values for is none: the chain ends there
    from logtool.sysid.pipeline import error_remedy

    assert error_remedy("x.bin: no usable segment; give a segment with `t_from`/`t_to`") is None
    assert error_remedy("the input copies the output; give another `input`") is None


#: the odd logs and how their remedy chains end (issue 18, item 8): each remedy followed ends in a model
#: evaluate replays or in a refusal with no further remedy; two boots: the remedy is the boot longest in the air
CHAIN_ENDS = {"normal": "evaluate replays", "with_gap": "evaluate replays", "two_boots": "evaluate replays",
              "dalt_is_alt": "identify refuses", "chatter": "evaluate replays", "plane": "identify refuses",
              "stabilize_only": "identify refuses", "short_holds": "identify refuses",
              "flat_command": "identify refuses", "mode_flips": "evaluate replays", "with_pscd": "evaluate replays"}


@pytest.mark.parametrize("name", sorted(CHAIN_ENDS))
def test_every_remedy_on_an_odd_log_leads_somewhere(logs, name, tmp_path):
    from tests.remedy_chains import follow_remedies, identify_json

    chains = follow_remedies(logs[name], identify_json(logs[name], (), tmp_path), tmp_path)
    assert chains and all(ch[-1].startswith(CHAIN_ENDS[name]) for ch in chains), chains
    for ch in chains:
        if ch[-1].startswith("identify refuses"):
            # a refusal with no remedy to follow says so, or is of a log identify does not model (a plane)
            assert "no remedy in this log" in ch[-1] or "inspect it instead" in ch[-1], ch
    if name == "two_boots":
        assert [c[:-1] for c in chains] == [[(), ("--boot", "1")]], chains
