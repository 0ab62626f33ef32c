"""The report's replay section: the seed's Figure 4.17 per scenario and load with the assumptions it rests on,
Table 4.3's layout over the replays, their box plots, every replay, the controllers' settings and cost.

Each replay figure (:func:`logtool.report.figures.replay_responses`: small multiples, one
pair of panels per controller, the autopilot dashed in every panel, the
colour-blind-safe controller colours of :mod:`logtool.control.registry`) has beside it
what its numbers depend on without having been measured: the load as a command
step, the measurement noise (both from the replays' records), the vehicle mass
and inner-loop stiffness (given in the results file's ``replay`` settings, or the
assumptions ``logtool evaluate`` wrote).
"""

from __future__ import annotations

import re
from pathlib import Path

from ..formats.model import WARNED_VERDICTS
from . import data as D
from . import figures as F
from . import html as H

BOX_METRICS = ("steady_state_error_m", "max_error_m", "compensation_time_s")
#: Above this many replays the page shows only their summary (results.csv has them all).
MAX_REPLAY_ROWS = 40
METRIC_HEADERS = {"max_error_m": "E_M (m)", "steady_state_error_m": "E_SS (m)",
                  "compensation_time_s": "T_C (s)", "overshoot_pct": "O_V (%)"}


def _group_records(g: dict, rrecs: list[dict]) -> list[dict]:
    return [r for r in rrecs if r.get("log") == g["log"] and r.get("scenario") == g["scenario"]
            and D.num(r.get("load_kg")) == g["load_kg"]]


def _given(inputs: D.ReportInputs, key: str) -> list[float]:
    """The values of ``replay.<key>`` the results files' settings give."""
    # the config is any JSON object a results file holds: its ``replay`` a table only when it is one
    replays = [(rf.doc.get("config") or {}).get("replay") for rf in inputs.results]
    vals = [D.num(r.get(key)) for r in replays if isinstance(r, dict)]
    return sorted({v for v in vals if v is not None})


#: what an assumption line of ``logtool evaluate`` (:func:`logtool.replay.scenarios.assumptions`) states, without
#: its file name before and its advice after (``; it sizes ...``, ``: give replay.<key> in --config``)
_ASSUMED = re.compile(r"(assumed (?:vehicle mass M|inner-loop stiffness K|measurement noise) .*?)"
                      r"(?:; it sizes|: give replay\.|$)")


def _assumed_lines(inputs: D.ReportInputs, models: set[str]) -> dict[str, str]:
    """The results files' assumption lines about the replays of ``models``: quantity -> what was assumed."""
    out: dict[str, str] = {}
    for rf in inputs.results:
        for a in rf.doc.get("assumptions") or ():
            path, _, line = str(a).partition(": ")
            m = _ASSUMED.match(line) if path in models else None
            if m:
                what = next(w for w in ("vehicle mass M", "inner-loop stiffness K", "measurement noise")
                            if m.group(1).startswith("assumed " + w))
                out.setdefault(what, m.group(1))
    return out


def assumptions_for(g: dict, inputs: D.ReportInputs, rrecs: list[dict]) -> list[str]:
    """What one replay figure's numbers rest on, one line each: the load as a command step, the measurement
    noise, the vehicle mass and the inner-loop stiffness (given in the replay settings, or what
    ``logtool evaluate`` assumed)."""
    recs = _group_records(g, rrecs)
    lines = []
    steps = sorted({round(v, 6) for v in (D.num(r.get("load_step_m")) for r in recs) if v is not None})
    direction = sorted({str(r["load_direction"]) for r in recs if r.get("load_direction")})
    if steps:
        load = "unknown" if g["load_kg"] is None else f"{g['load_kg']:g}"
        lines.append(f"load {load} kg{' ' + '/'.join(direction) if direction else ''} as a "
                     "command step of " + ", ".join(f"{s:+.3f}" for s in steps) + " m")
    assumed = _assumed_lines(inputs, {str(r.get("model")) for r in recs if r.get("model")})
    noise = sorted({round(v, 6) for v in (D.num(r.get("noise_m")) for r in recs) if v is not None})
    if "measurement noise" in assumed:
        lines.append(assumed["measurement noise"])
    elif noise:
        lines.append("measurement noise " + ", ".join(f"{v:g}" for v in noise) + " m (standard deviation)")
    for key, what, unit in (("vehicle_mass_kg", "vehicle mass M", "kg"),
                            ("inner_stiffness_s2", "inner-loop stiffness K", "s^-2")):
        given = _given(inputs, key)
        if given:
            lines.append(f"{what} " + ", ".join(f"{v:g}" for v in given) + f" {unit} (given in the replay settings)")
        elif what in assumed:
            lines.append(assumed[what])
    return lines


