"""logtool.sysid.cpu: a computation beside the caller in a forked child, with the serial result always."""

import os
import sys
import time
import warnings

import numpy as np
import pytest

from logtool.sysid import cpu
from logtool.workflows.identify import identify_logs, write_model

from tests.conftest import SAMPLE_LOGS

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the fork is used on Linux only")


@pytest.fixture
def forking(monkeypatch):
    # pytest-xdist's worker runs threads (execnet), where identify itself would not fork
    monkeypatch.setattr(cpu, "can_fork", lambda: True)


def _work():
    warnings.warn("first", UserWarning, stacklevel=2)
    warnings.warn("second", RuntimeWarning, stacklevel=2)
    return {"pid": os.getpid(), "x": np.arange(200_000) * 0.5}


def test_result_and_warnings_come_back_in_order(forking):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with cpu.beside(_work) as join:
            got = join()
    assert got["pid"] != os.getpid(), "the function ran in the caller, not in a child"
    np.testing.assert_array_equal(got["x"], np.arange(200_000) * 0.5)
    assert [(str(w.message), w.category) for w in caught] == [("first", UserWarning), ("second", RuntimeWarning)]


def test_a_child_that_fails_runs_again_in_the_caller(forking):
    parent = os.getpid()

    def fails_in_child():
        if os.getpid() != parent:
            raise ValueError("only in the child")
        return "caller"

    with cpu.beside(fails_in_child) as join:
        assert join() == "caller"

    def fails_everywhere():
        raise KeyError("both")

    with cpu.beside(fails_everywhere) as join, pytest.raises(KeyError, match="both"):
        join()


def test_a_result_that_cannot_be_pickled_is_computed_in_the_caller(forking):
    with cpu.beside(lambda: (lambda: os.getpid())) as join:
        assert join()() == os.getpid()


def _children() -> set:
    """This process's children (any state, zombies included), from /proc."""
    out = set()
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                stat = open(f"/proc/{p}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid():
                out.add(int(p))
    return out


def test_leaving_the_block_without_join_kills_the_child(forking):
    before = _children()
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError), cpu.beside(lambda: time.sleep(60)):
        assert len(_children() - before) == 1, "no child started"
        raise RuntimeError("the caller failed")
    assert time.perf_counter() - t0 < 10, "the child was waited for, not killed"
    assert _children() - before == set(), "the child is left (running or a zombie)"


def test_no_fork_without_a_second_core_or_with_the_variable(monkeypatch):
    monkeypatch.setattr(cpu, "_cores", lambda: 1)
    assert not cpu.can_fork()
    monkeypatch.setattr(cpu, "_cores", lambda: 2)
    monkeypatch.setenv("LOGTOOL_NO_FORK", "1")
    assert not cpu.can_fork()
    with cpu.beside(os.getpid) as join:
        assert join() == os.getpid()


def test_identify_forked_writes_the_serial_file(forking, monkeypatch, tmp_path):
    log = SAMPLE_LOGS / "pid_300g_s1.bin"
    write_model(identify_logs([log]), tmp_path / "forked.json")
    monkeypatch.setattr(cpu, "can_fork", lambda: False)
    write_model(identify_logs([log]), tmp_path / "serial.json")
    assert (tmp_path / "forked.json").read_bytes() == (tmp_path / "serial.json").read_bytes()
