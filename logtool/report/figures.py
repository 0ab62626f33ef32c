"""The report's figures: the only place in logtool that draws.

Every function takes plain arrays and dicts (never a log or a results file) and
returns a :class:`matplotlib.figure.Figure` built without :mod:`matplotlib.pyplot`,
so drawing never touches the global backend of a user's session; figures are
rendered by the Agg canvas (:func:`to_png`).  The artists a test may count carry
a ``gid``: box-plot boxes are ``"box|<controller>|<load_kg>"``, the flights shown
as points ``"points|<controller>|<load_kg>"`` and the mean lines ``"mean|<load_kg>"``.

Conventions kept across every figure: units on every axis, a legend wherever
more than one line shares an axis, and one colour per controller
(:func:`controller_colour`), the same in the box plots, the replay and the
flight figures.
"""

from __future__ import annotations

import io
import math
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..control import registry
from ..metrics import BAND_M

#: Colours for names outside the controller table, assigned in sorted order.
_SPARE_COLOURS = ["#e377c2", "#bcbd22", "#aec7e8", "#ffbb78", "#98df8a"]

_LABEL_BOX = dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.8)
_LOAD_MARKERS = ["o", "s", "^", "D", "v", "P", "X"]
_LOAD_HATCHES = ["", "//", "..", "xx", "\\\\", "++", "oo"]

METRIC_LABELS = {
    "steady_state_error_m": "Steady-state error E_SS (m)",
    "max_error_m": "Maximum error E_M (m)",
    "compensation_time_s": "Compensation time T_C (s)",
    "overshoot_pct": "Overshoot O_V (%)",
}


def __getattr__(name: str):
    # the table's rows as they are now (a registered controller included)
    if name == "CONTROLLER_COLOURS":  # one fixed colour per controller, used by every figure
        return {s.name: s.colour for s in registry.specs()}
    if name == "CONTROLLER_ORDER":  # the autopilot alone, the PID baselines, then the seed's order (Table 4.3)
        return list(registry.names())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def controller_order(names) -> list[str]:
    """Controller names in the table's order (:mod:`logtool.control.registry`), unknown names after, sorted."""
    names = set(names)
    known = [n for n in registry.names() if n in names]
    return known + sorted(names - set(known))


def controller_colour(name: str) -> str:
    """The colour of controller ``name`` in every figure of the report (its registry row's)."""
    if name in registry.names():
        return registry.spec(name).colour
    # Stable for a given name whatever else is in the report.
    return _SPARE_COLOURS[sum(name.encode()) % len(_SPARE_COLOURS)]


def controller_dash(name: str) -> str:
    """The line style of controller ``name``: dashed for a row with no outer controller (its gains
    ``"zero"``: the autopilot alone, the baseline every other is compared with), else solid."""
    return "--" if name in registry.names() and registry.spec(name).gains == "zero" else "-"


def controller_label(name: str) -> str:
    """What controller ``name`` is, in words (its registry row's label; the name itself when unknown)."""
    return registry.spec(name).label if name in registry.names() else name


def controller_legend(name: str) -> str:
    """``name (label)`` for a controller of the table, else the name alone."""
    label = controller_label(name)
    return name if label == name else f"{name} ({label})"


def _new_figure(width_in: float, height_in: float, margins_in: tuple | None = None,
                hspace: float = 0.2, wspace: float = 0.2) -> Figure:
    """A figure on the Agg canvas.

    ``margins_in`` = (left, right, top, bottom) in inches fixes the layout;
    without it matplotlib's constrained layout places everything, which costs
    about as much as drawing, so the report's figures all use fixed margins
    (their labels are known in advance).
    """
    fig = Figure(figsize=(width_in, height_in), layout=None if margins_in else "constrained")
    FigureCanvasAgg(fig)
    if margins_in:
        left, right, top, bottom = margins_in
        fig.subplots_adjust(left=left / width_in, right=1 - right / width_in, top=1 - top / height_in,
                            bottom=bottom / height_in, hspace=hspace, wspace=wspace)
    return fig


def to_png(fig: Figure, dpi: int = 80) -> bytes:
    """Render ``fig`` with the Agg canvas to a palette PNG.

    The image is quantised to 256 colours: line plots lose nothing visible and
    the file is three to four times smaller, which keeps the report small.
    No software version or date is written into the file, so the same figure
    gives the same bytes.
    """
    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    buf.seek(0)
    img = Image.open(buf).convert("RGB").quantize(colors=256)
    out = io.BytesIO()
    img.save(out, format="PNG", optimize=True)
    return out.getvalue()


