"""The interactive figures of a flight's page (Bokeh): its panels on one time axis and its release windows.

Functions take arrays and plain lists and return Bokeh models; the page embeds them with
:func:`logtool.report.interactive.embed`.  Choices:

* **Decimation.** A line keeps at most :data:`MAX_POINTS` points: the flight's span is cut into
  ``MAX_POINTS / 2`` equal time buckets and each keeps its minimum and its maximum sample (in
  time order), so a spike is never lost: on the page's 1400-px layout the plot area is about
  1000 px wide, one point per pixel column (a bucket is two columns: its min and its max).
  Series shorter than that are kept whole; values are stored as float32 (a millimetre of
  altitude, a microsecond of PWM at a flight's times).  The release windows keep every sample
  of their 25 s.  This keeps a flight's page near 100 kB and the demo's 24 under 3 MB.
* **Gaps.** Where the log has a gap (a step more than :data:`logtool.io.timeline.GAP_FACTOR`
  times the median step), the line stops: a NaN is inserted, and the log's own gaps (nothing
  logged) are shaded grey on every panel.
* **Time line.** A strip above the panels has a row each for the flight modes, the stretches
  identification used or rejected (hover: why), the data it estimated and validated on, and
  the EV / ERR / failsafe marks; mode changes are faint bands on every panel, releases a
  dashed line.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .interactive import OKABE_ITO

#: the most points a line keeps (min and max of MAX_POINTS / 2 time buckets)
MAX_POINTS = 1000
#: the release window drawn around each release: seconds before and after it
WINDOW_BEFORE_S, WINDOW_AFTER_S = 5.0, 20.0
#: the seed's settling band (section 4.4.3): +-0.15 m
BAND_M = 0.15
_ROWS = ("marks", "data used", "identification", "mode")
_MARK_COLOURS = {"EV": "#0072B2", "ERR": "#D55E00", "failsafe": "#CC0000"}
_STATUS_COLOURS = {"used": "#009E73"}
_GAP_COLOUR = "#777777"


def decimated(t_s, values, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` with at most ``max_points`` samples (the min and max of each time bucket) and a NaN at
    every gap of the original series (:func:`logtool.report.figures.broken_at_gaps`' rule), as float32."""
    from ..io.timeline import GAP_FACTOR

    t = np.asarray(t_s, dtype=float)
    y = np.asarray(values, dtype=float)
    ok = np.isfinite(t)
    t, y = t[ok], y[ok]
    n = t.size
    if n < 3:
        return t.astype(np.float32), y.astype(np.float32)
    dt = np.diff(t)
    pos = dt[dt > 0]
    cut = np.zeros(n, dtype=bool)  # the sample before a gap
    if pos.size:
        cut[:-1] = dt > GAP_FACTOR * float(np.median(pos))
    if n > max_points:
        buckets = max(1, max_points // 2)
        b = np.minimum(((t - t[0]) / max(t[-1] - t[0], 1e-12) * buckets).astype(np.int64), buckets - 1)
        key = np.where(np.isfinite(y), y, np.inf)
        order = np.lexsort((key, b))
        first = np.r_[True, b[order][1:] != b[order][:-1]]
        last = np.r_[b[order][1:] != b[order][:-1], True]
        keep = np.zeros(n, dtype=bool)
        keep[order[first]] = keep[order[last]] = True
        keep |= cut | np.r_[False, cut[:-1]]  # both sides of a gap
        idx = np.flatnonzero(keep)
    else:
        idx = np.arange(n)
    ts, ys = t[idx], y[idx]
    breaks = np.flatnonzero(cut[idx][:-1] & (np.diff(idx) == 1)) + 1
    ts, ys = np.insert(ts, breaks, np.nan), np.insert(ys, breaks, np.nan)
    return ts.astype(np.float32), ys.astype(np.float32)


def _figure(title: str, y_label: str, x_range=None, height: int = 210):
    from bokeh.plotting import figure

    kw = {"x_range": x_range} if x_range is not None else {}
    fig = figure(height=height, sizing_mode="stretch_width", title=title, x_axis_label="Time since boot (s)",
                 y_axis_label=y_label, tools="xpan,xwheel_zoom,box_zoom,reset,save",
                 active_scroll="xwheel_zoom", output_backend="canvas", **kw)
    fig.title.text_font_size = "13px"
    fig.axis.axis_label_text_font_size = "12px"
    fig.axis.major_label_text_font_size = "11px"
    return fig


def _lines(fig, series: Sequence[tuple[str, object, str, str]], unit: str) -> None:
    """Draw ``(label, channel, colour, dash)`` lines with a value hover and a legend that hides them."""
    from bokeh.models import ColumnDataSource, HoverTool, Legend

    items, renderers = [], []
    for label, ch, colour, dash in series:
        if ch is None:
            continue
        t, y = decimated(ch.t_s, ch.values)
        src = ColumnDataSource({"t": t, "y": y})
        r = fig.line("t", "y", source=src, color=colour, line_width=1.6, line_dash=dash, name=label)
        items.append((label, [r]))
        renderers.append(r)
    if not renderers:
        return
    fig.add_tools(HoverTool(renderers=renderers, mode="vline", line_policy="nearest",
                            tooltips=[("", "$name"), ("t", "@t{0.00} s"), ("value", f"@y{{0.000}} {unit}")]))
    legend = Legend(items=items, click_policy="hide", label_text_font_size="11px", spacing=0, padding=4)
    fig.add_layout(legend, "right")


def _shade(fig, timeline: dict, releases: Sequence[float]) -> None:
    """Mode bands (alternate faint fills), the log's gaps (grey) and the releases (dashed) on one panel."""
    from bokeh.models import BoxAnnotation, Span

    for i, (a, b, _) in enumerate(timeline.get("modes") or ()):
        if i % 2 and b > a:
            fig.add_layout(BoxAnnotation(left=a, right=b, fill_color="#5B6B7B", fill_alpha=0.06, line_alpha=0))
    for a, b, _ in timeline.get("gaps") or ():
        fig.add_layout(BoxAnnotation(left=a, right=b, fill_color=_GAP_COLOUR, fill_alpha=0.3, line_alpha=0,
                                     hatch_pattern="/", hatch_alpha=0.3))
    for t in releases:
        fig.add_layout(Span(location=t, dimension="height", line_color="#000000", line_dash="dashed",
                            line_width=1.2))


def _strip(timeline: dict, stretches: Sequence[dict], x_range):
    """The time line strip: modes, identification stretches (hover: status and why), data used, marks."""
    from bokeh.models import ColumnDataSource, HoverTool
    from bokeh.plotting import figure

    fig = figure(height=150, sizing_mode="stretch_width", x_range=x_range, y_range=list(_ROWS),
                 title="Time line: flight modes, the stretches identification used or rejected, EV / ERR / "
                       "failsafe marks, logging gaps (grey)",
                 tools="xpan,xwheel_zoom,reset", active_scroll="xwheel_zoom", output_backend="canvas")
    fig.title.text_font_size = "13px"
    fig.yaxis.major_label_text_font_size = "11px"
    fig.xaxis.visible = False
    rows = {"row": [], "left": [], "right": [], "colour": [], "what": [], "why": []}

    def add(row, a, b, colour, what, why=""):
        rows["row"].append(row)
        rows["left"].append(float(a))
        rows["right"].append(float(b))
        rows["colour"].append(colour)
        rows["what"].append(what)
        rows["why"].append(why)

    for i, (a, b, name) in enumerate(timeline.get("modes") or ()):
        add("mode", a, b, OKABE_ITO[(i % 2) + 5], f"mode {name}", f"{a:.1f}-{b:.1f} s")
    for s in stretches:
        colour = _STATUS_COLOURS.get(str(s.get("status")), "#E69F00")
        add(s["row"], s["t_start_s"], s["t_end_s"], s.get("colour") or colour, s["what"], s.get("why", ""))
    for a, b, what in timeline.get("gaps") or ():
        for row in ("mode", "identification"):
            add(row, a, b, _GAP_COLOUR, "logging gap", what)
    src = ColumnDataSource(rows)
    bars = fig.hbar(y="row", left="left", right="right", height=0.7, color="colour", source=src,
                    line_color="white", line_width=0.5)
    marks = timeline.get("events") or []
    msrc = ColumnDataSource({"t": [float(m[0]) for m in marks], "row": ["marks"] * len(marks),
                             "colour": [_MARK_COLOURS.get(m[1], "#000000") for m in marks],
                             "what": [m[1] for m in marks], "why": [m[2] for m in marks]})
    pts = fig.scatter("t", "row", source=msrc, size=9, marker="diamond", color="colour")
    fig.add_tools(HoverTool(renderers=[bars], tooltips=[("", "@what"), ("", "@why"),
                                                        ("from", "@left{0.0} s"), ("to", "@right{0.0} s")]),
                  HoverTool(renderers=[pts], tooltips=[("", "@what: @why"), ("t", "@t{0.00} s")]))
    return fig


def flight_panels(series: dict, *, stretches: Sequence[dict] = (), releases: Sequence[float] = ()):
    """The flight's panels on one linked time axis (a Bokeh ``gridplot``), or None without a signal.

    ``series``: :func:`logtool.report.data.flight_series`' dict (missing keys are no lines);
    ``stretches``: time-line bars (``row`` of :data:`_ROWS`, ``t_start_s``, ``t_end_s``, ``what``,
    ``why``, ``status`` or ``colour``); ``releases``: release times (s).
    """
    from bokeh.layouts import gridplot
    from bokeh.models import Range1d

    timeline = series.get("timeline") or {}
    chans = [c for c in (series.get(k) for k in ("altitude", "desired", "climb", "thrust", "load")) if c is not None]
    if not chans:
        return None
    t0 = min(float(np.nanmin(c.t_s)) for c in chans)
    t1 = max(float(np.nanmax(c.t_s)) for c in chans)
    x = Range1d(t0, t1 if t1 > t0 else t0 + 1.0, bounds=(t0 - 5.0, t1 + 5.0))
    alt = series.get("altitude")
    others = list((series.get("sources") or {}).items())
    alt_lines = [(f"measured ({alt.source})" if alt is not None else "measured", alt, OKABE_ITO[0], "solid"),
                 ("commanded (CTUN.DAlt)", series.get("desired"), "#000000", "dashed")]
    palette = (OKABE_ITO[1], OKABE_ITO[2], OKABE_ITO[4], OKABE_ITO[5], "#999999", "#8C564B")
    alt_lines += [(label, ch, palette[i % len(palette)], "dotted") for i, (label, ch) in enumerate(others)]
    panels = [(_figure("Altitude: measured, commanded and the log's other sources", "Altitude (m)", x, 300),
               alt_lines, "m"),
              (_figure("Climb rate", "Climb rate (m/s)", x),
               [("climb rate (CTUN.CRt)", series.get("climb"), OKABE_ITO[0], "solid"),
                ("demanded (CTUN.DCRt)", series.get("desired_climb"), "#000000", "dashed")], "m/s"),
              (_figure("Thrust: the throttle out of the altitude loop", "Throttle (0..1)", x),
               [("thrust out", series.get("thrust"), OKABE_ITO[3], "solid")], ""),
              (_figure("Load and pilot throttle PWM", "PWM (us)", x),
               [(f"load ({series['load'].source})" if series.get("load") is not None else "load",
                 series.get("load"), OKABE_ITO[2], "solid"),
                (f"pilot ({series['pilot'].source})" if series.get("pilot") is not None else "pilot",
                 series.get("pilot"), OKABE_ITO[4], "dashed")], "us")]
    figs = [_strip(timeline, stretches, x)]
    for fig, lines, unit in panels:
        if all(ch is None for _, ch, _, _ in lines):
            continue
        _lines(fig, lines, unit)
        _shade(fig, timeline, releases)
        figs.append(fig)
    return gridplot([[f] for f in figs], sizing_mode="stretch_width", merge_tools=True, toolbar_location="right")


def release_window(alt, *, release_t_s: float, reference_m: float, max_error_m: float | None,
                   steady_state_error_m: float | None, compensation_time_s: float | None, filtered=None,
                   title: str = ""):
    """One release window (seed's Figure 4.41): the altitude around the release, the reference, E_M at its
    peak, E_SS and the +-0.15 m band from T_C on, each with a hover."""
    from bokeh.models import BoxAnnotation, ColumnDataSource, HoverTool, Label, Legend, Span

    a, b = release_t_s - WINDOW_BEFORE_S, release_t_s + WINDOW_AFTER_S
    fig = _figure(title or "Release window", "Altitude (m)", height=320)
    fig.x_range.start, fig.x_range.end = a, b
    items = []
    for label, ch, colour in (("measured", alt, OKABE_ITO[0]), ("filtered (1 Hz)", filtered, OKABE_ITO[3])):
        if ch is None:
            continue
        t, y = np.asarray(ch.t_s, float), np.asarray(ch.values, float)
        m = (t >= a - 1.0) & (t <= b + 1.0)
        tw, yw = decimated(t[m], y[m])
        r = fig.line("t", "y", source=ColumnDataSource({"t": tw, "y": yw}), color=colour, line_width=1.8,
                     name=label)
        items.append((label, [r]))
    fig.add_tools(HoverTool(renderers=[r for _, (r,) in items], mode="vline",
                            tooltips=[("", "$name"), ("t", "@t{0.00} s"), ("altitude", "@y{0.000} m")]))
    fig.add_layout(Span(location=reference_m, dimension="width", line_color="#000000", line_dash="dashed"))
    fig.add_layout(Span(location=release_t_s, dimension="height", line_color="#000000", line_dash="dotted"))
    level = reference_m + (steady_state_error_m or 0.0)
    text = [f"reference {reference_m:.2f} m"]
    if compensation_time_s is not None:
        fig.add_layout(BoxAnnotation(left=release_t_s + compensation_time_s, bottom=level - BAND_M,
                                     top=level + BAND_M, fill_color=OKABE_ITO[2], fill_alpha=0.15))
        fig.add_layout(Span(location=release_t_s + compensation_time_s, dimension="height",
                            line_color=OKABE_ITO[2], line_width=1.5))
        text.append(f"T_C={compensation_time_s:.2f} s (band \u00b1{BAND_M:g} m)")
    else:
        text.append("T_C: never within \u00b10.15 m")
    if steady_state_error_m is not None:
        text.append(f"E_SS={steady_state_error_m:.2f} m")
    if max_error_m is not None and alt is not None:
        t, y = np.asarray(alt.t_s, float), np.asarray(alt.values, float)
        m = (t >= release_t_s) & (t <= b) & np.isfinite(y)
        if m.any():
            k = int(np.argmax(np.abs(y[m] - reference_m)))
            pk = ColumnDataSource({"t": [float(t[m][k])], "y": [float(y[m][k])],
                                   "what": [f"E_M = {max_error_m:.3f} m"]})
            r = fig.scatter("t", "y", source=pk, size=10, marker="circle", color=OKABE_ITO[1], name="E_M")
            fig.add_tools(HoverTool(renderers=[r], tooltips=[("", "@what"), ("t", "@t{0.00} s")]))
            items.append(("E_M (largest error)", [r]))
        text.append(f"E_M={max_error_m:.2f} m")
    fig.add_layout(Legend(items=items, click_policy="hide", label_text_font_size="11px"), "right")
    fig.add_layout(Label(x=8, y=8, x_units="screen", y_units="screen", text="; ".join(text),
                         text_font_size="12px", background_fill_color="white", background_fill_alpha=0.8))
    return fig


def box_plot(points: Sequence[dict], *, title: str, y_label: str, colours: dict[str, str]):
    """One index over the flights, a box per controller and load (the seed's Figure 4.48), interactive.

    ``points``: one dict per flight, ``controller``, ``load`` (its label), ``value`` (None: not
    computed, counted in the box's hover), ``flight`` (its name) and ``href`` (its page); the
    groups keep the order of their first point. Each flight is a point (hover: the flight and the
    value; click: its page), the box (hover anywhere over it: its numbers) spans the quartiles with the median drawn across it and the
    whiskers reach the extremes; the mean is a white diamond. No line joins the groups: the
    controllers are categories, not a trend.
    """
    from bokeh.models import ColumnDataSource, FactorRange, HoverTool, OpenURL, TapTool
    from bokeh.plotting import figure

    groups: dict[tuple[str, str], list[dict]] = {}
    for p in points:
        groups.setdefault((str(p["controller"]), str(p["load"])), []).append(p)
    fig = figure(height=300, sizing_mode="stretch_width", title=title, x_range=FactorRange(*groups),
                 y_axis_label=y_label, tools="pan,wheel_zoom,box_zoom,reset,save", output_backend="canvas")
    fig.title.text_font_size = "13px"
    fig.xaxis.major_label_orientation = 0.6
    fig.axis.major_label_text_font_size = "11px"
    fig.xaxis.group_text_font_size = "11px"
    fig.xgrid.grid_line_color = None
    box = {k: [] for k in ("x", "q1", "q2", "q3", "lo", "hi", "mean", "n", "missing", "colour")}
    pts = {k: [] for k in ("x", "y", "flight", "href", "colour")}
    for key, ps in groups.items():
        vals = np.array([p["value"] for p in ps if p["value"] is not None and np.isfinite(p["value"])], float)
        colour = colours.get(key[0], "#777777")
        spread = np.random.default_rng(len(pts["x"])).uniform(-0.15, 0.15, len(ps))  # the same bytes each run
        for p, dx in zip(ps, spread):
            if p["value"] is not None and np.isfinite(p["value"]):
                for k, v in (("x", (*key, float(round(dx, 3)))), ("y", float(p["value"])), ("flight", p["flight"]), ("href", p["href"]),
                             ("colour", colour)):
                    pts[k].append(v)
        if not vals.size:
            continue
        q1, q2, q3 = (float(q) for q in np.percentile(vals, [25, 50, 75]))
        for k, v in (("x", key), ("q1", q1), ("q2", q2), ("q3", q3), ("lo", float(vals.min())),
                     ("hi", float(vals.max())), ("mean", float(vals.mean())), ("n", int(vals.size)),
                     ("missing", len(ps) - int(vals.size)), ("colour", colour)):
            box[k].append(v)
    bsrc = ColumnDataSource(box)
    fig.segment("x", "lo", "x", "hi", source=bsrc, color="#333333")
    boxes = [fig.vbar("x", 0.6, "q1", "q2", source=bsrc, fill_color="colour", fill_alpha=0.45, line_color="#333333"),
             fig.vbar("x", 0.6, "q2", "q3", source=bsrc, fill_color="colour", fill_alpha=0.45, line_color="#333333")]
    fig.scatter("x", "mean", source=bsrc, marker="diamond", size=11, fill_color="white", line_color="#000000")
    dots = fig.scatter("x", "y", source=ColumnDataSource(pts), size=7,
                       color="#000000", fill_color="colour", line_width=1)
    fig.add_tools(HoverTool(renderers=[dots], tooltips=[("flight", "@flight"), ("value", "@y{0.000}")]),
                  HoverTool(renderers=[boxes[0]], mode="vline",  # anywhere over the group
                            tooltips=[("median", "@q2{0.000}"), ("quartiles", "@q1{0.000} .. @q3{0.000}"),
                                      ("range", "@lo{0.000} .. @hi{0.000}"), ("mean", "@mean{0.000}"),
                                      ("flights", "@n (@missing not computed)")]),
                  TapTool(renderers=[dots], callback=OpenURL(url="@href", same_tab=True)))
    return fig
