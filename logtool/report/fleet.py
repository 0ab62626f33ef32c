"""The fleet report: per-vehicle trends, the drift flags, the fleet table, failures, each flight.

:func:`build_fleet_report` reads a flight dataset (:mod:`logtool.fleet.query`),
runs the drift test of :mod:`logtool.fleet.trends` and writes, atomically,
into ``out_dir``: ``index.html`` (self-contained: figures embedded), the
figures as PNG files in ``figures/``, ``drift.json`` (the list of
``{vehicle, metric, slope_per_day, ci_low, ci_high, flagged, ...}``, one entry
per vehicle and metric tested) and ``flights/<log hash>.html``, each
flight's own review (its rows in every table), linked from the page.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from .._jsonio import atomic_dir, check_output_dir, to_jsonable
from ..errors import OutputError
from ..fleet import trends as T
from ..fleet.query import connect
from .figures import _new_figure, to_png
from .html import Raw, esc, figrow, figure, note, page, section, table

_PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf"]


def trend_figure(series: dict, metric: T.Metric, drifts: dict, t0) -> bytes:
    """One metric over time, one line per vehicle; flagged vehicles bold with their Theil-Sen line."""
    fig = _new_figure(6.4, 3.0, margins_in=(0.75, 1.35, 0.35, 0.5))
    ax = fig.add_subplot(1, 1, 1)
    for k, (vehicle, (days, values)) in enumerate(sorted(series.items())):
        colour = _PALETTE[k % len(_PALETTE)]
        d = drifts.get(vehicle)
        flagged = bool(d and d.flagged)
        ax.plot(days, values, marker="o", ms=3 if flagged else 2, lw=1.6 if flagged else 0.6,
                alpha=1.0 if flagged else 0.55, color=colour,
                label=f"{vehicle} (flagged)" if flagged else vehicle, gid=f"trend|{metric.name}|{vehicle}")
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
    return [{k: (None if v is None or (isinstance(v, float) and not np.isfinite(v)) else v)
             for k, v in r.items()} for r in df.to_dict("records")]


def _flight_page(boots: list, models: list, releases: list, events: list) -> str:
    """One log's page: each boot's flight row, its model, release indices and events."""
    def kv(d: dict) -> str:
        return table(["field", "value"], [(k, Raw(esc(v)) if not isinstance(v, (int, float)) or isinstance(v, bool)
                                           else v) for k, v in d.items()], text_columns=(0, 1))

    parts = []
    for f in boots:
        b = f["boot"]
        tag = f" (boot {b})" if len(boots) > 1 else ""
        parts.append((f"flight{b}", "Flight" + tag, [kv({k: (str(v) if k == "start_utc" else v) for k, v in f.items()})]))
        for m in (m for m in models if m["boot"] == b):
            parts.append((f"model{b}", "Identified model" + tag, [kv({k: (str(v) if k == "start_utc" else v)
                                                                       for k, v in m.items()})]))
        rel = [r for r in releases if r["boot"] == b]
        if rel:
            cols = ["release_index", "release_t_s", "signal", "reference_m", "max_error_m", "steady_state_error_m",
                    "compensation_time_s", "overshoot_pct", "iae_m_s", "ise_m2_s", "itae_m_s2", "control_effort_m",
                    "note"]
            parts.append((f"releases{b}", "Load releases: the seed's indices (section 4.5.2)" + tag, [
                table(cols, [[r.get(c) for c in cols] for r in rel], text_columns=(2, 12))]))
        ev = [e for e in events if e["boot"] == b]
        if ev:
            parts.append((f"events{b}", "Events" + tag, [table(["t (s)", "kind", "name", "value"], [
                (e["t_s"], e["kind"], e["name"], e["value"]) for e in ev], text_columns=(1, 2))]))
    flight = boots[0]
    name = flight.get("log_name") or flight.get("log_path") or ""
    sections = [(i, t, section(i, t, b)) for i, t, b in parts]
    return page(title=f"Flight {name}", subtitle=f"vehicle {flight.get('vehicle')}, {flight.get('start_utc')} UTC",
                sections=sections, footer='<a href="../index.html">fleet report</a>')


def _read_dataset(dataset) -> dict:
    """The dataset's tables (DataFrames), trend frames and usable-model counts."""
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
            "frames": T.trend_frames(con),
            "n_usable": con.execute(f"SELECT vehicle, count(*) FROM models WHERE {T.usable_models_sql()} "
                                    "GROUP BY vehicle").fetchall(),
        }
    finally:
        con.close()


def _trend_figures(frames: dict, by_vm: dict, t0) -> list[tuple[str, bytes, T.Metric]]:
    figs: list[tuple[str, bytes, T.Metric]] = []
    for m in T.metrics():
        f = frames.get(m.name)
        if f is None or not len(f) or t0 is None:
            continue
        series = {}
        for vehicle, g in f.groupby("vehicle", sort=True):
            series[str(vehicle)] = ((g["start_utc"] - t0).dt.total_seconds().to_numpy(float) / 86400.0,
                                    g["value"].to_numpy(float))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", module="matplotlib")
            png = trend_figure(series, m, {v: by_vm.get((v, m.name)) for v in series}, t0)
        figs.append((f"trend_{m.name}.png", png, m))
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
                           Raw("<b>FLAGGED</b>") if flags else "no", ", ".join(flags) or "-"))
    return table(["vehicle", "flights", "first date", "last date", "models", "models trended", "failures",
                  "drift", "drifting metrics"], fleet_rows, table_id="fleet", text_columns=(0, 2, 3, 7, 8),
                 wrap_columns=(8,))


