"""The report's pages beyond their tables: page names, each flight's page, the index's verdict lines.

The report folder (``logtool report --out``)::

    index.html            verdict per flight, fleet-wide summary, Table 4.3, box plots, every
                          flight and model file (each a link to its page), provenance
    flights/<stem>.html   a flight: interactive panels on one time axis, its release windows,
                          its indices, modes, marks and gaps
    models/<stem>.html    a model file's identification
    replay.html           the replays and the seed reproduction (their own page: they are
                          about the models and the method, not one flight)

Every page links back to the index; the index links to every page.  Nothing here
reads a file but the sidecar's vehicle mass (:func:`vehicle_mass`).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

from ..errors import LogtoolError
from ..formats.model import LOOP_NAMES
from . import data as D
from . import html as H

INDEX = "index.html"
REPLAY = "replay.html"
#: how the report shows a flight flown without a named controller (no sidecar, no --controller)
OWN_CONTROLLER = "the autopilot's own (no controller named)"


def stems(names: Sequence[str]) -> list[str]:
    """A file-name stem per name (``x.bin`` -> ``x``, ``x.model.json`` -> ``x``), unique in order."""
    out, seen = [], set()
    for name in names:
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(name).name)
        for suffix in (".json", ".model", ".bin", ".log", ".tlog"):
            stem = stem[: -len(suffix)] if stem.endswith(suffix) and len(stem) > len(suffix) else stem
        stem = stem.strip("._") or "page"
        cand, i = stem, 2
        while cand in seen:
            cand, i = f"{stem}_{i}", i + 1
        seen.add(cand)
        out.append(cand)
    return out


def flight_href(stem: str, prefix: str = "") -> str:
    return f"{prefix}flights/{stem}.html"


def model_href(stem: str, prefix: str = "") -> str:
    return f"{prefix}models/{stem}.html"


def controller_label(controller: str | None) -> str:
    """The controller as the pages show it: a flight no sidecar labels flew on the autopilot's own loop."""
    return OWN_CONTROLLER if controller in (None, "", "unknown") else str(controller)


def load_label(load_kg: float | None) -> str:
    return "load not given" if load_kg is None else f"{H.fmt(load_kg)} kg"


def vehicle_mass(f: D.Flight) -> str:
    """The vehicle's mass as the replays size a load with it: the sidecar's, else the assumed one."""
    from ..io.sidecar import sidecar_mass_kg
    from ..replay.scenarios import SIM_MASS_KG

    found = None
    if f.log_path is not None:
        try:
            found = sidecar_mass_kg(f.log_path)
        except LogtoolError:
            found = None
    if found is not None:
        return f"{found[0]:g} kg (from the sidecar {found[1]})"
    return f"{SIM_MASS_KG:g} kg assumed (the log does not hold the vehicle's mass: the bundled simulator's vehicle)"


# --------------------------------------------------------------------------- what belongs to a flight
def models_of(f: D.Flight, models: Sequence[D.InputFile]) -> list[int]:
    """The indices of the model files identified from the flight's log (by SHA-256, else by file name)."""
    out = []
    for k, m in enumerate(models):
        for src in (m.doc.get("source") or {}).get("logs") or []:
            same = (f.sha256 and src.get("sha256") == f.sha256) or (
                not (f.sha256 and src.get("sha256")) and Path(str(src.get("path"))).name == f.name)
            if same:
                out.append(k)
                break
    return out


def _loop_verdict(doc: dict) -> tuple[str, str | None]:
    """The model's verdict and the loop it is for (the preferred loop when the file has loops)."""
    loops = {l.get("loop"): l for l in doc.get("loops") or [] if isinstance(l, dict)}
    pref = doc.get("preferred_loop")
    if pref in loops:
        return str(loops[pref].get("verdict") or doc.get("verdict") or "not judged"), pref
    return str(doc.get("verdict") or "not judged"), None


