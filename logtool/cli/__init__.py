"""Command-line interface: one module per command, registered on :data:`app`."""

from __future__ import annotations

from .app import app

# Each command module registers itself on ``app`` when imported.
# (command modules are imported here as they land)
from . import report  # noqa: E402,F401


def main() -> None:
    """Console-script entry point."""
    app(prog_name="logtool")
