"""The numerics' parameter names, as the CLI's flags, in the messages a user reads.

The numeric packages name a parameter in backquotes (```ts_s` 0.01: finer
than ...``, ``give `t_from`/`t_to```): the names a library caller passes.
A command's user set them by flags; :func:`flagged` writes each backquoted
name as its flag (``--ts``, ``--from/--to``), and :func:`naming_flags` does so
for the error a workflow lets through.  A name without a flag loses its
backquotes only.
"""

from __future__ import annotations

import re
from contextlib import contextmanager
from typing import Iterator

from ..errors import LogtoolError

#: parameter -> flag, over every command (a parameter has one meaning everywhere)
FLAGS = {
    "input": "--input",
    "output": "--output",
    "ts_s": "--ts",
    "t_from": "--from",
    "t_to": "--to",
    "na": "--na",
    "nb": "--nb",
    "nk": "--nk",
    "offset": "--offset",
    "foptd": "--foptd",
    "max_nfev": "--foptd-max-nfev",
    "foptd_max_nfev": "--foptd-max-nfev",
    "lam": "--lambda",
    "load_channel": "--load-channel",
    "boot": "--boot",
    "jobs": "--jobs",
    "validate": "--validate",
    "each": "--each",
    "merge": "--merge",
    "disturbance": "--disturbance",
    "plant": "--plant",
    "load_kg": "--load",
}

_NAME = re.compile(r"`(\w+)`")


def flagged(text: str) -> str:
    """``text`` with every backquoted parameter name written as its flag (``--from/--to`` for
    ```t_from`/`t_to```)."""
    text = text.replace("`t_from`/`t_to`", "--from/--to")
    return _NAME.sub(lambda m: FLAGS.get(m.group(1), m.group(1)), text)


@contextmanager
def naming_flags() -> Iterator[None]:
    """Let a :class:`LogtoolError` through with its message :func:`flagged` (same object, same type)."""
    try:
        yield
    except LogtoolError as exc:
        if exc.args and isinstance(exc.args[0], str):
            exc.args = (flagged(exc.args[0]), *exc.args[1:])
        raise