def identification_stretches(f: D.Flight, models: Sequence[D.InputFile], ks: Sequence[int]) -> list[dict]:
    """The time-line bars of the flight's model files: each candidate stretch (used, or rejected and why) and
    the data estimated and validated on."""
    out = []
    for k in ks:
        m = models[k]
        doc = m.doc
        for c in doc.get("segments") or []:
            if c.get("log") and c.get("log") != f.name:
                continue
            a = D.num(c.get("stretch_start_s"))
            b = D.num(c.get("stretch_end_s"))
            if a is None or b is None:
                continue
            status = str(c.get("status") or "candidate")
            out.append({"row": "identification", "t_start_s": a, "t_end_s": b, "status": status,
                        "what": f"{status}: {c.get('kind') or 'stretch'} ({c.get('modes') or 'modes not logged'}), "
                                f"{m.path.name}",
                        "why": str(c.get("reason") or c.get("offers") or "")})
        src = doc.get("source") or {}
        for key, colour, what in (("estimation_segments", "#0072B2", "estimated on"),
                                  ("validation_segments", "#CC79A7", "validated on")):
            for seg in src.get(key) or []:
                if isinstance(seg, (list, tuple)) and len(seg) == 2:
                    out.append({"row": "data used", "t_start_s": float(seg[0]), "t_end_s": float(seg[1]),
                                "colour": colour, "what": f"{what} ({m.path.name})",
                                "why": f"{src.get('input', '?')} -> {src.get('output', '?')}"})
    return out


def replay_of(records: Sequence[dict], model: D.InputFile) -> list[dict]:
    """The replay records on ``model`` (by file name: evaluate records the path it was given)."""
    return [r for r in D.replay_records(records) if Path(str(r.get("model"))).name == model.path.name]


def _replay_phrase(recs: list[dict]) -> str:
    """``"replay E_M: PID 0.20 m, ADMC 0.15 m"`` over the first scenario and load of the records."""
    from .figures import controller_order

    if not recs:
        return ""
    first = recs[0]
    same = [r for r in recs if r.get("scenario") == first.get("scenario") and r.get("load_kg") == first.get("load_kg")]
    by = {str(r.get("controller")): r for r in same}
    parts = []
    for c in controller_order(by):
        r = by[c]
        if r.get("stable") is False:
            parts.append(f"{c.upper()} {r.get('unstable_reason') or 'diverged'}")
        elif D.num(r.get("max_error_m")) is not None:
            parts.append(f"{c.upper()} {D.num(r.get('max_error_m')):.2f} m")
    load = D.num(first.get("load_kg"))
    what = f"a {load:g} kg {first.get('scenario')}" if load is not None else str(first.get("scenario"))
    return f"replay E_M after {what}: " + ", ".join(parts) if parts else ""


def warnings_of(f: D.Flight, inputs: D.ReportInputs, ks: Sequence[int]) -> list[str]:
    """The warnings about a flight: its model files' identification warnings, the replay assumptions naming
    them, what evaluate skipped or failed of its log."""
    out = []
    for k in ks:
        m = inputs.models[k]
        out += [f"{m.path.name}: {w}" for w in m.doc.get("warnings") or []]
        out += [a for rf in inputs.results for a in rf.doc.get("assumptions") or [] if m.path.name in a]
    for rf in inputs.results:
        for key in ("skipped", "failed"):
            for item in rf.doc.get(key) or []:
                text = item if isinstance(item, str) else "; ".join(f"{a}: {b}" for a, b in item.items()) \
                    if isinstance(item, dict) else str(item)
                if f.name in text:
                    out.append(text)
    return list(dict.fromkeys(out))


