"""Options that take one of a fixed set of names, or a comma-separated list of them.

``typer.Option(..., parser=Choices(values))``: the value is checked when the
command line is parsed, so a bad one is a usage error (one line, exit 2,
:mod:`logtool.cli.app`) naming what was expected, and the help shows the
choices (``<a|b|c>``) instead of ``<str>`` (:func:`logtool.cli.app._plain_metavars`
asks :meth:`Choices.metavar`).  ``values`` may be a function, looked up at
parse and help time: the controllers come from the controller table, so a
registered controller is a valid choice at once.
"""

from __future__ import annotations

from typing import Callable, Sequence, Union

import typer

Values = Union[Sequence[str], Callable[[], Sequence[str]]]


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
