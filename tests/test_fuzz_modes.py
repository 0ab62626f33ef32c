"""benchmarks/fuzz.py's timeline operators and JSON mode (issue 21): the mutants are what they say.

The runs themselves are benchmarks (the lead's long runs); these tests check the operators on
the project's own sample flight, in milliseconds.
"""

from __future__ import annotations

import json
import struct
import sys

import numpy as np
import pytest

from conftest import SAMPLE_LOGS, one_fast
from test_corpus import ROOT, fuzz

sys.path.insert(0, str(ROOT / "benchmarks"))
import fuzz_json  # noqa: E402


@pytest.fixture(scope="module")
def seed():
    p = SAMPLE_LOGS / "pid_300g_s1.bin"
    return fuzz.parse_log(p.read_bytes(), str(p))


def _times(msgs, types):
    timed = fuzz._time_types(msgs, types)
    return [struct.unpack_from("<Q", m, 3)[0] for m, t in zip(msgs, types) if t in timed]


class _Fixed:
    """An rng whose ``choice`` gives ``k`` (the number of reboots), the rest a seeded generator's."""

    def __init__(self, k):
        self.k, self.rng = k, np.random.default_rng(3)

    def choice(self, _):
        return self.k

    def integers(self, *a, **kw):
        return self.rng.integers(*a, **kw)