def verdict_line(f: D.Flight, rec: dict, inputs: D.ReportInputs, records: Sequence[dict], ks: Sequence[int]) -> str:
    """One line: the model's verdict and loop, the flight's indices at its release, the replay, warnings."""
    parts = []
    if ks:
        verdict, loop = _loop_verdict(inputs.models[ks[0]].doc)
        parts.append(f"model {verdict}" + (f" on the {loop} loop" if loop in LOOP_NAMES else ""))
    else:
        parts.append("no model file from this log")
    ctrl = controller_label(f.controller)
    if rec and D.num(rec.get("release_t_s")) is not None:
        idx = ", ".join(f"{name} {D.num(rec.get(key)):.2f} {unit}" for name, key, unit in
                        (("E_M", "max_error_m", "m"), ("E_SS", "steady_state_error_m", "m"),
                         ("T_C", "compensation_time_s", "s")) if D.num(rec.get(key)) is not None)
        drop = f" after a {f.load_kg:g} kg drop" if f.load_kg is not None else " after the release"
        parts.append(f"flown with {ctrl}: {idx or 'no index computed'}{drop}")
    else:
        parts.append(f"flown with {ctrl}, no load release in the log")
    if ks:
        phrase = _replay_phrase(replay_of(records, inputs.models[ks[0]]))
        if phrase:
            parts.append(phrase)
    n = len(warnings_of(f, inputs, ks))
    parts.append(f"{n} warning{'s' * (n != 1)}")
    return "; ".join(parts)


# --------------------------------------------------------------------------- a flight's page
def timeline_tables(timeline: dict, k: int) -> list[str]:
    """The flight's modes, marks and gaps as tables (what the time line strip shows, to read and copy)."""
    body = []
    modes = timeline.get("modes") or []
    if modes:
        body.append(H.table(["Mode", "From (s)", "To (s)", "Duration (s)"],
                            [(name, a, b, b - a) for a, b, name in modes],
                            caption=f"Flight modes ({len(modes)})", table_id=f"modes-{k}"))
    marks = timeline.get("events") or []
    if marks:
        body.append(H.table(["Time (s)", "Kind", "What"], [(t, kind, what) for t, kind, what in marks],
                            caption=f"EV, ERR and failsafe marks ({len(marks)})", table_id=f"marks-{k}",
                            text_columns=(1, 2), wrap_columns=(2,)))
    gaps = timeline.get("gaps") or []
    body.append(H.table(["From (s)", "To (s)", "What"], [(a, b, what) for a, b, what in gaps],
                        caption=f"Logging gaps ({len(gaps)})", table_id=f"gaps-{k}", text_columns=(2,))
                if gaps else "<p>No logging gap: every periodic message was logged throughout.</p>")
    return body


def flight_models_html(f: D.Flight, inputs: D.ReportInputs, ks: Sequence[int], model_stems: Sequence[str]) -> str:
    """The flight's model files, each a link to its page with its loops' verdicts and reasons."""
    if not ks:
        return "<p>No model file was identified from this flight's log.</p>"
    items = []
    for k in ks:
        m = inputs.models[k]
        loops = [l for l in m.doc.get("loops") or [] if isinstance(l, dict)]
        detail = "".join(f"<li>{H.esc(l.get('loop'))} loop ({H.esc(l.get('input'))} -> {H.esc(l.get('output'))}): "
                         f"<b>{H.esc(l.get('verdict'))}</b>"
                         + (": " + H.esc("; ".join(l.get("verdict_reasons") or ())) if l.get("verdict_reasons") else "")
                         + "</li>" for l in loops)
        verdict, loop = _loop_verdict(m.doc)
        items.append(f'<li><a href="{model_href(model_stems[k], "../")}">{H.esc(m.path.name)}</a>: {H.esc(verdict)}'
                     + (f" (preferred loop: {H.esc(loop)})" if loop else "") + (f"<ul>{detail}</ul>" if detail else "")
                     + "</li>")
    return "<ul>" + "".join(items) + "</ul>"


def nav_links(prefix: str, *, replay: bool, fleet_href: str | None, extra=()) -> list[tuple[str, str]]:
    """The navigation bar's page links: the index first, the replay page, the fleet dashboard."""
    links = [(f"{prefix}{INDEX}", "Index")] + list(extra)
    if replay:
        links.append((f"{prefix}{REPLAY}", "Replay and reproduction"))
    if fleet_href:
        links.append((fleet_href if re.match(r"^[a-z]+:", fleet_href) else f"{prefix}{fleet_href}",
                      "Fleet dashboard"))
    return links


