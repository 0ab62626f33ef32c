"""The flight-scoring window ends before the landing descent (section 4.5.1: the pilot lands after the response)."""

from __future__ import annotations

import pytest

from logtool.workflows.flight import evaluate_log
from logtool.sim.flight import FlightConfig, simulate
from logtool.sim.write import write_flight


@pytest.fixture(scope="module")
def late_release_log(tmp_path_factory):
    # released at 40 s, landing from 46 s (duration 60 s minus the simulator's 14 s): the 10-s window
    # after the release would reach 50 s, 4 s into the descent
    d = tmp_path_factory.mktemp("late")
    cfg = FlightConfig(load_kg=0.3, seed=3, duration_s=60.0, release_t_s=40.0, nudges=False)
    assert cfg.land_t_s == pytest.approx(46.0)
    path, _ = write_flight(simulate(cfg), d / "late.bin")
    return path


def test_flight_window_is_cut_before_landing(late_release_log):
    flight, recs, skip = evaluate_log(late_release_log)
    assert skip is None and recs
    for r in recs:
        # inside the window the vehicle is still in hover: the error is the release's, not the descent's
        assert r["max_error_m"] < 0.8, r
        # ended at the landing descent the command shows (the pilot starts it at 46 s), not at 50 s
        assert 44.0 < r["window_end_s"] < 47.0, r
        assert "landing" in r["note"], r["note"]
