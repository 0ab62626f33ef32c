"""logtool report on the real outputs: identify and evaluate run on sample logs, then report.

Three sample flights keep this fast.  The content is checked against the
files the commands wrote: Table 4.3 against the results records, the box plot
against the controllers and loads present, the identification tables against
the model file, and each flight's four-panel figure against its log.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import sample_log_paths
from logtool.cli import app
from logtool.report import data as D, figures as F
from test_report import report_pages, report_tables, report_text

runner = CliRunner()


def _commands() -> set[str]:
    from typer.main import get_command

    from logtool.cli.app import COMMANDS

    # the lazily imported commands (cli/app.py COMMANDS) are not built until they run
    return set(COMMANDS) | set(get_command(app).commands)


def _pick_logs(n: int = 3) -> list[Path]:
    """Sample logs of different controllers and loads, first of each, ``n`` in all."""
    logs = sample_log_paths()
    if len(logs) < 2:
        pytest.skip("sample_logs/ has fewer than 2 logs (made by scripts/make_sample_logs.py)")
    missing = {"identify", "evaluate"} - _commands()
    if missing:
        pytest.skip(f"logtool {', '.join(sorted(missing))} not available yet")
    # Two loads of one controller and a second controller: boxes for 2 controllers, 2 loads.
    groups: dict[tuple[str, str], Path] = {}
    for p in logs:
        parts = p.stem.split("_")
        groups.setdefault((parts[0], parts[1] if len(parts) > 1 else ""), p)
    keys = sorted(groups)
    picked = []
    first = keys[0][0]
    picked += [groups[k] for k in keys if k[0] == first][:2]
    picked += [groups[k] for k in keys if k[0] != first][: max(0, n - len(picked))]
    if len(picked) < n:
        picked += [p for p in logs if p not in picked][: n - len(picked)]
    return picked[:n]


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    logs = _pick_logs(3)
    tmp = tmp_path_factory.mktemp("pipeline")
    model = tmp / "model.json"
    r = runner.invoke(app, ["identify", str(logs[0]), "--out", str(model)])
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(app, ["evaluate", *map(str, logs), str(model), "--out", str(tmp / "eval")])
    assert r.exit_code == 0, r.stderr
    results = tmp / "eval" / "results.json"
    r = runner.invoke(app, ["report", str(results), str(model), "--out", str(tmp / "report")])
    assert r.exit_code == 0, r.stderr
    return {"logs": logs, "model": model, "results": results, "report": tmp / "report"}


@pytest.mark.long  # the module's pipeline (identify, evaluate, report of the sample flights: about a minute)
def test_pipeline_tables_equal_the_files(pipeline):
    text = report_text(pipeline["report"])
    doc = json.loads(pipeline["results"].read_text())
    mdoc = json.loads(pipeline["model"].read_text())
    frames = report_tables(pipeline["report"])

    frecs = D.flight_records([{**r, "results_file": str(pipeline["results"])} for r in doc["records"]])
    assert frecs, "evaluate gave no flight record for the sample logs"
    t43 = frames["table-4-3"]
    assert len(t43) == len({(r["controller"], r["load_kg"]) for r in frecs})
    for _, row in t43.iterrows():
        recs = [r for r in frecs if r["controller"] == row["Controller"].strip()
                and r["load_kg"] == pytest.approx(row["Load (kg)"])]
        assert row["Flights"] == len(recs)
        vals = [r["steady_state_error_m"] for r in recs if r["steady_state_error_m"] is not None]
        if vals:
            got = float(re.match(r"\s*(-?\d+\.\d+)", str(row["E_SS (m)"])).group(1))
            np.testing.assert_allclose(got, np.mean(vals), atol=6e-4, err_msg=row["Controller"])

    fl = frames["flights"]
    assert sorted(fl["Flight log"]) == sorted(Path(f["log"]).name for f in doc["flights"])
    assert (fl["Log found"] == "yes").all()

    models = frames["models"]
    fit = mdoc["fit_percent"]["validation"]
    fit = fit["value"] if isinstance(fit, dict) else fit
    np.testing.assert_allclose(models["Fit, validation (%)"].iloc[0], fit, atol=6e-4)
    np.testing.assert_allclose(frames["dmc-0"]["p"].iloc[0], mdoc["dmc_tuning"]["p"])

    # every input's SHA-256 is in the footer
    assert D.sha256_file(pipeline["results"]) in text and D.sha256_file(pipeline["model"]) in text
    for f in doc["flights"]:
        assert f["sha256"] in text


@pytest.mark.long  # the module's pipeline
def test_pipeline_box_plot_has_a_box_per_controller_and_load(pipeline):
    doc = json.loads(pipeline["results"].read_text())
    frecs = D.flight_records(doc["records"])
    fig = F.box_plot(D.box_values(frecs, "max_error_m"), "max_error_m")
    boxes = {p.get_gid() for p in fig.axes[0].patches if (p.get_gid() or "").startswith("box|")}
    expected = {f"box|{r['controller']}|{'n/a' if r['load_kg'] is None else format(r['load_kg'], 'g')}"
                for r in frecs
                if r["max_error_m"] is not None}
    assert boxes == expected


@pytest.mark.long  # the module's pipeline
def test_pipeline_figures_per_flight(pipeline):
    figs = {p.name for p in (pipeline["report"] / "figures").glob("*.png")}
    for log in pipeline["logs"]:
        stem = log.stem
        assert f"flight_{stem}.png" in figs or "release_windows.png" in figs, (stem, figs)
    for suffix in ("validation", "residuals", "step", "rls"):
        assert f"model0_model_{suffix}.png" in figs


@pytest.mark.long  # the module's pipeline
def test_pipeline_flight_log_moved(pipeline, tmp_path):
    """A results file whose logs moved: rows and box plots stay, notes replace the time series."""
    doc = json.loads(pipeline["results"].read_text())
    for f in doc["flights"]:
        f["log"] = str(tmp_path / "moved" / Path(f["log"]).name)
    moved = tmp_path / "results.json"
    moved.write_text(json.dumps(doc))
    r = runner.invoke(app, ["report", str(moved), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    text = (tmp_path / "rep" / "index.html").read_text()
    assert text.count("no longer at its recorded path") == len(doc["flights"])
    assert (tmp_path / "rep" / "figures" / "boxplot_steady_state_error_m.png").exists()


@pytest.mark.long  # the module's pipeline
def test_pipeline_footer_checks_the_recorded_hashes(pipeline, tmp_path):
    text = (pipeline["report"] / "index.html").read_text()
    doc = json.loads(pipeline["results"].read_text())
    assert text.count("the file matches") >= len(doc["flights"])
    assert "HAS CHANGED" not in text
    # a log changed after the evaluation is flagged
    log = tmp_path / Path(doc["flights"][0]["log"]).name
    log.write_bytes(Path(doc["flights"][0]["log"]).read_bytes() + b"\0")
    doc["inputs"] = [{"path": str(log), "sha256": doc["flights"][0]["sha256"], "kind": "log"}]
    doc["flights"] = doc["flights"][:1]
    changed = tmp_path / "results.json"
    changed.write_text(json.dumps(doc))
    r = runner.invoke(app, ["report", str(changed), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    assert "THE FILE HAS CHANGED since" in (tmp_path / "rep" / "index.html").read_text()


def test_demo_report_is_small_and_complete():
    """The committed demo report (make demo) stays under its 10 MB budget (issue 23: all pages, BokehJS once,
    the fleet dashboard) and holds every section; a page per flight and per model file."""
    root = Path(__file__).resolve().parents[1] / "reports" / "demo"
    if not (root / "index.html").exists():
        pytest.skip(f"{root}/index.html is absent: run `make demo` to make it")
    size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert size < 10_000_000, f"demo report is {size / 1e6:.2f} MB"
    # BokehJS once (interactive.BUNDLES in static/), whichever page (the fleet dashboard too) loads it
    from logtool.report.interactive import BUNDLES

    bokeh_js = sorted(str(p.relative_to(root)) for p in root.rglob("bokeh*.js"))
    assert len(bokeh_js) == len(BUNDLES) and all(n.startswith("static/") for n in bokeh_js), bokeh_js
    # make demo's screenshots of the four pages at 1400 px (scripts/screenshots.py); README shows the index's
    for key in ("index", "flight", "identification", "fleet"):
        png = (root / f"screenshot-{key}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(png[16:20], "big") == 1400, key
    assert "](reports/demo/screenshot-index.png)" in (root.parents[1] / "README.md").read_text()
    # a page is its tables and decimated plot data (flightview.MAX_POINTS a line): well under 1 MB each
    big = {str(p.relative_to(root)): p.stat().st_size for p in root.rglob("*.html") if p.stat().st_size > 1_000_000}
    assert not big, big
    if not (root / "flights").is_dir():
        pytest.skip(f"{root} is the one-page report of before issue 23: run `make demo` to remake it")
    text = (root / "index.html").read_text()
    for section in ('id="overview"', 'id="boxplots"', 'id="flights-detail"', 'id="replay"',
                    'id="table-4-3"', 'id="inputs"'):
        assert section in text, section
    pages = report_pages(root)
    assert len([n for n in pages if n.startswith("flights/")]) == len(list((root.parents[1] / "sample_logs").glob("*.bin")))
    figures = {p.name for p in (root / "figures").glob("*.png")}
    # every figure of the report's own pages (not the fleet dashboard's, fleet/) is on a page
    own = "".join(text for name, text in pages.items() if not name.startswith("fleet/"))
    assert len(set(re.findall(r'<img src="([^"]+)"', own))) == len(figures)


@pytest.mark.long  # a real log end to end (about 30 s); test_shared_corpus's fast form runs one
@pytest.mark.filterwarnings("ignore::logtool.errors.LogDamageWarning")
def test_real_log_without_release_end_to_end(tmp_path):
    """A real ALT_HOLD log (no load on board): the report lists it, draws it, explains the gaps."""
    from conftest import real_log

    log = real_log("copter-3.3-althold.bin")
    if {"identify", "evaluate"} - _commands():
        pytest.skip("logtool identify/evaluate not available")
    r = runner.invoke(app, ["identify", str(log), "--out", str(tmp_path / "m.json")])
    assert r.exit_code == 0, r.stderr
    # --force: the log's position loop is refused (its command barely moves), and evaluate says so and
    # replays only when told to (tests/test_evaluate_tracks.py)
    r = runner.invoke(app, ["evaluate", str(tmp_path / "m.json"), str(log), "--controller", "pid",
                            "--load", "0.3", "--force", "--out", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(app, ["report", str(tmp_path / "ev"), str(tmp_path / "m.json"),
                            "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.stderr
    text = report_text(tmp_path / "rep")
    assert "copter-3.3-althold.bin" in text and "ArduCopter V3.3-dev" in text
    assert "no load-release event in the log" in text  # evaluate's skip reason, shown
    assert "no release in this flight" in text
    figs = {p.name for p in (tmp_path / "rep" / "figures").glob("*.png")}
    assert "flight_copter-3.3-althold.png" in figs and "model0_m_validation.png" in figs


def _visible_text(page: str) -> str:
    """A page's text as a reader sees it: no script, no style, no tag, entities decoded."""
    import html

    page = re.sub(r"<(script|style)\b.*?</\1>", " ", page, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


@pytest.mark.long  # a real log end to end (about 30 s)
@pytest.mark.filterwarnings("ignore::logtool.errors.LogDamageWarning")
def test_real_log_report_has_no_na_where_the_log_has_the_data(tmp_path):
    """identify + evaluate + report on a real ALT_HOLD log as a new user runs them (no sidecar, no --controller,
    no --load, no release in the log): no page says "n/a"; what the log does not hold is said in words
    ("load not given", "the autopilot's own"), and its time line, models and replays are shown (issue 23)."""
    from conftest import real_log

    log = real_log("copter-3.3-althold.bin")
    if {"identify", "evaluate"} - _commands():
        pytest.skip("logtool identify/evaluate not available")
    for args in (["identify", str(log), "--out", str(tmp_path / "m.json")],
                 # --force: evaluate's own remedy for the refused position loop (the command barely moves)
                 ["evaluate", str(tmp_path / "m.json"), str(log), "--force", "--out", str(tmp_path / "ev")],
                 ["report", str(tmp_path / "ev"), str(tmp_path / "m.json"), "--out", str(tmp_path / "rep")]):
        r = runner.invoke(app, args)
        assert r.exit_code == 0, (args[0], r.stderr)
    pages = report_pages(tmp_path / "rep")
    assert {"index.html", "flights/copter-3.3-althold.html", "models/m.html", "replay.html"} <= set(pages)
    for name, page in pages.items():
        text = _visible_text(page)
        found = [text[max(0, m.start() - 80):m.end() + 20] for m in re.finditer(r"\bn/a\b", text)]
        assert not found, f"{name}: {found[:3]}"
    flight = _visible_text(pages["flights/copter-3.3-althold.html"])
    # the log's data on its page: firmware, modes (../shared/logs/README.md: STABILIZE, ALT_HOLD), the assumed mass
    for needle in ("ArduCopter V3.3-dev", "ALT_HOLD", "STABILIZE", "0.55 kg assumed", "load not given",
                   "model caution", "replay E_M after a 0.3 kg dropoff: AUTOPILOT"):
        assert needle in flight, needle
    assert pages["flights/copter-3.3-althold.html"].count("data-root-id=") == 1  # the panels; no release window
