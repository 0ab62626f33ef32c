"""Put the report together: read the inputs, draw, compose the page, write the folder.

What a report holds and why (choices for a small, readable page):

* Every flight gets its rows (flights, releases, Table 4.3, its indices) and
  counts in the box plots, and its release window is a panel of one grid
  figure (rows controller x load, the seed's repeated experiments).  The
  seed's four-panel figure and the annotated release zoom (Figure 4.41) are
  drawn for the first flight of each controller x load (``all_flights=True``
  draws them for every flight).  That keeps the 24-flight sample report
  near 1 MB (figures at 80 dpi, 256-colour PNG) and its drawing to a few
  seconds; ``--all-flights`` adds about 1.5 MB.
* Every model file is a row of the models table; the identification figures
  are drawn for the first ``max_models`` (3) model files.
* One replay figure (Figure 4.17) per scenario and load, the first model's
  (at most ``max_replays``); every replay is in the replay tables (Table 4.3
  layout over the models; one by one when there are at most 40).
* The page has no date in it and the PNGs no software stamp, so the same
  inputs and command line give the same bytes.

Output folder: ``index.html``, ``figures/*.png`` (the same images as the page),
``results.csv`` (every record of every results file, with ``results_file``),
``table_4_3.csv``, ``flights.csv``, ``compute_cost.csv``.  It is written with
:func:`logtool._jsonio.atomic_dir`: a failed run leaves the previous report
untouched.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import pandas as pd

from .. import __version__
from .._jsonio import atomic_dir, check_output_dir
from .._parallel import check_jobs
from ..errors import LogtoolError, OutputError
from . import data as D
from . import figures as F
from . import html as H
from .model_page import model_tables, render_model_page, models_table as _models_table
from .replay_section import BOX_METRICS, METRIC_HEADERS as _METRIC_HEADERS
from .replay_section import replay_section as _replay_section
from .reproduce_section import reproduce_section as _reproduce_section
from . import pages as P
from . import flightview as V
from . import interactive as I
from .interactive import write_static



def _render_png(job: tuple) -> bytes:
    """One figure (pickled for other processes, else as built) to its PNG; a module-level
    function for :func:`logtool._parallel.run_jobs`."""
    import pickle

    fig, dpi = job
    return F.to_png(pickle.loads(fig) if isinstance(fig, bytes) else fig, dpi=dpi)


@dataclass
class _Figures:
    """The figures of the page: file name -> PNG bytes, names kept unique.

    :meth:`add` keeps each figure (pickled when ``jobs`` > 1, for the
    workers) and returns a placeholder; :meth:`draw` renders them all, in
    ``jobs`` processes, and puts them in the page.  The bytes do not depend
    on ``jobs`` (tested): a figure renders the same unpickled.
    """

    dpi: int
    jobs: int = 1
    files: dict[str, bytes] = field(default_factory=dict)
    _pending: dict = field(default_factory=dict)
    _slots: dict = field(default_factory=dict)

    def add(self, fig, stem: str, *, alt: str, caption: str, dpi: int | None = None,
            width_px: int | None = None) -> str:
        import pickle

        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).strip("_") or "figure"
        name, i = f"{stem}.png", 2
        while name in self.files or name in self._pending:
            name, i = f"{stem}_{i}.png", i + 1
        self._pending[name] = (pickle.dumps(fig) if self.jobs > 1 else fig, dpi or self.dpi)
        return self.reuse(name, alt=alt, caption=caption, width_px=width_px)

    def reuse(self, name: str, *, alt: str, caption: str, width_px: int | None = None) -> str:
        """A placeholder for the figure ``name`` (added before), replaced by :meth:`draw`."""
        key = f"{len(self._slots):06d}"
        self._slots[key] = (name, alt, caption, width_px)
        return f'<figure data-pending="{key}"></figure>'

    def draw(self, page: str, prefix: str = "") -> str:
        """Render the pending figures (``jobs`` processes) into :attr:`files` and the placeholders of ``page``;
        ``prefix`` reaches the report folder from the page."""
        return self.draw_pages({"page": page}, {"page": prefix})["page"]

    def draw_pages(self, pages: dict[str, str], prefixes: dict[str, str] | None = None) -> dict[str, str]:
        """:meth:`draw` over several pages at once (one pool of processes); a page's prefix is ``"../"`` per
        folder in its name unless ``prefixes`` gives it."""
        from .._parallel import run_jobs

        names = list(self._pending)
        pngs = run_jobs(_render_png, [self._pending[n] for n in names], jobs=self.jobs)
        self.files.update(zip(names, pngs))
        self._pending.clear()
        out = {}
        for page_name, page in pages.items():
            prefix = (prefixes or {}).get(page_name, "../" * page_name.count("/"))

            def figure_html(m: re.Match, prefix=prefix) -> str:
                name, alt, caption, width_px = self._slots[m.group(1)]
                return H.figure(self.files[name], alt=alt, caption=caption, filename=name, width_px=width_px,
                                prefix=prefix)

            out[page_name] = re.sub(r'<figure data-pending="(\d+)"></figure>', figure_html, page)
        return out


def _legend_html(controllers) -> str:
    # each controller's colour and, from its registry row, what it is
    return "<p>Colours: " + "; ".join(H.swatch(F.controller_colour(c), F.controller_legend(c))
                                      for c in F.controller_order(controllers)) + "</p>"


def _overview(inputs: D.ReportInputs, flights: list[D.Flight], frecs: list[dict],
              box_html: dict[str, str], stems: Sequence[str] = (), summary: Sequence[str] = ()) -> str:
    body = list(summary)
    if frecs:
        body.append(_legend_html({r.get("controller") for r in frecs}))
        t43 = D.table_4_3(frecs)
        body.append(H.figrow([H.table(
            ["Controller", "Load (kg)", "Flights"] + [_METRIC_HEADERS[m] for m in D.METRICS],
            [(H.swatch(F.controller_colour(r["controller"]), r["controller"]), r["load_kg"], r["n"])
             + tuple(H.mean_sd(r[f"{m}_mean"], r[f"{m}_sd"], r[f"{m}_missing"]) for m in D.METRICS)
             for r in t43],
            caption="Final evaluation of the flights (layout of the seed's Table 4.3): mean \u00b1 "
                    "sample standard deviation over the flights of each controller and load",
            table_id="table-4-3"), box_html.get("steady_state_error_m", "")]))
    else:
        body.append(H.note("The results files hold no flight records (only replays): "
                           "Table 4.3 and the box plots need flights."))
    def releases(f: D.Flight, key: str, digits: int) -> str:
        if not f.release_events:
            return "none"
        return "; ".join(H.fmt(D.num(ev.get(key)), digits) if digits >= 0 else str(ev.get(key, "not recorded"))
                         for ev in f.release_events)

    stems = list(stems) or P.stems([f.name for f in flights])
    rows = [(H.Raw(f'<a href="{P.flight_href(stem)}">{H.esc(f.name)}</a>'), f.firmware or "not in the log",
             H.fmt(f.duration_s, 1), P.controller_label(f.controller),
             f.load_kg if f.load_kg is not None else "not given",
             releases(f, "t_s", 3), releases(f, "source", -1), releases(f, "pwm_before", 0),
             releases(f, "pwm_after", 0), releases(f, "altitude_m", 3),
             "yes" if f.log_path else "no (not at recorded path)")
            for f, stem in zip(flights, stems)]
    skipped = [(rf.path.name, item if isinstance(item, str) else "; ".join(f"{k}: {v}" for k, v in item.items())
                if isinstance(item, dict) else str(item))
               for rf in inputs.results for item in rf.doc.get("skipped") or []]
    if skipped:
        body.append(H.table(["Results file", "Skipped by logtool evaluate"], skipped,
                            caption=f"Inputs skipped ({len(skipped)})", table_id="skipped",
                            text_columns=(0, 1), wrap_columns=(1,)))
    n_rel = sum(len(f.release_events) for f in flights)
    body.append(H.table(["Flight log", "Firmware", "Duration (s)", "Controller", "Load (kg)",
                         "Release (s)", "Found in", "PWM before (us)", "PWM after (us)",
                         "Altitude at release (m)", "Log found"], rows,
                        caption=f"Flights reviewed ({len(flights)}) and the load releases found in "
                                f"them ({n_rel})",
                        table_id="flights", text_columns=(0, 1, 3, 6, 10)))
    if not n_rel:
        body.append(H.note("No load release was found in any flight."))
    return H.section("overview", "Overview", body)


def _boxplots(frecs: list[dict], figs: _Figures) -> dict[str, str]:
    """The three box plots (steady-state error, maximum error, compensation time) as HTML."""
    out = {}
    for m in BOX_METRICS:
        fig = F.box_plot(D.box_values(frecs, m), m)
        out[m] = figs.add(fig, f"boxplot_{m}", alt=f"box plot of {m}",
                          caption=f"{F.METRIC_LABELS[m]}: one box per load, flights as points, "
                                  "mean per load as a line (seed's Figure 4.48).")
    return out


def _box_models(frecs: list[dict], flights: list[D.Flight], stems: Sequence[str]):
    """The three box plots of the index, interactive (:func:`logtool.report.flightview.box_plot`), in a row:
    each flight a point that opens its page."""
    from bokeh.layouts import row

    href = {(str(f.results_file), f.log): P.flight_href(st) for f, st in zip(flights, stems)}
    colours = {c: F.controller_colour(c) for c in {str(r.get("controller")) for r in frecs}}
    order = F.controller_order(colours)
    recs = sorted(frecs, key=lambda r: (order.index(str(r.get("controller"))),
                                        D.load_sort_key(D.num(r.get("load_kg")))))
    figs = []
    for m in BOX_METRICS:
        pts = [{"controller": str(r.get("controller")), "load": P.load_label(D.num(r.get("load_kg"))),
                "value": D.num(r.get(m)), "flight": Path(str(r.get("log"))).name,
                "href": href.get((str(r.get("results_file")), r.get("log")), "")} for r in recs]
        figs.append(V.box_plot(pts, title=F.METRIC_LABELS[m], y_label=F.METRIC_LABELS[m], colours=colours))
    return row(figs, sizing_mode="stretch_width")


def _flight_sections(flights: list[D.Flight], frecs: list[dict], all_frecs: list[dict],
                     figs: _Figures, all_flights: bool, series_reader=None,
                     stems: Sequence[str] = ()) -> tuple[str, list[dict]]:
    """The index's flights section (grid of every release window, indices of every flight) and, per flight,
    what its page needs: ``series`` (None when the log could not be read), ``static`` (the PNGs of the first
    flight of each group, or of every flight with ``all_flights``), ``notes`` and its indices ``rows``."""
    series_reader = series_reader or D.flight_series
    stems = list(stems) or P.stems([f.name for f in flights])
    by_log: dict = {}
    for r in sorted(frecs, key=lambda r: D.num(r.get("release_t_s")) or 0.0):
        by_log.setdefault((str(r.get("results_file")), r.get("log")), r)  # the first release
    seen_groups: set = set()
    series: dict = {}  # log -> its signals, or why they could not be read: each log decoded once
    notes, rows, pages = [], [], []
    grid: list[dict] = []
    order = F.controller_order({f.controller or "n/a" for f in flights})
    for i, f in enumerate(flights):
        rec = by_log.get((str(f.results_file), f.log), {})
        group = (f.controller, f.load_kg)
        full = all_flights or group not in seen_groups
        seen_groups.add(group)
        own = _flight_index_rows(i, f, all_frecs, stems[i])
        rows += own
        page = {"series": None, "static": [], "notes": [], "rows": own}
        pages.append(page)
        s = None
        if f.log_path is None:
            msg = f"{f.name}: time-series figure not drawn: the log is no longer at its recorded path {f.log}."
        else:
            key = f.log_path.resolve()
            if key not in series:  # the same log may be a flight of several results files
                try:
                    series[key] = series_reader(f.log_path)
                except (LogtoolError, OSError) as exc:  # a damaged or unreadable log: a note, not a failure
                    series[key] = exc
            s = series[key]
            msg = f"{f.name}: time-series figure not drawn: {s}" if isinstance(s, Exception) else ""
        if msg:
            notes.append(H.note(msg))
            page["notes"].append(H.note(msg))
            continue
        page["series"] = s
        parts = _flight_figures(f, rec, s, full, figs, order, grid)
        page["static"] = [p for p in parts if p.startswith("<figure")]
        page["notes"] += [p for p in parts if not p.startswith("<figure")]
    return _flights_body(grid, notes, rows, figs, all_flights), pages


def _flight_index_rows(i: int, f: D.Flight, all_frecs: list[dict], stem: str = "") -> list[tuple]:
    """The rows of one flight in the indices table: one per release and signal evaluated."""
    recs = sorted((r for r in all_frecs if str(r.get("results_file")) == str(f.results_file)
                   and r.get("log") == f.log),
                  key=lambda r: (D.num(r.get("release_t_s")) or 0.0,
                                 D._SIGNAL_PREFERENCE.get(r.get("signal"), 9)))
    name = H.Raw(f'<a id="flight-{i}" href="{P.flight_href(stem)}">{H.esc(f.name)}</a>' if stem
                 else f'<span id="flight-{i}">{H.esc(f.name)}</span>')
    rows = []
    ctrl, load = P.controller_label(f.controller), f.load_kg if f.load_kg is not None else "not given"
    if not recs:
        rows.append((name, ctrl, load, "none", "", "", "", "", "", "", "", "no flight record (no release evaluated)"))
    for j, r in enumerate(recs):
        rows.append((name if j == 0 else "", ctrl, load,
                     str(r.get("signal", "n/a")), D.num(r.get("release_t_s")),
                     D.num(r.get("reference_m")), D.num(r.get("max_error_m")),
                     D.num(r.get("steady_state_error_m")), D.num(r.get("compensation_time_s")),
                     D.num(r.get("overshoot_pct")), D.num(r.get("iae")), str(r.get("note") or "")))
    return rows


def _flight_figures(f: D.Flight, rec: dict, s: dict, full: bool, figs: _Figures, order: list,
                    grid: list[dict]) -> list[str]:
    """One flight's figures (``full``) or notes; its release window appended to ``grid``."""
    rel_t = D.num(rec.get("release_t_s"))
    if rel_t is None and f.release_events:
        rel_t = D.num(f.release_events[0].get("t_s"))
    ref = D.num(rec.get("reference_m"))
    alt = s["altitude"]
    parts = []
    title = f"{f.name} ({f.controller or 'n/a'}, {H.fmt(f.load_kg)} kg)"
    if full:
        ch = {k: s[k] for k in ("altitude", "filtered", "load", "pilot")}
        fig = F.flight_panels(
            {k: (c.t_s if c is not None else None) for k, c in ch.items()},
            *(c.values if c is not None else None for c in ch.values()),
            release_t_s=rel_t, reference_m=ref, controller=f.controller or "", title=title,
            altitude_label=f"measured ({alt.source})" if alt is not None else "measured",
            filtered_label=f"filtered ({s['filtered'].source})" if s["filtered"] is not None
            else "filtered")
        parts.append(figs.add(fig, f"flight_{Path(f.name).stem}", alt=f"flight {f.name}",
                              caption="Altitude with the reference from the release, filtered "
                                      "altitude, load PWM and pilot PWM (seed's Figures 4.39-4.47)."))
    if alt is not None and rel_t is not None and ref is not None:
        kw = dict(release_t_s=rel_t, reference_m=ref, max_error_m=D.num(rec.get("max_error_m")),
                  steady_state_error_m=D.num(rec.get("steady_state_error_m")),
                  compensation_time_s=D.num(rec.get("compensation_time_s")),
                  controller=f.controller or "", signal=str(rec.get("signal") or "measured"))
        if s["filtered"] is not None:
            kw.update(filtered_t_s=s["filtered"].t_s, filtered_m=s["filtered"].values)
        if full:
            fig = F.release_zoom(alt.t_s, alt.values, title=f"Release window: {title}", **kw)
            parts.append(figs.add(fig, f"release_{Path(f.name).stem}", alt=f"release {f.name}",
                                  caption="E_M, E_SS, T_C and the \u00b10.15 m band "
                                          "(seed's Figure 4.41)."))
        grid.append({"row": f"{f.controller or 'n/a'}, {H.fmt(f.load_kg, 1)} kg",
                     "order": (order.index(f.controller or "n/a"), D.load_sort_key(f.load_kg)),
                     "name": Path(f.name).stem, "controller": f.controller or "",
                     "t_s": alt.t_s, "altitude_m": alt.values,
                     "filtered_t_s": kw.get("filtered_t_s"), "filtered_m": kw.get("filtered_m"),
                     "release_t_s": rel_t, "reference_m": ref,
                     "steady_state_error_m": kw["steady_state_error_m"],
                     "compensation_time_s": kw["compensation_time_s"]})
    elif rel_t is None:
        parts.append(H.note(f"{f.name}: no release in this flight, no release-window figure."))
    return parts


