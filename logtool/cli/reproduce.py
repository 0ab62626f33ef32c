"""``logtool reproduce``: the dissertation's checkable claims beside logtool's values."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from ._rich import Console, Table
from .app import command_app

_STYLE = {"reproduced": "green", "partly": "yellow", "not reproduced": "red", "not comparable": "blue"}


def print_rows(rows, console: Console) -> None:
    """The claims table: claim, section, seed, logtool, status, why."""
    t = Table(title="Seed reproduction (Chikasha 2018) beside logtool", show_lines=True,
              caption="status: reproduced | partly | not reproduced | not comparable; why: the reason in numbers")
    for col in ("claim", "section", "seed value", "logtool value", "status", "why"):
        t.add_column(col, overflow="fold")
    for r in rows:
        t.add_row(r.claim, r.section, r.seed_value, r.logtool_value,
                  f"[{_STYLE[r.status]}]{r.status}[/]", r.why)
    console.print(t)


app = command_app()


@app.command("reproduce")
def reproduce(
    as_json: bool = typer.Option(False, "--json", help="Print the rows as a JSON list (keys claim, section, "
                                                       "seed_value, logtool_value, status, why)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o",
                                       help="Also write reproduce.json (rows, replay records, Figure 4.2 "
                                            "traces) into this folder, for logtool report."),
    timing: bool = typer.Option(True, "--timing/--no-timing",
                                help="Measure Table 4.4's ADMC/PID step-time ratio (a timing: --no-timing "
                                     "for files that are committed or compared)."),
) -> None:
    """Put each checkable claim of the dissertation beside logtool's value, with its status and why.

    Example:

    \b
        logtool reproduce
        logtool reproduce --json --no-timing
    """
    from .._jsonio import check_writable, output_dir, write_json
    from ..replay.reproduce import SCHEMA, run_reproduction

    if out is not None:
        check_writable(out, folder=True)
    result = run_reproduction(timing=timing)
    if out is not None:
        write_json(output_dir(out) / "reproduce.json", result.to_dict(), *SCHEMA)
    if as_json:
        json.dump([r.to_dict() for r in result.rows], sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
    print_rows(result.rows, Console(soft_wrap=False, highlight=False, width=200))
