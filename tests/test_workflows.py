"""The workflow layer through its own API (not the CLI): batch isolation, --each, flags, files, layers."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from conftest import SAMPLE_LOGS
from logtool.errors import ConfigError, LogFormatError, OutputError

LOG = SAMPLE_LOGS / "pid_300g_s1.bin"

pytestmark = pytest.mark.skipif(not LOG.exists(), reason=f"{LOG} not made yet (make sample logs)")


def _damaged(tmp_path: Path, name: str = "damaged.bin") -> Path:
    """The sample log cut after its first 64 bytes and padded with zeros: no log at all."""
    bad = tmp_path / name
    bad.write_bytes(LOG.read_bytes()[:64] + bytes(4000))
    return bad


def _settings(**kw):
    from logtool.workflows.evaluate import make_settings

    return make_settings(controllers="pid", **kw)


# --------------------------------------------------------------------------- evaluate batch
def test_run_batch_isolates_an_unreadable_log(tmp_path):
    from logtool.workflows.evaluate import SkipWarning, run_batch

    bad = _damaged(tmp_path)
    with pytest.warns(SkipWarning, match="damaged.bin"):
        doc = run_batch([str(LOG), str(bad)], _settings(), argv=["logtool", "evaluate"])
    assert [f["log"] for f in doc["flights"]] == [str(LOG)]
    assert len(doc["failed"]) == 1 and str(bad) in doc["failed"][0], doc["failed"]
    assert doc["records"] and all(r["log"] == str(LOG) for r in doc["records"])
    # the labels come from the good log's sidecar (pid, 0.3 kg)
    assert {r["controller"] for r in doc["records"]} == {"pid"}
    assert {r["load_kg"] for r in doc["records"]} == {0.3}


def test_run_batch_isolates_an_internal_error(tmp_path, monkeypatch):
    import shutil

    from logtool.workflows import evaluate as wf

    broken = tmp_path / "broken.bin"
    shutil.copy(LOG, broken)
    real = wf.evaluate_log

    def flaky(path, *a, **k):
        if Path(path).name == "broken.bin":
            raise IndexError("forced")
        return real(path, *a, **k)

    monkeypatch.setattr(wf, "evaluate_log", flaky)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = wf.run_batch([str(LOG), str(broken)], _settings())
    assert doc["failed"] == [f"{broken}: internal error IndexError: forced (skipped)"], doc["failed"]
    assert [f["log"] for f in doc["flights"]] == [str(LOG)]


def test_run_batch_with_only_bad_logs_writes_nothing(tmp_path):
    from logtool.workflows.evaluate import run_batch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(LogFormatError, match="nothing to evaluate"):
            run_batch([str(_damaged(tmp_path))], _settings())


def test_write_results_keeps_the_folder(tmp_path):
    from logtool.workflows.evaluate import run_batch, write_results

    out = tmp_path / "ev"
    out.mkdir()
    (out / "mine.txt").write_text("the user's")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = run_batch([str(LOG)], _settings())
    with pytest.raises(OutputError, match="mine.txt"):  # a folder of the user's: refused, as by report
        write_results(doc, out)
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]
    jpath, cpath = write_results(doc, out, overwrite=True)
    assert (out / "mine.txt").read_text() == "the user's"
    back = json.loads(jpath.read_text())
    assert back["schema"] == "logtool.results" and len(back["records"]) == len(doc["records"])
    assert cpath.read_text().splitlines()[0].startswith("source,log,model,controller")
    assert len(cpath.read_text().splitlines()) == 1 + len(doc["records"])


@pytest.mark.parametrize("kw, flag", [
    ({"controllers": " , "}, "--controllers"),
    ({"controllers": "pid", "load": [-1.0]}, "--load"),
    ({"controllers": "pid", "horizons": "long"}, "--horizons"),
    ({"controllers": "pid", "plant_ts": 0.0}, "--plant-ts"),
    ({"controllers": "pid", "config": "no-such.json"}, "--config"),
])
def test_make_settings_names_the_flag(kw, flag):
    from logtool.workflows.evaluate import make_settings

    with pytest.raises(ConfigError) as exc:
        make_settings(**kw)
    assert str(exc.value).startswith(flag), str(exc.value)


# --------------------------------------------------------------------------- flights
def test_evaluate_log_reads_the_sidecar_and_scores_as_score_flight():
    from logtool.io import read_log
    from logtool.replay.flight import score_flight
    from logtool.workflows.flight import evaluate_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flight, recs, skip = evaluate_log(LOG)
        f2, recs2, skip2 = score_flight(read_log(LOG), str(LOG), flight["sha256"], "pid", 0.3)
    assert skip is None and flight["controller"] == "pid" and flight["load_kg"] == 0.3
    assert (flight, recs, skip) == (f2, recs2, skip2)
    # the caller's labels win over the sidecar's
    assert evaluate_log(LOG, controller="dmc", load_kg=0.5)[0]["controller"] == "dmc"


# --------------------------------------------------------------------------- identify
def test_identify_each_isolates_a_bad_log(tmp_path):
    from logtool.workflows.identify import load_model
    from logtool.workflows.identify import identify_each

    bad = _damaged(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = identify_each([LOG, bad], tmp_path / "models", output="CTUN.Alt")
    good, failed = res
    assert good.ok and Path(good.out) == tmp_path / "models" / "pid_300g_s1.model.json"
    assert load_model(good.out).doc["source"]["logs"][0]["path"] == str(LOG)
    assert not failed.ok and failed.out is None and "damaged.bin" in failed.error
    assert "\n" not in failed.error
    assert not (tmp_path / "models" / "damaged.model.json").exists()


def test_identify_options_name_flags_in_the_workflow_and_parameters_below():
    from logtool.sysid import pipeline
    from logtool.workflows.identify import check_options, identify_each, identify_logs

    with pytest.raises(ConfigError) as low:
        pipeline.check_options(na=0)
    assert str(low.value).startswith("`na` 0: expected at least 1"), str(low.value)
    with pytest.raises(ConfigError, match=r"^--na 0: expected at least 1"):
        check_options(na=0)
    with pytest.raises(ConfigError, match=r"^--ts 20.0: expected a sample time"):
        identify_logs([LOG], ts_s=20.0)
    with pytest.raises(ConfigError, match=r"^--foptd-max-nfev 0"):
        identify_each([LOG], "unused", foptd_max_nfev=0)


def test_identify_logs_errors_from_deep_inside_name_flags():
    """A sample time finer than the log's: --ts through the workflow, ts_s below it."""
    from logtool.io import read_log
    from logtool.sysid.pipeline import identify_logs as identify_read
    from logtool.workflows.identify import identify_logs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ConfigError) as flagged:
            identify_logs([LOG], ts_s=0.001)
        with pytest.raises(ConfigError) as plain:
            identify_read([read_log(LOG)], ts_s=0.001)
    assert "--ts 0.001: finer than" in str(flagged.value) and "expected --ts >=" in str(flagged.value), \
        str(flagged.value)
    assert "`ts_s` 0.001: finer than" in str(plain.value) and "--" not in str(plain.value), str(plain.value)


