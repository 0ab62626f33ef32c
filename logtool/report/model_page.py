"""A model file shown: the identification page (``models/<stem>.html``) and the index's model sections.

:func:`render_model_page` is one whole page per model file: a summary of its
loops (verdict, DC gain, t63, delay with their 95 % intervals, fits against the
baselines), then per loop (:data:`logtool.formats.model.LOOP_NAMES`) the verdict
and its reasons beside the loop's figures (Bode plot over the empirical transfer
function with the coherence and the coherent band, pole-zero map, unit-step
response with its 95 % band, residual autocorrelation and input cross-correlation
with their bounds) and the stretch it used, then the preferred model's tables and
figures (the seed's).  The figures are interactive (Bokeh, one
:func:`logtool.report.interactive.embed` per page); each loop's static PNG
(:func:`logtool.report.ident_figures.loop_panels`) is in the report's
``figures/`` folder, shown inside ``<noscript>``.  The numbers drawn are
recomputed from the model file alone by :mod:`logtool.sysid.loop_views`.

The index's identification section (:func:`model_section`, :func:`models_table`)
is the same as before this page existed.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

from ..formats.model import VERDICTS, ModelFile
from ..sysid import loop_views as LV
from . import data as D
from . import figures as F
from . import html as H
from . import ident_figures as IF
from . import ident_plots as IP
from . import interactive as I

#: where the page's PNGs are, from ``models/``
FIGURES_HREF = "../figures/"
#: the unit of a loop's step response (output per unit input)
STEP_UNITS = {"position": "m per m", "velocity": "m/s per m/s", "thrust": "m/s\u00b2 per unit throttle"}
VERDICT_CLASS = {"accepted": "pass", "caution": "warn", "tracks": "warn", "rejected": "fail", "refused": "fail"}
PAGE_CSS = """<style>
.loop { display: flex; flex-wrap: wrap; gap: 12px; align-items: flex-start; }
.verdict-box { flex: 0 1 380px; background: white; border: 1px solid #dde; padding: 6px 10px; }
.verdict-box table { font-size: 0.82em; }
.verdict-box td.wrap { min-width: 10em; }
.loop .plots { display: flex; flex-wrap: wrap; gap: 8px; flex: 1 1 700px; }
p.verdict { font-size: 1.1em; margin: 4px 0; }
</style>"""


def _int(v):
    f = D.num(v)
    return "n/a" if f is None else str(int(round(f)))


def _verdict(passed, yes: str, no: str) -> str:
    return "" if passed is None else (yes if passed else no)


def _ci(value, ci, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    return H.fmt(value, digits) + ("" if ci is None else f" [{H.fmt(ci[0], digits)}, {H.fmt(ci[1], digits)}]")


# ---------------------------------------------------------------------- static images
def png_file(figs, fig, stem: str, *, alt: str, caption: str, prefix: str = FIGURES_HREF) -> str:
    """Render ``fig`` into ``figs.files`` (the report's ``figures/`` folder) and return a ``<figure>``
    that links it by ``prefix`` (no base64 copy in the page)."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).strip("_") or "figure"
    pending = getattr(figs, "_pending", {})
    name, i = f"{stem}.png", 2
    while name in figs.files or name in pending:
        name, i = f"{stem}_{i}.png", i + 1
    png = F.to_png(fig, dpi=figs.dpi)
    figs.files[name] = png
    w, h = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    return (f'<figure><img src="{H.esc(prefix + name)}" alt="{H.esc(alt)}" width="{w}" height="{h}">'
            f'<figcaption style="max-width:{w}px">{H.esc(caption)} '
            f'<a href="{H.esc(prefix + name)}">{H.esc(name)}</a></figcaption></figure>')


# ---------------------------------------------------------------------- one loop
def _loop_numbers(lp) -> str:
    """The loop's numbers: model, intervals, fits against the baselines, band, residual tests."""
    ts = lp.ts_s
    rows = [("Input \u2192 output", f"{lp.input} \u2192 {lp.output}"),
            ("Sample time (s)", H.fmt(ts, 4)),
            ("ARX orders na, nb, nk", f"{_int(lp.na)}, {_int(lp.nb)}, {_int(lp.nk)}"),
            ("DC gain [95 %]", _ci(lp.dc_gain, lp.dc_gain_ci95)),
            ("t63 (s) [95 %]", _ci(lp.t63_s, lp.t63_ci95_s)),
            ("Delay (s) [95 %]", _ci(lp.delay_s, lp.delay_ci95_s)),
            ("Fit, validation (%)", H.fmt(lp.fit_validation_pct, 1)),
            ("Static baseline fit (%)", H.fmt(lp.fit_static_baseline_pct, 1)),
            ("Pure-delay baseline fit (%)", H.fmt(lp.fit_delay_baseline_pct, 1)),
            ("Baseline error removed, static / delay", f"{H.fmt(_pct(lp.margin_static), 0)} % / "
                                                       f"{H.fmt(_pct(lp.margin_delay), 0)} %"),
            ("Coherent band (Hz)", "none" if lp.coherent_band_hz is None
             else f"{H.fmt(lp.coherent_band_hz[0], 3)}-{H.fmt(lp.coherent_band_hz[1], 3)}"),
            ("In the band: gain / phase error", f"{H.fmt(lp.band_gain_error_db, 2)} dB / "
                                               f"{H.fmt(lp.band_phase_error_deg, 1)} deg"),
            ("Residual |r| max / bound (whiteness)", f"{H.fmt(lp.whiteness_max_abs)} / {H.fmt(lp.whiteness_bound)}"),
            ("Ljung-Box p", H.fmt(lp.ljung_box_p, 4)),
            ("Input-residual |r| max", H.fmt(lp.cross_correlation_max_abs)),
            ("Tracking error RMS / lag bound (s)", f"{H.fmt(lp.tracking_error_rms)} / {H.fmt(lp.lag_bound_s)}"),
            ("Command std", H.fmt(lp.command_std, 4))]
    return H.table(["Quantity", "Value"], rows, text_columns=(0, 1), wrap_columns=(1,))


def _pct(margin):
    return None if margin is None else 100.0 * margin


def _stretch(lp) -> str:
    """The stretch the loop used, in words."""
    if lp.airborne_s is None:
        return "No stretch identified."
    n = len(lp.validation_u or ())
    if lp.validation_on is None:  # refused before a model was fitted (too still a command, a channel missing)
        return f"Airborne stretch of {H.fmt(lp.airborne_s, 1)} s; no model fitted on it (the reasons below)."
    est = ("the whole airborne stretch" if lp.validation_on == "the other flight"
           else "its first two thirds")
    return (f"Airborne stretch of {H.fmt(lp.airborne_s, 1)} s; estimation on {est}, validation on "
            f"{lp.validation_on} ({n} samples, {H.fmt(n * (lp.ts_s or 0.0), 1)} s).")


def _verdict_box(lp) -> str:
    cls = VERDICT_CLASS.get(lp.verdict, "")
    parts = [f'<p class="verdict"><b>Verdict:</b> <span class="{cls}">{H.esc(lp.verdict)}</span></p>',
             "<ul class=\"verdict\">" + "".join(f"<li>{H.esc(r)}</li>" for r in lp.verdict_reasons) + "</ul>",
             f"<p><b>Stretch used:</b> {H.esc(_stretch(lp))}</p>"]
    if lp.a is not None:
        parts.append(_loop_numbers(lp))
    return '<div class="verdict-box">' + "\n".join(parts) + "</div>"


def loop_views(lp) -> dict | None:
    """What the loop's figures draw (:mod:`logtool.sysid.loop_views`), or None for a loop with no model."""
    m = LV.loop_model(lp)
    if m is None:
        return None
    n_val = len(lp.validation_u or ()) or None
    cov = LV.coefficient_covariance(m, lp)
    return {"model": m, "bode": LV.frequency_response(m, LV.frequency_grid(m.ts_s, n_val)),
            "etfe": LV.empirical_response(m, lp), "pz": LV.pole_zero(m), "step": LV.step_band(m, cov),
            "residuals": LV.residual_correlations(m, lp), "band_hz": lp.coherent_band_hz}


def loop_figures(lp, v: dict) -> list:
    """The loop's Bokeh figures: Bode, pole-zero, step, residual correlations."""
    st, res = v["step"], v["residuals"]
    out = [IP.bode(v["bode"], v["etfe"], v["band_hz"],
                   title="Bode: the model over the empirical (ETFE)"),
           IP.pole_zero(v["pz"]["poles"], v["pz"]["zeros"]),
           IP.step(st["t_s"], st["y"], st["low"], st["high"], unit=STEP_UNITS.get(lp.loop, ""),
                   title="Unit-step response, 95 % band (delta method)")]
    if res is not None:
        w, ind = res["whiteness"], res["independence"]
        out.append(IP.correlations(
            res, auto_title=f"Residual autocorrelation: {'white' if w.passed else 'not white'}",
            cross_title=f"Input-residual cross-correlation: {'independent' if ind.passed else 'correlated'}"))
    return out


def _loop_caption(lp, v: dict) -> str:
    band = ("the file's coherent band (computed on the whole stretch) shaded" if v["band_hz"] is not None
            else "no coherent band")
    return (f"The {lp.loop} loop. Bode: the model's gain and phase over the empirical transfer function "
            f"(Welch, on the validation data stored in the model file) with its coherence; {band}. "
            "Poles (x) and zeros (o) with the unit circle (the delay's poles at the origin left out). "
            "Step: the 95 % band propagated from the coefficient covariance by the delta method. "
            "Residual tests on the validation data with their simultaneous 99 % bounds.")


def _loop_section(lp, k: int, stem: str, figs, models: list, static: bool) -> tuple[str, str, str]:
    """One loop's section; its Bokeh figures appended to ``models``, their div slots left as ``{{div:i}}``."""
    sec_id = f"loop-{lp.loop}"
    title = f"{lp.loop.capitalize()} loop"
    v = loop_views(lp)
    if v is None:
        return sec_id, title, H.section(sec_id, title, ['<div class="loop">' + _verdict_box(lp) + "</div>"])
    slots = []
    for model in loop_figures(lp, v):
        slots.append(f"{{{{div:{len(models)}}}}}")
        models.append(model)
    caption = _loop_caption(lp, v)
    body = ['<div class="loop">' + _verdict_box(lp) + '<div class="plots">' + "".join(slots) + "</div></div>",
            f"<p class=\"caption\">{H.esc(caption)}</p>"]
    if static:
        fig = IF.loop_panels(v["bode"], v["etfe"], v["band_hz"], v["pz"], v["step"], v["residuals"],
                             unit=STEP_UNITS.get(lp.loop, ""), title=f"{lp.loop} loop: {lp.input} -> {lp.output}")
        body.append("<noscript>" + png_file(figs, fig, f"{stem}_{lp.loop}", alt=f"{lp.loop} loop figures",
                                            caption=caption) + "</noscript>")
    return sec_id, title, H.section(sec_id, title, body)


# ---------------------------------------------------------------------- the page
def _summary(mf, model: ModelFile) -> str:
    loops = model.loops or ()
    body = []
    if loops:
        body.append(H.table(
            ["Loop", "Input \u2192 output", "Verdict", "DC gain [95 %]", "t63 (s) [95 %]", "Delay (s) [95 %]",
             "Fit, validation (%)", "Best baseline (%)", "Coherent band (Hz)"],
            [_summary_row(lp) for lp in loops],
            caption="The loops tried (logtool identify): verdict and numbers with their 95 % intervals",
            table_id="loops", text_columns=(0, 1, 2, 3, 4, 5, 8)))
        body.append(f"<p>Preferred loop: <b>{H.esc(model.preferred_loop or 'none (no loop accepted or caution)')}"
                    "</b>.</p>")
    else:
        body.append(H.note("This model file has no loops section (written before logtool identified the "
                           "vertical loops one by one): the preferred model's figures are below."))
    return H.section("summary", "Summary", body)


def _summary_row(lp) -> tuple:
    head = (H.Raw(f'<a href="#loop-{lp.loop}">{H.esc(lp.loop)}</a>'), f"{lp.input} \u2192 {lp.output}",
            H.Raw(f'<span class="{VERDICT_CLASS.get(lp.verdict, "")}">{H.esc(lp.verdict)}</span>'))
    if lp.a is None:  # refused: no model, so nothing is missing (its reasons are in its section)
        return head + ("no model", "", "", "", "", "")
    return head + (_ci(lp.dc_gain, lp.dc_gain_ci95), _ci(lp.t63_s, lp.t63_ci95_s), _ci(lp.delay_s, lp.delay_ci95_s),
                   lp.fit_validation_pct, _best_baseline(lp),
                   "none" if lp.coherent_band_hz is None else
                   f"{H.fmt(lp.coherent_band_hz[0], 3)}-{H.fmt(lp.coherent_band_hz[1], 3)}")


def _best_baseline(lp):
    vals = [x for x in (lp.fit_static_baseline_pct, lp.fit_delay_baseline_pct) if x is not None]
    return max(vals) if vals else None


def page_href(mf: D.InputFile, k: int) -> str:
    """Where the identification page of model file ``mf`` (the ``k``-th) sits, from the report folder:
    ``models/model<k>_<stem>.html`` (the stem of its PNGs too), unique within a report."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"model{k}_{mf.path.stem}").strip("_")
    return f"models/{stem}.html"


def render_model_page(mf: D.InputFile, k: int, figs, *, index_href: str = "../index.html",
                      static: bool = True, links=None) -> str:
    """The identification page of model file ``mf`` (the ``k``-th of the report), a whole HTML page.

    The page sits in the report's ``models/`` folder: BokehJS from ``../static/``
    (:func:`logtool.report.interactive.head`), its PNGs rendered into ``figs.files``
    (``figs``: the report's figures, with ``files`` and ``dpi``), which the report writes
    into ``figures/`` and the page links as ``../figures/<name>.png``: one per loop
    with a model (``model<k>_<stem>_<loop>.png``) and the preferred model's
    (``model<k>_<stem>_validation.png`` & co).  ``static=False`` draws no PNG
    (the interactive figures only).  ``links``: the nav bar's ``(href, label)`` pairs (default: the
    index at ``index_href``).
    """
    model = ModelFile.from_dict(mf.doc)
    stem = f"model{k}_{mf.path.stem}"
    models: list = []
    sections = [("summary", "Summary", _summary(mf, model))]
    for lp in model.loops or ():
        sections.append(_loop_section(lp, k, stem, figs, models, static))
    add = (lambda fig, s, *, alt, caption: png_file(figs, fig, s, alt=alt, caption=caption)) if static else None
    sections.append(("preferred-model", "Preferred model",
                     H.section("preferred-model", "Preferred model (the replay's)",
                               [model_section(mf, k, figs, add=add, heading=False)])))
    script, divs = I.embed(_in_one_document(models))
    footer = (f"<p>Model file <code>{H.esc(mf.path)}</code>, SHA-256 <code>{H.esc(mf.sha256)}</code>.</p>")
    page = H.page(title=f"Identification: {mf.path.name}", subtitle=_subtitle(model),
                  sections=sections, footer=footer, head=I.head("../") + PAGE_CSS + script,
                  links=links if links is not None else [(index_href, "Index")])
    return re.sub(r"\{\{div:(\d+)\}\}", lambda m: divs[int(m.group(1))], page)


def _in_one_document(models: list) -> list:
    """``models`` as the roots of one Bokeh document, added with its model index frozen: Bokeh's
    ``components`` then embeds that document as it is, where it would add the roots one by one,
    walking every model at each (twice as fast for a page of four loops)."""
    from bokeh.document import Document

    if models:
        doc = Document()
        with doc.models.freeze():
            for m in models:
                doc.add_root(m)
    return models


def _subtitle(model: ModelFile) -> str:
    loops = model.loops or ()
    if not loops:
        return f"Verdict of the model: {model.verdict or 'n/a'}"
    return "; ".join(f"{lp.loop}: {lp.verdict}" for lp in loops)


# ---------------------------------------------------------------------- the index's sections (moved from build.py)
def model_section(mf: D.InputFile, k: int, figs, *, add: Callable | None = None, heading: bool = True) -> str:
    """The preferred model's tables and figures; ``add`` (default ``figs.add``) turns a figure into HTML."""
    add = add or figs.add
    v = D.model_views(mf.doc)
    stem = f"model{k}_{mf.path.stem}"
    body = ([f"<h3>{H.esc(mf.path.name)}</h3>"] if heading else []) + model_tables(mf, k, v)
    body += model_figures(v, stem, add)
    dmc, fo = v["dmc"] or {}, v["foptd"] or {}
    if dmc or fo:
        body.append(H.table(
            ["K (m/m)", "tau (s)", "delay (s)", "Method", "p", "c", "k", "Sample time (s)"],
            [(D.num(fo.get("K")), D.num(fo.get("tau_s")), D.num(fo.get("delay_s")),
              str(fo.get("method", "n/a")), _int(dmc.get("p")), _int(dmc.get("c")), _int(dmc.get("k")),
              D.num(dmc.get("ts_s")))],
            caption="FOPTD model and the DMC horizons its tuning rules give (seed's Table 3.1)",
            table_id=f"dmc-{k}", text_columns=(3,)))
    # Tables first, then the figures side by side.
    return ("\n".join(b for b in body if not b.startswith("<figure"))
            + H.figrow([b for b in body if b.startswith("<figure")]))


def model_tables(mf: D.InputFile, k: int, v: dict) -> list[str]:
    """The model file's source, ARX model, fits, verdict, warnings and candidate segments."""
    body = []
    src = mf.doc.get("source") or {}
    logs = ", ".join(Path(str(l.get("path", ""))).name for l in src.get("logs") or [])
    body.append(H.table(["Logs", "Input", "Output", "Sample time (s)", "Segments"],
                        [(logs or "n/a", str(src.get("input", "n/a")), str(src.get("output", "n/a")),
                          D.num(v["ts_s"]), str(len(src.get("segments") or [])))],
                        text_columns=(0, 1, 2, 4)))
    arx = v["arx"] or {}
    if arx:  # one column per coefficient, of whatever order
        coef = v["coefficients"]
        body.append(H.table(["na", "nb", "nk", *(n for n, _ in coef), "Sample time (s)", "Offset (m)"],
                            [(str(arx.get("na")), str(arx.get("nb")), str(arx.get("nk")),
                              *(H.fmt(x, 4) for _, x in coef),
                              D.num(arx.get("ts_s")), D.num(arx.get("offset")))],
                            caption=f"ARX model used ({v['preferred']})", table_id=f"arx-{k}",
                            text_columns=()))
    if v["fits"]:
        body.append(H.table(["Fit", "Percent", "What it is"],
                            [(name, value, v["fit_labels"].get(name, "")) for name, value in v["fits"].items()],
                            caption="Fit percentages, 100 (1 - |y - y_hat| / |y - mean y|)",
                            table_id=f"fits-{k}", text_columns=(0, 2), wrap_columns=(2,)))
    if v["verdict"]:
        body.append(f"<p><b>Verdict:</b> {H.esc(v['verdict'])}</p>")
    if v["verdict_reasons"]:
        body.append("<ul class=\"verdict\">" + "".join(f"<li>{H.esc(r)}</li>" for r in v["verdict_reasons"])
                    + "</ul>")
    if v["baseline_verdict"]:
        body.append(f"<p>{H.esc(v['baseline_verdict'])}</p>")
    if v["warnings"]:
        body.append(H.note("Warnings during identification: " + "; ".join(v["warnings"])))
    if v["segments"]:
        body.append(H.table(
            ["Log", "Modes", "Stretch (s)", "After margins (s)", "Kind", "Status", "Reason"],
            [(str(c.get("log", "")), str(c.get("modes", "")),
              f"{H.fmt(c.get('stretch_start_s'), 1)}-{H.fmt(c.get('stretch_end_s'), 1)}",
              f"{H.fmt(c.get('t_start_s'), 1)}-{H.fmt(c.get('t_end_s'), 1)}", str(c.get("kind", "")),
              str(c.get("status", "")), str(c.get("reason", ""))) for c in v["segments"]],
            caption="Candidate segments and what became of each", table_id=f"segments-{k}",
            text_columns=(0, 1, 2, 3, 4, 5, 6), wrap_columns=(6,)))
    return body


def model_figures(v: dict, stem: str, add: Callable) -> list[str]:
    """Validation, residual tests, step response and RLS figures (with the table of a1 across releases);
    ``add(fig, stem, alt=..., caption=...)`` turns each figure into its HTML."""
    body = []
    if v["validation"]:
        d = v["validation"]
        body.append(add(F.validation_fit(d["t_s"], d["y_measured"], d["y_simulated"], fit_percent=d["fit_percent"]),
                        f"{stem}_validation", alt="validation",
                        caption=f"Measured and simulated (free-run, {d['model']} model) output "
                                "on the validation data (seed's Figure 2.23)."))
    else:
        body.append(H.note("The model file has no validation data."))
    if v["residuals"]:
        a, c = v["residuals"]["auto"], v["residuals"]["cross"]
        body.append(add(F.residual_correlations(
            a["lags"], a["values"], a["bound"], c["lags"], c["values"], c["bound"],
            auto_verdict=_verdict(a["pass"], "white", "not white"),
            cross_verdict=_verdict(c["pass"], "independent of the input", "correlated with the input")),
            f"{stem}_residuals", alt="residual correlations",
            caption="Residual tests with their 99 % confidence bounds (seed's Figure 2.24). "
                    + " ".join(str(x["verdict"]).rstrip(".") + "." for x in (a, c)
                               if isinstance(x["verdict"], str))))
    if v["step"]:
        d = v["step"]
        body.append(add(F.foptd_step(d["t_s"], d["y"], K=d["K"], tau_s=d["tau_s"], delay_s=d["delay_s"],
                                     t1_s=d["t1_s"], t2_s=d["t2_s"]),
                        f"{stem}_step", alt="step response",
                        caption="Step response, FOPTD fit and the two-point marks (seed's "
                                "Figure 3.13, eq. 3.108-3.109)."))
    if v["rls"]:
        d = v["rls"]
        body.append(add(F.rls_trajectories(d["t_s"], d["params"], release_times_s=d["release_times_s"]),
                        f"{stem}_rls", alt="rls trajectories",
                        caption=f"RLS estimates (lambda={H.fmt(d['lam'])}, rho={H.fmt(d['rho'], 0)}) "
                                "with the releases marked (seed's Figure 4.2)."))
        if d["releases"]:
            body.append(H.table(["Release (s)", "a1 before", "a1 after", "delta a1"],
                                [(D.num(r.get("t_s")), D.num(r.get("a1_before")), D.num(r.get("a1_after")),
                                  D.num(r.get("delta_a1"))) for r in d["releases"]],
                                caption="a1 across each release", text_columns=()))
    return body


def models_table(models, *, hrefs: dict | None = None) -> str:
    """Every model file, one row: its logs, verdict, fits, FOPTD and horizons; ``hrefs`` (file name ->
    its identification page) links each name."""
    rows = []
    for m in models:
        v = D.model_views(m.doc)
        src = m.doc.get("source") or {}
        fo, dmc, arx = v["foptd"] or {}, v["dmc"] or {}, v["arx"] or {}
        logs = ", ".join(Path(str(l.get("path", ""))).name for l in src.get("logs") or [])
        verdict = v["verdict"] if v["verdict"] in VERDICTS else "n/a"
        href = (hrefs or {}).get(m.path.name)
        name = H.Raw(f'<a href="{H.esc(href)}">{H.esc(m.path.name)}</a>') if href else m.path.name
        rows.append((name, logs or "n/a", verdict, D.num(arx.get("ts_s")),
                     v["fits"].get("estimation"), v["fits"].get("validation"),
                     v["fits"].get("validation_static_baseline"),
                     D.num(fo.get("K")), D.num(fo.get("tau_s")), D.num(fo.get("delay_s")),
                     _int(dmc.get("p")), _int(dmc.get("c"))))
    return H.table(["Model file", "Logs", "Verdict", "Sample time (s)", "Fit, estimation (%)",
                    "Fit, validation (%)", "Static baseline, validation (%)", "K (m/m)", "tau (s)", "delay (s)",
                    "p", "c"], rows,
                   caption=f"Identified models ({len(models)})", table_id="models", text_columns=(0, 1, 2))


__all__ = ["render_model_page", "page_href", "loop_figures", "model_section", "model_tables", "model_figures", "models_table", "loop_views",
           "png_file", "FIGURES_HREF"]
