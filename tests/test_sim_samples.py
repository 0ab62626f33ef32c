"""The shipped sample flights: readable by pymavlink, releases found, reproducible from their seeds."""

from __future__ import annotations

import importlib.util
import json

import pytest
from pymavlink import DFReader

from conftest import FAST_SAMPLES, ROOT, SAMPLE_LOGS, sample_log_paths, sample_params

SAMPLES = sample_log_paths()


def _script():
    spec = importlib.util.spec_from_file_location("make_sample_logs", ROOT / "scripts" / "make_sample_logs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sample_folder_holds_the_table_and_stays_small():
    mod = _script()
    names = {mod.flight_name(c, load, seed) for c, load, seed, _ in mod.FLIGHTS}
    assert names <= {p.name for p in SAMPLES}, "a flight of the table is missing from sample_logs/"
    total = 0
    for p in SAMPLES:
        size = p.stat().st_size
        assert size < 750_000, f"{p.name}: {size} bytes (at most 0.75 MB each)"
        assert p.with_name(p.stem + ".truth.json").exists(), f"{p.name} has no sidecar"
        total += size + p.with_name(p.stem + ".truth.json").stat().st_size
    assert total < 20_000_000
    assert (SAMPLE_LOGS / "README.md").exists()


def test_every_sample_has_the_same_message_types_and_formats():
    """What makes :data:`conftest.FAST_SAMPLES` stand for the 24 in the sweeps' fast forms: one writer,
    one set of message types and formats (each type's columns and their types)."""
    from logtool import read_log

    def formats(path):
        log = read_log(path)
        try:
            return {name: [(c, str(t)) for c, t in log[name].dtypes.items()] for name in log.types}
        finally:
            log.close()

    first = formats(SAMPLES[0])
    assert {p.name for p in SAMPLES} >= set(FAST_SAMPLES)
    assert len(first) >= 10 and all(first.values())
    for p in SAMPLES[1:]:
        assert formats(p) == first, f"{p.name}: other message types or formats than {SAMPLES[0].name}"


@pytest.mark.parametrize("path", sample_params())  # pymavlink's loop, about 1 s a log: 4 of 24 in make test
def test_pymavlink_reads_every_message_silently(path, capfd):
    r = DFReader.DFReader_binary(str(path))
    n = 0
    while r.recv_msg() is not None:
        n += 1
    r.close()
    out, err = capfd.readouterr()
    assert out == "" and err == "", f"pymavlink printed: {(out + err)[:200]!r}"
    assert n > 5000
    assert r.params["RCMAP_THROTTLE"] == 3
    gripper_rc = [k for k, v in r.params.items() if k.startswith("RC") and k.endswith("_OPTION") and v == 19]
    gripper_servo = [k for k, v in r.params.items() if k.startswith("SERVO") and k.endswith("_FUNCTION") and v == 28]
    assert gripper_rc and gripper_servo


@pytest.mark.parametrize("path", SAMPLES, ids=[p.name for p in SAMPLES])
def test_inspect_finds_the_release_within_one_logging_interval(path):
    from logtool import read_log
    from logtool.events import load_releases

    truth = json.loads(path.with_name(path.stem + ".truth.json").read_text())
    assert truth["schema"] == "logtool.truth"
    log = read_log(path)
    assert "logtool" in (log.firmware or "") and "ArduCopter" in log.firmware
    releases = load_releases(log)
    assert len(releases) == 1, f"{path.name}: {releases}"
    interval = 1.0 / truth["rates_hz"]["RCIN"]  # the slowest channel a release can be read from
    assert abs(releases[0].t_s - truth["release_t_s"]) <= interval, (
        f"{path.name}: release found at {releases[0].t_s}, sidecar says {truth['release_t_s']}")


def test_regenerating_a_sample_from_its_seed_gives_the_same_bytes():
    from logtool.sim import simulate
    from logtool.sim.write import build_log

    mod = _script()
    controller, load, seed, params = mod.FLIGHTS[0]
    path = SAMPLE_LOGS / mod.flight_name(controller, load, seed)
    flight = simulate(mod.config_for(controller, load, seed, params))
    assert build_log(flight).getvalue() == path.read_bytes()


def test_logtool_inspect_reports_the_release():
    from typer.testing import CliRunner

    from logtool.cli import app

    path = SAMPLE_LOGS / "pid_400g_s1.bin"
    truth = json.loads(path.with_name(path.stem + ".truth.json").read_text())
    r = CliRunner().invoke(app, ["inspect", str(path)])
    assert r.exit_code == 0, r.stderr
    assert "logtool-sim" in r.stdout
    assert f"{truth['release_t_s']:.2f}" in r.stdout.split("load releases", 1)[1]
