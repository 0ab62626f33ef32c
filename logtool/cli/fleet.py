"""``logtool fleet ingest|query|report|compact|check``: every flight of every vehicle, as a queryable dataset."""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import List, Optional

import typer

from ..errors import ConfigError
from .app import command_app, stderr_is_terminal, warning_line
from .choices import Choices

fleet_app = command_app(
    help="Fleet scale: ingest every log into a Parquet flight dataset (on Dask), query it with SQL, "
         "report per-vehicle trends and drift.\n\n"
         "Example:\n\n\b\n"
         "    logtool fleet ingest logs/ --out fleet.ds\n"
         "    logtool fleet query fleet.ds \"SELECT vehicle, count(*) FROM flights GROUP BY vehicle\"\n"
         "    logtool fleet report fleet.ds --out fleet-report",
    no_args_is_help=True,
)

FORMATS = ("table", "csv", "json")


@fleet_app.command("ingest")
def ingest_cmd(
    logs: List[Path] = typer.Argument(..., help="DataFlash logs, or folders searched recursively for *.bin."),
    out: Path = typer.Option(..., "--out", "-o", help="The dataset folder (created; an existing dataset is added to)."),
    scheduler: Optional[str] = typer.Option(
        None, "--scheduler",
        help="Address of a running Dask scheduler (tcp://host:8786), or 'synchronous' for no cluster. "
             "Default: a local cluster of processes."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Processes of the local cluster (default: cores)."),
    vehicle: Optional[str] = typer.Option(
        None, "--vehicle", help="Vehicle id for every log of this run (default: BRD_SERIAL_NUM, the flight "
                                "controller's id in MSG, SYSID_THISMAV, else the log's folder name)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Logs per task (default: about four tasks per "
                                                              "worker, at most 8)."),
    as_json: bool = typer.Option(False, "--json", help="Print the counts as JSON on stdout (keys found, committed, "
                                                       "failed, skipped, duplicates, scheduler, dataset, workers, "
                                                       "batches, wall_s, review_s, commit_s, startup_s, lost_tasks)."),
    wait: bool = typer.Option(False, "--wait", help="Wait for another ingest or compact of DATASET to end "
                                                    "(default: refuse, naming it)."),
) -> None:
    """Review every log (inspect summary, identification, release indices, maintenance figures) into DATASET.

    Example:

    \b
        logtool fleet ingest logs/ --out fleet.ds --workers 2
        logtool fleet ingest logs/ --out fleet.ds --scheduler tcp://scheduler:8786
    """
    from ..fleet.ingest import ingest

    if workers is not None and scheduler is not None:
        raise ConfigError("--workers sizes the local cluster: not with --scheduler")
    if batch is not None and batch < 1:
        raise ConfigError(f"--batch {batch}: expected a positive number of logs per task")
    logging.getLogger("distributed").setLevel(logging.ERROR)
    with _progress_bar() as progress:
        result = ingest(logs, out, scheduler=scheduler, workers=workers, vehicle=vehicle, progress=progress,
                        batch_size=batch, wait=wait)
    if result.failed:
        warning_line(f"{result.failed} log(s) could not be reviewed: see the failures table "
                     f"(logtool fleet query {out} \"SELECT log_path, reason FROM failures\")")
    if as_json:
        doc = dict(result.to_dict(), scheduler=str(result.scheduler), dataset=str(out))
        typer.echo(json.dumps({k: _cell(v) for k, v in doc.items()}, indent=2))
        return
    typer.echo(f"{result.found} logs: {result.committed} committed ({result.failed} as failures), "
               f"{result.skipped + result.duplicates} already in the dataset; scheduler {result.scheduler}; "
               f"{result.wall_s:.1f} s; dataset {out}")


@contextlib.contextmanager
def _progress_bar():
    """A rich bar on stderr (logs done, rate, time left) while the ingest runs; nothing when stderr is no terminal.

    Yields the ``progress(done, total)`` callback of :func:`logtool.fleet.ingest.ingest`.
    """
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TaskProgressColumn, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    columns = (TextColumn("fleet ingest"), BarColumn(), MofNCompleteColumn(), TextColumn("logs"),
               TaskProgressColumn(), TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
               TextColumn("left"), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=False, refresh_per_second=4,
                  disable=not stderr_is_terminal()) as bar:
        task = bar.add_task("logs", total=None, rate="")
        t0 = time.perf_counter()

        def progress(done: int, total: int) -> None:
            dt = time.perf_counter() - t0
            rate = f"{done / dt:.2f} logs/s" if done and dt > 0 else "starting"
            bar.update(task, completed=done, total=total, rate=rate)

        yield progress


def _cell(v):
    if v is None:
        return None
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (_dt.datetime, _dt.date)):
        return v.isoformat()
    if isinstance(v, (list, tuple)):
        return [_cell(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):  # numpy scalars
        return _cell(v.item())
    if isinstance(v, (int, bool, str)):
        return v
    return str(v)


@fleet_app.command("query")
def query_cmd(
    dataset: Path = typer.Argument(..., help="A dataset folder made by 'logtool fleet ingest'."),
    sql: str = typer.Argument(..., help="SQL (DuckDB) over the views flights, releases, models, events, failures."),
    fmt: str = typer.Option("table", "--format", parser=Choices(FORMATS),
                            help="table (rich), csv, or json (a list of row objects)."),
    as_json: bool = typer.Option(False, "--json", help="Print the rows as JSON (a list of row objects): --format json."),
    unsafe: bool = typer.Option(False, "--unsafe", help="The full DuckDB: read and write any file, COPY, ATTACH, "
                                                        "extensions (default: SELECT over the dataset only)."),
) -> None:
    """Run SQL over the dataset's tables with DuckDB (read-only, the dataset's files only, unless --unsafe).

    Example:

    \b
        logtool fleet query fleet.ds "SELECT vehicle, median(battery_res_ohm) FROM flights GROUP BY vehicle"
    """
    from ..fleet.query import run_query

    if as_json and fmt not in ("table", "json"):
        raise ConfigError(f"--json with --format {fmt}: --json is --format json, give one of them")
    fmt = "json" if as_json else fmt
    names, rows = run_query(dataset, sql, unsafe=unsafe)
    rows = [[_cell(v) for v in r] for r in rows]
    if fmt == "json":
        typer.echo(json.dumps([dict(zip(names, r)) for r in rows], indent=1, allow_nan=False))
    elif fmt == "csv":
        w = csv.writer(sys.stdout, lineterminator="\n")
        w.writerow(names)
        for r in rows:
            w.writerow(["" if v is None else (json.dumps(v) if isinstance(v, list) else v) for v in r])
    else:
        from rich.console import Console
        from rich.table import Table

        t = Table(show_lines=False)
        for n in names:
            t.add_column(n)
        for r in rows:
            t.add_row(*["" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)) for v in r])
        Console(highlight=False, soft_wrap=True).print(t)
        typer.echo(f"{len(rows)} row(s)")


