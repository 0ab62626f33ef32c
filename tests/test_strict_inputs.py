"""Input files checked as strictly as logs, bounded work, special files, Ctrl-C, batch isolation.

Every hand-tried case of the robustness review has a test here (the output
folder cases are in test_output_folders.py, the damaged logs in test_corpus.py).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from conftest import SAMPLE_LOGS
from logtool.cli import app
from logtool.errors import LogFormatError, SchemaError
from logtool.sysid.model import IdentifiedModel, MAX_DELAY_SAMPLES, MAX_ORDER
from logtool.workflows.identify import load_model

from test_report import make_model, make_results

runner = CliRunner()
LOG = SAMPLE_LOGS / "pid_300g_s1.bin"


def _one_error(r, *needles):
    """Exit 1 with exactly one stderr line, an error naming each of ``needles``."""
    assert r.exit_code == 1, (r.exit_code, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("logtool: error: "), r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr and "Usage" not in r.stderr
    for n in needles:
        assert n in lines[-1], (n, lines[-1])
    return lines[-1]


def _model_doc(**arx_changes):
    """The seed's plant (eq. 2.54-2.55) as a model file, with ``arx`` fields changed or removed."""
    arx = {"na": 2, "nb": 2, "nk": 1, "a": [-1.8, 0.81], "b": [0.0, 0.01], "ts_s": 0.02, "offset": 0.0}
    for k, v in arx_changes.items():
        if v is _DROP:
            del arx[k]
        else:
            arx[k] = v
    return {"arx": arx}


_DROP = object()


def _write_model(tmp_path, doc, name="m.model.json"):
    """Written as is (NaN and Infinity too, which Python's json writes and reads)."""
    p = tmp_path / name
    p.write_text(json.dumps({"schema": "logtool.model", "schema_version": 1, **doc}))
    return p


# --------------------------------------------------------------------------- model files
@pytest.mark.parametrize("change, needle", [
    ({"ts_s": _DROP}, "'ts_s'"),                      # was: silently 1.0 s
    ({"na": 2.5}, "arx.na = 2.5"),                    # was: truncated to 2
    ({"na": True}, "arx.na = True"),
    ({"nk": 10 ** 7}, f"arx.nk = {10 ** 7}"),          # was: > 120 s and rising memory
    ({"a": [math.nan, 0.81]}, "arx.a[0] = nan"),      # was: LinAlgError, exit 2
    ({"b": [0.0, math.inf]}, "arx.b[1] = inf"),       # was: "poles ... not stable"
    ({"b": [0.0, "0.01"]}, "arx.b[1] = '0.01'"),
    ({"ts_s": 1e-300}, "arx.ts_s = 1e-300"),          # was: "Maximum allowed size exceeded"
    ({"ts_s": 1e6}, "arx.ts_s = 1000000.0"),
    ({"a": [-1.8]}, "arx.a has 1 coefficients"),
    ({"offset": math.nan}, "arx.offset = nan"),
])
def test_model_field_refused_with_its_name(tmp_path, change, needle):
    p = _write_model(tmp_path, _model_doc(**change))
    with pytest.raises(SchemaError) as info:
        load_model(p)
    assert needle in str(info.value) and str(p) in str(info.value), str(info.value)
    r = runner.invoke(app, ["evaluate", str(p), "--controllers", "pid", "--out", str(tmp_path / "ev")])
    _one_error(r, needle)
    assert not (tmp_path / "ev").exists()
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    _one_error(r, needle)
    assert not (tmp_path / "rep").exists()


def test_huge_coefficient_lists_are_refused_at_once(tmp_path):
    """10^5 coefficients (the review tried 10^7: > 240 s): refused by the order bound, not run."""
    n = 100_000
    p = _write_model(tmp_path, _model_doc(na=n, a=[0.0] * n))
    with pytest.raises(SchemaError, match=f"arx.na = {n}: expected 1..{MAX_ORDER}"):
        load_model(p)
    p = _write_model(tmp_path, _model_doc(b=[0.0] * n), "b.model.json")
    with pytest.raises(SchemaError, match=f"arx.b has {n:,} values; expected at most 64"):
        load_model(p)


