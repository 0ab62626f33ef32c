"""``logtool report``: results and model files to one HTML page with its figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional

import typer

from ._rich import Console
from .app import command_app


app = command_app()


@app.command("report")
def report(
    inputs: Optional[List[Path]] = typer.Argument(
        None, readable=False, help="Results files (logtool evaluate; its --out folder stands for its results.json) "
                   "and model files (logtool identify; an --each folder for its *.model.json).",
        show_default=False),
    out: Path = typer.Option(..., "--out", "-o", help="Report folder: index.html, flights/*.html, models/*.html, "
                                                      "replay.html, static/ (BokehJS), figures/*.png, CSV."),
    all_flights: bool = typer.Option(
        False, "--all-flights", help="Draw the four-panel figure and release zoom for every flight "
                                     "(default: the first flight of each controller and load)."),
    dpi: int = typer.Option(80, "--dpi", min=30, max=300, help="Resolution of the PNG figures."),
    jobs: int = typer.Option(1, "--jobs", help="Parallel processes drawing the figures (the report is the same "
                                               "for any number)."),
    overwrite: bool = typer.Option(
        False, "--overwrite", help="Write into an --out folder that holds files logtool did not write "
                                   "(they are kept; only the report's own files are replaced)."),
    fleet: Optional[str] = typer.Option(
        None, "--fleet", help="The fleet dashboard (logtool fleet report --out) the index links to, as a path "
                              "relative to --out (e.g. fleet, for --out review and the dashboard in review/fleet) "
                              "or a URL.", show_default=False),
    as_json: bool = typer.Option(False, "--json", help="Print what was written as JSON on stdout (keys index, "
                                                       "figures, bytes)."),
) -> None:
    """Write the post-flight review: an index (a verdict per flight), a page per flight and per model, replay.

    Example:

    \b
        logtool report evaluation/results.json flight.model.json --out review --jobs 2
    """
    from ..report import build_report

    from .._jsonio import check_writable

    check_writable(out, folder=True)
    paths = list(inputs or [])
    command = ["logtool", "report", *map(str, paths), "--out", str(out)]
    if all_flights:
        command.append("--all-flights")
    if dpi != 80:
        command += ["--dpi", str(dpi)]
    if fleet:
        command += ["--fleet", fleet]
    # --jobs is left out of the recorded command: it does not change a byte of the report
    index = build_report(paths, out, command=command, all_flights=all_flights, dpi=dpi,
                         overwrite=overwrite, jobs=jobs, fleet_href=_fleet_index(fleet))
    n_fig = len(list((index.parent / "figures").glob("*.png")))
    size = sum(p.stat().st_size for p in index.parent.rglob("*") if p.is_file())
    if as_json:
        typer.echo(json.dumps({"index": str(index), "figures": n_fig, "bytes": size}, indent=2))
        return
    Console(soft_wrap=True, highlight=False).print(
        f"report written: {index} ({n_fig} figures, {size / 1e6:.1f} MB in {index.parent})")


def _fleet_index(fleet: str | None) -> str | None:
    """The link to the fleet dashboard: its folder's ``index.html`` unless a page is named."""
    if not fleet:
        return None
    return fleet if fleet.endswith(".html") else fleet.rstrip("/") + "/index.html"