# --------------------------------------------------------------------------- the index's summary
def first_records(flights: Sequence[D.Flight], frecs: Sequence[dict]) -> list[list[dict]]:
    """Each flight's evaluated releases (one record each, the measured signal first), in time order."""
    out = []
    for f in flights:
        recs = [r for r in frecs if str(r.get("results_file")) == str(f.results_file) and r.get("log") == f.log
                and r.get("controller") in (f.controller, None) and D.num(r.get("load_kg")) == f.load_kg]
        out.append(sorted(recs, key=lambda r: D.num(r.get("release_t_s")) or 0.0))
    return out


def index_summary(flights: Sequence[D.Flight], flight_stems: Sequence[str], recs: Sequence[list[dict]],
                  inputs: D.ReportInputs, records: Sequence[dict], fleet_href: str | None = None) -> list[str]:
    """The top of the index: the fleet-wide counts, the vehicle mass the replays assume and the link to the
    fleet dashboard first, then a verdict line per flight (each a link to its page)."""
    body = ["<h3>Fleet-wide summary</h3><p>" + H.esc(fleet_counts(flights, recs, inputs, records)) + "</p>"]
    masses: dict[str, int] = {}
    for f in flights:  # grouped by the mass and where it comes from (each flight's page names its sidecar)
        key = re.sub(r"the sidecar [^)]*\)", "the flight's sidecar)", vehicle_mass(f))
        masses[key] = masses.get(key, 0) + 1
    if masses:
        body.append("<p><b>Vehicle mass</b> (what sizes a load in the replays): " + H.esc("; ".join(
            f"{m} for {n} flight{'s' * (n != 1)}" for m, n in masses.items())) + ".</p>")
    assumed = list(dict.fromkeys(a for rf in inputs.results for a in (rf.doc.get("assumptions") or ())))
    if assumed:
        body.append(H.note("Assumed in the replays: " + "; ".join(assumed) + "."))
    if fleet_href:
        body.append(f'<p>Fleet dashboard (trends per vehicle): <a href="{H.esc(fleet_href)}">{H.esc(fleet_href)}</a></p>')
    if flights:
        lines = []
        for f, stem, rs in zip(flights, flight_stems, recs):
            ks = models_of(f, inputs.models)
            lines.append(f'<li><a href="{flight_href(stem)}">{H.esc(f.name)}</a>: '
                         f"{H.esc(verdict_line(f, rs[0] if rs else {}, inputs, records, ks))}</li>")
        body.append('<h3>Verdict per flight</h3><ul class="verdicts">' + "".join(lines) + "</ul>")
    return body


def fleet_counts(flights, recs, inputs: D.ReportInputs, records) -> str:
    """``"24 flights, 24 releases evaluated; 24 model files: 20 caution, 4 accepted; 120 replays, all stable"``."""
    n_rel = sum(len(f.release_events) for f in flights)
    parts = [f"{len(flights)} flight{'s' * (len(flights) != 1)}, {n_rel} load release{'s' * (n_rel != 1)} found, "
             f"{sum(len(r) for r in recs)} evaluated"]
    if inputs.models:
        verdicts: dict[str, int] = {}
        for m in inputs.models:
            v, _ = _loop_verdict(m.doc)
            verdicts[v] = verdicts.get(v, 0) + 1
        parts.append(f"{len(inputs.models)} model file{'s' * (len(inputs.models) != 1)}: "
                     + ", ".join(f"{n} {v}" for v, n in sorted(verdicts.items())))
    rrecs = D.replay_records(records)
    if rrecs:
        bad = len(D.unstable_replays(rrecs))
        parts.append(f"{len(rrecs)} replays, " + (f"{bad} unstable" if bad else "all stable"))
    for f in inputs.reproductions:
        rows = f.doc.get("rows") or []
        counts = {s: sum(r.get("status") == s for r in rows) for s in ("reproduced", "partly", "not reproduced")}
        parts.append("seed reproduction: " + ", ".join(f"{n} {s}" for s, n in counts.items()))
    return "; ".join(parts) + "."


