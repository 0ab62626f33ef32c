"""The fleet report: the fleet dashboard (a chart per metric, the drift table), failures, each flight.

:func:`build_fleet_report` reads a flight dataset (:mod:`logtool.fleet.query`),
runs the drift test of :mod:`logtool.fleet.trends` and writes, atomically,
into ``out_dir``:

* ``index.html``, the dashboard: the vehicles, one small interactive chart per
  row of the fleet metric table (:mod:`logtool.report.fleet_charts`: every
  vehicle a grey line, the flagged ones in colour and named, linked time axes,
  hover values, a click opens the flight's page), the drift table below them
  (sortable, flagged rows first), the failures and every flight (sortable);
* ``static/``, BokehJS (:func:`logtool.report.interactive.write_static`: the
  folder works offline from ``file://``);
* ``figures/trend_<metric>.png``, each chart as a static matplotlib image (for
  print and for readers without JavaScript);
* ``drift.json`` (the list of ``{vehicle, metric, slope_per_day, ci_low,
  ci_high, flagged, ...}``, one entry per vehicle and metric tested);
* ``flights/<log hash>.html``, each flight's small page
  (:mod:`logtool.report.fleet_flights`).
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from .._jsonio import atomic_dir, check_output_dir, to_jsonable
from ..errors import OutputError
from ..fleet import metrics as M
from ..fleet import trends as T
from ..fleet.query import connect
from . import fleet_charts as C
from . import interactive
from .fleet_flights import flight_pages
from .figures import _new_figure, to_png
from .html import Raw, esc, note, page, section, table


def trend_figure(series: dict, metric: T.Metric, drifts: dict, t0, colours: dict | None = None) -> bytes:
    """One metric over time, one line per vehicle: grey, the flagged vehicles (``colours``) in colour.

    A vehicle whose drift test of this metric flags it is drawn bold with its dashed Theil-Sen
    line; ``colours`` (:func:`logtool.report.fleet_charts.vehicle_colours`) keeps each flagged
    vehicle's colour the same as on the interactive charts.
    """
    colours = colours or {}
    fig = _new_figure(6.4, 3.0, margins_in=(0.75, 1.35, 0.35, 0.5))
    ax = fig.add_subplot(1, 1, 1)
    grey_named = False
    for vehicle, (days, values) in sorted(series.items(), key=lambda kv: (kv[0] in colours, kv[0])):
        d = drifts.get(vehicle)
        flagged = bool(d and d.flagged)
        colour = colours.get(vehicle, C.GREY)
        if vehicle in colours:
            label = f"{vehicle} (drift)" if flagged else vehicle
        else:
            label, grey_named = (None if grey_named else "other vehicles"), True
        ax.plot(days, values, marker="o", ms=3 if flagged else 2, lw=1.6 if flagged else 0.7,
                alpha=1.0 if vehicle in colours else 0.5, color=colour, label=label,
                gid=f"trend|{metric.name}|{vehicle}")
        if flagged and d.slope_per_day is not None:
            x = np.array([np.min(days), np.max(days)])
            ax.plot(x, d.start_value + d.slope_per_day * (x - x[0]), color=colour, lw=1.0, ls="--")
    ax.set_title(metric.title, fontsize=9)
    ax.set_xlabel(f"days since {t0:%Y-%m-%d %H:%M} UTC", fontsize=8)
    ax.set_ylabel(metric.unit, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return to_png(fig)


def _records(df) -> list[dict]:
    """The rows as dicts, a missing value (None, NaN, NaT: a flight without a UTC time) None."""
    return [{k: (None if v is None or v is pd.NaT or (isinstance(v, float) and not np.isfinite(v)) else v)
             for k, v in r.items()} for r in df.to_dict("records")]


def _read_dataset(dataset) -> dict:
    """The dataset's tables (DataFrames), every fleet metric's points and the usable-model counts."""
    con = connect(dataset)
    try:
        return {
            "flights": con.execute("SELECT * REPLACE (CAST(date AS VARCHAR) AS date) FROM flights "
                                   "ORDER BY vehicle, start_utc, log_hash, boot").df(),
            "models": con.execute("SELECT * FROM models ORDER BY vehicle, start_utc, log_hash").df(),
            "releases": con.execute("SELECT * FROM releases ORDER BY vehicle, start_utc, log_hash, release_index, "
                                    "signal").df(),
            "events": con.execute("SELECT * FROM events ORDER BY log_hash, t_s, kind").df(),
            "failures": con.execute("SELECT * FROM failures ORDER BY vehicle, log_path").df(),
            # every row of the table: the drift test reads the trended ones, the charts all
            "frames": T.trend_frames(con, M.FLEET_METRICS),
            "n_usable": con.execute(f"SELECT vehicle, count(*) FROM models WHERE {T.usable_models_sql()} "
                                    "GROUP BY vehicle").fetchall(),
        }
    finally:
        con.close()


def _trend_figures(frames: dict, by_vm: dict, t0, colours: dict) -> dict[str, tuple[str, bytes]]:
    """``{metric: (file name, PNG)}`` of every metric with points (the charts' static images)."""
    figs: dict[str, tuple[str, bytes]] = {}
    for m in M.FLEET_METRICS:
        f = frames.get(m.name)
        if f is None or not len(f) or t0 is None:
            continue
        series = {}
        for vehicle, g in f.groupby("vehicle", sort=True):
            series[str(vehicle)] = ((g["start_utc"] - t0).dt.total_seconds().to_numpy(float) / 86400.0,
                                    g["value"].to_numpy(float))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", module="matplotlib")
            png = trend_figure(series, m, {v: by_vm.get((v, m.name)) for v in series}, t0, colours)
        figs[m.name] = (f"trend_{m.name}.png", png)
    return figs


def _fleet_table(d: dict, vehicles: list, drifts: list) -> str:
    flights, models, failures, usable = d["flights"], d["models"], d["failures"], dict(d["n_usable"])
    fleet_rows = []
    for v in vehicles:
        fv = flights[flights["vehicle"] == v]
        flags = [x.metric for x in drifts if x.vehicle == v and x.flagged]
        fleet_rows.append((v, len(fv), str(fv["date"].min()) if len(fv) else "n/a",
                           str(fv["date"].max()) if len(fv) else "n/a",
                           int((models["vehicle"] == v).sum()), int(usable.get(v, 0)),
                           int((failures["vehicle"] == v).sum()),
                           Raw("<b>FLAGGED</b>") if flags else "no",
                           Raw(", ".join(f'<a href="#chart-{esc(x)}">{esc(x)}</a>' for x in flags) or "-")))
    return C.sortable(table(["vehicle", "flights", "first date", "last date", "models", "models trended",
                             "failures", "drift", "drifting metrics"], fleet_rows, table_id="fleet",
                            text_columns=(0, 2, 3, 7, 8), wrap_columns=(8,)))


def _drift_parts(drifts: list) -> list[str]:
    """The drift section: the test's method, the drift table (sortable), the metrics' thresholds."""
    method = note(
        "Drift test: Theil-Sen slope (scipy.stats.theilslopes) with its 95 % confidence interval, days from the "
        f"fleet's first flight. Flagged when the interval excludes 0 and the change over the span reaches the "
        f"metric's threshold (relative: a fraction of the fitted starting value; absolute: in the metric's unit). "
        f"At least {T.MIN_POINTS} flights over {T.MIN_SPAN_DAYS:g} days. Model trends use only identified, stable "
        "models that beat the static baseline and are not rejected; release trends the filtered altitude at the "
        "first release of each flight. Flagged rows first; click a column's header to sort by it.")
    thresholds = table(["metric", "source", "unit", "threshold", "kind"],
                       [(m.name, f"{m.table}.{m.column}", m.unit,
                         m.threshold if m.threshold is not None else "not drift-tested", m.kind)
                        for m in M.FLEET_METRICS], text_columns=(0, 1, 2, 4), table_id="thresholds")
    return [method, C.drift_table(drifts), thresholds]


def _flights_table(flights, models, releases) -> str:
    model_by = {(r["log_hash"], r["boot"]): r for r in _records(models)}
    em = releases[(releases["signal"] == "filtered") & (releases["release_index"] == 0)]
    em_by = {(r["log_hash"], r["boot"]): r for r in _records(em)}
    flight_rows = []
    for r in _records(flights):
        m = model_by.get((r["log_hash"], r["boot"]), {})
        e = em_by.get((r["log_hash"], r["boot"]), {})
        link = Raw(f'<a href="flights/{esc(r["log_hash"])}.html">{esc(r["log_name"])}</a>')
        flight_rows.append((r["vehicle"], str(r["start_utc"])[:19] if r["start_utc"] is not None else "n/a", link,
                            r["boot"], r["duration_s"], r.get("hover_throttle_frac"), r.get("battery_res_ohm"),
                            m.get("dc_gain"), m.get("fit_validation_pct"),
                            m.get("verdict") or ("refused" if m.get("error") else "n/a"), e.get("max_error_m"),
                            e.get("compensation_time_s")))
    html = C.sortable(table(["vehicle", "start (UTC)", "log", "boot", "duration (s)", "hover throttle",
                             "BAT.Res (Ohm)", "DC gain", "validation fit (%)", "model verdict", "E_M (m)",
                             "T_C (s)"], flight_rows, table_id="flights", text_columns=(0, 1, 2, 9)))
    # folded: a row per flight is thousands of rows in a fleet, and each chart's point already leads to its page
    return (f"<details><summary>every flight ({len(flight_rows)} rows; click a column's header to sort)</summary>"
            f"{html}</details>")


def _dashboard(d: dict, drifts: list, figs: dict, static_prefix: str = "") -> tuple[str, str]:
    """The charts' section and the page's ``<head>`` additions (BokehJS, the embed script, the sort script)."""
    pts = C.points_frame(d["flights"], d["frames"])
    charts = C.dashboard_charts(pts, drifts)
    script, divs = interactive.embed([f for _, f in charts if f is not None])
    it = iter(divs)
    cells = [C.chart_cell(m, next(it), figs.get(m.name, (None,))[0]) for m, f in charts if f is not None]
    # the metrics no flight has after the charts, small: a gap among the charts would break the grid
    cells += [C.chart_cell(m, None, None) for m, f in charts if f is None]
    if not len(pts):
        cells = [note("no flight has a UTC start time: no trends")]
    how = note("One chart per fleet metric: x the flight's start (UTC), every vehicle a grey line, each vehicle the "
               "drift test flags in its own colour on every chart (bold, with its dashed Theil-Sen line, on the "
               "metric it drifts on). Zoom or pan one chart and all follow; hover a point for its value; click it "
               "for the flight's page; click a legend entry to hide its lines.")
    head = "\n".join([interactive.head(static_prefix), C.CHART_CSS, C.SORT_SCRIPT, script])
    return "\n".join([how, '<div class="charts">', *cells, "</div>"]), head


def build_fleet_report(dataset: str | os.PathLike, out_dir: str | os.PathLike, *,
                       command: Sequence[str] = (), parent_static: bool = False) -> dict:
    """Write the fleet report of ``dataset`` into ``out_dir``; returns a summary (flagged vehicles, counts).

    ``parent_static``: the page loads BokehJS from ``../static/`` (a dashboard written inside a
    ``logtool report`` folder, which holds it: the library once per folder) and ``out_dir`` gets no
    copy of its own; by default it gets one (the folder works alone, moved or zipped)."""
    check_output_dir(out_dir, kind="fleet-report")  # before the work, not after it (a link, a user's folder)
    d = _read_dataset(dataset)
    flights, failures, frames = d["flights"], d["failures"], d["frames"]
    drifts = T.drift_table(frames)
    flagged = T.flagged_vehicles(drifts)
    by_vm = {(x.vehicle, x.metric): x for x in drifts}
    starts = [f["start_utc"].min() for f in frames.values() if len(f)]
    t0 = min(starts) if starts else None
    vehicles = sorted(set(flights["vehicle"]) | set(failures["vehicle"]))
    figs = _trend_figures(frames, by_vm, t0, C.vehicle_colours(flagged))
    charts_html, head = _dashboard(d, drifts, figs, "../" if parent_static else "")
    fail_html = table(["vehicle", "log", "reason"], [(r["vehicle"], r["log_path"], r["reason"])
                                                     for r in _records(failures)],
                      table_id="failures", text_columns=(0, 1, 2), wrap_columns=(2,)) if len(failures) else \
        note("no failures: every log was read")
    n_f = len(flights)
    subtitle = (f"{n_f} flights of {len(vehicles)} vehicles"
                + (f", {flights['date'].min()} to {flights['date'].max()}" if n_f else "")
                + f"; {len(failures)} failures; drift flagged on: {', '.join(flagged) or 'none'}")
    footer = (f"<p>dataset: <code>{esc(Path(dataset).resolve())}</code></p>"
              + (f"<p>command: <code>{esc(' '.join(command))}</code></p>" if command else "")
              + '<p>beside this page: <a href="drift.json">drift.json</a>, figures/ (the charts as PNG), '
                "flights/ (a page per flight), static/ (BokehJS)</p>")
    parts = [("fleet", "Fleet", "Fleet", [_fleet_table(d, vehicles, drifts)]),
             ("trends", "Trends", "Trends per metric", [charts_html]),
             ("drift", "Drift", "Drift flags", _drift_parts(drifts)),
             ("failures", "Failures", "Failures", [fail_html]),
             ("flights", "Flights", "Flights", [_flights_table(flights, d["models"], d["releases"])])]
    # "sec-": the tables inside have the plain names as their ids, and an id is the page's once
    html = page(title="logtool fleet dashboard", subtitle=subtitle, footer=footer, head=head,
                sections=[(f"sec-{i}", nav, section(f"sec-{i}", title, body)) for i, nav, title, body in parts])
    by_log: dict = {}
    for name in ("flights", "models", "releases", "events"):
        for r in _records(d[name]):
            by_log.setdefault(r["log_hash"], {}).setdefault(name, []).append(r)
    try:
        _write(out_dir, html, figs, drifts, by_log, static=not parent_static)
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write the fleet report to {out_dir}: {exc.strerror or exc}") from None
    return {"flights": n_f, "vehicles": vehicles, "failures": len(failures), "flagged": flagged,
            "drift": [x.to_dict() for x in drifts], "out": str(out_dir)}


def _write(out_dir, html, figs: dict, drifts, by_log: dict, static: bool = True) -> None:
    """Everything into ``out_dir``, replaced as a whole only once all is written."""
    with atomic_dir(out_dir, kind="fleet-report") as tmp:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report is for reading
        (tmp / "figures").mkdir()
        (tmp / "flights").mkdir()
        if static:
            interactive.write_static(tmp)
        for name, png in figs.values():
            (tmp / "figures" / name).write_bytes(png)
        (tmp / "index.html").write_text(html, encoding="utf-8")
        (tmp / "drift.json").write_text(json.dumps(to_jsonable([d.to_dict() for d in drifts]), indent=1,
                                                   allow_nan=False) + "\n", encoding="utf-8")
        for name, text in flight_pages(by_log, drifts):
            (tmp / "flights" / name).write_text(text, encoding="utf-8")


__all__ = ["build_fleet_report", "trend_figure"]