def test_flagged():
    from logtool.workflows.flags import flagged

    assert flagged("give `t_from`/`t_to` or another input with `input`") == \
        "give --from/--to or another input with --input"
    assert flagged("`ts_s` 0.01: expected `ts_s` >= 0.1 s") == "--ts 0.01: expected --ts >= 0.1 s"
    assert flagged("`no_such_parameter` 3") == "no_such_parameter 3"
    assert flagged("offset = 'x'") == "offset = 'x'"  # only backquoted names are parameters


# --------------------------------------------------------------------------- layers
def test_no_flag_names_in_the_numeric_messages():
    """sysid, control, replay and metrics name parameters; the flags are the workflows' and cli's."""
    import ast
    import re

    root = Path(__file__).resolve().parents[1] / "logtool"
    files = [*(root / "sysid").glob("*.py"), root / "metrics.py", root / "replay" / "flight.py",
             root / "replay" / "batch.py"]
    flag = re.compile(r"(^|[\s(])--[a-z]")
    found = []
    for f in files:
        tree = ast.parse(f.read_text())
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef)) and n.body
                and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                if flag.search(node.value):
                    found.append(f"{f.name}:{node.lineno}: {node.value!r}")
    assert not found, found


def _sysid_import_orders() -> list[list[str]]:
    """Each sysid module alone, and first before all the others in reverse order."""
    import pkgutil

    import logtool.sysid as sysid

    names = [m.name for m in pkgutil.iter_modules(sysid.__path__)]
    assert {"arx", "validation", "model", "pipeline", "release", "offsets"} <= set(names)
    return [order for n in names for order in ([n], [n, *reversed(names)])]


# one interpreter for every order: logtool's modules are forgotten before each (the third-party ones
# stay imported, which is what makes it quick); the fresh-interpreter form below is the long run
_ORDERS_IN_ONE_INTERPRETER = """
import importlib, json, sys
failed = []
for order in json.loads(sys.argv[1]):
    for name in [m for m in sys.modules if m == "logtool" or m.startswith("logtool.")]:
        del sys.modules[name]
    try:
        for m in order:
            importlib.import_module("logtool.sysid." + m)
    except Exception as exc:
        failed.append([order, f"{type(exc).__name__}: {exc}"])
print(json.dumps(failed))
"""


@pytest.mark.long  # every sysid module imported alone (about 10 s); the fresh-interpreter form beside it is the full run, test_no_import_cycles_in_sysid the fast check
def test_sysid_modules_import_alone_in_any_order():
    """Each sysid module imports alone with no logtool module imported before (the orders with every
    other module after it: test_sysid_modules_import_alone_in_any_order_in_fresh_interpreters)."""
    orders = [o for o in _sysid_import_orders() if len(o) == 1]
    r = subprocess.run([sys.executable, "-c", _ORDERS_IN_ONE_INTERPRETER, json.dumps(orders)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.splitlines()[-1]) == [], r.stdout


@pytest.mark.long
def test_sysid_modules_import_alone_in_any_order_in_fresh_interpreters():
    """Each sysid module imports alone in a fresh interpreter (no order of imports is load-bearing)."""
    for order in _sysid_import_orders():
        r = subprocess.run([sys.executable, "-c", "; ".join(f"import logtool.sysid.{m}" for m in order)],
                           capture_output=True, text=True)
        assert r.returncode == 0, (order, r.stderr)


def test_no_import_cycles_in_sysid():
    import grimp

    graph = grimp.build_graph("logtool")
    mods = sorted(m for m in graph.modules if m.startswith("logtool.sysid."))
    cycles = [(a, b) for a in mods for b in mods
              if a < b and graph.chain_exists(a, b) and graph.chain_exists(b, a)]
    assert not cycles, cycles


def test_summary_is_a_library_module():
    """The inspect report is built below cli/ (fleet may use it) and reads no file itself."""
    from logtool.io import read_log
    from logtool.summary import summarize

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = summarize(read_log(LOG))
    assert s["path"] == str(LOG) and s["load_events"] and s["vehicle_type"] == "copter"
    json.dumps(s, allow_nan=False)
