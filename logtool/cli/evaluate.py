"""``logtool evaluate``: replay the controllers on identified models and score real flights."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ..control.registry import default_names
from ..errors import LogFormatError
from ._rich import BarColumn, Console, MofNCompleteColumn, Progress, Table, TextColumn, TimeElapsedColumn
from .app import command_app, stderr_is_terminal
from .choices import DISTURBANCES, HORIZONS, PLANT_NAMES, SCENARIOS, Choices, controller_names, controllers_help

app = command_app()


def _fmt(v, nd=2):
    return "-" if v is None else f"{v:.{nd}f}"


def print_table(rows: list[dict], console: Console) -> None:
    """The seed's Table 4.3 layout: rows controller x load, columns E_M, E_SS, T_C, O_V."""
    by_section: dict = {}
    for r in rows:
        by_section.setdefault((r["source"], r.get("plant"), r["scenario"]), []).append(r)
    for (source, plant, scenario), rs in by_section.items():
        title = (f"Replay on {plant}" if source == "replay" else source.replace("flight", "Flights")) + \
            f": {scenario} (Table 4.3 layout; means over stable runs)"
        t = Table(title=title, caption="E_M maximum error, E_SS steady-state error, T_C compensation "
                                       "time (+/-0.15 m), O_V percentage overshoot")
        t.add_column("Controller (load)")
        t.add_column("E_M (m)", justify="right")
        t.add_column("E_SS (m)", justify="right")
        t.add_column("T_C (s)", justify="right")
        t.add_column("O_V (%)", justify="right")
        t.add_column("n", justify="right")
        if source == "replay":
            t.add_column("step (us)", justify="right")
        for r in rs:
            load = "?" if r["load_kg"] is None else f"{r['load_kg']:g} kg"
            cells = [f"{r['controller']} ({load})", _fmt(r["max_error_m"]), _fmt(r["steady_state_error_m"]),
                     _fmt(r["compensation_time_s"], 1), _fmt(r["overshoot_pct"], 0),
                     f"{r['n']}" + (f" ({r['unstable']} unstable)" if r["unstable"] else "")]
            if source == "replay":
                cells.append(_fmt(r["step_time_us"], 1))
            t.add_row(*cells)
        console.print(t)


def print_unstable(records: list[dict], console: Console) -> None:
    """The replays that were not stable, apart: they are in no mean above."""
    bad = [r for r in records if r.get("source") == "replay" and r.get("stable") is False]
    if not bad:
        return
    t = Table(title=f"Unstable replays ({len(bad)}): not in the means")
    for col in ("Plant", "Scenario", "Controller (load)", "Reason", "From (s)"):
        t.add_column(col)
    for r in bad:
        load = "?" if r.get("load_kg") is None else f"{r['load_kg']:g} kg"
        at = r.get("unstable_at_s") if r.get("unstable_at_s") is not None else r.get("diverged_at_s")
        t.add_row(str(r.get("plant") or "identified"), str(r.get("scenario")), f"{r['controller']} ({load})",
                  str(r.get("unstable_reason") or "diverged"), _fmt(at))
    console.print(t)