def _flights_body(grid: list[dict], notes: list[str], rows: list, figs: _Figures, all_flights: bool) -> str:
    body = []
    if grid:
        grid.sort(key=lambda p: p["order"])
        body.append(figs.add(F.release_grid(grid), "release_windows", alt="release windows of every flight",
                             caption="Release windows of every flight, one row per controller and "
                                     "load (the seed's repeated experiments, section 4.5)."))
    body += notes
    body.append(H.table(["Flight log", "Controller", "Load (kg)", "Signal", "Release (s)", "Reference (m)",
                         "E_M (m)", "E_SS (m)", "T_C (s)", "O_V (%)", "IAE (m s)", "Note"], rows,
                        caption="Indices of every flight, on each signal evaluated",
                        table_id="flight-indices", text_columns=(0, 1, 3, 11), wrap_columns=(11,)))
    body.append("<p>Each flight's page (a link in the tables) has its signals on one zoomable time axis, its "
                "release windows, modes, marks and logging gaps; the static figures of "
                + ("every flight" if all_flights else "the first flight of each controller and load "
                   "(logtool report --all-flights: every flight)") + " are beside them for print.</p>")
    return H.section("flights-detail", "Flights", body)


def _footer(inputs: D.ReportInputs, command: Sequence[str]) -> str:
    rows = [(str(f.path), f.kind, H.Raw(f"<code>{f.sha256}</code>"), "computed") for f in inputs.files]
    # Each file hashed once: the inputs already are, and a log named by both a results
    # file and a model file (or by two paths) is the same file.
    checked: dict[Path, str] = {f.path.resolve(): f.sha256 for f in inputs.files}

    def check(recorded_path, recorded_sha, owner: D.InputFile) -> str:
        """Recorded hash, compared with the file when it is still where it was."""
        where = f"recorded in {owner.path.name}"
        found = D.locate_log(str(recorded_path), owner.path) if recorded_path else None
        if found is None or not recorded_sha:
            return where + ("; file not found" if found is None else "")
        found = found.resolve()
        if found not in checked:
            checked[found] = D.sha256_file(found)
        return where + ("; the file matches" if checked[found] == recorded_sha
                        else "; THE FILE HAS CHANGED since")

    for f in inputs.results:
        for item in f.doc.get("inputs") or []:
            rows.append((str(item.get("path")), str(item.get("kind", "log")),
                         H.Raw(f"<code>{H.esc(item.get('sha256') or 'n/a')}</code>"),
                         check(item.get("path"), item.get("sha256"), f)))
    for f in inputs.models:
        for item in (f.doc.get("source") or {}).get("logs") or []:
            rows.append((str(item.get("path")), "log",
                         H.Raw(f"<code>{H.esc(item.get('sha256') or 'n/a')}</code>"),
                         check(item.get("path"), item.get("sha256"), f)))
    cmds = [f"<li><code>{H.esc(' '.join(map(str, f.doc['command'])))}</code> ({H.esc(f.path.name)})</li>"
            for f in inputs.files if isinstance(f.doc.get("command"), list)]
    return (f"<p>logtool {H.esc(__version__)}. Report command: <code>{H.esc(' '.join(command))}</code></p>"
            + (f"<p>Commands that made the inputs:</p><ul>{''.join(cmds)}</ul>" if cmds else "")
            + H.table(["File", "Kind", "SHA-256", "Hash"], rows, caption="Input files",
                      table_id="inputs", text_columns=(0, 1, 2, 3)))


