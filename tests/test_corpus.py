"""The regression corpus (tests/corpus/): each reproducer keeps the reader's contract.

The contract (logtool/io/__init__.py): for any bytes, read_log, every listed
type, its units, every channel, the events and the inspect summary return or
raise LogFormatError (ChannelError for a channel the log lacks) with a message
in the log's terms; a malformed or conflicting FMT drops that type with a
warning naming it and the rest of the log is read; counts, types and tables
agree; files are closed; numpy's warnings do not reach the caller.
"""

from __future__ import annotations

import importlib.util
import json
import re
import sys
import warnings
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logtool.cli import app
from logtool.errors import LogFormatError, LogtoolWarning
from logtool.io import read_log

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "corpus"
CASES = json.loads((CORPUS / "cases.json").read_text())


def _module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


fuzz = _module(ROOT / "benchmarks" / "fuzz.py", "logtool_fuzz")
build = _module(CORPUS / "build.py", "logtool_corpus_build")


def test_corpus_files_are_what_build_makes():
    """The committed bytes are reproducible from the sample log (python tests/corpus/build.py)."""
    made = build.cases()
    assert sorted(made) == sorted(CASES), "run python tests/corpus/build.py"
    for name, (data, desc) in made.items():
        assert (CORPUS / name).read_bytes() == data, f"{name}: rebuild with python tests/corpus/build.py"
        assert CASES[name] == json.loads(json.dumps(desc)), name


def _fds() -> int:
    import os

    return len(os.listdir("/proc/self/fd"))


@pytest.mark.parametrize("name", sorted(CASES))
def test_reproducer_keeps_the_contract(name):
    case = CASES[name]
    path = CORPUS / name
    before = _fds()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if case["expect"] == "refused":
            with pytest.raises(LogFormatError) as info:
                fuzz.exercise(str(path))
            msg = str(info.value)
            assert not any(p in msg for p in fuzz.RAW_PHRASES), msg
        elif case["expect"] == "any":  # read or refused in one line; nothing else
            try:
                fuzz.exercise(str(path))
            except LogFormatError as exc:
                assert not any(p in str(exc) for p in fuzz.RAW_PHRASES), str(exc)
        else:
            fuzz.exercise(str(path))  # raises on anything but LogtoolError; checks counts == rows
    assert _fds() == before, f"{name}: a file was left open"
    foreign = [str(w.message) for w in caught if not issubclass(w.category, LogtoolWarning)]
    assert not foreign, f"{name}: warnings from outside logtool: {foreign}"
    texts = [str(w.message) for w in caught]
    if case["warns"]:
        assert any(re.search(case["warns"], t) for t in texts), (name, texts)
    if case["expect"] != "read":
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_log(path)
    try:
        for t in case["present"]:
            assert t in log.types, (name, t, log.types)
            assert len(log[t]) == log.counts[t]
        for t in case["absent"]:
            assert t not in log.types, (name, t)
        assert set(log.types) == set(log.counts)
        if case["check"] == "firmware":
            assert log.firmware and "logtool-sim" in log.firmware, log.firmware
            assert len(log["MSG"]) == log.counts["MSG"] > 0
        if case["check"] == "params_finite":
            import math

            assert log.params and all(math.isfinite(v) for v in log.params.values())
            assert "RCMAP_THROTTLE" not in log.params
        if case["check"] == "no_modes":
            from logtool import events

            assert events.mode_changes(log) == []
    finally:
        log.close()


@pytest.mark.parametrize("name", sorted(CASES))
def test_reproducer_through_inspect_is_one_line_or_a_report(name):
    """The CLI: exit 0 with the JSON report, or exit 1 with one error line; never exit 2."""
    r = CliRunner().invoke(app, ["inspect", "--json", str(CORPUS / name)])
    assert r.exit_code in (0, 1), (r.exit_code, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    if r.exit_code == 0:
        json.loads(r.stdout)
    else:
        assert r.stderr.strip().splitlines()[-1].startswith("logtool: error: ")
    assert "logtool: warning: overflow" not in r.stderr
