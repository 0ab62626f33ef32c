"""The fleet report's page of each flight: ``flights/<log hash>.html``, small and made in one pass.

A fleet holds thousands of flights, and each point of the dashboard's charts opens one of these
pages, so each is a few kilobytes of plain HTML with no script and no image: the log (vehicle,
path, SHA-256, firmware), per boot its value of every fleet metric with its unit and the
vehicle's drift test of that metric, the identified model's verdict and reasons, the release
indices and the events, and the dataset's other fields folded away.  :func:`flight_pages` makes
them all from the dataset's rows grouped by log once.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from ..fleet import metrics as M
from ..fleet.trends import Drift
from .html import esc

#: The pages' style sheet, one file beside them (``flights/style.css``), not repeated in each.
CSS_NAME = "style.css"
CSS = ("body{font-family:system-ui,sans-serif;margin:14px 24px;color:#222;line-height:1.35}"
       "table{border-collapse:collapse;font-size:.86em;margin:6px 0 12px;background:#fff}"
       "th,td{border:1px solid #ccd;padding:2px 7px;text-align:left;vertical-align:top}th{background:#eef1f5}"
       "td.n{text-align:right}h1{font-size:1.3em;margin:6px 0}h2{font-size:1.08em;border-bottom:2px solid #1f3b57}"
       "h3{font-size:.95em;margin:10px 0 2px}b.flag{color:#cf222e}")

#: The release indices a flight page shows (the dataset's columns; the others are under "every field").
RELEASE_COLUMNS = ("release_index", "signal", "release_t_s", "max_error_m", "steady_state_error_m",
                   "compensation_time_s", "overshoot_pct", "iae_m_s", "note")


def _text(v) -> str:
    """A cell's text: numbers to 6 significant digits, lists joined, missing ``n/a``."""
    if v is None:
        return "n/a"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}" if np.isfinite(v) else "n/a"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "; ".join(_text(x) for x in v) or "-"
    return str(v)


def _cell(v) -> str:
    numeric = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
    return f'<td class="n">{esc(_text(v))}</td>' if numeric else f"<td>{esc(_text(v))}</td>"


def _table(headers, rows) -> str:
    """A table; ``headers`` None: none (a key-value table)."""
    head = "" if headers is None else "<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in headers) + "</tr></thead>"
    body = "".join("<tr>" + "".join(c if isinstance(c, _Html) else _cell(c) for c in r) + "</tr>" for r in rows)
    return f"<table>{head}<tbody>{body}</tbody></table>"


class _Html(str):
    """A whole ``<td>`` already written."""


def _drift_cell(d: Drift | None) -> _Html:
    if d is None:
        return _Html("<td>-</td>")  # no threshold, or no value of the vehicle
    if d.flagged:
        return _Html(f'<td><b class="flag">drift</b>: {esc(d.reason.removeprefix("drift: "))}</td>')
    return _Html("<td>no drift</td>" if d.slope_per_day is not None else "<td>too few flights</td>")


def _metric_rows(flight: dict, model: dict, release: dict, drifts: dict) -> list:
    rows = []
    for m in M.FLEET_METRICS:
        src = {"flights": flight, "models": model, "releases": release}.get(m.table, {})
        link = _Html(f'<td><a href="../index.html#chart-{esc(m.name)}">{esc(m.name)}</a></td>')
        rows.append((link, src.get(m.column), m.unit, _drift_cell(drifts.get((flight["vehicle"], m.name)))))
    return rows