def _assumption_box(lines: list[str]) -> str:
    if not lines:
        return ""
    return ('<div class="note"><b>This figure assumes</b><ul>' + "".join(f"<li>{H.esc(x)}</li>" for x in lines)
            + "</ul></div>")


def replay_section(inputs: D.ReportInputs, records: list[dict], figs, max_replays: int) -> str:
    """The whole replay section (``<section id="replay">``)."""
    body = []
    groups = D.replay_groups(inputs)
    picked = D.pick_replays(groups, max_replays)
    rrecs = D.replay_records(records)
    for g in picked:
        load = "unknown load" if g["load_kg"] is None else f"{g['load_kg']:g} kg"
        title = f"Replay: {Path(str(g['log'])).name}, scenario {g['scenario']}, {load}"
        fig = figs.add(F.replay_responses(g["traces"], release_t_s=g["release_t_s"], title=title),
                       f"replay_{Path(str(g['log'])).stem}_{g['scenario']}",
                       alt="replay", caption="Each controller's response and command on the identified plant, "
                                             "one pair of panels each, the autopilot dashed in every panel "
                                             "(seed's Figure 4.17).")
        body.append(H.figrow([fig, _assumption_box(assumptions_for(g, inputs, rrecs))]))
    assumed = list(dict.fromkeys(a for rf in inputs.results for a in (rf.doc.get("assumptions") or ())))
    if assumed:  # what the figures and tables below depend on without having been measured or given
        body.append(H.note("Assumed in these replays (logtool evaluate's warnings): " + "; ".join(assumed) + "."))
    if len(groups) > len(picked):
        body.append(H.note(f"One replay figure for each scenario and load (at most {max_replays}); the "
                           f"{len(groups) - len(picked)} other replays are in the tables below."))
    flagged = sorted({(Path(str(r.get("model"))).name, str(r.get("model_verdict"))) for r in rrecs
                      if r.get("model_verdict") in WARNED_VERDICTS})
    if flagged:
        body.append(H.note("Replays on models the identification did not accept (their verdict; see the model "
                           "section): " + ", ".join(f"{m} ({v})" for m, v in flagged)
                           + ". Their indices describe the model as much as the controllers."))
    if rrecs:
        body += replay_summary(rrecs, figs)
    if rrecs and len(rrecs) <= MAX_REPLAY_ROWS:
        body.append(replay_rows(rrecs))
    elif rrecs:
        body.append(H.note(f"The {len(rrecs)} replays one by one are in results.csv beside this page."))
    body += controller_settings(inputs, records)
    if not body:
        body.append(H.note("No replay in the results files."))
    return H.section("replay", "Replay", body)


def replay_summary(rrecs: list[dict], figs) -> list[str]:
    """Table 4.3's layout over the stable replays, their box plots, and the unstable replays."""
    body = []
    summary = D.replay_table(rrecs)
    body.append(H.table(
        ["Plant", "Scenario", "Controller", "Load (kg)", "Replays", "Stable"]
        + [METRIC_HEADERS[m] for m in D.METRICS],
        [(r["plant"], r["scenario"], H.swatch(F.controller_colour(r["controller"]), r["controller"]),
          r["load_kg"], r["replays"], r["stable"])
         + tuple(H.mean_sd(r[f"{m}_mean"], r[f"{m}_sd"], r[f"{m}_missing"]) for m in D.METRICS)
         for r in summary],
        caption="Replays (layout of the seed's Table 4.3): mean \u00b1 sample standard deviation over "
                "the stable replays only (identified plants: over the model files); unstable runs are "
                "listed below, never averaged", table_id="replay-summary",
        text_columns=(0, 1, 2)))
    stable = D.stable_replays(rrecs)
    boxes = []
    for m in BOX_METRICS:
        vals = D.box_values(stable, m)
        if any(v is not None for vs in vals.values() for v in vs):
            boxes.append(figs.add(F.box_plot(vals, m), f"replay_boxplot_{m}", alt=f"replay box plot of {m}",
                                  caption=f"{F.METRIC_LABELS[m]} of the stable replays, autopilot "
                                          "included: one box per load, each replay a point, the mean a "
                                          "diamond (seed's Figure 4.48)."))
    if boxes:
        body.append(H.figrow(boxes))
    bad = D.unstable_replays(rrecs)
    if bad:
        body.append(H.table(
            ["Plant", "Log / model", "Scenario", "Controller", "Load (kg)", "Reason", "From (s)", "Note"],
            [(str(r.get("plant") or "identified"), Path(str(r.get("log"))).name, str(r.get("scenario")),
              H.swatch(F.controller_colour(str(r.get("controller"))), str(r.get("controller"))),
              D.num(r.get("load_kg")), str(r.get("unstable_reason") or "diverged"),
              D.num(r.get("unstable_at_s") if r.get("unstable_at_s") is not None else r.get("diverged_at_s")),
              str(r.get("note") or "")) for r in bad],
            caption=f"Unstable replays ({len(bad)}): left out of the means and box plots above",
            table_id="unstable-replays", text_columns=(0, 1, 2, 3, 5, 7), wrap_columns=(7,)))
    return body


