"""The controller interface shared by the simulator and the offline replay.

A controller is the outer altitude loop (see ``docs/replay.md``): every
``ts_s`` seconds it receives the altitude reference and the measured altitude,
both in metres, and returns the altitude command in metres that the vehicle's
stabilised inner loop follows (ArduPilot's ``CTUN.DAlt``).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Controller(Protocol):
    """Outer-loop altitude controller: ``step(reference_m, measurement_m, disturbance=None) -> command_m``.

    What the replay (:func:`logtool.replay.loop.run_loop`) and the simulator
    call: ``reset`` once at the operating point, then ``step`` once per
    sample.  ``disturbance`` is the measured input disturbance at this sample
    (metres at the command, DMC's eq. 3.87 feed-forward); it is passed only to
    a controller whose registry row ``takes_disturbance``, and every other
    controller accepts and ignores it.
    """

    #: Sample time in seconds; ``step`` is called once per sample.
    ts_s: float
    #: Short name used in results and figures (``pid``, ``mrac``, ``dmc``, ...).
    name: str
    #: Its frozen config (:mod:`logtool.control.config`); the replay reads the command limits from it.
    config: Any

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        """Clear the internal state, starting bumpless at the given operating point."""

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """Advance one sample and return the command (metres)."""


@runtime_checkable
class HorizonController(Controller, Protocol):
    """A DMC-family controller: the horizons the replay chose and records.

    ``p`` prediction horizon and ``c`` control horizon (samples of the
    controller's grid), ``n_model`` the number of step-response coefficients
    (section 3.2).
    """

    p: int
    c: int
    n_model: int


class CommandLimits:
    """The allowed command: ``reference +/- span`` inside ``[u_min, u_max]`` (metres).

    Every controller clips its command with this, so the replay compares
    controllers under the same actuator limits.
    """

    __slots__ = ("span", "u_min", "u_max")

    def __init__(self, span_m: float, u_min_m: float, u_max_m: float):
        self.span, self.u_min, self.u_max = float(span_m), float(u_min_m), float(u_max_m)

    def bounds(self, r: float) -> tuple[float, float]:
        """Lowest and highest command allowed at reference ``r``."""
        # plain comparisons: this runs once per controller step
        lo = r - self.span
        if self.u_min > lo:
            lo = self.u_min
        hi = r + self.span
        if self.u_max < hi:
            hi = self.u_max
        return lo, hi