def broken_at_gaps(t_s, *ys, factor: float | None = None):
    """``t_s`` and each of ``ys`` with a NaN inserted at every gap, so that a line stops there.

    A gap is a time step longer than ``factor`` (default the log's gap rule,
    :data:`logtool.io.timeline.GAP_FACTOR`) times the median step: a line
    drawn straight across it would show data the log does not have.
    """
    from ..io.timeline import GAP_FACTOR

    t = np.asarray(t_s, dtype=float)
    out = [np.asarray(y, dtype=float) for y in ys]
    if t.size < 3:
        return (t, *out)
    dt = np.diff(t)
    pos = dt[np.isfinite(dt) & (dt > 0)]
    if pos.size == 0:
        return (t, *out)
    cut = np.flatnonzero(dt > (factor or GAP_FACTOR) * float(np.median(pos))) + 1
    if cut.size == 0:
        return (t, *out)
    return (np.insert(t, cut, np.nan), *[np.insert(y, cut, np.nan) if y.shape == t.shape else y for y in out])


def _finite(values) -> np.ndarray:
    arr = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float)
    return arr[np.isfinite(arr)]


def _load_label(load_kg: float | None) -> str:
    return "load n/a" if load_kg is None else f"{load_kg:g} kg"


def _lg(load_kg: float | None) -> str:
    return "n/a" if load_kg is None else f"{load_kg:g}"


# --------------------------------------------------------------------------- box plots
def box_plot(values: Mapping[tuple[str, float], Sequence[float]], metric: str,
             title: str | None = None) -> Figure:
    """Box plot of one index per controller, one box per load (the seed's Figure 4.48).

    Parameters
    ----------
    values
        ``{(controller, load_kg): [value per flight, ...]}``; ``None``/NaN values
        (an index that could not be computed, e.g. a flight that never settled)
        are left out of the box and counted in the tick label.
    metric
        Record key, e.g. ``"steady_state_error_m"``; gives the axis label.

    Each controller is a group on the x axis with one box per load present; the
    individual flights are drawn as points over the box (the seed draws three
    flights per box) and each box's mean is a white diamond on it (gid
    ``"mean|<controller>|<load_kg>"``).  The controllers are categories, so no line
    joins them (the seed's dotted mean lines read as a trend that is not there).
    Boxes take the controller's colour, loads are told apart by hatching and by
    the points' marker.
    """
    fig = _new_figure(7.0, 3.6, margins_in=(0.75, 0.15, 0.35, 0.62))
    ax = fig.add_subplot()
    controllers = controller_order({c for c, _ in values})
    loads = sorted({None if l is None else float(l) for _, l in values},
                   key=lambda l: (l is None, l or 0.0))
    n_loads = max(len(loads), 1)
    width = 0.8 / n_loads
    rng = np.random.default_rng(0)  # deterministic jitter of the points
    tick_labels = []
    for ci, ctrl in enumerate(controllers):
        missing = 0
        for li, load in enumerate(loads):
            key = next((k for k in values if k[0] == ctrl
                        and (None if k[1] is None else float(k[1])) == load), None)
            if key is None:
                continue
            raw = list(values[key])
            data = _finite(raw)
            missing += len(raw) - data.size
            if data.size == 0:
                continue
            x = ci + (li - (n_loads - 1) / 2) * width
            bp = ax.boxplot([data], positions=[x], widths=width * 0.8, patch_artist=True,
                            showfliers=False, manage_ticks=False)
            for box in bp["boxes"]:
                box.set_facecolor(controller_colour(ctrl))
                box.set_alpha(0.55)
                box.set_hatch(_LOAD_HATCHES[li % len(_LOAD_HATCHES)])
                box.set_gid(f"box|{ctrl}|{_lg(load)}")
            for med in bp["medians"]:
                med.set_color("black")
            jitter = rng.uniform(-width * 0.2, width * 0.2, size=data.size)
            pts = ax.scatter(x + jitter, data, s=14, color="black", zorder=3,
                             marker=_LOAD_MARKERS[li % len(_LOAD_MARKERS)])
            pts.set_gid(f"points|{ctrl}|{_lg(load)}")
            (mean,) = ax.plot([x], [float(np.mean(data))], marker="D", markersize=6, color="white",
                              markeredgecolor="black", linestyle="none", zorder=4,
                              label="mean" if not any(l.get_label() == "mean" for l in ax.lines) else None)
            mean.set_gid(f"mean|{ctrl}|{_lg(load)}")
        tick_labels.append(ctrl if not missing else f"{ctrl}\n({missing} n/a)")
    ax.set_xticks(range(len(controllers)), tick_labels)
    ax.set_xlim(-0.6, len(controllers) - 0.4)
    ax.set_xlabel("Controller")
    ax.set_ylabel(METRIC_LABELS.get(metric, metric))
    ax.grid(axis="y", alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(facecolor="white", edgecolor="black",
                      hatch=_LOAD_HATCHES[li % len(_LOAD_HATCHES)], label=f"box, {_load_label(l)}")
                for li, l in enumerate(loads)]
    handles += [Line2D([], [], marker=_LOAD_MARKERS[li % len(_LOAD_MARKERS)], color="black", linestyle="none",
                       markersize=4, label=f"flight, {_load_label(l)}") for li, l in enumerate(loads)]
    if handles:
        ax.legend(handles=handles, fontsize="small", ncols=2)
    ax.set_title(title or f"{METRIC_LABELS.get(metric, metric)} per controller and load")
    return fig