@pytest.mark.parametrize("k", [2, 20, 500])
def test_reboots_step_time_back_at_many_places(seed, k):
    def steps_back(times):  # by over 50 ms: messages of several types interleave by a few ms
        return sum(b < a - 50_000 for a, b in zip(times, times[1:]))

    assert steps_back(_times(seed.msgs, seed.types)) == 0  # one boot
    msgs = fuzz.reboots(list(seed.msgs), list(seed.types), _Fixed(k))
    n = steps_back(_times(msgs, seed.types))
    assert 1 <= n <= k and (k < 20 or n >= k // 10), n
    assert len(msgs) == len(seed.msgs) and [len(m) for m in msgs] == [len(m) for m in seed.msgs]


def test_concat_holds_two_logs_definitions(seed):
    rng = np.random.default_rng(5)
    for _ in range(20):
        data, ops, single = fuzz.mutate_timeline([seed], rng)
        if ops == ["concat"]:
            break
    assert ops == ["concat"] and not single
    fmts = data.count(fuzz.HEAD + bytes([fuzz.FMT_TYPE]) + bytes([fuzz.FMT_TYPE]))  # FMT's own FMT record
    assert fmts == 2, fmts


def test_timeline_share_zero_keeps_the_fixed_seed_cases(monkeypatch, tmp_path):
    """--timeline-share 0 (the default) never makes a timeline case: make test's 2,000 cases stay as they were."""
    made = []
    monkeypatch.setattr(fuzz, "mutate_timeline", lambda *a: made.append(1) or (b"", ["concat"], False))
    assert fuzz.main(["--cases", "4", "--no-shared", "--work", str(tmp_path), "--no-minimise"]) == 0
    assert made == []
    fuzz.main(["--cases", "4", "--no-shared", "--work", str(tmp_path), "--no-minimise", "--timeline-share", "1"])
    assert len(made) >= 3  # every case not drawn as a single-FMT one


@pytest.fixture(scope="module")
def model_text():
    doc = {"schema": "logtool.model", "schema_version": 2, "arx": {"a": [0.9, -0.1], "b": [0.01]},
           "segments": [{"t_from_s": 1.0, "kind": "hover"}], "name": "x"}
    return json.dumps(doc).encode()


@pytest.mark.parametrize("op", fuzz_json.TREE_OPS + fuzz_json.FILE_OPS)
def test_every_json_operator_makes_its_mutant(model_text, op):
    weights = np.where(np.array(fuzz_json.TREE_OPS + fuzz_json.FILE_OPS) == op, 1.0, 0.0)
    saved = fuzz_json.WEIGHTS
    fuzz_json.WEIGHTS = weights
    try:
        rng = np.random.default_rng(11)
        data, ops = fuzz_json.mutate(model_text, rng)
    finally:
        fuzz_json.WEIGHTS = saved
    assert ops and all(o.split("@")[0].split("=")[0] == op for o in ops), ops
    if op == "empty":
        assert data == b""
    elif op == "not_utf8":
        assert data.startswith(b"\xff\xfe")
    elif op == "deep":
        assert b"[" * 1000 in data or b'{"a":' * 1000 in data
    elif op == "long_array":
        assert data.count(b"0.5") >= 10 ** 4
    elif op == "huge" and b"9" * 5000 in data:
        pass  # a 5,000-digit integer: JSON, but over Python's 4,300-digit limit
    elif op != "truncate":
        json.loads(data)  # still JSON (with NaN tokens Python reads)


def test_a_json_case_names_its_input_and_command(model_text):
    seeds = {k: model_text for k in fuzz_json.KINDS}
    data, ops = fuzz_json.make_case(seeds, np.random.default_rng(2))
    head = json.loads(data.split(b"\n", 1)[0])
    assert head["kind"] in fuzz_json.KINDS and head["command"] in fuzz_json.COMMANDS[head["kind"]]
    assert ops[0] == f"{head['kind']}:{head['command']}"


def test_thinning_keeps_a_sections_arrays_matching():
    doc = {"v": {"t_s": list(range(1000)), "y": [float(i) * 2 for i in range(1000)], "lags": list(range(20))},
           "records": [{"i": i} for i in range(300)], "name": "x"}
    thin = fuzz_json._thin(doc)
    n = fuzz_json.THIN_TO
    assert len(thin["v"]["t_s"]) == len(thin["v"]["y"]) == n and thin["v"]["lags"] == list(range(20))
    assert [2.0 * t for t in thin["v"]["t_s"]] == thin["v"]["y"]  # the same indices in both
    assert thin["v"]["t_s"][0] == 0 and thin["v"]["t_s"][-1] == 999 and len(thin["records"]) == n
    assert thin["name"] == "x"


def test_a_figure_of_equal_inputs_is_drawn_once(monkeypatch):
    from logtool.report import figures as F

    for name in (*fuzz_json.FIGURES, "to_png"):
        monkeypatch.setattr(F, name, getattr(F, name))  # undone after the test
    monkeypatch.setattr(F, "_fuzz_memo", None, raising=False)
    drawn = []
    real = F.to_png
    monkeypatch.setattr(F, "to_png", lambda fig, dpi=80: drawn.append(dpi) or real(fig, dpi=dpi))
    fuzz_json.memo_figures()
    values = {("pid", 0.3): [0.1, 0.2, 0.3]}
    first = F.to_png(F.box_plot(values, "max_error_m"), dpi=20)
    again = F.to_png(F.box_plot({("pid", 0.3): [0.1, 0.2, 0.3]}, "max_error_m"), dpi=20)
    other = F.to_png(F.box_plot({("pid", 0.3): [0.1, 0.2, 0.4]}, "max_error_m"), dpi=20)
    assert first == again != other and drawn == [20, 20]
    with pytest.raises(ValueError):  # a figure that fails still fails, at its drawing
        F.to_png(F.box_plot({("pid", 0.3): [1e308]}, "max_error_m"), dpi=20)


#: the hang bound of one real-log mutant's inspect (seconds; over 80 s before the fix, about 2 s now)
HANG_S = 300


# the log (3.4.4-rc1) in make test, the other in make test-long: each case is a 500-boot log inspected
@pytest.mark.parametrize("name", one_fast(["copter-3.4.4-rc1.bin", "copter-3.6.4-auto-mission.bin"],
                                          fast="copter-3.4.4-rc1.bin"))
@pytest.mark.parametrize("spliced", [False, True])
def test_a_real_log_rebooted_at_500_places_inspects_without_hanging(name, spliced, tmp_path):
    """The issue's mutants (time stepped back at hundreds of places, or two real logs spliced and then stepped
    back) took over 80 s in ``inspect`` before the timeline was linear; now about 2 s.  ``inspect`` runs in a
    process of its own, stopped as a hang after :data:`HANG_S` (a hang's bound on a busy machine, not a speed
    figure: benchmarks/fuzz.py's --case-seconds 10 is the run's limit); nothing about its time is asserted."""
    import os
    import subprocess

    from conftest import real_log

    first = fuzz.parse_log(real_log(name).read_bytes(), name)
    msgs, types = list(first.msgs), list(first.types)
    if spliced:
        other = fuzz.parse_log(real_log("copter-3.3-althold.bin").read_bytes(), "other")
        msgs, types = msgs + list(other.msgs), types + list(other.types)
    path = tmp_path / "mutant.bin"
    path.write_bytes(b"".join(fuzz.reboots(msgs, types, _Fixed(500))))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    try:
        r = subprocess.run([sys.executable, "-m", "logtool", "inspect", str(path), "--json"], env=env,
                           capture_output=True, text=True, timeout=HANG_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"inspect of {name} rebooted at 500 places{' and spliced' if spliced else ''} hung "
                    f"(stopped after {HANG_S} s)")
    assert r.returncode == 0, r.stderr
    assert len(json.loads(r.stdout)["boots"]) >= 10
