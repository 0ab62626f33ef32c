"""A P-only controller from outside logtool: one module and one row.

The fake distribution beside it (``logtool_p_only-0.1.dist-info``) declares the entry point
``p-only = p_only:ROW`` of the group ``logtool.controllers``: with this folder on ``sys.path``
(``PYTHONPATH=$PWD:$PWD/tests/plugins``) the controller table has the row and every test that
reads the table tests it too (``docs/controllers.md``); ``tests/test_registry.py`` puts it there
itself.  ``u = r + kp (r - y)``, clipped like every controller: with ``kp = 0`` it is the autopilot
alone; it holds an input-step load with the offset of a proportional loop.
"""

from __future__ import annotations

from dataclasses import dataclass

from logtool.control.base import CommandLimits
from logtool.control.config import CommonConfig, check_ts
from logtool.control.registry import ControllerSpec
from logtool.errors import ConfigError
from logtool.numbers import number


@dataclass(frozen=True)
class POnlyConfig(CommonConfig):
    """A proportional controller's one gain."""

    kp: float = 0.8

    def validate(self) -> "POnlyConfig":
        self._validate_common()
        if number("kp", self.kp) < 0.0:
            raise ConfigError(f"kp={self.kp!r}: expected a gain >= 0")
        return self


class POnly:
    """``step(reference_m, measurement_m) -> r + kp (r - y)``, clipped to the common limits."""

    name = "p-only"

    def __init__(self, ts_s: float, config: POnlyConfig) -> None:
        self.ts_s, self.config = check_ts(ts_s), config
        self._limits = CommandLimits(config.max_correction_m, config.u_min_m, config.u_max_m)

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        """Nothing to reset: a proportional controller has no state."""

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """One sample: the clipped proportional command; ``disturbance`` is not used."""
        lo, hi = self._limits.bounds(reference_m)
        return min(max(reference_m + self.config.kp * (reference_m - measurement_m), lo), hi)


def _build(ts_s: float, model, config: POnlyConfig) -> POnly:
    return POnly(ts_s, config)


ROW = ControllerSpec("p-only", POnlyConfig, _build, "proportional only", "#e377c2")