@pytest.mark.parametrize("extra, needle", [
    ({"preferred": "best"}, "preferred = 'best'"),
    ({"preferred": "refined"}, "no 'refined' model"),
    ({"refined": {"na": 2, "nb": 2, "nk": 1, "a": [1, 2], "b": [0, 1]}}, "refined has no 'ts_s'"),
    ({"dmc_tuning": {"p": 10 ** 8, "c": 5, "k": 3, "ts_s": 0.02}}, "dmc_tuning.p = 100000000"),
    ({"dmc_tuning": {"p": 78, "c": 100, "k": 3, "ts_s": 0.02}}, "dmc_tuning.c = 100"),
    ({"dmc_tuning": {"p": 78, "c": 5, "k": 3}}, "dmc_tuning has no 'ts_s'"),
    ({"foptd": {"K": 1.0, "tau_s": math.inf, "delay_s": 0.05}}, "foptd.tau_s = inf"),
    ({"source": "a string"}, "source = 'a string'"),
    ({"release_disturbance": {"model": {"na": 2}}}, "release_disturbance.model has no 'nb'"),
])
def test_model_sections_checked(tmp_path, extra, needle):
    p = _write_model(tmp_path, {**_model_doc(), **extra})
    with pytest.raises(SchemaError) as info:
        load_model(p)
    assert needle in str(info.value), str(info.value)


def test_model_file_keeps_fields_it_does_not_know():
    """Newer files add keys: tolerated and kept; the keys it declares are typed (a verdict is one of three)."""
    arx = {k: v for k, v in _model_doc()["arx"].items() if k != "ts_s"}  # the current version: ts_s once
    doc = {"ts_s": 0.02, "arx": dict(arx, future_key=[1]), "verdict_reasons": [], "warnings": ["x"],
           "preferred": "arx", "future_section": {"x": [[1.0, 2.0]]}}
    m = IdentifiedModel.from_dict(doc)
    assert m.doc["future_section"] == {"x": [[1.0, 2.0]]} and m.doc["arx"]["future_key"] == [1]
    assert m.arx.ts_s == 0.02
    with pytest.raises(SchemaError, match="verdict = 'usable': expected one of accepted, caution, rejected"):
        IdentifiedModel.from_dict(dict(doc, verdict="usable"))
    with pytest.raises(SchemaError, match=r"segments\[0\] = \[1.0, 2.0\]: expected an object"):
        IdentifiedModel.from_dict(dict(doc, segments=[[1.0, 2.0]]))


def test_identify_refuses_what_the_reader_would(tmp_path):
    r = runner.invoke(app, ["identify", str(LOG), "--nk", str(MAX_DELAY_SAMPLES + 1), "--out",
                            str(tmp_path / "m.json")])
    _one_error(r, "--nk")
    r = runner.invoke(app, ["identify", str(LOG), "--na", str(MAX_ORDER + 1), "--out", str(tmp_path / "m.json")])
    _one_error(r, "--na")
    assert not (tmp_path / "m.json").exists()


def test_a_real_model_file_passes(tmp_path):
    make_model(tmp_path)
    assert load_model(tmp_path / "model.json").arx.na == 2


# --------------------------------------------------------------------------- results files
def _results_doc(tmp_path):
    (tmp_path / "in").mkdir(exist_ok=True)
    p = make_results(tmp_path / "in", n_per_group=1)
    return p, json.loads(p.read_text())


