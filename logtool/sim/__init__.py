"""Simulated load-drop flights written as genuine DataFlash logs.

:func:`simulate` flies a :class:`FlightConfig` (vehicle of
:mod:`~logtool.sim.vehicle`, sensors of :mod:`~logtool.sim.sensors`, pilot of
:mod:`~logtool.sim.pilot`, ArduPilot-like inner loop of :mod:`~logtool.sim.inner`,
outer-loop controller under test); :func:`write_flight` writes the ``.bin``
and its ``.truth.json`` sidecar; :func:`truth_model` is the linear
command -> altitude model the simulation implies (:mod:`~logtool.sim.truth`).
"""

from .flight import FlightConfig, SimulatedFlight, simulate, truth_model
from .write import TRUTH_SCHEMA, TRUTH_VERSION, read_truth, write_flight

__all__ = [
    "FlightConfig",
    "SimulatedFlight",
    "simulate",
    "truth_model",
    "write_flight",
    "read_truth",
    "TRUTH_SCHEMA",
    "TRUTH_VERSION",
]
