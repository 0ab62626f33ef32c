"""What the simulator's parameter dataclasses share: dict round trip and number checks."""

from __future__ import annotations

from dataclasses import asdict

from ..numbers import positive as check_positive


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
        check_positive(f"{prefix}{name}", getattr(obj, name), zero_ok=not positive, parse=False, sep=" = ")