def _drift_parts(drifts: list) -> list[str]:
    """The drift section: the test's method, the drift table, the metrics' thresholds."""
    drift_rows = [(d.vehicle, d.metric, d.n_points, d.span_days, d.slope_per_day, d.ci_low, d.ci_high, d.change,
                   d.threshold, d.threshold_kind, Raw("<b>yes</b>") if d.flagged else "no", d.reason)
                  for d in drifts]
    drift_html = table(["vehicle", "metric", "flights", "span (days)", "slope per day", "CI low", "CI high",
                        "change over span", "threshold", "threshold kind", "flagged", "test"], drift_rows,
                       table_id="drift", text_columns=(0, 1, 9, 10, 11), wrap_columns=(11,))
    method = note(
        "Drift test: Theil-Sen slope (scipy.stats.theilslopes) with its 95 % confidence interval, days from the "
        f"fleet's first flight. Flagged when the interval excludes 0 and the change over the span reaches the "
        f"metric's threshold (relative: a fraction of the fitted starting value; absolute: in the metric's unit). "
        f"At least {T.MIN_POINTS} flights over {T.MIN_SPAN_DAYS:g} days. Model trends use only identified, stable "
        "models that beat the static baseline and are not rejected; release trends the filtered altitude at the "
        "first release of each flight.")
    thresholds = table(["metric", "source", "unit", "threshold", "kind"],
                       [(m.name, f"{m.table}.{m.column}", m.unit, m.threshold, m.kind) for m in T.metrics()],
                       text_columns=(0, 1, 2, 4))
    return [method, drift_html, thresholds]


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
    return table(["vehicle", "start (UTC)", "log", "boot", "duration (s)", "hover throttle", "BAT.Res (Ohm)",
                  "DC gain", "validation fit (%)", "model verdict", "E_M (m)", "T_C (s)"], flight_rows,
                 table_id="flights", text_columns=(0, 1, 2, 9))


def build_fleet_report(dataset: str | os.PathLike, out_dir: str | os.PathLike, *,
                       command: Sequence[str] = ()) -> dict:
    """Write the fleet report of ``dataset`` into ``out_dir``; returns a summary (flagged vehicles, counts)."""
    check_output_dir(out_dir, kind="fleet-report")  # before the work, not after it (a link, a user's folder)
    d = _read_dataset(dataset)
    flights, failures, frames = d["flights"], d["failures"], d["frames"]
    drifts = T.drift_table(frames)
    flagged = T.flagged_vehicles(drifts)
    by_vm = {(x.vehicle, x.metric): x for x in drifts}
    starts = [f["start_utc"].min() for f in frames.values() if len(f)]
    t0 = min(starts) if starts else None
    vehicles = sorted(set(flights["vehicle"]) | set(failures["vehicle"]))
    figs = _trend_figures(frames, by_vm, t0)
    trend_html = [figrow([figure(png, alt=m.title, caption=f"{m.title} ({m.unit}); dashed: Theil-Sen line of a "
                                 "flagged vehicle", filename=name) for name, png, m in figs])] if figs else \
        [note("no flight has a UTC start time: no trends")]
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
              + '<p>beside this page: <a href="drift.json">drift.json</a>, figures/, flights/</p>')
    html = page(title="logtool fleet report", subtitle=subtitle, footer=footer, sections=[
        ("fleet", "Fleet", section("fleet", "Fleet", [_fleet_table(d, vehicles, drifts)])),
        ("drift", "Drift", section("drift", "Drift flags", _drift_parts(drifts))),
        ("trends", "Trends", section("trends", "Trends per vehicle", trend_html)),
        ("failures", "Failures", section("failures", "Failures", [fail_html])),
        ("flights", "Flights", section("flights", "Flights", [_flights_table(flights, d["models"],
                                                                               d["releases"])])),
    ])
    by_log: dict = {}
    for name in ("flights", "models", "releases", "events"):
        for r in _records(d[name]):
            by_log.setdefault(r["log_hash"], {}).setdefault(name, []).append(r)
    try:
        _write(out_dir, html, figs, drifts, by_log)
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write the fleet report to {out_dir}: {exc.strerror or exc}") from None
    return {"flights": n_f, "vehicles": vehicles, "failures": len(failures), "flagged": flagged,
            "drift": [x.to_dict() for x in drifts], "out": str(out_dir)}


def _write(out_dir, html, figs, drifts, by_log: dict) -> None:
    """Everything into ``out_dir``, replaced as a whole only once all is written."""
    with atomic_dir(out_dir, kind="fleet-report") as tmp:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report is for reading
        (tmp / "figures").mkdir()
        (tmp / "flights").mkdir()
        for name, png, _ in figs:
            (tmp / "figures" / name).write_bytes(png)
        (tmp / "index.html").write_text(html, encoding="utf-8")
        (tmp / "drift.json").write_text(json.dumps(to_jsonable([d.to_dict() for d in drifts]), indent=1,
                                                   allow_nan=False) + "\n", encoding="utf-8")
        for h, rows in by_log.items():  # one page per log, its boots in order
            if "flights" not in rows:
                continue
            text = _flight_page(rows["flights"], rows.get("models", []), rows.get("releases", []),
                                rows.get("events", []))
            (tmp / "flights" / f"{h}.html").write_text(text, encoding="utf-8")


__all__ = ["build_fleet_report", "trend_figure"]
