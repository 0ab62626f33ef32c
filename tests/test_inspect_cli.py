"""``logtool inspect``: the report, --json, --load-channel, no progress bar off a terminal."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from logtool.cli import app
from tests.conftest import real_log
from tests.test_io_reader import mini_log

KEYS = {"firmware", "duration_s", "messages", "channels", "modes", "load_events", "hover_segments"}


def _inspect(*args):
    return CliRunner().invoke(app, ["inspect", *map(str, args)])


def test_auto_mission_report():
    r = _inspect(real_log("copter-3.6.4-auto-mission.bin"))
    assert r.exit_code == 0, r.output
    assert "ArduCopter V3.6.4 (6c4da9e3)" in r.stdout
    assert "7 MODE messages" in r.stdout
    # mode table rows (the events table names AUTO_ARMED, LAND_COMPLETE...: whole cells only)
    mode_rows = [ln for ln in r.stdout.splitlines() if any(f"│ {m} " in ln for m in ("STABILIZE", "AUTO", "LAND"))]
    assert len(mode_rows) == 7, mode_rows
    assert "CTUN.Alt" in r.stdout and "CTUN.DAlt" in r.stdout
    assert r.stderr == ""  # a clean log: no warnings, and no progress bar off a terminal


def test_auto_mission_json():
    r = _inspect(real_log("copter-3.6.4-auto-mission.bin"), "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert KEYS <= set(doc)
    assert doc["firmware"] == "ArduCopter V3.6.4 (6c4da9e3)"
    assert len(doc["modes"]) == 7 and doc["modes"][3]["mode"] == "LAND"
    assert doc["messages"]["BARO"]["count"] == 728  # ../shared/logs/README.md
    assert doc["channels"]["altitude"] == "CTUN.Alt" and doc["channels"]["load_pwm"] is None
    # first time stamp ~208.57 s (EV/MODE at arming), last a PARM at 989.775 s
    assert 781.0 < doc["duration_s"] < 781.3


def test_load_channel_option_finds_the_release(tmp_path):
    p = tmp_path / "drop.bin"
    p.write_bytes(mini_log(60, params={"RCMAP_THROTTLE": 3.0}, rc7=lambda i: 1900 if i >= 30 else 1100))
    r = _inspect(p, "--json")
    assert json.loads(r.stdout)["load_events"] == []
    r = _inspect(p, "--json", "--load-channel", "RCIN.C7")
    assert r.exit_code == 0, r.output
    (ev,) = json.loads(r.stdout)["load_events"]
    assert ev["source"] == "RCIN.C7" and ev["pwm_before"] == 1100 and ev["pwm_after"] == 1900
    r = _inspect(p, "--load-channel", "RCIN.C7")
    assert "load releases" in r.stdout and "RCIN.C7" in r.stdout


def test_json_of_an_old_log_is_valid():
    r = _inspect(real_log("copter-3.3-althold.bin"), "--json")
    assert r.exit_code == 0
    doc = json.loads(r.stdout)  # NaN would not parse as JSON
    assert doc["firmware"].startswith("ArduCopter V3.3") and len(doc["modes"]) == 4
    # its last message is cut off: 18 of CTUN's 26 bytes (pymavlink reads the same messages without it);
    # said once, as a note of the report, not as a damaged log
    cut = "cut off: the last message is 8 bytes short (18 of its 26 bytes written)"
    assert doc["notes"].count(cut) == 1, doc["notes"]
    assert "damaged" not in r.stderr and cut not in r.stderr


def test_progress_bar_only_on_a_terminal(tmp_path, monkeypatch):
    import logtool.io as mod  # logtool.cli.inspect imports read_log when the command runs

    p = tmp_path / "mini.bin"
    p.write_bytes(mini_log())
    calls = []
    real = mod.read_log

    def spy(path, types=None, progress=None):
        calls.append(progress)
        return real(path, types=types, progress=progress)

    monkeypatch.setattr(mod, "read_log", spy)
    assert _inspect(p).exit_code == 0
    assert calls == [None]  # CliRunner's stderr is not a terminal: no bar
    import logtool.cli.inspect as cli_inspect

    monkeypatch.setattr(cli_inspect, "stderr_is_terminal", lambda: True)
    r = _inspect(p)
    assert r.exit_code == 0, r.output
    assert callable(calls[-1])


def test_text_log_rates(tmp_path):
    # BARO at 10 Hz (5 samples, 0.1 s apart): a text log gets the same per-type rates as a .bin
    lines = [
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns",
        "FMT, 130, 23, BARO, Qff, TimeUS,Alt,Press",
    ] + [f"BARO, {1000000 + 100000 * i}, {10 + 0.5 * i}, 101325" for i in range(5)]
    p = tmp_path / "flight.log"
    p.write_text("\n".join(lines) + "\n")
    r = _inspect(p, "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["messages"]["BARO"] == {"count": 5, "rate_hz": 10.0}
    assert abs(doc["duration_s"] - 0.4) < 1e-9
