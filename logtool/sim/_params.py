"""What the simulator's parameter dataclasses share: dict round trip and number checks."""

from __future__ import annotations

import math
from dataclasses import asdict

from ..errors import ConfigError


class ParamsDict:
    """Mixin for frozen parameter dataclasses: ``to_dict`` / ``from_dict`` (unknown keys ignored).

    Keys a subclass adds to ``to_dict`` (derived values) are dropped again by
    ``from_dict``, so the round trip holds.
    """

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict):
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in names})


def check_numbers(obj, names, prefix: str = "", positive: bool = True) -> None:
    """Refuse a field of ``obj`` that is not a finite number > 0 (``positive``) or >= 0."""
    for name in names:
        v = getattr(obj, name)
        ok = isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 if positive else v >= 0)
        if not ok:
            what = "a positive number" if positive else "a non-negative number"
            raise ConfigError(f"{prefix}{name} = {v!r}: expected {what}")
