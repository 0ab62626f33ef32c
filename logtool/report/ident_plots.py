"""The identification page's interactive figures (Bokeh), one function per figure, arrays in, a model out.

Each figure names its data sources (``name``) so that a test can read back what
is drawn: ``bode-model``, ``bode-etfe``, ``coherence``, ``poles``, ``zeros``,
``step``, ``step-band``, ``autocorrelation``, ``cross-correlation`` and the
bounds ``autocorrelation-bound`` / ``cross-correlation-bound``.  Colours are the
report's colour-blind-safe palette (:data:`logtool.report.interactive.OKABE_ITO`);
every legend hides its line on a click; hovering shows the values.  The static
PNG of the same figures is :func:`logtool.report.ident_figures.loop_panels`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from bokeh.layouts import column
from bokeh.models import BoxAnnotation, ColumnDataSource, HoverTool, Range1d, Span
from bokeh.plotting import figure

from ..sysid.loops import COHERENCE_MIN
from .interactive import OKABE_ITO

MODEL, DATA, BAND, ACCENT = OKABE_ITO[0], OKABE_ITO[1], OKABE_ITO[5], OKABE_ITO[3]
WIDTH, HEIGHT = 430, 240
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def _figure(title: str, x_label: str, y_label: str, *, height: int = HEIGHT, width: int = WIDTH, **kw):
    fig = figure(title=title, width=width, height=height, tools=TOOLS, toolbar_location="above", **kw)
    fig.xaxis.axis_label, fig.yaxis.axis_label = x_label, y_label
    fig.title.text_font_size = "11pt"
    return fig


def _legend(fig) -> None:
    if fig.legend:
        fig.legend.click_policy = "hide"
        fig.legend.label_text_font_size = "9pt"
        fig.legend.background_fill_alpha = 0.7


def _finite(x) -> np.ndarray:
    return np.where(np.isfinite(x), x, np.nan)


def bode(model: dict, etfe: dict | None, band_hz: Sequence[float] | None, *, title: str = ""):
    """Gain, phase and coherence against frequency (log axis, linked): the model over the ETFE.

    ``model``: ``f_hz``, ``gain_db``, ``phase_deg``; ``etfe`` (or None): the same and ``coherence``;
    ``band_hz``: the coherent band, shaded on every panel.
    """
    src = ColumnDataSource({"f_hz": model["f_hz"], "gain_db": _finite(model["gain_db"]),
                            "phase_deg": _finite(model["phase_deg"])}, name="bode-model")
    fmin = float(model["f_hz"][0])
    fmax = float(model["f_hz"][-1])
    x_range = Range1d(fmin, fmax)
    gain = _figure(title or "Bode plot: model over the empirical transfer function", "Frequency (Hz)",
                   "Gain (dB)", x_axis_type="log", x_range=x_range)
    phase = _figure("", "Frequency (Hz)", "Phase (deg)", x_axis_type="log", x_range=x_range, height=200)
    panels = [gain, phase]
    lm = gain.line("f_hz", "gain_db", source=src, color=MODEL, line_width=2, legend_label="model")
    pm = phase.line("f_hz", "phase_deg", source=src, color=MODEL, line_width=2, legend_label="model")
    hover = [(gain, lm, "gain_db", "dB"), (phase, pm, "phase_deg", "deg")]
    if etfe is not None:
        esrc = ColumnDataSource({"f_hz": etfe["f_hz"], "gain_db": _finite(etfe["gain_db"]),
                                 "phase_deg": _finite(etfe["phase_deg"]), "coherence": etfe["coherence"]},
                                name="bode-etfe")
        ge = gain.scatter("f_hz", "gain_db", source=esrc, color=DATA, size=5, legend_label="empirical (ETFE)")
        pe = phase.scatter("f_hz", "phase_deg", source=esrc, color=DATA, size=5, legend_label="empirical (ETFE)")
        coh = _figure("", "Frequency (Hz)", "Coherence (1)", x_axis_type="log", x_range=x_range, height=170,
                      y_range=Range1d(0, 1.05))
        ce = coh.line("f_hz", "coherence", source=esrc, color=DATA, line_width=2, legend_label="coherence")
        coh.add_layout(Span(location=COHERENCE_MIN, dimension="width", line_color="black", line_dash="dashed",
                            name="coherence-threshold"))
        panels.append(coh)
        hover += [(gain, ge, "gain_db", "dB"), (phase, pe, "phase_deg", "deg"), (coh, ce, "coherence", "")]
    for fig, rend, key, unit in hover:
        label = {"gain_db": "gain", "phase_deg": "phase"}.get(key, key)
        fig.add_tools(HoverTool(renderers=[rend], tooltips=[("f", "@f_hz{0.000} Hz"), (label, f"@{key}{{0.00}} {unit}")]))
    if band_hz is not None:
        for fig in panels:
            fig.add_layout(BoxAnnotation(left=float(band_hz[0]), right=float(band_hz[1]), fill_color=BAND,
                                         fill_alpha=0.18, name="coherent-band"))
    for fig in panels:
        _legend(fig)
    return column(*panels, name="bode")


def pole_zero(poles, zeros, *, title: str = "Poles and zeros (z plane)"):
    """Poles (x) and zeros (o) with the unit circle; equal axes."""
    fig = _figure(title, "Real (1)", "Imaginary (1)", height=330, width=330, match_aspect=True)
    th = np.linspace(0, 2 * np.pi, 241)
    fig.line(np.cos(th), np.sin(th), color="black", line_width=1, legend_label="unit circle")
    rends = []
    for name, pts, marker, colour in (("poles", poles, "x", ACCENT), ("zeros", zeros, "circle", MODEL)):
        pts = np.asarray(pts, complex)
        src = ColumnDataSource({"re": pts.real, "im": pts.imag, "modulus": np.abs(pts)}, name=name)
        rends.append(fig.scatter("re", "im", source=src, marker=marker, size=11, line_width=2, color=colour,
                                 fill_alpha=0.0 if marker == "circle" else 1.0, legend_label=name))
    fig.add_tools(HoverTool(renderers=rends, tooltips=[("re", "@re{0.0000}"), ("im", "@im{0.0000}"),
                                                      ("|z|", "@modulus{0.0000}")]))
    lim = max(1.1, float(np.max(np.abs(np.concatenate((np.asarray(poles, complex), np.asarray(zeros, complex),
                                                         [0]))))) * 1.1)
    fig.x_range, fig.y_range = Range1d(-lim, lim), Range1d(-lim, lim)
    _legend(fig)
    fig.legend.location = "bottom_left"
    return fig


def step(t_s, y, low=None, high=None, *, unit: str = "", title: str = "Unit-step response"):
    """The model's unit-step response with its 95 % band (when given)."""
    fig = _figure(title, "Time after the step (s)", f"Output per unit input ({unit})" if unit else "Output (1)")
    banded = low is not None and high is not None
    src = ColumnDataSource({"t_s": t_s, "y": y, **({"low": low, "high": high} if banded else {})}, name="step")
    tips = [("t", "@t_s{0.000} s"), ("y", "@y{0.0000}")]
    if banded:
        bsrc = ColumnDataSource({"t_s": t_s, "low": low, "high": high}, name="step-band")
        fig.varea("t_s", "low", "high", source=bsrc, fill_color=BAND, fill_alpha=0.35, legend_label="95 % band")
        tips.append(("95 %", "[@low{0.0000}, @high{0.0000}]"))
    fig.step("t_s", "y", source=src, mode="after", color=MODEL, line_width=2, legend_label="model")
    # Bokeh's step glyph has no hit test: an invisible line over the samples carries the hover
    hit = fig.line("t_s", "y", source=src, line_alpha=0.0, name="step-hover")
    fig.add_tools(HoverTool(renderers=[hit], tooltips=tips, mode="vline"))
    _legend(fig)
    fig.legend.location = "bottom_right"
    return fig