def print_json(records: list[dict], jpath: Path, cpath: Path) -> None:
    """What the tables say, as one JSON document: the Table 4.3 rows, the unstable replays, the files."""
    from .._jsonio import to_jsonable
    from ..replay.batch import table_rows

    unstable = [{k: r.get(k) for k in ("plant", "scenario", "controller", "load_kg", "unstable_reason",
                                       "unstable_at_s", "diverged_at_s")}
                for r in records if r.get("source") == "replay" and r.get("stable") is False]
    doc = {"rows": table_rows(records), "unstable": unstable, "results": str(jpath), "csv": str(cpath),
           "records": len(records)}
    json.dump(to_jsonable(doc), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


@app.command("evaluate")
def evaluate(
    inputs: Optional[List[Path]] = typer.Argument(None, readable=False,
                                                  help="Model files (logtool identify, .json) and/or flight logs "
                                                       "(.bin); none with --plant."),
    plant: Optional[List[str]] = typer.Option(None, "--plant", parser=Choices(PLANT_NAMES, many=True),
                                              help="Replay a seed plant too (repeatable or comma-separated; at "
                                                   "0.01 s unless --plant-ts)."),
    plant_ts: Optional[float] = typer.Option(None, "--plant-ts",
                                             help="Sample time (s) of the seed plants: re-discretised by zero-order "
                                                  "hold from their continuous equivalents (default: 0.01 s)."),
    controllers: str = typer.Option(",".join(default_names()), "--controllers",
                                    parser=Choices(controller_names, many=True),
                                    help=f"Comma-separated controllers to replay ({controllers_help()})."),
    scenario: str = typer.Option("dropoff", "--scenario", parser=Choices(SCENARIOS),
                                 help="Replay scenario (logs are always scored at their load releases)."),
    load: Optional[List[float]] = typer.Option(None, "--load",
                                               help="Load mass (kg) for replays (repeatable; default 0.3 and "
                                                    "0.4); for logs, the load label when given once."),
    config: Optional[Path] = typer.Option(None, "--config", readable=False, help="JSON of controller parameters and a 'replay' section."),
    jobs: int = typer.Option(1, "--jobs", help="Parallel processes."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder for results.json and results.csv."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Write into an --out folder that holds other files "
                                                              "(they are kept)."),
    controller: Optional[str] = typer.Option(None, "--controller", parser=Choices(controller_names),
                                             help="Controller label for the flight logs."),
    load_channel: Optional[str] = typer.Option(None, "--load-channel", help="Load PWM field, e.g. RCIN.C7."),
    disturbance: Optional[str] = typer.Option(
        None, "--disturbance", parser=Choices(DISTURBANCES),
        help="How the load enters a replay: auto (the flight's release response when the model file has it, "
             "else an input step), release (the flight's, required), mass (input step sized from --load)."),
    horizons: Optional[str] = typer.Option(
        None, "--horizons", parser=Choices(HORIZONS),
        help="DMC/ADMC horizons: seed (default; p 5 c 5, smoothed p 4 c 2 n_model 8, tuned for the seed's "
             "plant) or model (p = 5 tau/T + k from the model file's dmc_tuning, eq. 3.106, capped at the "
             "step response, full step response); --config values win."),
    force: bool = typer.Option(False, "--force", help="Replay models evaluate refuses (rejected; a position loop that tracks its command or is "
                                    "refused), labelled."),
    boot: Optional[int] = typer.Option(None, "--boot", help="Which boot of flight logs that hold several, from 1."),
    flight: Optional[int] = typer.Option(
        None, "--flight", help="Which flight of the flight logs (take-off to landing, from 1, as inspect lists them)."),
    timing: Optional[bool] = typer.Option(
        None, "--timing/--no-timing",
        help="Measure each controller step's time (Table 4.4; default). --no-timing leaves it out, so that "
             "the same inputs give the same results file."),
    as_json: bool = typer.Option(False, "--json", help="Print the table as JSON on stdout (keys rows, unstable, "
                                                       "results, csv, records)."),
) -> None:
    """Replay the autopilot alone, PID, MRAC, DMC, ADMC and smoothed ADMC on identified models and seed
    plants, and score flights (Table 4.3).

    Example:

    \b
        logtool evaluate flight.model.json flight.bin --out evaluation
        logtool evaluate --plant seed-foptd --scenario input-step --load 0.4 --out seed
    """
    from .._jsonio import check_output_dir, check_writable
    from ..replay.batch import table_rows
    from ..workflows.evaluate import make_settings, run_batch, write_results

    s = make_settings(controllers=controllers, scenario=scenario, load=load, config=config, controller=controller,
                      load_channel=load_channel, disturbance=disturbance, horizons=horizons, force=force, boot=boot,
                      timing=timing, plant=plant, plant_ts=plant_ts, flight=flight)
    check_writable(out, folder=True)
    check_output_dir(out, overwrite=overwrite, kind="results")  # before the work, not after it
    err = Console(stderr=True)
    with Progress(TextColumn("evaluate"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=err, transient=True, disable=not stderr_is_terminal()) as bar:
        task = bar.add_task("runs", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        doc = run_batch([str(p) for p in (inputs or ())], s, jobs=jobs, progress=progress,
                        argv=["logtool", *sys.argv[1:]])
    jpath, cpath = write_results(doc, out, overwrite=overwrite)
    if as_json:
        print_json(doc["records"], jpath, cpath)
    else:
        console = Console()
        print_table(table_rows(doc["records"]), console)
        print_unstable(doc["records"], console)
        console.print(f"wrote {jpath} and {cpath} ({len(doc['records'])} records)")
    if doc.get("failed"):  # each is a warning line; the batch went on, the exit says so
        n = len(doc["failed"])
        raise LogFormatError(f"{n} input{'s' * (n > 1)} could not be read and {'were' if n > 1 else 'was'} "
                             f"skipped; the others' results are in {jpath}")