def _boot_html(flight: dict, models: list, releases: list, events: list, drifts: dict, several: bool) -> str:
    b = flight["boot"]
    model = next((m for m in models if m["boot"] == b), {})
    rel = [r for r in releases if r["boot"] == b]
    first = next((r for r in rel if r.get("signal") == "filtered" and r.get("release_index") == 0), {})
    ev = [e for e in events if e["boot"] == b]
    start = flight.get("start_utc")
    start = "no UTC time" if start is None else f"{start:%Y-%m-%d %H:%M:%S} UTC"
    out = [f'<h2 id="boot{b}">{"Boot %d: " % b if several else ""}{esc(start)}, '
           f'{esc(_text(flight.get("duration_s")))} s</h2>',
           _table(["fleet metric", "value", "unit", f"drift test of {flight['vehicle']}"],
                  _metric_rows(flight, model, first, drifts))]
    if model:
        verdict = model.get("verdict") or ("refused: " + model["error"] if model.get("error") else "n/a")
        given = model.get("verdict_reasons")
        reasons = "".join(f"<li>{esc(r)}</li>" for r in ([] if given is None else list(given)))
        out.append(f"<p>identified model ({esc(_text(model.get('input')))} to {esc(_text(model.get('output')))}): "
                   f"<b>{esc(verdict)}</b></p>" + (f"<ul>{reasons}</ul>" if reasons else ""))
    if rel:
        out.append("<h3>Load releases</h3>" + _table(RELEASE_COLUMNS, [[r.get(c) for c in RELEASE_COLUMNS] for r in rel]))
    if ev:
        out.append("<h3>Events</h3>" + _table(["t (s)", "kind", "name", "value"], [(e["t_s"], e["kind"], e["name"], e["value"])
                                                              for e in ev]))
    shown = {"log_hash", "vehicle", "boot", "log_path", "firmware", "start_utc", "duration_s", "verdict_reasons"}
    shown |= {m.column for m in M.FLEET_METRICS}
    rest = [(f"flights.{k}", v) for k, v in flight.items() if k not in shown]
    rest += [(f"models.{k}", v) for k, v in model.items() if k not in shown | {"date"}]
    fields = "; ".join(f"<b>{esc(k)}</b> {esc(_text(v))}" for k, v in rest)
    out.append(f"<details><summary>every other field of the dataset's rows</summary><p>{fields}</p></details>")
    return "\n".join(out)


def flight_page(boots: list, models: list, releases: list, events: list, drifts: dict) -> str:
    """One log's page (its boots in order); ``drifts``: ``{(vehicle, metric): Drift}``."""
    f = boots[0]
    name = f.get("log_name") or f.get("log_path") or f["log_hash"]
    vehicle = f["vehicle"]
    flagged = sorted(m for (v, m), d in drifts.items() if v == vehicle and d.flagged)
    info = _table(None, [("vehicle", vehicle), ("path", f.get("log_path")), ("SHA-256", f["log_hash"]),
                                   ("firmware", f.get("firmware"))])
    body = "\n".join(_boot_html(b, models, releases, events, drifts, len(boots) > 1) for b in boots)
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><link rel="icon" href="data:,">'
            f'<title>Flight {esc(name)}</title><link rel="stylesheet" href="{CSS_NAME}"></head><body>\n'
            f'<p><a href="../index.html">fleet dashboard</a></p><h1>Flight {esc(name)}</h1>\n{info}\n'
            f"<p>drift flagged on {esc(vehicle)}: {esc(', '.join(flagged)) or 'none'}</p>\n{body}\n</body></html>\n")


def flight_pages(by_log: dict, drifts: list[Drift]) -> Iterator[tuple[str, str]]:
    """``(file name, text)`` of every file of ``flights/``: the style sheet, then the page of every log with
    a flight row; ``by_log``: ``{log hash: {table: [row, ...]}}``."""
    yield CSS_NAME, CSS + "\n"
    by_vm = {(d.vehicle, d.metric): d for d in drifts}
    for h in sorted(by_log):
        rows = by_log[h]
        if "flights" not in rows:
            continue
        yield f"{h}.html", flight_page(rows["flights"], rows.get("models", []), rows.get("releases", []),
                                       rows.get("events", []), by_vm)


__all__ = ["flight_page", "flight_pages"]
