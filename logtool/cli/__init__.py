"""Command-line interface: one module per command, registered on :data:`app`."""

from __future__ import annotations

from .app import app

# Each command module registers itself on ``app`` when imported.
from . import inspect as _inspect  # noqa: F401,E402
from . import report  # noqa: E402,F401
from . import identify as _identify  # noqa: E402,F401
from . import evaluate as _evaluate  # noqa: E402,F401
from . import simulate as _simulate  # noqa: E402,F401


def main() -> None:
    """Console-script entry point."""
    app(prog_name="logtool")