def render(inputs: D.ReportInputs, *, command: Sequence[str], all_flights: bool = False,
           dpi: int = 80, max_replays: int = 6, max_models: int = 3, series_reader=None, jobs: int = 1,
           fleet_href: str | None = None) -> tuple[dict[str, str], dict[str, bytes], dict[str, pd.DataFrame]]:
    """The pages (name relative to the report folder -> HTML), their figures (file name -> PNG, drawn in
    ``jobs`` processes) and the CSV tables, in memory (:mod:`logtool.report.pages` lists the pages).

    ``series_reader``, ``fleet_href``: as :func:`build_report`'s.
    """
    figs = _Figures(dpi=dpi, jobs=jobs)
    records = D.all_records(inputs)
    frecs = D.flight_records(records)
    flights = D.flights(inputs)
    # Flights in the seed's controller order, then by load and file name.
    order = F.controller_order({f.controller or "n/a" for f in flights})
    flights.sort(key=lambda f: (order.index(f.controller or "n/a"), D.load_sort_key(f.load_kg), f.name))
    stems = P.stems([f.name for f in flights])
    model_stems = P.stems([m.path.name for m in inputs.models])
    box_html = _boxplots(frecs, figs) if frecs else {}
    # Beside Table 4.3: where its flights are drawn (the interactive box plots, each flight a point).
    overview_fig = {"steady_state_error_m": '<p>Each flight of these means is a point of the <a href="#boxplots">'
                                            'box plots</a> below (hover: which; click: its page).</p>'} \
        if box_html else {}
    recs = P.first_records(flights, frecs)
    summary = P.index_summary(flights, stems, recs, inputs, records, fleet_href)
    sections = [("overview", "Overview", _overview(inputs, flights, frecs, overview_fig, stems, summary))]
    box_script = ""
    if box_html:
        box_script, box_divs = I.embed([_box_models(frecs, flights, stems)])
        sections.append(("boxplots", "Box plots", H.section("boxplots", "Box plots", [
            "<p>One box per controller and load (the seed's Figure 4.48): the quartiles with the median across, "
            "whiskers to the extremes, the mean a white diamond, each flight a point (hover: which; click: its "
            "page). Drag to pan, scroll or drag a box to zoom.</p>", *box_divs,
            "<noscript>" + H.figrow(list(box_html.values())) + "</noscript>"])))
    per_flight: list[dict] = []
    all_frecs = [r for r in records if r.get("source") == "flight"]
    if flights:
        body, per_flight = _flight_sections(flights, frecs, all_frecs, figs, all_flights, series_reader, stems)
        sections.append(("flights-detail", "Flights", body))
    if inputs.models:
        links = ", ".join(f'<a href="{P.model_href(st)}">{H.esc(m.path.name)}</a>'
                          for m, st in zip(inputs.models, model_stems))
        sections.append(("identification", "Identification", H.section("identification", "Identification", [
            _models_table(inputs.models), f"<p>Each model file's page: {links}.</p>"])))
    replay = bool(inputs.results or inputs.reproductions)
    if replay:
        sections.append(("replay", "Replay", H.section("replay", "Replay and seed reproduction", [
            f'<p>The replays of every model and the seed reproduction are on <a href="{P.REPLAY}">their own '
            f"page</a>. {H.esc(P.fleet_counts(flights, recs, inputs, records))}</p>"])))
    n_flights = len(flights)
    subtitle = (f"{n_flights} flight{'s' * (n_flights != 1)}, {len(inputs.models)} model "
                f"file{'s' * (len(inputs.models) != 1)}, {len(inputs.results)} results "
                f"file{'s' * (len(inputs.results) != 1)}")
    short = (f'<p>logtool {H.esc(__version__)}. The inputs and their SHA-256: <a href="../{P.INDEX}#inputs">'
             "the index</a>.</p>")
    pages = {P.INDEX: H.page(title="logtool post-flight review", subtitle=subtitle, sections=sections,
                             footer=_footer(inputs, command), head=(I.head("") + box_script) if box_script else "",
                             links=P.nav_links("", replay=replay, fleet_href=fleet_href))}
    for i, (f, stem, page) in enumerate(zip(flights, stems, per_flight)):
        ks = P.models_of(f, inputs.models)
        index_table = H.table(["Flight log", "Controller", "Load (kg)", "Signal", "Release (s)", "Reference (m)",
                               "E_M (m)", "E_SS (m)", "T_C (s)", "O_V (%)", "IAE (m s)", "Note"],
                              _flight_index_rows(i, f, all_frecs),
                              caption="Indices of this flight, on each signal evaluated", table_id="indices",
                              text_columns=(0, 1, 3, 11), wrap_columns=(11,))
        near = [(P.flight_href(stems[j], "../"), label) for j, label in ((i - 1, "Previous flight"),
                                                                          (i + 1, "Next flight"))
                if 0 <= j < len(stems)]
        pages[P.flight_href(stem)] = P.flight_page(
            f, i, series=page["series"], recs=recs[i], index_table=index_table, static=page["static"],
            notes=page["notes"], inputs=inputs, records=records, ks=ks, model_stems=model_stems,
            links=P.nav_links("../", replay=replay, fleet_href=fleet_href, extra=near), footer=short)
    for k, (m, stem) in enumerate(zip(inputs.models, model_stems)):
        pages[P.model_href(stem)] = _identification_page(m, k, figs, draw=k < max_models, n_models=len(inputs.models),
                                                         max_models=max_models, footer=short,
                                                         links=P.nav_links("../", replay=replay,
                                                                           fleet_href=fleet_href))
    if replay:
        pages[P.REPLAY] = _replay_page(inputs, records, figs, max_replays, footer=short.replace("../", ""),
                                       links=P.nav_links("", replay=False, fleet_href=fleet_href))
    tables = {
        **({"reproduce.csv": pd.DataFrame([r for f in inputs.reproductions for r in f.doc.get("rows") or []])}
           if inputs.reproductions else {}),
        "results.csv": pd.DataFrame(records),
        "table_4_3.csv": pd.DataFrame(D.table_4_3(frecs)),
        "flights.csv": pd.DataFrame([{"results_file": str(f.results_file), "log": f.log,
                                      "sha256": f.sha256, "firmware": f.firmware,
                                      "duration_s": f.duration_s, "controller": f.controller,
                                      "load_kg": f.load_kg, "releases": len(f.release_events),
                                      "log_found": f.log_path is not None} for f in flights]),
        "compute_cost.csv": pd.DataFrame(D.compute_cost(records)),
    }
    return figs.draw_pages(pages), figs.files, tables