@fleet_app.command("report")
def report_cmd(
    dataset: Path = typer.Argument(..., help="A dataset folder made by 'logtool fleet ingest'."),
    out: Path = typer.Option(..., "--out", "-o",
                             help="Report folder (index.html, drift.json, figures/, flights/, static/)."),
    as_json: bool = typer.Option(False, "--json", help="Print the report's summary as JSON on stdout (keys index, "
                                                       "flights, vehicles, failures, flagged)."),
    parent_static: bool = typer.Option(False, "--parent-static",
                                       help="Load BokehJS from ../static/ (a dashboard inside a 'logtool report' "
                                            "folder, which holds it) instead of copying it into --out."),
) -> None:
    """The fleet dashboard (a chart per metric, the drift flags, sortable tables) and each flight's page, as HTML.

    Example:

    \b
        logtool fleet report fleet.ds --out fleet-report
    """
    from ..fleet.dataset import Dataset
    from ..report.fleet import build_fleet_report

    Dataset.open(dataset)  # a folder that is not a dataset is one error line before any work
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    summary = build_fleet_report(dataset, out, parent_static=parent_static,
                                 command=["logtool", "fleet", "report", str(dataset), "--out", str(out),
                                          *(["--parent-static"] if parent_static else [])])
    if as_json:
        doc = {"index": str(out / "index.html"), "flights": summary["flights"],
               "vehicles": list(summary["vehicles"]), "failures": summary["failures"],
               "flagged": list(summary["flagged"])}
        typer.echo(json.dumps({k: _cell(v) for k, v in doc.items()}, indent=2))
        return
    typer.echo(f"fleet report: {out / 'index.html'} ({summary['flights']} flights, {len(summary['vehicles'])} "
               f"vehicles, {summary['failures']} failures); drift flagged on: {', '.join(summary['flagged']) or 'none'}")


