"""The fleet dashboard (``logtool fleet report``): a chart per fleet metric, the flagged vehicles, the flight pages.

The dataset is written here row by row (no simulation: a second), through the dataset's own
writer (:func:`logtool.fleet.dataset.fragments`, ``stage``, ``commit_batch``): 4 vehicles, one
flight a day for 8 days, every metric of the fleet metric table near a constant (0.2 % noise),
except two drifts made on purpose, ``v2``'s battery resistance (+15 % of its first value a day,
relative threshold 25 %) and ``v3``'s motor divergence (+5 us a day, absolute threshold 20 us),
so the drift test flags exactly ``(v2, battery_res_ohm)`` and ``(v3, motor_divergence_us)``.
``esc_divergence_rpm`` is never logged (its chart says so), one log of ``v1`` holds two boots,
and one flight of ``v4`` has no UTC time (a page, no point).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import html as htmllib
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bokeh.models import HoverTool, Legend, TapTool
from typer.testing import CliRunner

from logtool.cli import app
from logtool.fleet import metrics as M
from logtool.fleet import trends as T
from logtool.fleet.dataset import Dataset, fragments, manifest_bytes, stage
from logtool.report import fleet_charts as C
from logtool.report import interactive
from logtool.report.fleet import _read_dataset, build_fleet_report

runner = CliRunner()
VEHICLES = ("v1", "v2", "v3", "v4")
DAYS = 8
T0 = dt.datetime(2026, 3, 2, 9, 0, tzinfo=dt.timezone.utc)
FLAGGED = {("v2", "battery_res_ohm"), ("v3", "motor_divergence_us")}
NEVER_LOGGED = "esc_divergence_rpm"


def _value(m: M.FleetMetric, vehicle: str, day: int, rng) -> float | int | None:
    """The made-up value of metric ``m`` (module docstring)."""
    if m.name == NEVER_LOGGED:
        return None
    if m.dtype == "int64":
        return 0
    base = 1.0 + 0.1 * M.FLEET_METRICS.index(m)
    if (vehicle, m.name) == ("v2", "battery_res_ohm"):
        return 0.03 * (1.0 + 0.15 * day)
    if (vehicle, m.name) == ("v3", "motor_divergence_us"):
        return 2.0 + 5.0 * day
    return float(base * (1.0 + rng.normal(0.0, 0.002)))


def _log_rows(vehicle: str, day: int, boots: int, rng, utc: bool = True) -> dict:
    """One log's rows in every table (``boots`` boots, an hour apart)."""
    name = f"{vehicle}-d{day}.bin"
    h = hashlib.sha256(name.encode()).hexdigest()  # as a log's SHA-256 looks
    out: dict = {"flights": [], "models": [], "releases": [], "events": []}
    for b in range(1, boots + 1):
        start = T0 + dt.timedelta(days=day, hours=VEHICLES.index(vehicle) + b - 1) if utc else None
        key = {"log_hash": h, "vehicle": vehicle, "date": start.date() if utc else None, "boot": b}
        vals = {m.name: _value(m, vehicle, day, rng) for m in M.FLEET_METRICS}
        out["flights"].append(dict(key, log_path=f"/logs/{vehicle}/{name}", log_name=name, start_utc=start,
                                   start_utc_source="gps" if utc else "none", duration_s=60.0,
                                   firmware="ArduCopter V4.5.0 (test)", vehicle_type="copter",
                                   modes=["STABILIZE", "ALT_HOLD"], n_events=2,
                                   **{m.name: vals[m.name] for m in M.FLEET_METRICS if m.table == "flights"}))
        out["models"].append(dict(key, start_utc=start, input="CTUN.DAlt", output="CTUN.Alt", stable=True,
                                  beats_static_baseline=True, verdict="accepted", verdict_reasons=["ok: test"],
                                  **{m.name: vals[m.name] for m in M.FLEET_METRICS if m.table == "models"}))
        for signal in ("filtered", "measured"):
            out["releases"].append(dict(key, start_utc=start, release_index=0, release_t_s=26.0, signal=signal,
                                        **{m.name: vals[m.name] for m in M.FLEET_METRICS
                                           if m.table == "releases"}))
        out["events"] += [dict(key, t_s=3.0, kind="ev", name="ARMED", value=10),
                          dict(key, t_s=26.0, kind="ev", name="GRIPPER_RELEASE", value=47)]
    return out