@pytest.mark.parametrize("change, needle", [
    ({"flights": ["a.bin", "b.bin"]}, "flights[0] = 'a.bin': expected an object"),   # was: AttributeError
    ({"inputs": "a string"}, "inputs = 'a string': expected a list"),                # was: AttributeError
    ({"records": None}, "'records' is not a list of objects"),
    ({"config": []}, "config = []"),
])
def test_results_file_refused_with_its_field(tmp_path, change, needle):
    p, doc = _results_doc(tmp_path)
    doc.update(change)
    p.write_text(json.dumps(doc))
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    _one_error(r, needle, str(p))
    assert not (tmp_path / "rep").exists()


def test_results_record_fields_checked(tmp_path):
    p, doc = _results_doc(tmp_path)
    doc["records"][0]["max_error_m"] = "big"
    p.write_text(json.dumps(doc))
    r = runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")])
    _one_error(r, "records[0].max_error_m = 'big'")
    doc["records"][0]["max_error_m"] = 0.1
    doc["records"][0]["source"] = "elsewhere"
    p.write_text(json.dumps(doc))
    _one_error(runner.invoke(app, ["report", str(p), "--out", str(tmp_path / "rep")]), "records[0].source")


def test_a_header_only_file_is_refused_by_report(tmp_path):
    """A file that holds only a schema header was an empty report (exit 0)."""
    model = tmp_path / "header.model.json"
    model.write_text(json.dumps({"schema": "logtool.model", "schema_version": 1}))
    _one_error(runner.invoke(app, ["report", str(model), "--out", str(tmp_path / "rep")]), "no 'arx' section")
    res = tmp_path / "header.json"
    res.write_text(json.dumps({"schema": "logtool.results", "schema_version": 1}))
    _one_error(runner.invoke(app, ["report", str(res), "--out", str(tmp_path / "rep")]), "'records'")
    # as evaluate refuses a file that is not a model file
    _one_error(runner.invoke(app, ["evaluate", str(model), "--out", str(tmp_path / "ev")]), "no 'arx' section")
    assert not (tmp_path / "rep").exists() and not (tmp_path / "ev").exists()


# --------------------------------------------------------------------------- evaluate batches
def _damaged_copy(tmp_path) -> Path:
    """The sample log with bytes that are no log (not even a header) after 64 bytes."""
    bad = tmp_path / "damaged.bin"
    data = LOG.read_bytes()
    bad.write_bytes(data[:64] + bytes(4000))
    return bad


def test_evaluate_batch_goes_on_past_a_bad_log(tmp_path):
    """One unreadable log is reported and skipped; the others are scored; exit 1 at the end."""
    bad = _damaged_copy(tmp_path)
    out = tmp_path / "ev"
    r = runner.invoke(app, ["evaluate", str(LOG), str(bad), "--out", str(out)])
    assert r.exit_code == 1, r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert any(line.startswith("logtool: warning: ") and str(bad) in line for line in lines), r.stderr
    assert lines[-1].startswith("logtool: error: 1 input could not be read"), r.stderr
    doc = json.loads((out / "results.json").read_text())
    assert [f["log"] for f in doc["flights"]] == [str(LOG)]
    assert doc["failed"] and str(bad) in doc["failed"][0]
    assert any(rec["log"] == str(LOG) and rec["max_error_m"] is not None for rec in doc["records"])


def test_evaluate_batch_isolates_an_internal_error(tmp_path, monkeypatch):
    """Even a bug on one log (here a forced one) does not abort the batch."""
    from logtool.workflows import evaluate as batch

    real = batch.evaluate_log

    def flaky(path, *a, **k):
        if Path(path).name == "broken.bin":
            raise IndexError("forced")
        return real(path, *a, **k)

    monkeypatch.setattr(batch, "evaluate_log", flaky)
    broken = tmp_path / "broken.bin"
    shutil.copy(LOG, broken)
    r = runner.invoke(app, ["evaluate", str(LOG), str(broken), "--out", str(tmp_path / "ev")])
    assert r.exit_code == 1 and "broken.bin: internal error IndexError: forced" in r.stderr, r.stderr
    assert json.loads((tmp_path / "ev" / "results.json").read_text())["flights"]