# --------------------------------------------------------------------------- one flight
def flight_panels(t_s, altitude_m, filtered_m, load_pwm, pilot_pwm, *,
                  release_t_s: float | None, reference_m: float | None,
                  controller: str = "", title: str = "",
                  altitude_label: str = "measured", filtered_label: str = "filtered") -> Figure:
    """The seed's four-panel flight figure (Figures 4.39-4.47).

    ``t_s`` is a dict of time arrays keyed ``"altitude"``, ``"filtered"``,
    ``"load"``, ``"pilot"`` (each signal keeps its own sample times) or one
    array shared by all four.  A signal given as ``None`` is left out and its
    panel says so.  The reference is drawn from the release to the end of the
    flight at ``reference_m`` (the hover altitude at the release), and the
    release is a vertical line through all panels.
    """
    times = t_s if isinstance(t_s, Mapping) else {k: t_s for k in ("altitude", "filtered", "load", "pilot")}
    fig = _new_figure(7.6, 6.4, margins_in=(0.85, 0.15, 0.4, 0.5), hspace=0.12)
    axes = fig.subplots(4, 1, sharex=True)
    colour = controller_colour(controller) if controller else "#1f77b4"
    panels = [
        ("altitude", altitude_m, "Altitude (m)", f"altitude, {altitude_label}", colour),
        ("filtered", filtered_m, "Filtered alt. (m)", f"altitude, {filtered_label}", colour),
        ("load", load_pwm, "Load PWM (us)", "load servo", "0.3"),
        ("pilot", pilot_pwm, "Pilot PWM (us)", "pilot throttle", "0.3"),
    ]
    t_end = max((float(np.max(times[k])) for k, v, *_ in panels
                 if v is not None and len(v)), default=None)
    for ax, (key, y, ylabel, label, col) in zip(axes, panels):
        if y is None or len(y) == 0:
            ax.text(0.5, 0.5, f"no {label} in this log", transform=ax.transAxes,
                    ha="center", va="center", color="0.4")
            ax.set_yticks([])
        else:
            ax.plot(*broken_at_gaps(times[key], y), color=col, linewidth=1.0, label=label)
        if key in ("altitude", "filtered") and reference_m is not None and release_t_s is not None \
                and t_end is not None:
            ax.hlines(reference_m, release_t_s, t_end, colors="black", linestyles="--", linewidth=1.0,
                      label="reference (altitude at release)" if key == "altitude" else None)
        if release_t_s is not None:
            ax.axvline(release_t_s, color="#d62728", linewidth=0.9, alpha=0.8,
                       label="load release" if key == "altitude" else None)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="x-small", loc="upper left")
    axes[-1].set_xlabel("Time since boot (s)")
    fig.suptitle(title or "Flight", fontsize="medium")
    return fig