def _write_dataset(root: Path) -> Path:
    ds = Dataset.open(root, create=True)
    rng = np.random.default_rng(3)
    logs = [_log_rows(v, d, 2 if (v, d) == ("v1", DAYS - 1) else 1, rng) for v in VEHICLES for d in range(DAYS)]
    logs.append(_log_rows("v4", DAYS, 1, rng, utc=False))
    rows = {t: [r for log in logs for r in log[t]] for t in ("flights", "models", "releases", "events")}
    manifest = [{"log_hash": log["flights"][0]["log_hash"], "log_path": log["flights"][0]["log_path"],
                 "size_bytes": 1000, "mtime_ns": 0, "vehicle": log["flights"][0]["vehicle"], "status": "reviewed",
                 "batch": "b0"} for log in logs]
    names = stage(ds.staging, "b0", fragments(rows), manifest_bytes(manifest))
    ds.commit_batch("b0", names)
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return _write_dataset(tmp_path_factory.mktemp("fleetds") / "ds")


@pytest.fixture(scope="module")
def report(dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fleetreport") / "report"
    r = runner.invoke(app, ["fleet", "report", str(dataset), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def charts(dataset) -> dict:
    d = _read_dataset(dataset)
    drifts = T.drift_table(d["frames"])
    pts = C.points_frame(d["flights"], d["frames"])
    return {"pts": pts, "drifts": drifts, "charts": dict((m.name, f) for m, f in C.dashboard_charts(pts, drifts))}


def _legend(fig) -> dict:
    """``{label: [renderer, ...]}`` of a chart's legend."""
    (legend,) = fig.select(type=Legend)
    return {item.label["value"]: item.renderers for item in legend.items}


def test_the_made_drifts_are_the_flagged_ones(charts):
    """The dataset's premise (module docstring), which the other tests lean on."""
    assert {(d.vehicle, d.metric) for d in charts["drifts"] if d.flagged} == FLAGGED


@pytest.mark.parametrize("metric", [m.name for m in M.FLEET_METRICS])
def test_one_chart_per_fleet_metric_row(metric, report, charts):
    """Every row of the fleet metric table has its chart (its place in the page, and a Bokeh figure
    with a static PNG where a flight has a value)."""
    page = (report / "index.html").read_text()
    assert page.count(f'id="chart-{metric}"') == 1
    fig = charts["charts"][metric]
    if metric == NEVER_LOGGED:
        assert fig is None and f"no flight has a value of {metric}" in page
        assert not (report / "figures" / f"trend_{metric}.png").exists()
        return
    assert fig is not None and fig.name == f"trend|{metric}"
    assert f'"name":"trend|{metric}"' in page  # embedded in the page
    assert (report / "figures" / f"trend_{metric}.png").stat().st_size > 1000
    assert f'src="figures/trend_{metric}.png"' in page  # the static image, for readers without JavaScript
    n = int(charts["pts"][metric].notna().sum())
    assert n == len(VEHICLES) * DAYS + 1, "every flight with a UTC time is a point (v1's last log: 2 boots)"


def test_the_charts_follow_the_table_the_metrics_without_values_last(report):
    page = (report / "index.html").read_text()
    ids = re.findall(r' id="([^"]+)"', page)
    assert len(ids) == len(set(ids)), sorted({i for i in ids if ids.count(i) > 1})  # each id once in the page
    order = re.findall(r'<div class="chart" id="chart-(\w+)">', page)
    assert order == [m.name for m in M.FLEET_METRICS if m.name != NEVER_LOGGED] + [NEVER_LOGGED]
    # every flight's row is there (the charts' points lead to the same pages), folded away
    assert re.search(r'<details><summary>every flight \(%d rows[^<]*</summary><div class="sortable">'
                     r'<div class="wide"><table id="flights">' % (len(VEHICLES) * DAYS + 2), page)


def test_the_charts_share_one_time_axis(charts):
    figs = [f for f in charts["charts"].values() if f is not None]
    assert len({id(f.x_range) for f in figs}) == 1 and figs[0].x_range.name == "fleet_time"
    x = charts["pts"]["x"]
    assert figs[0].x_range.start < x.min() and figs[0].x_range.end > x.max()


def test_flagged_vehicles_are_drawn_in_colour_and_named(charts):
    colours = C.vehicle_colours(["v2", "v3"])
    assert colours == {"v2": C.OKABE_ITO[0], "v3": C.OKABE_ITO[1]}
    for metric, fig in charts["charts"].items():
        if fig is None:
            continue
        legend = _legend(fig)
        assert set(legend) == {"other vehicles", *(lab for lab in legend if lab.split(":")[0] in colours)}
        for v, colour in colours.items():
            (label,) = [lab for lab in legend if lab.split(":")[0] == v]
            line = legend[label][0]
            if (v, metric) in FLAGGED:  # bold, its drift in the legend, its dashed Theil-Sen line
                assert label.startswith(f"{v}: drift +") and line.glyph.line_width > 2
                assert [r.glyph.line_dash for r in legend[label][2:]] == [[6]]  # Bokeh's "dashed"
            else:
                assert label == v and line.glyph.line_width < 2
            assert line.glyph.line_color == colour
        grey = legend["other vehicles"]
        assert grey[0].glyph.line_color == C.GREY and len(grey[0].data_source.data["xs"]) == 2  # v1 and v4
        shown = [v for v, on in zip(charts["pts"]["vehicle"], grey[1].view.filter.booleans) if on]
        assert set(shown) == {"v1", "v4"}


def test_the_flagged_vehicles_are_named_in_the_page(report):
    page = (report / "index.html").read_text()
    assert "drift flagged on: v2, v3" in page
    assert '"label":{"type":"value","value":"v2: drift +' in page
    assert '"label":{"type":"value","value":"v3: drift +' in page


def test_every_point_opens_an_existing_flight_page(report, charts):
    page = (report / "index.html").read_text()
    assert f'"url":"{C.FLIGHT_URL}"' in page and '"same_tab":true' in page
    for metric, fig in charts["charts"].items():
        if fig is None:
            continue
        (tap,) = fig.select(type=TapTool)
        (hover,) = fig.select(type=HoverTool)
        assert set(tap.renderers) == set(hover.renderers) and tap.callback.url == C.FLIGHT_URL
        for r in tap.renderers:  # the points each renderer draws: its view's rows with a value
            data, f = r.data_source.data, r.view.filter
            rows = [i for i in range(len(data["x"])) if np.isfinite(data[metric][i])
                    and (f.booleans[i] if hasattr(f, "booleans") else data["vehicle"][i] == f.group)]
            assert rows, (metric, r)
            for i in rows:
                url = C.FLIGHT_URL.replace("@log_hash", data["log_hash"][i])
                assert (report / url).is_file(), url
        labels = dict(hover.tooltips)
        assert {"vehicle", "date", metric, "log"} <= set(labels)
    hashes = set(re.findall(r'"([0-9a-f]{64})"', page))  # the hashes the page's data carries
    pages = {p.stem for p in (report / "flights").glob("*.html")}
    assert hashes and hashes <= pages
    assert len(pages) == len(VEHICLES) * DAYS + 1 and len(hashes) == len(pages) - 1  # v4's flight without UTC


def test_the_drift_table_is_sortable_with_the_flagged_rows_first(report):
    page = (report / "index.html").read_text()
    assert C.SORT_SCRIPT in page
    for table_id in ("drift", "fleet", "flights"):
        assert f'<div class="sortable"><div class="wide"><table id="{table_id}">' in page, table_id
    (drift,) = pd.read_html(report / "index.html", attrs={"id": "drift"})
    flags = drift["flagged"].tolist()
    assert flags[:2] == ["yes", "yes"] and set(flags[2:]) == {"no"}
    assert set(zip(drift["vehicle"][:2], drift["metric"][:2])) == FLAGGED
    assert len(drift) == len(VEHICLES) * len(T.metrics()) - len(VEHICLES)  # every series but the unlogged one
    # the numbers as the drift test gives them (4 significant digits), one click from the chart
    by = {(d["vehicle"], d["metric"]): d for d in drift.to_dict("records")}
    np.testing.assert_allclose(by[("v3", "motor_divergence_us")]["slope per day"], 5.0, rtol=1e-3,
                               err_msg="the slope of the 2 + 5 us/day line")
    assert '<a href="#chart-battery_res_ohm">battery_res_ohm</a>' in page


def test_a_flight_page_holds_the_flight(report, dataset):
    """v2's flight of day 3: its metrics with units, log, firmware, releases, events and the drift flag."""
    d = _read_dataset(dataset)
    flight = d["flights"][(d["flights"]["vehicle"] == "v2") & (d["flights"]["log_name"] == "v2-d3.bin")].iloc[0]
    text = (report / "flights" / f"{flight['log_hash']}.html").read_text()
    for field in ("v2", flight["log_path"], flight["log_hash"], "ArduCopter V4.5.0 (test)", "GRIPPER_RELEASE"):
        assert htmllib.escape(field) in text, field
    rows = dict(re.findall(r'<a href="../index.html#chart-(\w+)">\w+</a></td><td class="n">([^<]+)</td>', text))
    for m in M.FLEET_METRICS:
        if m.table == "flights" and m.name != NEVER_LOGGED:
            assert float(rows[m.name]) == pytest.approx(float(flight[m.name]), rel=1e-5), m.name
    assert f"<td>{htmllib.escape(M.FLEET_METRICS[0].unit)}</td>" in text
    assert '<b class="flag">drift</b>: change +' in text and "drift flagged on v2: battery_res_ohm" in text
    assert re.search(r"<th>max_error_m</th>.*<td>filtered</td>", text, re.S)
    assert '<link rel="stylesheet" href="style.css">' in text and (report / "flights" / "style.css").is_file()
    two = (report / "flights" / f"{d['flights'][d['flights']['log_name'] == f'v1-d{DAYS - 1}.bin'].iloc[0]['log_hash']}"
           ".html").read_text()
    assert 'id="boot1"' in two and 'id="boot2"' in two


def test_the_report_reaches_nothing_outside_its_folder(report):
    """Every ``src`` and ``href`` of the dashboard and of a flight page is a file of the folder (or an anchor)."""
    for page in [report / "index.html", next((report / "flights").glob("*.html"))]:
        text = page.read_text()
        for ref in re.findall(r'(?:src|href)="([^"]*)"', text):
            if ref.startswith("#") or ref == "data:,":
                continue
            assert "://" not in ref and not ref.startswith("/"), (page.name, ref)
            assert (page.parent / ref.split("#")[0]).resolve().is_file(), (page.name, ref)
    assert all((report / n).is_file() for n in interactive.static_files())


@pytest.mark.long  # a fleet report built twice (about 25 s)
def test_the_report_is_the_same_bytes_twice(dataset, report, tmp_path):
    again = tmp_path / "again"
    build_fleet_report(dataset, again, command=["logtool", "fleet", "report", str(dataset), "--out",
                                                str(report)])
    files = sorted(p.relative_to(report) for p in report.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    differ = [str(f) for f in files if (report / f).read_bytes() != (again / f).read_bytes()]
    assert not differ, differ