def correlations(res: dict, *, auto_title: str, cross_title: str):
    """Residual autocorrelation and input-residual cross-correlation as stems, their bounds dashed and shaded."""
    figs = []
    for key, title in (("auto", auto_title), ("cross", cross_title)):
        name = "autocorrelation" if key == "auto" else "cross-correlation"
        lags, vals, bound = np.asarray(res[f"{key}_lags"], float), np.asarray(res[key], float), res[f"{key}_bound"]
        fig = _figure(title, "Lag (samples)", "Correlation (1)", height=200)
        src = ColumnDataSource({"lag": lags, "r": vals, "zero": np.zeros(lags.size)}, name=name)
        bsrc = ColumnDataSource({"lag": [lags[0] - 0.5, lags[-1] + 0.5], "low": [-bound] * 2, "high": [bound] * 2},
                                name=f"{name}-bound")
        fig.varea("lag", "low", "high", source=bsrc, fill_color=BAND, fill_alpha=0.3,
                  legend_label=f"99 % bound \u00b1{bound:.3f}")
        fig.segment("lag", "zero", "lag", "r", source=src, color=MODEL, line_width=2)
        r = fig.scatter("lag", "r", source=src, color=MODEL, size=5, legend_label="correlation")
        fig.add_tools(HoverTool(renderers=[r], tooltips=[("lag", "@lag"), ("r", "@r{0.000}")]))
        _legend(fig)
        figs.append(fig)
    return column(*figs, name="residuals")


__all__ = ["bode", "pole_zero", "step", "correlations", "OKABE_ITO"]
