"""The stock autopilot alone: no outer controller, the altitude set-point is the reference.

The identified model maps the altitude set-point (``CTUN.DAlt``) to the
altitude with ArduPilot's own altitude controller inside it
(``docs/replay.md``), so "no outer controller" is ``u(k) = r(k)``: the
baseline every outer controller has to improve on.  The command stays in the
common allowed range (it is the reference, clipped to ``u_min_m``/``u_max_m``).
"""

from __future__ import annotations

from .base import CommandLimits
from .config import CommonConfig, check_ts, config_for


class Autopilot:
    """``step(reference_m, measurement_m) -> reference_m`` (clipped to the absolute bounds)."""

    name = "autopilot"

    def __init__(self, ts_s: float, config: CommonConfig | None = None, **params) -> None:
        self.ts_s = check_ts(ts_s)
        self.config = config_for(CommonConfig, config, params, owner=self.name)
        self._limits = CommandLimits(self.config.max_correction_m, self.config.u_min_m, self.config.u_max_m)

    def reset(self, reference_m: float = 0.0, measurement_m: float = 0.0) -> None:
        """Nothing to reset: the autopilot has no state of its own here."""

    def step(self, reference_m: float, measurement_m: float, disturbance: float | None = None) -> float:
        """The reference, clipped; ``disturbance`` is not used."""
        lo, hi = self._limits.bounds(reference_m)
        return min(max(reference_m, lo), hi)