def test_evaluate_warns_when_altitude_is_all_nan(tmp_path):
    """Was: null indices with no warning."""
    data = bytearray(LOG.read_bytes())
    pos, lengths = 0, {0x80: 89}
    ctun = None
    while pos < len(data):
        t = data[pos + 2]
        n = lengths[t]
        if t == 0x80:
            lengths[data[pos + 3]] = data[pos + 4]
            if bytes(data[pos + 5:pos + 9]).rstrip(b"\0") == b"CTUN":
                ctun = data[pos + 3]
        elif t == ctun:
            struct.pack_into("<f", data, pos + 3 + 8 + 4 * 5, math.nan)  # CTUN.Alt
        pos += n
    p = tmp_path / "nan_alt.bin"
    p.write_bytes(bytes(data))
    r = runner.invoke(app, ["evaluate", str(p), str(LOG), "--out", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.stderr
    assert "altitude channel CTUN.Alt has no finite samples" in r.stderr, r.stderr


# --------------------------------------------------------------------------- special files
def _special_files(tmp_path):
    fifo = tmp_path / "pipe.bin"
    os.mkfifo(fifo)  # no writer: open() would block forever
    return [(fifo, "is a FIFO"), (Path("/dev/zero"), "is a character device")]


@pytest.mark.skipif(not hasattr(os, "mkfifo") or not Path("/dev/zero").exists(), reason="POSIX only")
@pytest.mark.parametrize("command", ["inspect", "identify", "evaluate", "report"])
def test_special_files_get_one_line_and_never_block(tmp_path, command):
    for path, needle in _special_files(tmp_path):
        args = {"inspect": ["inspect", str(path)],
                "identify": ["identify", str(path), "--out", str(tmp_path / "m.json")],
                "evaluate": ["evaluate", str(path), "--out", str(tmp_path / "ev")],
                "report": ["report", str(path), "--out", str(tmp_path / "rep")]}[command]
        _one_error(runner.invoke(app, args), needle, str(path))
        (path.unlink() if path.parent == tmp_path else None)


def test_unreadable_file_is_one_line(tmp_path, monkeypatch):
    """No read permission: one line, exit 1 (was click's usage box, exit 2)."""
    p = tmp_path / "secret.bin"
    shutil.copy(LOG, p)
    real = os.access
    monkeypatch.setattr(os, "access", lambda f, mode, *a, **k: False if Path(f) == p else real(f, mode, *a, **k))
    for args in (["inspect", str(p)], ["evaluate", str(p), "--out", str(tmp_path / "ev")],
                 ["identify", str(p), "--out", str(tmp_path / "m.json")]):
        _one_error(runner.invoke(app, args), "permission denied", str(p))


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_file_for_real(tmp_path):
    p = tmp_path / "secret.bin"
    shutil.copy(LOG, p)
    p.chmod(0)
    _one_error(runner.invoke(app, ["inspect", str(p)]), "permission denied")


def test_read_log_refuses_special_files_directly(tmp_path):
    from logtool.io import read_log

    for path, needle in _special_files(tmp_path):
        with pytest.raises(LogFormatError, match=needle):
            read_log(path)


# --------------------------------------------------------------------------- Ctrl-C
def test_ctrl_c_in_a_command_exits_quietly_with_130(monkeypatch):
    import logtool.io  # logtool.cli.inspect imports read_log when the command runs

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(logtool.io, "read_log", interrupted)
    r = runner.invoke(app, ["inspect", str(LOG)])
    assert r.exit_code == 130 and r.stderr == "", r.stderr


def test_ctrl_c_while_starting_exits_quietly_with_130():
    """The command's start-up: SIGINT after logtool is imported and before the CLI is ready."""
    code = ("import sys; sys.argv[0] = 'logtool'; import logtool, os, signal, time; "
            "os.kill(os.getpid(), signal.SIGINT); time.sleep(30); print('not interrupted')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 130 and p.stderr == "" and p.stdout == "", (p.returncode, p.stderr)