def _identification_page(mf: D.InputFile, k: int, figs: _Figures, *, draw: bool, n_models: int, max_models: int,
                         footer: str, links) -> str:
    """A model file's page: its loops and preferred model with their figures
    (:func:`logtool.report.model_page.render_model_page`) for the first ``max_models`` model files, the
    tables alone beyond them (each page's figures cost seconds: a fleet's hundred model files)."""
    if draw:
        return render_model_page(mf, k, figs, links=links)
    body = [f"<h3>{H.esc(mf.path.name)}</h3>", *model_tables(mf, k, D.model_views(mf.doc)),
            H.note(f"Figures are drawn for the first {max_models} of {n_models} model files.")]
    return H.page(title=f"Identification: {mf.path.name}", subtitle=str(mf.path),
                  sections=[("identification", "Identification", H.section("identification", "Identification", body))],
                  footer=footer, links=links)


def _replay_page(inputs: D.ReportInputs, records: list[dict], figs: _Figures, max_replays: int, *,
                 footer: str, links) -> str:
    """The replays of every model and the seed reproduction: one page."""
    sections = []
    if inputs.results:
        sections.append(("replay", "Replay", _replay_section(inputs, records, figs, max_replays)))
    if inputs.reproductions:
        sections.append(("reproduce", "Seed reproduction", _reproduce_section(inputs, figs)))
    return H.page(title="Replay and seed reproduction", subtitle="the identified models in closed loop; the "
                  "dissertation's checkable claims", sections=sections, footer=footer, links=links)