@fleet_app.command("compact")
def compact_cmd(
    dataset: Path = typer.Argument(..., help="A dataset folder made by 'logtool fleet ingest' (rewritten in place)."),
    as_json: bool = typer.Option(False, "--json", help="Print the sizes as JSON on stdout (keys files_before, "
                                                       "files_after, bytes_before, bytes_after, folders_merged, "
                                                       "dataset)."),
    wait: bool = typer.Option(False, "--wait", help="Wait for an ingest of DATASET to end (default: refuse)."),
) -> None:
    """Merge each vehicle and date's fragments into one file (atomic per folder; holds the dataset's lock).

    Example:

    \b
        logtool fleet compact fleet.ds
    """
    from ..fleet.compact import compact

    r = compact(dataset, wait=wait)
    if as_json:
        typer.echo(json.dumps(r.to_dict(), indent=2))
        return
    typer.echo(f"fleet compact: {r.files_before} files, {r.bytes_before / 1e6:.2f} MB -> {r.files_after} files, "
               f"{r.bytes_after / 1e6:.2f} MB ({r.folders_merged} folders merged); dataset {dataset}")


@fleet_app.command("check")
def check_cmd(
    dataset: Path = typer.Argument(..., help="A dataset folder made by 'logtool fleet ingest'."),
    repair: bool = typer.Option(False, "--repair", help="Move what is damaged or foreign into DATASET/_quarantine/ "
                                                        "and review the missing logs again from their paths."),
    scheduler: Optional[str] = typer.Option(
        "synchronous", "--scheduler", help="Where --repair reviews the missing logs: 'synchronous' (default, "
                                           "this process), a Dask scheduler's address, or 'local' for a local "
                                           "cluster."),
    wait: bool = typer.Option(False, "--wait", help="With --repair: wait for an ingest or compact of DATASET to end."),
    as_json: bool = typer.Option(False, "--json", help="Print the findings as JSON on stdout (keys dataset, clean, "
                                                       "damaged, missing, repaired, quarantined, reingested, gone)."),
) -> None:
    """List the damaged, foreign and missing files and logs of DATASET; --repair mends it. Exit 1 if not clean.

    Example:

    \b
        logtool fleet check fleet.ds
        logtool fleet check fleet.ds --repair
    """
    from ..fleet.repair import check

    r = check(dataset, repair=repair, scheduler=None if scheduler == "local" else scheduler, wait=wait)
    if as_json:
        typer.echo(json.dumps(r.to_dict(), indent=2))
    else:
        for d in r.damaged:
            typer.echo(f"damaged: {d['file']}: {d['reason']}")
        for m in r.missing:
            typer.echo(f"missing: {m['log_path']} ({m['log_hash']})" + (f": {m['lost']}" if m.get("lost") else ""))
        for g in r.gone:
            typer.echo(f"gone: {g}: no longer there, cannot be reviewed again")
        state = "clean" if r.clean else f"{len(r.damaged)} file(s) damaged or foreign, {len(r.missing)} log(s) missing"
        done = (f"; repaired: {len(r.quarantined)} moved to _quarantine/, {r.reingested} log(s) reviewed again"
                if r.repaired else "")
        typer.echo(f"fleet check: {state}{done}; dataset {dataset}")
    if not r.clean and not r.repaired:
        raise typer.Exit(1)
