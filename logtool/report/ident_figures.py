"""The static PNG of a loop's identification figures (matplotlib, :mod:`logtool.report.figures`' style).

One figure per loop holds the panels the interactive page draws one by one
(:mod:`logtool.report.ident_plots`): gain, phase and coherence over frequency with
the coherent band shaded, the pole-zero map with the unit circle, the unit-step
response with its 95 % band, the residual autocorrelation and the
input-residual cross-correlation with their bounds.  One image per loop keeps
the report folder small; it is the page's ``<noscript>`` fallback and the print copy.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..sysid.loops import COHERENCE_MIN
from .figures import _new_figure
from .ident_plots import ACCENT, BAND, DATA, MODEL


def _shade(ax, band_hz) -> None:
    if band_hz is not None:
        ax.axvspan(band_hz[0], band_hz[1], color=BAND, alpha=0.2, linewidth=0, label="coherent band")


def _bode_panels(axes, model: dict, etfe: dict | None, band_hz) -> None:
    ax_g, ax_p, ax_c = axes
    ax_g.semilogx(model["f_hz"], model["gain_db"], color=MODEL, linewidth=1.6, label="model")
    ax_p.semilogx(model["f_hz"], model["phase_deg"], color=MODEL, linewidth=1.6, label="model")
    if etfe is not None:
        ax_g.semilogx(etfe["f_hz"], etfe["gain_db"], "o", color=DATA, markersize=3, label="empirical (ETFE)")
        ax_p.semilogx(etfe["f_hz"], etfe["phase_deg"], "o", color=DATA, markersize=3, label="empirical (ETFE)")
        ax_c.semilogx(etfe["f_hz"], etfe["coherence"], color=DATA, linewidth=1.4, label="coherence")
        ax_c.axhline(COHERENCE_MIN, color="black", linestyle="--", linewidth=0.8)
    ax_c.set_ylim(0, 1.05)
    for ax, label in ((ax_g, "Gain (dB)"), (ax_p, "Phase (deg)"), (ax_c, "Coherence (1)")):
        _shade(ax, band_hz)
        ax.set_ylabel(label)
        ax.set_xlim(model["f_hz"][0], model["f_hz"][-1])
        ax.grid(alpha=0.3, which="both")
    ax_c.set_xlabel("Frequency (Hz)")
    ax_g.legend(fontsize="x-small", loc="best")
    ax_g.set_title("Bode plot over the ETFE", fontsize="small")


def _pole_zero_panel(ax, pz: dict) -> None:
    th = np.linspace(0, 2 * np.pi, 241)
    ax.plot(np.cos(th), np.sin(th), color="black", linewidth=0.8, label="unit circle")
    p, z = np.asarray(pz["poles"], complex), np.asarray(pz["zeros"], complex)
    ax.plot(p.real, p.imag, "x", color=ACCENT, markersize=9, markeredgewidth=2, label="poles")
    if z.size:
        ax.plot(z.real, z.imag, "o", color=MODEL, markerfacecolor="none", markersize=9, markeredgewidth=2,
                label="zeros")
    lim = max(1.1, 1.1 * float(np.max(np.abs(np.concatenate((p, z, [0]))))))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Real (1)")
    ax.set_ylabel("Imaginary (1)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="lower left")
    ax.set_title("Poles and zeros (z plane)", fontsize="small")


def _step_panel(ax, st: dict, unit: str) -> None:
    if st.get("low") is not None:
        ax.fill_between(st["t_s"], st["low"], st["high"], step="post", color=BAND, alpha=0.4, linewidth=0,
                        label="95 % band")
    ax.step(st["t_s"], st["y"], where="post", color=MODEL, linewidth=1.6, label="model")
    ax.set_xlabel("Time after the step (s)")
    ax.set_ylabel(f"Output per unit input ({unit})" if unit else "Output (1)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="lower right")
    ax.set_title("Unit-step response", fontsize="small")


def _correlation_panel(ax, lags, vals, bound, title: str) -> None:
    lags = np.asarray(lags, float)
    ax.fill_between([lags[0] - 0.5, lags[-1] + 0.5], -bound, bound, color=BAND, alpha=0.35, linewidth=0,
                    label=f"99 % bound \u00b1{bound:.3f}")
    ax.vlines(lags, 0.0, vals, color=MODEL, linewidth=1.2)
    ax.plot(lags, vals, "o", color=MODEL, markersize=3, label="correlation")
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.set_xlabel("Lag (samples)")
    ax.set_ylabel("Correlation (1)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper right")
    ax.set_title(title, fontsize="small")


def loop_panels(model: dict, etfe: dict | None, band_hz, pz: dict, st: dict, res: dict | None, *,
                unit: str = "", title: str = "") -> Figure:
    """A loop's identification figures in one image: Bode (3 panels), pole-zero, step, residual tests.

    Arguments as :mod:`logtool.report.ident_plots`' (``res`` None: no residual panels).
    """
    fig = _new_figure(12.0, 7.4, margins_in=(0.8, 0.2, 0.5 if title else 0.3, 0.55), hspace=0.55, wspace=0.32)
    grid = fig.add_gridspec(3, 3)
    bode_axes = [fig.add_subplot(grid[0, 0])]
    bode_axes += [fig.add_subplot(grid[i, 0], sharex=bode_axes[0]) for i in (1, 2)]
    _bode_panels(bode_axes, model, etfe, band_hz)
    _pole_zero_panel(fig.add_subplot(grid[0:2, 1]), pz)
    _step_panel(fig.add_subplot(grid[0, 2]), st, unit)
    if res is not None:
        _correlation_panel(fig.add_subplot(grid[1, 2]), res["auto_lags"], res["auto"], res["auto_bound"],
                           "Residual autocorrelation")
        _correlation_panel(fig.add_subplot(grid[2, 2]), res["cross_lags"], res["cross"], res["cross_bound"],
                           "Input-residual cross-correlation")
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


__all__ = ["loop_panels"]