def build_report(paths: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *,
                 command: Sequence[str] | None = None, all_flights: bool = False, dpi: int = 80,
                 max_replays: int = 6, overwrite: bool = False, series_reader=None,
                 jobs: int = 1, fleet_href: str | None = None) -> Path:
    """Write the report's pages (``index.html``, ``flights/*.html``, ``models/*.html``, ``replay.html``),
    BokehJS (``static/``), ``figures/*.png`` and the CSV tables into ``out_dir``.

    Parameters
    ----------
    paths
        Results files (``logtool evaluate``; a folder stands for its
        ``results.json``) and model files (``logtool identify``), any mix.
    out_dir
        The report folder, replaced as a whole only when everything is written,
        and only when it is new, empty or holds only what logtool wrote there;
        a folder with other files is refused unless ``overwrite``, which writes
        the report's files into it and keeps the others
        (:func:`logtool._jsonio.atomic_dir`).
    command
        The command line to record in the footer (default: ``logtool report`` +
        the paths).
    series_reader
        ``path -> signals`` of a flight's log, called once per log
        (default :func:`logtool.report.data.flight_series`).
    jobs
        Processes drawing the figures (:func:`logtool._parallel.run_jobs`); the
        report's bytes are the same for any number.
    fleet_href
        The fleet dashboard (``logtool fleet report``) the index links to, as a path relative
        to ``out_dir`` or a URL; None: no link.

    Returns the path of ``index.html``.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"cannot write report to {out}: it is a file, expected a folder")
    check_jobs(jobs)
    check_output_dir(out, overwrite=overwrite, kind="report")  # before the work, not after it
    inputs = D.load_inputs(paths)
    if command is None:
        command = ["logtool", "report", *map(str, paths), "--out", str(out)]
    with warnings.catch_warnings():
        # Our figures are small; matplotlib's layout notes are not the user's business.
        warnings.filterwarnings("ignore", module="matplotlib")
        pages, figures, tables = render(inputs, command=command, all_flights=all_flights, dpi=dpi,
                                        max_replays=max_replays, series_reader=series_reader, jobs=jobs,
                                        fleet_href=fleet_href)
    try:
        with atomic_dir(out, overwrite=overwrite, kind="report") as tmp:
            (tmp / "figures").mkdir()
            for name, png in figures.items():
                (tmp / "figures" / name).write_bytes(png)
            for name, df in tables.items():
                df.to_csv(tmp / name, index=False)
            write_static(tmp)
            for name, text in pages.items():
                (tmp / name).parent.mkdir(parents=True, exist_ok=True)
                (tmp / name).write_text(text, encoding="utf-8")
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write report to {out}: {exc.strerror or exc}") from None
    return out / "index.html"
