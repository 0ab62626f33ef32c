"""The fleet dashboard's charts and tables: one small Bokeh chart per fleet metric, the sortable tables.

One chart per row of the fleet metric table (:data:`logtool.fleet.metrics.FLEET_METRICS`, read
at call time, so a new row is a new chart): x the flight's UTC start, every vehicle a muted grey
line, and each vehicle the drift test flags (:mod:`logtool.fleet.trends`) in its own Okabe-Ito
colour on every chart, named in the legend, drawn bold with its dashed Theil-Sen line on the
chart of each metric it drifts on.  The charts share one x range (zoom or pan one, all follow)
and one data source of the flights (vehicle, log, log hash and each metric's value), so the
page holds each flight's strings once.  Hovering a point shows the vehicle, date, value and log;
clicking it opens the flight's page, ``flights/<log hash>.html``.

The tables are plain HTML (read back by ``pandas.read_html``, printed as they are) made
sortable by :data:`SORT_SCRIPT`, a few lines inline: a click on a column's header sorts by it,
numbers as numbers, the cells without a number last.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from bokeh.models import (BooleanFilter, CDSView, ColumnDataSource, GroupFilter, HoverTool, Legend, LegendItem,
                          OpenURL, Range1d, TapTool)
from bokeh.plotting import figure

from ..fleet import metrics as M
from ..fleet.trends import Drift
from .html import Raw, esc, table
from .interactive import OKABE_ITO

#: The colour of the vehicles no drift test flags.
GREY = "#8c8c8c"

#: Where a point's click leads (a Bokeh URL template over the flights' source).
FLIGHT_URL = "flights/@log_hash.html"

#: A chart's size in CSS pixels: three side by side in the page's 1300-px column.
CHART_WIDTH, CHART_HEIGHT = 400, 250

#: Sorts every table inside ``<div class="sortable">`` by the column whose header is clicked
#: (again: the other way); numbers as numbers, text as text, cells that are no number last.
SORT_SCRIPT = """<script>
document.addEventListener("DOMContentLoaded", function () {
  document.querySelectorAll("div.sortable th").forEach(function (th) {
    th.style.cursor = "pointer"; th.title = "click to sort";
    th.addEventListener("click", function () {
      var body = th.closest("table").tBodies[0], i = th.cellIndex;
      var dir = th.dataset.dir === "asc" ? -1 : 1; th.dataset.dir = dir > 0 ? "asc" : "desc";
      var key = function (row) {
        var s = row.cells[i] ? row.cells[i].textContent.trim() : "", n = Number(s);
        return s !== "" && isFinite(n) ? [0, n] : [1, s];
      };
      Array.from(body.rows).map(function (r) { return [key(r), r]; }).sort(function (a, b) {
        if (a[0][0] !== b[0][0]) return a[0][0] - b[0][0];
        return (a[0][1] < b[0][1] ? -1 : a[0][1] > b[0][1] ? 1 : 0) * (a[0][0] ? 1 : dir);
      }).forEach(function (p) { body.appendChild(p[1]); });
    });
  });
});
</script>"""

#: The dashboard's layout: the charts side by side, wrapping.
CHART_CSS = """<style>
.charts { display: flex; flex-wrap: wrap; gap: 8px; align-items: flex-start; }
.chart { background: white; border: 1px solid #dde; padding: 4px; width: %dpx; }
.chart p { margin: 2px 4px; font-size: 0.8em; color: #555; }
div.sortable th { user-select: none; }
</style>""" % CHART_WIDTH


def sortable(html: str) -> str:
    """A table (:func:`logtool.report.html.table`) that :data:`SORT_SCRIPT` sorts."""
    return f'<div class="sortable">{html}</div>'


def num(value, digits: int = 4) -> str:
    """A number in a table cell: ``digits`` significant digits (a slope of 0.0015 Ohm/day stays 0.0015)."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def points_frame(flights: pd.DataFrame, frames: dict) -> pd.DataFrame:
    """One row per flight with a UTC start: ``x`` (ms since 1970, UTC), vehicle, log, log hash, boot,
    and a column per metric of ``frames`` (:func:`logtool.fleet.trends.trend_frames`; NaN where none).

    Sorted by vehicle, start, log hash and boot.
    """
    f = flights.loc[flights["start_utc"].notna(), ["log_hash", "boot", "vehicle", "log_name", "start_utc"]]
    f = f.rename(columns={"log_name": "log"}).reset_index(drop=True)
    for name, fr in frames.items():
        if not len(fr):
            f[name] = np.nan
            continue
        v = fr[["log_hash", "boot", "value"]].drop_duplicates(["log_hash", "boot"]).rename(columns={"value": name})
        f = f.merge(v, on=["log_hash", "boot"], how="left")
        f[name] = f[name].astype(float)
    f["x"] = (f["start_utc"] - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(float) * 1000.0
    f["vehicle"] = f["vehicle"].astype(str)
    return f.sort_values(["vehicle", "x", "log_hash", "boot"], kind="stable").reset_index(drop=True)


def vehicle_colours(flagged: list[str]) -> dict[str, str]:
    """Each flagged vehicle's colour, the same on every chart (palette order, vehicles sorted)."""
    return {v: OKABE_ITO[i % len(OKABE_ITO)] for i, v in enumerate(sorted(flagged))}


class _Shared:
    """The models every chart of the page shares: the flights' source, its views' filters, the x range."""

    def __init__(self, pts: pd.DataFrame, colours: dict[str, str]):
        data = {c: pts[c].to_numpy() for c in pts.columns if c != "start_utc"}
        data["boot"] = pts["boot"].to_numpy(np.int64)
        self.source = ColumnDataSource(data=data, name="flights")
        self.grey = BooleanFilter(booleans=[v not in colours for v in pts["vehicle"]])
        self.by_vehicle = {v: GroupFilter(column_name="vehicle", group=v) for v in colours}
        x = pts["x"].to_numpy(float)
        lo, hi = (float(x.min()), float(x.max())) if x.size else (0.0, 86400e3)
        pad = max(0.02 * (hi - lo), 3600e3)
        self.x_range = Range1d(start=lo - pad, end=hi + pad, name="fleet_time")
        self.open_url = OpenURL(url=FLIGHT_URL, same_tab=True)


def _new_chart(metric: M.FleetMetric, shared: _Shared):
    f = figure(width=CHART_WIDTH, height=CHART_HEIGHT, x_axis_type="datetime", x_range=shared.x_range,
               tools="xpan,xwheel_zoom,box_zoom,reset,save", toolbar_location="above",
               name=f"trend|{metric.name}", title=metric.title)
    f.title.text_font_size = "9pt"
    f.yaxis.axis_label = metric.unit
    f.axis.major_label_text_font_size = "7pt"
    f.yaxis.axis_label_text_font_size = "8pt"
    f.toolbar.autohide = True
    f.toolbar.logo = None
    f.min_border_right = 8
    return f


def _tools(f, metric: M.FleetMetric, shared: _Shared, points: list) -> None:
    """Hover (vehicle, date, value, log) and tap (the flight's page) on the chart's points."""
    col = "@{%s}" % metric.name
    f.add_tools(HoverTool(renderers=points, tooltips=[
        ("vehicle", "@vehicle"), ("date", "@x{%F %H:%M} UTC"), (metric.name, f"{col}{{%.4g}} {metric.unit}"),
        ("log", "@log")], formatters={"@x": "datetime", col: "printf"}))
    f.add_tools(TapTool(renderers=points, callback=shared.open_url))


def metric_chart(metric: M.FleetMetric, pts: pd.DataFrame, shared: _Shared, colours: dict[str, str],
                 drifts: dict):
    """The chart of one metric, or None when no flight has a value; ``drifts``: ``{(vehicle, metric): Drift}``."""
    have = pts[pts[metric.name].notna()]
    if not len(have):
        return None
    f = _new_chart(metric, shared)
    grey = [(g["x"].to_numpy(float), g[metric.name].to_numpy(float))
            for v, g in have.groupby("vehicle", sort=True) if v not in colours]
    items, points = [], []
    if grey:
        lines = f.multi_line(xs=[x for x, _ in grey], ys=[y for _, y in grey], line_color=GREY, line_alpha=0.45,
                             line_width=1)
        dots = f.scatter("x", metric.name, source=shared.source, view=CDSView(filter=shared.grey), size=4,
                         color=GREY, alpha=0.6)
        items.append(LegendItem(label="other vehicles", renderers=[lines, dots]))
        points.append(dots)
    for v, colour in colours.items():
        g = have[have["vehicle"] == v]
        if not len(g):
            continue
        d: Drift | None = drifts.get((v, metric.name))
        bold = bool(d and d.flagged)
        x, y = g["x"].to_numpy(float), g[metric.name].to_numpy(float)
        rs = [f.line(x, y, line_color=colour, line_width=2.2 if bold else 1.2, line_alpha=1.0 if bold else 0.8),
              f.scatter("x", metric.name, source=shared.source, view=CDSView(filter=shared.by_vehicle[v]),
                        size=5 if bold else 4, color=colour)]
        points.append(rs[1])
        if bold and d.slope_per_day is not None:
            rs.append(f.line([x[0], x[-1]], [d.start_value, d.start_value + d.slope_per_day * d.span_days],
                             line_color=colour, line_dash="dashed", line_width=1.2))
        label = f"{v}: drift {d.change:+.3g} {metric.unit}" if bold else v
        items.append(LegendItem(label=label, renderers=rs))
    # above the plot, one line: over the data it would hide the points it names
    f.add_layout(Legend(items=items, orientation="horizontal", click_policy="hide", label_text_font_size="7pt",
                        glyph_height=10, glyph_width=14, spacing=6, padding=0, margin=2, border_line_alpha=0,
                        label_standoff=3), "above")
    _tools(f, metric, shared, points)
    return f


def dashboard_charts(pts: pd.DataFrame, drifts: list[Drift], rows=None) -> list[tuple[M.FleetMetric, object]]:
    """``[(metric, Bokeh figure or None), ...]``, one per row of the fleet metric table (or ``rows``), in order."""
    colours = vehicle_colours(sorted({d.vehicle for d in drifts if d.flagged}))
    shared = _Shared(pts, colours)
    by_vm = {(d.vehicle, d.metric): d for d in drifts}
    return [(m, metric_chart(m, pts, shared, colours, by_vm)) for m in (M.FLEET_METRICS if rows is None else rows)]


def chart_cell(metric: M.FleetMetric, div: str | None, png_name: str | None) -> str:
    """One chart in the page: its Bokeh ``<div>``, its PNG (for readers without JavaScript; a link)."""
    body = div if div is not None else f'<p>no flight has a value of {esc(metric.name)}</p>'
    png = ""
    if png_name:
        png = (f'<noscript><img src="figures/{esc(png_name)}" alt="{esc(metric.title)}" width="{CHART_WIDTH}">'
               f'</noscript><p><code>{esc(metric.table)}.{esc(metric.column)}</code> ({esc(metric.unit)}); '
               f'<a href="figures/{esc(png_name)}">PNG</a></p>')
    return f'<div class="chart" id="chart-{esc(metric.name)}">{body}{png}</div>'


def drift_table(drifts: list[Drift]) -> str:
    """The drift tests, flagged rows first (then vehicle, metric), sortable; the metric links to its chart."""
    rows = sorted(drifts, key=lambda d: (not d.flagged, d.vehicle, d.metric))
    out = [(d.vehicle, Raw(f'<a href="#chart-{esc(d.metric)}">{esc(d.metric)}</a>'), d.n_points, num(d.span_days, 3),
            num(d.slope_per_day), num(d.ci_low), num(d.ci_high), num(d.change), d.unit, num(d.threshold),
            d.threshold_kind, Raw("<b>yes</b>") if d.flagged else "no", d.reason) for d in rows]
    return sortable(table(["vehicle", "metric", "flights", "span (days)", "slope per day", "CI low", "CI high",
                           "change over span", "unit", "threshold", "threshold kind", "flagged", "test"], out,
                          table_id="drift", text_columns=(0, 1, 8, 10, 11, 12), wrap_columns=(12,)))


__all__ = ["SORT_SCRIPT", "CHART_CSS", "FLIGHT_URL", "GREY", "chart_cell", "dashboard_charts", "drift_table",
           "metric_chart", "num", "points_frame", "sortable", "vehicle_colours"]