# --------------------------------------------------------------------------- a flight's page, whole
def flight_page(f: D.Flight, k: int, *, series, recs: Sequence[dict], index_table: str, static: Sequence[str],
                notes: Sequence[str], inputs: D.ReportInputs, records: Sequence[dict], ks: Sequence[int],
                model_stems: Sequence[str], links, footer: str) -> str:
    """A flight's page: its verdict and facts, the interactive panels, its release windows (each with its
    static PNG in ``<noscript>`` when ``static`` has it), its indices, models, modes, marks and gaps.

    ``series``: :func:`logtool.report.data.flight_series`' dict, or None when the log could not be read
    (``notes`` say why).
    """
    from . import flightview as V
    from . import interactive as I

    releases = "; ".join(f"{H.fmt(D.num(e.get('t_s')), 2)} s ({e.get('source', 'found')})"
                         for e in f.release_events) or "none"
    facts = H.table(["Fact", "Value"], [
        ("Log", f.log), ("Firmware", f.firmware or "not in the log"), ("Duration (s)", H.fmt(f.duration_s, 1)),
        ("Controller", controller_label(f.controller)), ("Load", load_label(f.load_kg)),
        ("Vehicle mass", vehicle_mass(f)), ("Releases found", releases)],
        table_id="flight", text_columns=(0, 1), wrap_columns=(1,))
    rec = recs[0] if recs else {}
    top = [f"<p><b>{H.esc(verdict_line(f, rec, inputs, records, ks))}</b></p>", facts]
    said = warnings_of(f, inputs, ks)
    if said:
        top.append(f"<details><summary>{len(said)} warning{'s' * (len(said) != 1)}</summary>"
                   + "".join(H.note(w) for w in said) + "</details>")
    models, n_panels = [], 0
    if series is not None:
        rel = [t for t in (D.num(e.get("t_s")) for e in f.release_events) if t is not None]
        panels = V.flight_panels(series, stretches=identification_stretches(f, inputs.models, ks), releases=rel)
        if panels is not None:
            models.append(panels)
            n_panels = 1
        alt = series.get("altitude")
        for r in recs:
            t, ref = D.num(r.get("release_t_s")), D.num(r.get("reference_m"))
            if alt is not None and t is not None and ref is not None:
                models.append(V.release_window(
                    alt, filtered=series.get("filtered"), release_t_s=t, reference_m=ref,
                    max_error_m=D.num(r.get("max_error_m")), steady_state_error_m=D.num(r.get("steady_state_error_m")),
                    compensation_time_s=D.num(r.get("compensation_time_s")),
                    title=f"Release at {t:.2f} s: E_M, E_SS, T_C and the \u00b10.15 m band (seed's Figure 4.41), "
                          f"{r.get('signal', 'measured')} altitude"))
    script, divs = I.embed(models)
    noscript = ("<noscript>" + H.figrow(list(static)) + "</noscript>") if static else ""
    signals = (divs[:n_panels] or ["<p>No signal of this flight could be drawn.</p>"]) + list(notes)
    sections = [("flight", "Flight", H.section("flight", "Flight", top)),
                ("signals", "Signals", H.section("signals", "Signals on one time axis", [
                    "<p>Drag to pan, scroll to zoom the time axis of every panel at once, hover for values; click a "
                    "legend entry to hide its line. Lines stop at logging gaps; each keeps at most "
                    f"{V.MAX_POINTS} points (the minimum and maximum of each of {V.MAX_POINTS // 2} time "
                    "buckets).</p>", *signals, noscript]))]
    rel_body = list(divs[n_panels:]) or ["<p>No release window: no load release was evaluated in this flight.</p>"]
    sections.append(("releases", "Release windows", H.section("releases", "Release windows and indices",
                                                                rel_body + [index_table])))
    sections.append(("models", "Identification", H.section("models", "Identification of this log",
                                                            [flight_models_html(f, inputs, ks, model_stems)])))
    if series is not None:
        sections.append(("timeline", "Modes, marks, gaps", H.section(
            "timeline", "Modes, marks and logging gaps", timeline_tables(series.get("timeline") or {}, k))))
    return H.page(title=f"Flight {f.name}", subtitle=f"{controller_label(f.controller)}, {load_label(f.load_kg)}",
                  sections=sections, footer=footer, head=I.head("../") + script, links=links)
