"""``logtool inspect LOG``: what is in a flight log and what happened in the flight."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from .. import channels as _channels
from .. import events as _events
from .._jsonio import to_jsonable
from ..errors import ChannelError
from ..io import read_log
from .app import app, stderr_is_terminal

_FRAME_RE = re.compile(r"^Frame:\s*(.+)$")


def _frame(log) -> str | None:
    if "MSG" not in log or "Message" not in log["MSG"]:
        return None
    for text in log["MSG"]["Message"]:
        m = _FRAME_RE.match(str(text).strip())
        if m:
            return m.group(1).strip()
    return None


def _hovers(log, airborne) -> list:
    try:
        alt = _channels.get(log, "altitude")
    except ChannelError:  # no altitude channel: nothing to report
        return []
    if airborne:
        spans = airborne
    elif len(alt):
        spans = [_events.Segment(float(alt.t_s[0]), float(alt.t_s[-1]))]
    else:
        spans = []
    out = []
    for seg in spans:
        m = (alt.t_s >= seg.t_start_s) & (alt.t_s <= seg.t_end_s)
        part = _channels.Channel(alt.name, alt.source, alt.unit, alt.t_s[m], alt.values[m])
        out.extend(_events.hover_segments(part))
    return out


def summarize(log, load_channel: str | None = None) -> dict:
    """The inspect report of ``log`` as a JSON-ready dict."""
    duration = log.duration_s
    messages = {}
    for name in log.types:
        n = log.counts[name]
        # each type's own span: a type logged only part of the flight has its true rate
        t0, t1 = log.spans_s.get(name, (0.0, 0.0))
        rate = (n - 1) / (t1 - t0) if n > 1 and t1 > t0 else None
        messages[name] = {"count": n, "rate_hz": None if rate is None else round(rate, 3)}
    airborne = _events.airborne_intervals(log)
    return to_jsonable({
        "path": str(log.path),
        "firmware": log.firmware,
        "vehicle": log.vehicle,
        "frame": _frame(log),
        "duration_s": duration,
        "t_start_s": log.t_start_s,
        "t_end_s": log.t_end_s,
        "n_params": len(log.params),
        "messages": messages,
        "channels": _channels.available(log, load_channel),
        "modes": [m.to_dict() for m in _events.mode_changes(log)],
        "armed_intervals": [s.to_dict() for s in _events.armed_intervals(log)],
        "airborne_intervals": [s.to_dict() for s in airborne],
        "load_events": [e.to_dict() for e in _events.load_releases(log, load_channel)],
        "hover_segments": [s.to_dict() for s in _hovers(log, airborne)],
    })


def _read(path: Path):
    if not stderr_is_terminal():
        return read_log(path)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("reading {task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(path.name, total=1.0)
        return read_log(path, progress=lambda f: bar.update(task, completed=f))


def _fmt(x, nd=2) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


def _print(s: dict) -> None:
    out = Console(highlight=False, soft_wrap=True)
    out.print(f"[bold]{s['path']}[/bold]")
    out.print(f"firmware: {s['firmware'] or 'unknown'}")
    vehicle = s["vehicle"] or "unknown"
    out.print(f"vehicle: {vehicle}" + (f" (frame {s['frame']})" if s["frame"] else ""))
    out.print(f"duration: {_fmt(s['duration_s'], 1)} s "
              f"(t = {_fmt(s['t_start_s'], 1)} .. {_fmt(s['t_end_s'], 1)} s since boot), "
              f"{s['n_params']} parameters")

    t = Table(title="messages", title_justify="left")
    for col in ("type", "count", "rate (Hz)"):
        t.add_column(col, justify="left" if col == "type" else "right")
    for name, m in s["messages"].items():
        t.add_row(name, str(m["count"]), _fmt(m["rate_hz"], 1))
    out.print(t)

    t = Table(title="channels", title_justify="left")
    t.add_column("channel")
    t.add_column("source")
    for name, src in s["channels"].items():
        t.add_row(name, src or "[dim]not available[/dim]")
    out.print(t)

    t = Table(title=f"modes ({len(s['modes'])} MODE messages)", title_justify="left")
    for col in ("t (s)", "mode", "number"):
        t.add_column(col)
    for m in s["modes"]:
        t.add_row(_fmt(m["t_s"]), m["mode"], str(m["mode_num"]))
    out.print(t)

    for key, title in (("armed_intervals", "armed"), ("airborne_intervals", "airborne")):
        spans = ", ".join(f"{_fmt(x['t_start_s'], 1)}-{_fmt(x['t_end_s'], 1)} s" for x in s[key])
        out.print(f"{title}: {spans or 'none'}")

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

    hov = s["hover_segments"]
    text = ", ".join(f"{_fmt(h['t_start_s'], 1)}-{_fmt(h['t_end_s'], 1)} s" for h in hov)
    out.print(f"hover segments (altitude within +/-0.15 m for >= 2 s): {text or 'none'}")


@app.command("inspect")
def inspect(
    log: Path = typer.Argument(..., help="A DataFlash log (.bin; .log and .tlog where they fit)."),
    json_out: bool = typer.Option(False, "--json", help="Print the report as JSON on stdout."),
    load_channel: Optional[str] = typer.Option(
        None, "--load-channel",
        help="MESSAGE.Field of the load (gripper) PWM when the parameters name none, e.g. RCIN.C7.",
    ),
) -> None:
    """Firmware, duration, messages, channels, modes, load releases and hovers of LOG.

    Example:

    \b
        logtool inspect flight.bin --json > flight.inspect.json
    """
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