def release_zoom(t_s, altitude_m, *, release_t_s: float, reference_m: float,
                 max_error_m: float | None, steady_state_error_m: float | None,
                 compensation_time_s: float | None, band_m: float = BAND_M,
                 controller: str = "", title: str = "", before_s: float = 2.0,
                 after_s: float | None = None, width_in: float = 5.2,
                 height_in: float = 3.4, legend: bool = True, filtered_t_s=None,
                 filtered_m=None, signal: str = "measured") -> Figure:
    """The release window with the seed's indices drawn as in Figure 4.41.

    Marks: the reference (altitude at the release, dashed); the +/-``band_m``
    steady-state band (shaded) around the steady-state level
    ``reference_m + steady_state_error_m`` from ``release + T_C`` on; E_M as a
    vertical arrow from the reference, ``max_error_m`` long, at the sample of
    largest deviation after the release in the window drawn; E_SS as a vertical arrow from the reference
    to the steady-state level; T_C as a horizontal arrow from the release to
    the time the output stays inside the band.

    ``filtered_t_s``/``filtered_m``, when given, are drawn over the measured
    altitude; ``signal`` names the one the indices were computed on.

    ``steady_state_error_m`` and ``max_error_m`` are magnitudes (as
    :mod:`logtool.metrics` gives them and Table 4.3 lists them); the side of the
    reference they are drawn on is taken from the data: the mean output after
    ``release + T_C`` for E_SS, the sample of largest deviation for E_M.
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(altitude_m, dtype=float)
    tc = compensation_time_s if compensation_time_s is not None and math.isfinite(compensation_time_s) else None
    if after_s is None:
        after_s = max(8.0, (tc or 0.0) + 4.0)
    t0, t1 = release_t_s - before_s, release_t_s + after_s
    sel = (t >= t0) & (t <= t1)
    if legend:
        width_in += 1.8  # room for the legend on the right
    fig = _new_figure(width_in, height_in,
                      margins_in=(0.7, 1.95 if legend else 0.15, 0.55 if legend else 0.35, 0.5))
    ax = fig.add_subplot()
    colour = controller_colour(controller) if controller else "#1f77b4"
    ax.plot(*broken_at_gaps(t[sel] - release_t_s, y[sel]), color=colour, linewidth=1.0,
            alpha=0.55 if filtered_m is not None else 1.0, label="altitude, measured")
    if filtered_m is not None and filtered_t_s is not None:
        tf = np.asarray(filtered_t_s, dtype=float)
        yf = np.asarray(filtered_m, dtype=float)
        fsel = (tf >= t0) & (tf <= t1)
        ax.plot(*broken_at_gaps(tf[fsel] - release_t_s, yf[fsel]), color="0.1", linewidth=1.3,
                label="altitude, filtered")
    ax.axhline(reference_m, color="black", linestyle="--", linewidth=1.0, label="reference")
    ax.axvline(0.0, color="#d62728", linewidth=0.9, label="load release")

    after = sel & (t >= release_t_s + (tc or 0.0))
    side = 1.0
    if after.any():
        side = 1.0 if np.mean(y[after]) >= reference_m else -1.0
    if steady_state_error_m is not None and math.isfinite(steady_state_error_m):
        ess = float(steady_state_error_m)
        level = reference_m + (ess if ess < 0 else side * ess)
        x_band0 = tc if tc is not None else 0.0
        ax.fill_between([x_band0, after_s], level - band_m, level + band_m, color=colour,
                        alpha=0.15, linewidth=0, label=f"steady-state band +/-{band_m:g} m")
        ax.annotate("", xy=(after_s * 0.92, level), xytext=(after_s * 0.92, reference_m),
                    arrowprops=dict(arrowstyle="<->", color="0.2"))
        ax.text(after_s * 0.90, (level + reference_m) / 2, f"E_SS={abs(ess):.2f} m",
                fontsize="small", va="center", ha="right", bbox=_LABEL_BOX)
    if max_error_m is not None and math.isfinite(max_error_m):
        window = sel & (t >= release_t_s)
        if window.any():
            dev = y[window] - reference_m
            i = int(np.argmax(np.abs(dev)))
            t_peak = float(t[window][i] - release_t_s)
            y_peak = reference_m + float(np.sign(dev[i]) or side) * abs(float(max_error_m))
            ax.annotate("", xy=(t_peak, y_peak), xytext=(t_peak, reference_m),
                        arrowprops=dict(arrowstyle="<->", color="#d62728"))
            ax.text(t_peak - 0.05 * (after_s + before_s), (y_peak + reference_m) / 2,
                    f"E_M={abs(float(max_error_m)):.2f} m", fontsize="small", color="#d62728",
                    va="center", ha="right", bbox=_LABEL_BOX)
    # Room under the curves for the T_C arrow, clear of the reference line.
    y_lo, y_hi = ax.get_ylim()
    span = y_hi - y_lo
    side_down = side >= 0
    if side_down:
        ax.set_ylim(y_lo - 0.18 * span, y_hi)
        y_arrow = y_lo - 0.09 * span
    else:
        ax.set_ylim(y_lo, y_hi + 0.18 * span)
        y_arrow = y_hi + 0.09 * span
    if tc is not None:
        ax.annotate("", xy=(tc, y_arrow), xytext=(0.0, y_arrow),
                    arrowprops=dict(arrowstyle="<->", color="0.2"))
        ax.text(tc + 0.1, y_arrow, f"T_C={tc:.2f} s", fontsize="small", ha="left", va="center",
                bbox=_LABEL_BOX)
    else:
        ax.text(0.1, y_arrow, "T_C: not settled in the log", fontsize="small", color="0.3",
                va="center", bbox=_LABEL_BOX)
    ax.set_xlim(-before_s, after_s)
    ax.set_xlabel("Time from release (s)")
    ax.set_ylabel("Altitude (m)")
    ax.grid(alpha=0.3)
    if legend:
        # Outside the axes, on the right: the curves and the index marks keep the plot area.
        ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_title((title or "Release window") + ("" if not legend else f"\nindices of the {signal} altitude"),
                 fontsize="medium" if legend else "small")
    return fig


def release_grid(panels: Sequence[Mapping], *, before_s: float = 2.0, after_s: float = 10.0,
                 band_m: float = BAND_M, title: str = "") -> Figure:
    """Small multiples of the release windows: one row per controller x load, one column per flight.

    Each panel: dict with ``row`` (label, e.g. ``"pid, 0.3 kg"``), ``name``
    (the flight), ``controller``, ``t_s``, ``altitude_m``, optional
    ``filtered_t_s``/``filtered_m``, ``release_t_s``, ``reference_m``,
    ``steady_state_error_m``, ``compensation_time_s``.  Drawn: the measured
    (light) and filtered (dark) altitude relative to the reference, the
    +/-``band_m`` band around the steady-state level and T_C as a dotted line,
    on shared axes so the flights compare at a glance (the seed's three
    experiments per controller and load).  Axes carry ``gid`` ``"release|<name>"``.
    """
    rows: list[str] = []
    for p in panels:
        if p["row"] not in rows:
            rows.append(p["row"])
    ncols = max(sum(1 for p in panels if p["row"] == r) for r in rows) if rows else 1
    fig = _new_figure(2.6 * ncols + 0.8, 1.6 * len(rows) + 0.8,
                      margins_in=(0.8, 0.1, 0.85, 0.45), hspace=0.45, wspace=0.08)
    axes = np.atleast_2d(fig.subplots(len(rows), ncols, sharex=True, sharey=True, squeeze=False))
    used = set()
    col_of: dict[str, int] = {}
    for p in panels:
        r = rows.index(p["row"])
        c = col_of.get(p["row"], 0)
        col_of[p["row"]] = c + 1
        used.add((r, c))
        ax = axes[r, c]
        ax.set_gid(f"release|{p['name']}")
        t0 = p["release_t_s"]
        ref = p["reference_m"]
        t = np.asarray(p["t_s"], dtype=float)
        y = np.asarray(p["altitude_m"], dtype=float)
        sel = (t >= t0 - before_s) & (t <= t0 + after_s)
        colour = controller_colour(p.get("controller", ""))
        ax.plot(t[sel] - t0, y[sel] - ref, color=colour, linewidth=0.7, alpha=0.6)
        if p.get("filtered_m") is not None:
            tf = np.asarray(p["filtered_t_s"], dtype=float)
            yf = np.asarray(p["filtered_m"], dtype=float)
            fs = (tf >= t0 - before_s) & (tf <= t0 + after_s)
            ax.plot(tf[fs] - t0, yf[fs] - ref, color="0.1", linewidth=1.0)
        ax.axhline(0.0, color="black", linestyle="--", linewidth=0.7)
        ax.axvline(0.0, color="#d62728", linewidth=0.7)
        ess = p.get("steady_state_error_m")
        tc = p.get("compensation_time_s")
        post = sel & (t >= t0 + (tc or 0.0))
        side = 1.0 if (not post.any() or np.mean(y[post]) >= ref) else -1.0
        if ess is not None and math.isfinite(ess) and tc is not None and math.isfinite(tc):
            level = side * abs(ess)
            x0 = tc
            ax.fill_between([x0, after_s], level - band_m, level + band_m, color=colour, alpha=0.15,
                            linewidth=0)
        if tc is not None and math.isfinite(tc):
            ax.axvline(tc, color="0.3", linestyle=":", linewidth=0.9)
        label = f"T_C={tc:.1f} s" if tc is not None and math.isfinite(tc) else "T_C n/a"
        ax.set_title(f"{p['name']}\n{label}", fontsize="x-small")
        ax.tick_params(labelsize="x-small")
        ax.grid(alpha=0.3)
    for r, row in enumerate(rows):
        axes[r, 0].set_ylabel(f"{row}\nalt. - ref. (m)", fontsize="x-small")
        for c in range(ncols):
            if (r, c) not in used:
                axes[r, c].set_axis_off()
    for c in range(ncols):
        axes[-1, c].set_xlabel("Time from release (s)", fontsize="x-small")
    axes[0, 0].set_xlim(-before_s, after_s)
    fig.suptitle(title or "Release windows of every flight: measured (light), filtered (dark), "
                 f"reference (dashed),\n+/-{band_m:g} m band around the steady state from T_C (dotted)",
                 fontsize="small", y=1 - 0.08 / fig.get_figheight(), va="top")
    return fig


# --------------------------------------------------------------------------- identification
def validation_fit(t_s, y_measured, y_simulated, *, fit_percent: float | None,
                   title: str = "") -> Figure:
    """Measured against simulated (free-run) output with the fit %, the seed's Figure 2.23."""
    fig = _new_figure(7.0, 3.2, margins_in=(0.75, 0.15, 0.35, 0.5))
    ax = fig.add_subplot()
    # the validation data are segments: lines stop between them (and at logging gaps)
    t_b, ym_b, ys_b = broken_at_gaps(t_s, y_measured, y_simulated)
    ax.plot(t_b, ym_b, color="0.25", linewidth=1.0, label="measured")
    fit = "" if fit_percent is None else f" (fit {fit_percent:.1f} %)"
    ax.plot(t_b, ys_b, color="#1f77b4", linewidth=1.2, linestyle="--",
            label=f"simulated, free run{fit}")
    ax.set_xlabel("Time since boot (s)")
    ax.set_ylabel("Altitude (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(title or f"Validation: measured and simulated output{fit}", fontsize="medium")
    return fig


def residual_correlations(auto_lags, auto_values, auto_bound, cross_lags, cross_values,
                          cross_bound, *, auto_verdict: str = "", cross_verdict: str = "",
                          title: str = "") -> Figure:
    """Residual autocorrelation and input-residual cross-correlation, the seed's Figure 2.24.

    ``*_bound`` is the half-width of the confidence band (e.g. 2.58/sqrt(N) for
    99 %), drawn as a shaded band; a scalar or one value per lag.
    """
    fig = _new_figure(7.0, 4.6, margins_in=(0.75, 0.15, 0.55 if title else 0.3, 0.5), hspace=0.6)
    axes = fig.subplots(2, 1)
    for ax, lags, vals, bound, name, verdict in (
        (axes[0], auto_lags, auto_values, auto_bound, "Autocorrelation of residuals e", auto_verdict),
        (axes[1], cross_lags, cross_values, cross_bound, "Cross-correlation of input u and residuals e",
         cross_verdict),
    ):
        lags = np.asarray(lags, dtype=float)
        vals = np.asarray(vals, dtype=float)
        bnd = np.broadcast_to(np.asarray(bound, dtype=float), lags.shape) if bound is not None else None
        ax.vlines(lags, 0.0, vals, color="#1f77b4", linewidth=1.0)
        ax.plot(lags, vals, "o", color="#1f77b4", markersize=2.5, label="correlation")
        if bnd is not None:
            ax.fill_between(lags, -bnd, bnd, color="#ffbb78", alpha=0.5, linewidth=0,
                            label="confidence bound")
        ax.axhline(0.0, color="0.3", linewidth=0.6)
        ax.set_ylabel("Correlation (1)")
        ax.set_xlabel("Lag (samples)")
        ax.set_title(name + (f": {verdict}" if verdict else ""), fontsize="small")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", loc="upper right")
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def foptd_step(t_s, y, *, K: float, tau_s: float, delay_s: float,
               t1_s: float | None = None, t2_s: float | None = None, title: str = "") -> Figure:
    """The model's step response with the FOPTD fit and the two-point marks (Figure 3.13).

    The two points are where the FOPTD response reaches 1 - exp(-0.4) (33 %) and
    1 - exp(-1.1) (67 %) of K, which is what eq. 3.108-3.109 invert:
    tau = (t2 - t1)/0.7, t_d = t1 - 0.4 tau.  When ``t1_s``/``t2_s`` are not
    given they are computed from K, tau_s, delay_s.
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    if t1_s is None:
        t1_s = delay_s + 0.4 * tau_s
    if t2_s is None:
        t2_s = t1_s + 0.7 * tau_s
    tt = np.linspace(0.0, float(t.max()) if t.size else 1.0, 400)
    fo = np.where(tt >= delay_s, K * (1.0 - np.exp(-(tt - delay_s) / max(tau_s, 1e-12))), 0.0)
    fig = _new_figure(6.0, 3.4, margins_in=(0.75, 0.15, 0.35, 0.5))
    ax = fig.add_subplot()
    ax.step(t, y, where="post", color="#1f77b4", linewidth=1.2, label="ARX model step response")
    ax.plot(tt, fo, color="#d62728", linestyle="--", linewidth=1.1,
            label=f"FOPTD: K={K:.3f}, tau={tau_s:.3f} s, t_d={delay_s:.3f} s")
    for tm, frac, name in ((t1_s, 1 - math.exp(-0.4), "t1"), (t2_s, 1 - math.exp(-1.1), "t2")):
        ax.plot([tm, tm], [0, frac * K], color="0.3", linestyle=":", linewidth=1.0)
        ax.plot([0, tm], [frac * K, frac * K], color="0.3", linestyle=":", linewidth=1.0)
        ax.plot([tm], [frac * K], "ko", markersize=4)
        ax.annotate(f"{name}={tm:.3f} s ({frac * 100:.0f} %)", (tm, frac * K),
                    textcoords="offset points", xytext=(6, -10), fontsize="x-small")
    ax.axhline(K, color="0.5", linewidth=0.6)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Altitude per unit command (m/m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="lower right")
    ax.set_title(title or "Step response and FOPTD fit", fontsize="medium")
    return fig


def rls_trajectories(t_s, params: Mapping[str, Sequence[float]], *,
                     release_times_s: Sequence[float] = (), title: str = "") -> Figure:
    """RLS parameter estimates against time with the releases marked (Figure 4.2).

    ``params`` maps a name (``a1``, ``a2``, ``b1``, ``b2``) to its trajectory;
    the a's and b's get their own panels since they differ by orders of magnitude.
    """
    fig = _new_figure(7.0, 4.4, margins_in=(0.8, 0.15, 0.4, 0.5), hspace=0.12)
    axes = fig.subplots(2, 1, sharex=True)
    groups = (("a", axes[0]), ("b", axes[1]))
    styles = ["-", "--", "-.", ":"]
    for prefix, ax in groups:
        names = sorted(k for k in params if k.startswith(prefix))
        for i, name in enumerate(names):
            ax.plot(*broken_at_gaps(t_s, params[name]), linestyle=styles[i % len(styles)], linewidth=1.1,
                    color="0.15" if i == 0 else "#1f77b4", label=name)
        for j, tr in enumerate(release_times_s):
            ax.axvline(tr, color="#d62728", linewidth=0.9, label="load release" if j == 0 else None)
        ax.set_ylabel(f"{prefix} parameters (1)")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="x-small", loc="best")
    axes[1].set_xlabel("Time since boot (s)")
    fig.suptitle(title or "Recursive least squares estimates", fontsize="medium")
    return fig


def supervisor_trajectories(panels: Sequence[Mapping], *, change_t_s: float, title: str = "") -> Figure:
    """The supervisor's ``k(t)`` and the RLS ``a1(t)`` across a load change (Figure 4.2).

    ``panels``: one mapping per run with ``label``, ``t_s``, ``k``, ``a1_hat``
    and ``a1_true`` (the plant's a1 before and after, a pair); drawn as
    columns, ``a1`` above ``k``.
    """
    n = max(len(panels), 1)
    fig = _new_figure(3.6 * n + 0.6, 4.4, margins_in=(0.75, 0.15, 0.45, 0.5), hspace=0.12, wspace=0.3)
    axes = np.atleast_2d(fig.subplots(2, n, sharex=True, squeeze=False))
    for j, p in enumerate(panels):
        t = np.asarray(p["t_s"], dtype=float)
        ax_a, ax_k = axes[0, j], axes[1, j]
        ax_a.plot(t, p["a1_hat"], color="0.15", linewidth=1.0, label="RLS a1")
        before, after = p["a1_true"]
        ax_a.plot([t[0], change_t_s, change_t_s, t[-1]], [before, before, after, after], color="#1f77b4",
                  linestyle="--", linewidth=1.0, label="plant a1")
        # the plant's a1 and the bulk of the estimate (a biased estimate is shown where it is)
        est = _finite(np.asarray(p["a1_hat"], dtype=float)[t > 0.25 * change_t_s])
        lo, hi = min(before, after), max(before, after)
        if est.size:
            lo, hi = min(lo, float(np.percentile(est, 2))), max(hi, float(np.percentile(est, 98)))
        pad = max(0.1 * (hi - lo), 0.02)
        ax_a.set_ylim(lo - pad, hi + pad)
        ax_k.plot(t, p["k"], color=controller_colour("admc"), linewidth=1.1, label="k (eq. 4.1)")
        for ax in (ax_a, ax_k):
            ax.axvline(change_t_s, color="#d62728", linewidth=0.9)
            ax.grid(alpha=0.3)
        ax_a.set_title(str(p.get("label", "")), fontsize="small")
        ax_k.set_xlabel("Time (s)")
        if j == 0:
            ax_a.set_ylabel("a1 (1)")
            ax_k.set_ylabel("k (1)")
            ax_a.legend(fontsize="x-small", loc="best")
    fig.suptitle(title or "Supervisor scale k and RLS a1 across the load change", fontsize="medium")
    return fig


# --------------------------------------------------------------------------- replay
def replay_responses(traces: Sequence[Mapping], *, release_t_s: float | None = None,
                     title: str = "", columns: int = 3) -> Figure:
    """Each controller's response and command on the identified plant (Figure 4.17), as small multiples.

    ``traces``: one dict per controller with ``controller``, ``t_s``,
    ``reference_m``, ``output_m``, ``command_m`` (``None`` when not recorded)
    and optionally ``stable`` / ``diverged_at_s``.  One pair of panels per
    controller (altitude above, command below; ``columns`` pairs a row, axes
    shared), so no curve hides another; the autopilot (:func:`controller_dash`:
    dashed) is drawn in every panel as the baseline.  A replay that diverged is
    labelled so, and the axes are scaled to the stable ones (else one runaway
    loop would flatten every other curve).
    """
    order = controller_order({tr["controller"] for tr in traces})
    traces = sorted(traces, key=lambda d: order.index(d["controller"]))
    n = max(len(traces), 1)
    cols = min(n, columns)
    rows = -(-n // cols)
    fig = _new_figure(2.5 * cols + 0.9, 3.3 * rows + 0.5, margins_in=(0.8, 0.15, 0.45, 0.5),
                      hspace=0.4, wspace=0.35)
    # one cell per controller, its altitude over its command (close together); the cells further apart,
    # so a command panel's time axis never runs into the next row's title
    outer = fig.add_gridspec(rows, cols)
    cells = [outer[i // cols, i % cols].subgridspec(2, 1, hspace=0.1, height_ratios=(1.3, 1.0)) for i in range(n)]
    out_axes: list = []  # all the altitude panels first (fig.axes[:n]), then the commands; axes shared
    for c in cells:
        first = out_axes[0] if out_axes else None
        out_axes.append(fig.add_subplot(c[0], sharex=first, sharey=first))
    cmd_axes: list = []
    for c in cells:
        cmd_axes.append(fig.add_subplot(c[1], sharex=out_axes[0], sharey=cmd_axes[0] if cmd_axes else None))
    for ax in out_axes:
        ax.xaxis.set_tick_params(labelbottom=False)
    baseline = [tr for tr in traces if controller_dash(tr["controller"]) == "--"]
    limits: dict[int, list] = {0: [], 1: []}
    for i, tr in enumerate(traces):
        _replay_panel(out_axes[i], cmd_axes[i], tr, [b for b in baseline if b is not tr], release_t_s, limits,
                      legend=i == min(len(baseline), n - 1))  # one legend: the first panel with the baseline
    if any(tr.get("stable") is False for tr in traces):
        for k, ax in ((0, out_axes[0]), (1, cmd_axes[0])):
            vals = np.concatenate(limits[k]) if limits[k] else np.array([])
            vals = vals[np.isfinite(vals)]
            if vals.size:
                lo, hi = float(vals.min()), float(vals.max())
                pad = 0.1 * (hi - lo) or 0.1
                ax.set_ylim(lo - pad, hi + pad)
    for ax in cmd_axes:
        ax.set_xlabel("Time (s)")
    fig.suptitle(title or "Replay on the identified plant", fontsize="medium")
    return fig


def _replay_panel(ax_out, ax_cmd, tr: Mapping, baseline: Sequence[Mapping], release_t_s, limits, *,
                  legend: bool) -> None:
    """One controller's pair of panels: its altitude over the reference and the baseline, its command."""
    name = tr["controller"]
    col, dash = controller_colour(name), controller_dash(name)
    diverged = tr.get("stable") is False
    label = name
    if diverged:
        at = tr.get("diverged_at_s")
        label += " (diverged" + (f" at {at:.1f} s)" if at is not None else ")")
    if tr.get("reference_m") is not None:
        ax_out.plot(tr["t_s"], tr["reference_m"], color="0.55", linewidth=0.9, label="reference")
        limits[0].append(np.asarray(tr["reference_m"], dtype=float))
    for b in baseline:
        ax_out.plot(b["t_s"], b["output_m"], color=controller_colour(b["controller"]), linewidth=1.0,
                    linestyle=controller_dash(b["controller"]), label=b["controller"])
    ax_out.plot(tr["t_s"], tr["output_m"], color=col, linewidth=1.4, label=label,
                linestyle=":" if diverged else dash)
    if tr.get("command_m") is not None:
        ax_cmd.plot(tr["t_s"], tr["command_m"], color=col, linewidth=1.1, linestyle=":" if diverged else dash)
    if not diverged:
        limits[0].append(np.asarray(tr["output_m"], dtype=float))
        if tr.get("command_m") is not None:
            limits[1].append(np.asarray(tr["command_m"], dtype=float))
    for ax in (ax_out, ax_cmd):
        if release_t_s is not None:
            ax.axvline(release_t_s, color="0.4", linewidth=0.8, linestyle=":",
                       label="load change" if ax is ax_out else None)
        ax.grid(alpha=0.3)
    ax_out.set_title(label, fontsize="small", color="black")
    if legend:
        ax_out.legend(fontsize="x-small", loc="best")
    ax_out.set_ylabel("Altitude (m)")
    ax_cmd.set_ylabel("Command (m)")
