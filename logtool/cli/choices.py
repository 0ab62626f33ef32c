"""Options that take one of a fixed set of names, or a comma-separated list of them.

``typer.Option(..., parser=Choices(values))``: the value is checked when the
command line is parsed, so a bad one is a usage error (one line, exit 2,
:mod:`logtool.cli.app`) naming what was expected, and the help shows the
choices (``<a|b|c>``) instead of ``<str>`` (:class:`logtool.cli.app.LogtoolCommand`
asks :meth:`Choices.metavar`).  ``values`` may be a function, looked up at
parse and help time: the controllers come from the controller table, so a
registered controller is a valid choice at once.

The other fixed sets belong to modules that import numpy, which a command's
``--help`` and usage errors must not wait for (``benchmarks/cli_startup.py``):
the command line keeps its copy of each name list below, and
``tests/test_cli_lazy.py`` fails when one differs from its owner's.
"""

from __future__ import annotations

from typing import Callable, Sequence, Union

import typer

Values = Union[Sequence[str], Callable[[], Sequence[str]]]

#: :data:`logtool.sysid.data.OFFSET_MODES`
OFFSET_MODES = ("segment", "constant", "common", "means", "none")
#: :data:`logtool.sysid.pipeline.FOPTD_METHODS`
FOPTD_METHODS = ("two-point", "step-least-squares", "least-squares")
#: :data:`logtool.replay.plants.PLANT_NAMES`
PLANT_NAMES = ("seed-arx", "seed-foptd")
#: :data:`logtool.replay.scenarios.SCENARIOS`, ``DISTURBANCES`` and ``HORIZONS``
SCENARIOS = ("dropoff", "pick-and-place", "input-step", "output-step", "parameter-change", "step", "ramp", "sine")
DISTURBANCES = ("auto", "release", "mass")
HORIZONS = ("seed", "model")


class Choices:
    """A typer ``parser``: one of ``values`` (``many``: comma-separated, each one of them).

    Returns the value as given, stripped (a list: its names joined by commas,
    repeats dropped), so that the command's own parsing is unchanged.
    """

    def __init__(self, values: Values, *, many: bool = False) -> None:
        self._values = values
        self.many = many

    def values(self) -> tuple[str, ...]:
        v = self._values() if callable(self._values) else self._values
        return tuple(v)

    def metavar(self) -> str:
        names = "|".join(self.values())
        return f"<{names}>[,...]" if self.many else f"<{names}>"

    def __call__(self, value):
        if value is None or not isinstance(value, str):
            return value
        allowed = self.values()
        items = [s for s in (s.strip() for s in value.split(",")) if s] if self.many else [value.strip()]
        bad = [s for s in items if s not in allowed]
        if bad or not items:
            what = "names from" if self.many else "one of"
            raise typer.BadParameter(f"{(bad[0] if bad else value)!r}: expected {what} {', '.join(allowed)}")
        return ",".join(dict.fromkeys(items)) if self.many else items[0]


def controller_names() -> tuple[str, ...]:
    """Every controller of the table (:mod:`logtool.control.registry`, which imports no numerics)."""
    from ..control import registry

    return registry.names()


def simulated_controller_names() -> tuple[str, ...]:
    """The controllers the simulator can fly."""
    from ..control import registry

    return registry.names(simulated=True)


def controllers_help() -> str:
    """``name: label`` of every controller, for an option's help."""
    from ..control import registry

    return "; ".join(f"{s.name}: {s.label}" for s in registry.specs())