def replay_rows(rrecs: list[dict]) -> str:
    """Every replay, one row each."""
    order = F.controller_order([str(x.get("controller")) for x in rrecs])
    rows = [(Path(str(r.get("log"))).name + (f" ({r['model_verdict']} model)" if r.get("model_verdict")
                                             in WARNED_VERDICTS else ""),
             str(r.get("plant") or "identified"), str(r.get("scenario")),
             H.swatch(F.controller_colour(str(r.get("controller"))), str(r.get("controller"))),
             D.num(r.get("load_kg")), D.num(r.get("max_error_m")), D.num(r.get("steady_state_error_m")),
             D.num(r.get("compensation_time_s")), D.num(r.get("overshoot_pct")), D.num(r.get("iae")),
             "yes" if r.get("stable") else f"no ({r.get('unstable_reason') or 'diverged'})")
            for r in sorted(rrecs, key=lambda r: (str(r.get("log")), str(r.get("scenario")),
                                                  order.index(str(r.get("controller")))))]
    return H.table(["Log", "Plant", "Scenario", "Controller", "Load (kg)", "E_M (m)", "E_SS (m)",
                    "T_C (s)", "O_V (%)", "IAE (m s)", "Stable"], rows,
                   caption="Every replay (indices on the measured altitude)", table_id="replays",
                   text_columns=(0, 1, 2, 3, 10))


def controller_settings(inputs: D.ReportInputs, records: list[dict]) -> list[str]:
    """The controllers' parameters (the results files' config) and their compute cost (Table 4.4)."""
    body = []
    params = []
    for rf in inputs.results:
        cfg = rf.doc.get("config") or {}
        for name in F.controller_order([k for k, v in cfg.items() if isinstance(v, dict)]):
            if name in F.CONTROLLER_ORDER or name in {r.get("controller") for r in records}:
                text = ", ".join(f"{k}={short(v)}" for k, v in cfg[name].items())
                params.append((H.swatch(F.controller_colour(name), name), text, rf.path.name))
    if params:
        body.append(H.table(["Controller", "Parameters used", "Results file"], params,
                            caption="Controller parameters (the results files' config)",
                            table_id="controller-config", text_columns=(0, 1, 2), wrap_columns=(1,)))
    cost = D.compute_cost(records)
    if cost:
        body.append(H.table(["Controller", "Median time per step (us)", "Ratio to PID", "Records"],
                            [(H.swatch(F.controller_colour(c["controller"]), c["controller"]),
                              c["median_step_time_us"], c["ratio_to_pid"], c["records"]) for c in cost],
                            caption="Compute cost (layout of the seed's Table 4.4), measured on "
                                    "the machine that ran logtool evaluate", table_id="compute-cost"))
    elif records:
        body.append(H.note("Compute cost (Table 4.4): not measured (logtool evaluate --no-timing); "
                           "benchmarks/replay.py measures it."))
    return body


def short(v) -> str:
    """A parameter value for a table cell: numbers to 4 significant digits."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (int, float)):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(short(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {short(x)}" for k, x in v.items()) + "}"
    return str(v)


__all__ = ["replay_section", "replay_summary", "replay_rows", "controller_settings", "assumptions_for",
           "BOX_METRICS", "MAX_REPLAY_ROWS", "METRIC_HEADERS"]
