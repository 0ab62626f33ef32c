"""``logtool inspect LOG``: what is in a flight log and what happened in the flight."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Optional

import typer

from ._rich import Console, Table
from .app import command_app, stderr_is_terminal

app = command_app()


def _read(path: Path):
    """The log read; its warnings passed on, but for a cut-off last message: the report's notes say it."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = _read_with_progress(path)
    for w in caught:
        if ": cut off: " not in str(w.message):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return log


def _read_with_progress(path: Path):
    from ..io import read_log

    if not stderr_is_terminal():
        return read_log(path)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("reading {task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(path.name, total=1.0)
        return read_log(path, progress=lambda f: bar.update(task, completed=f))


def _fmt(x, nd=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


def _spans(items) -> str:
    return ", ".join(f"{_fmt(x['t_start_s'], 1)}-{_fmt(x['t_end_s'], 1)} s" for x in items) or "none"


def _placed(entry: dict) -> str:
    return " *" if entry.get("placed_after_gap") else ""


def _print_flights(s: dict, out: Console) -> None:
    """The flights, take-off to landing, and how each was found."""
    if not s["flights"]:
        out.print("flights: none (no take-off found)")
        return
    t = Table(title=f"flights ({len(s['flights'])}; identify and evaluate take one with --flight)",
              title_justify="left")
    for col in ("flight", "boot", "take-off (s)", "landing (s)", "duration (s)", "take-off found by",
                "landing found by"):
        t.add_column(col)
    for f in s["flights"]:
        t.add_row(str(f["flight"]), str(f["boot"]), _fmt(f["t_takeoff_s"]), _fmt(f["t_landing_s"]),
                  _fmt(f["duration_s"], 1), f["takeoff"], f["landing"])
    out.print(t)


def _print(s: dict) -> None:
    out = Console(highlight=False, soft_wrap=True)
    multi = len(s["boots"]) > 1
    _print_header(s, out, multi)
    _print_logging(s, out)
    _print_altitude(s, out)
    _print_events(s, out, multi)
    _print_flights(s, out)
    _print_intervals(s, out, multi)


def _print_header(s: dict, out: Console, multi: bool) -> None:
    """Firmware, vehicle, duration, notes and the boots."""
    out.print(f"[bold]{s['path']}[/bold]")
    out.print(f"firmware: {s['firmware'] or 'unknown'}")
    vehicle = s["vehicle_type"]
    out.print(f"vehicle: {vehicle}" + (f" (frame {s['frame']})" if s["frame"] else "")
              + f" [dim]from {s['vehicle_type_evidence']}[/dim]")
    out.print(f"duration: {_fmt(s['duration_s'], 1)} s "
              f"(t = {_fmt(s['t_start_s'], 1)} .. {_fmt(s['t_end_s'], 1)} s since boot), "
              f"{s['n_params']} parameters")
    for n in s["notes"]:
        out.print(f"[bold]note:[/bold] {n}")
    if multi:
        t = Table(title=f"boots ({len(s['boots'])}: the time since boot restarts)", title_justify="left")
        for col in ("boot", "t (s)", "duration (s)", "armed", "airborne"):
            t.add_column(col)
        for b in s["boots"]:
            t.add_row(str(b["boot"]), f"{_fmt(b['t_start_s'], 1)}-{_fmt(b['t_end_s'], 1)}",
                      _fmt(b["duration_s"], 1), str(b["n_armed"]), str(b["n_airborne"]))
        out.print(t)


def _print_logging(s: dict, out: Console) -> None:
    """Message rates, logging gaps and channels."""
    t = Table(title="messages (rate over the time actually logged)", title_justify="left")
    for col in ("type", "count", "rate (Hz)"):
        t.add_column(col, justify="left" if col == "type" else "right")
    for name, m in s["messages"].items():
        t.add_row(name, str(m["count"]), _fmt(m["rate_hz"], 1))
    out.print(t)

    from ..io import timeline as _timeline

    groups = _timeline.grouped([_timeline.Gap(**g) for g in s["gaps"]])
    if groups:
        t = Table(title=f"logging gaps ({s['gap_rule']})", title_justify="left")
        for col in ("boot", "from (s)", "to (s)", "duration (s)", "messages"):
            t.add_column(col)
        for g in groups:
            names = ["nothing logged" if m == "*" else m for m in g["messages"]]
            t.add_row(str(g["boot"]), _fmt(g["t_s"]), _fmt(g["t_end_s"]), _fmt(g["duration_s"], 1),
                      ", ".join(names[:8]) + (f" (+{len(names) - 8})" if len(names) > 8 else ""))
        out.print(t)
    else:
        out.print("logging gaps: none")

    t = Table(title="channels", title_justify="left")
    t.add_column("channel")
    t.add_column("source")
    for name, src in s["channels"].items():
        t.add_row(name, src or "[dim]not available[/dim]")
    out.print(t)


def _print_altitude(s: dict, out: Console) -> None:
    """The altitude sources against the altitude channel."""
    alt = [a for a in s["altitude_sources"] if not a["reference"]]
    if alt:
        t = Table(title="altitude sources against the altitude channel "
                        f"({s['altitude_sources'][0]['source']}; 95th percentile of |difference|)",
                  title_justify="left")
        for col in ("boot", "source", "median diff (m)", "p95 |diff| (m)", "max |diff| (m)", "agrees"):
            t.add_column(col)
        for a in alt:
            p95 = _fmt(a["p95_abs_difference_m"], 1)
            agrees = (f"yes ({p95} <= {a['threshold_m']:g} m)" if a["agrees"]
                      else f"[bold red]NO ({p95} > {a['threshold_m']:g} m)[/bold red]")
            src = a["source"] + (f" (offset {a['offset_removed_m']:.1f} m removed)"
                                 if a.get("offset_removed_m") is not None else "")
            if a.get("n_without_3d_fix"):
                src += f" ({a['n_without_3d_fix']} samples without a 3D fix left out)"
            t.add_row(str(a["boot"]), src, _fmt(a["median_difference_m"]), _fmt(a["p95_abs_difference_m"]),
                      _fmt(a["max_abs_difference_m"]), agrees)
        out.print(t)
        out.print(f"[dim]{s['altitude_agree_rule']}[/dim]")


def _print_events(s: dict, out: Console, multi: bool) -> None:
    """Modes, EV events, ERR errors and failsafes."""
    t = Table(title=f"modes ({len(s['modes'])} MODE messages)", title_justify="left")
    for col in ("boot", "t (s)", "mode", "number", "reason") if multi else ("t (s)", "mode", "number", "reason"):
        t.add_column(col)
    for m in s["modes"]:
        row = [_fmt(m["t_s"]) + _placed(m), m["mode"], str(m["mode_num"]), m.get("reason_name") or "-"]
        t.add_row(*([str(m["boot"])] if multi else []), *row)
    out.print(t)

    if s["events"]:
        t = Table(title=f"events ({len(s['events'])} EV messages)", title_justify="left")
        for col in ("boot", "t (s)", "id", "event") if multi else ("t (s)", "id", "event"):
            t.add_column(col)
        for e in s["events"]:
            t.add_row(*([str(e["boot"])] if multi else []), _fmt(e["t_s"]) + _placed(e), str(e["id"]), e["name"])
        out.print(t)
    else:
        out.print("events: none")
    if s["errors"]:
        t = Table(title=f"errors ({len(s['errors'])} ERR messages)", title_justify="left")
        for col in ("boot", "t (s)", "subsystem", "code", "error") if multi else ("t (s)", "subsystem", "code", "error"):
            t.add_column(col)
        for e in s["errors"]:
            t.add_row(*([str(e["boot"])] if multi else []), _fmt(e["t_s"]) + _placed(e),
                      f"{e['subsystem']} ({e['subsystem_id']})",
                      str(e["code"]), e["name"])
        out.print(t)
    else:
        out.print("errors: none")
    for f in s["failsafes"]:
        then = f" -> {f['action_mode']} at {_fmt(f['action_t_s'])} s" if f.get("action_mode") else ""
        out.print(f"[bold]failsafe[/bold]: {f['kind']} {f['state']} at {_fmt(f['t_s'])} s{_placed(f)} "
                  f"({f['source']}){then}")
    if any(x.get("placed_after_gap") for k in ("modes", "events", "errors", "failsafes") for x in s[k]):
        out.print("* written at a logging stop with no newer time than the data before it: placed, by file "
                  "order, where logging resumed")


def _print_intervals(s: dict, out: Console, multi: bool) -> None:
    """Armed and airborne intervals, load releases and hovers."""
    from .. import events as _events

    def spans(key: str, label: str) -> None:
        if multi:
            for b in s["boots"]:
                out.print(f"{label}, boot {b['boot']}: {_spans([x for x in s[key] if x['boot'] == b['boot']])}")
        else:
            out.print(f"{label}: {_spans(s[key])}")

    for key, title in (("armed_intervals", "armed"), ("airborne_intervals", "airborne")):
        spans(key, f"{title} (merged across chatter < {_events.CHATTER_S:g} s)")

    if s["load_events"]:
        t = Table(title="load releases", title_justify="left")
        for col in ("t (s)", "source", "PWM before (us)", "PWM after (us)", "altitude (m)"):
            t.add_column(col)
        for e in s["load_events"]:
            t.add_row(_fmt(e["t_s"]), e["source"], _fmt(e["pwm_before"], 0),
                      _fmt(e["pwm_after"], 0), _fmt(e["altitude_m"]))
        out.print(t)
    else:
        out.print("load releases: none found")

    spans("hover_segments", "hover segments (altitude within +/-0.15 m for >= 2 s)")


@app.command("inspect")
def inspect(
    log: Path = typer.Argument(..., readable=False, help="A DataFlash log (.bin; .log and .tlog where they fit)."),
    json_out: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    load_channel: Optional[str] = typer.Option(
        None, "--load-channel",
        help="MESSAGE.Field of the load (gripper) PWM when the parameters name none, e.g. RCIN.C7.",
    ),
) -> None:
    """Firmware, vehicle type, boots, message rates, logging gaps, channels, altitude sources, modes,
    EV events, ERR errors, failsafes, armed/airborne intervals, load releases and hovers of LOG.

    Example:

    \b
        logtool inspect flight.bin --json > flight.inspect.json
    """
    from .. import channels as _channels
    from ..summary import summarize

    if load_channel is not None:
        _channels._split(load_channel)  # a malformed name is a ConfigError before reading
    parsed = _read(log)
    try:
        summary = summarize(parsed, load_channel)
    finally:
        parsed.close()
    if json_out:
        typer.echo(json.dumps(summary, indent=2, allow_nan=False))
    else:
        _print(summary)
