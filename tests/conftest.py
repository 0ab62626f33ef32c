"""Shared test fixtures: where the real logs and the sample logs are."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_LOGS = ROOT.parent / "shared" / "logs"
SAMPLE_LOGS = ROOT / "sample_logs"
REAL_LOGS = [
    "copter-3.3-althold.bin",
    "copter-3.4.4-rc1.bin",
    "copter-3.6.4-auto-mission.bin",
    "copter-4.6.2-short.bin",
]


def real_log(name: str) -> Path:
    """Path of a real log in ../shared/logs, or skip the test with the reason."""
    path = SHARED_LOGS / name
    if not path.exists():
        pytest.skip(f"real log {path} is absent (../shared/logs is not part of a user's clone)")
    return path


def sample_log_paths() -> list[Path]:
    return sorted(SAMPLE_LOGS.glob("*.bin"))


#: the shared log that stands for all of them in a real-log sweep's fast form (make test): it has two
#: flights, a mission and a hold; the others run in make test-long (.ci/run runs both)
FAST_REAL_LOG = "copter-3.6.4-auto-mission.bin"


def one_fast(names, fast: str = FAST_REAL_LOG) -> list:
    """``names`` as parameters, every one but ``fast`` marked ``long`` (a sweep whose fast form is one case).

    A name may be a path: its file name is compared with ``fast`` and its stem is the case's id."""
    return [pytest.param(n, id=getattr(n, "stem", n), marks=() if getattr(n, "name", n) == fast else pytest.mark.long)
            for n in names]


#: the sample flights that stand for the 24 in a sample sweep's fast form, one per controller: the 24 are
#: written by one writer with one set of message types (tests/test_sim_samples.py checks it), so a
#: comparison of every message's values holds for the others as it does for these; make test-long runs all
FAST_SAMPLES = ("pid_300g_s1.bin", "mrac_400g_s2.bin", "admc_300g_s3.bin", "admc-smooth_400g_s1.bin")


def sample_params(fast=FAST_SAMPLES) -> list:
    """The sample logs as parameters (id: the file name), every one but ``fast`` marked ``long``."""
    return [pytest.param(p, id=p.name, marks=() if p.name in fast else pytest.mark.long)
            for p in sample_log_paths()]


@pytest.fixture
def shared_logs() -> Path:
    if not SHARED_LOGS.is_dir():
        pytest.skip(f"{SHARED_LOGS} is absent (real logs are not part of a user's clone)")
    return SHARED_LOGS


# How many tests the session collected before any deselection (-m, -k, --deselect), kept only when it
# collected the whole suite (pytest run with no paths: testpaths; nothing ignored, no --lf); then
# tests/test_docs.py need not collect the suite again in a subprocess.
WHOLE_SUITE_COUNT = pytest.StashKey[int]()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    whole = (config.args_source is pytest.Config.ArgsSource.TESTPATHS
             and not config.getoption("lf", default=False)
             and not config.getoption("ignore", default=None)
             and not config.getoption("ignore_glob", default=None))
    if whole:
        config.stash[WHOLE_SUITE_COUNT] = len(items)


def fleet_rows(ds, paths: bool = True) -> dict:
    """Every table of fleet dataset ``ds``: its rows sorted, as plain text (the dataset's content whatever
    its file layout), read through one connection (:func:`logtool.fleet.query.connect`, which scans the
    dataset once); without ``paths``, the log's path and name left out (two copies of one log: either
    may be kept)."""
    from logtool.fleet.dataset import TABLES, columns
    from logtool.fleet.query import connect

    con = connect(ds)
    try:
        out = {}
        for t in TABLES:
            names = [n for n, _, _, _ in columns(t) if paths or n not in ("log_path", "log_name")]
            out[t] = con.execute(f"SELECT {', '.join(names)} FROM {t} ORDER BY ALL").df().astype(str).values.tolist()
        return out
    finally:
        con.close()
