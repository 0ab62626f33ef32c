"""logtool report on synthetic results and model files (docs/formats.md keys), figure by figure.

The files here are built by hand with the keys of docs/formats.md (model files of
schema version 1, which the reader migrates), so
these tests do not depend on identify/evaluate; tests/test_report_pipeline.py
runs the real commands on sample logs.
"""

from __future__ import annotations

import json
import re
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_rgba

from logtool._jsonio import write_json
from logtool.errors import SchemaError
from logtool.report import build_report, figures as F, data as D

CONTROLLERS = ["pid", "mrac", "admc", "admc-smooth"]
LOADS = [0.3, 0.4]


def make_results(folder: Path, *, n_per_group: int = 3, seed: int = 1, log_paths=None,
                 name: str = "results.json", controllers=CONTROLLERS) -> Path:
    """A results file with flights controller x load x n, plus replays and traces."""
    rng = np.random.default_rng(seed)
    records, flights, inputs, traces = [], [], [], []
    k = 0
    for ctrl in controllers:
        for load in LOADS:
            for j in range(n_per_group):
                log = str(log_paths[k % len(log_paths)]) if log_paths else f"/nonexistent/{ctrl}_{load}_{j}.bin"
                k += 1
                rel = 30.0 + j
                flights.append({"log": log, "sha256": f"{k:064x}", "firmware": "ArduCopter V4.6.2",
                                "duration_s": 60.0 + j, "controller": ctrl, "load_kg": load,
                                "release_events": [{"t_s": rel, "source": "RCOU.C9", "pwm_before": 1100.0,
                                                    "pwm_after": 1900.0, "altitude_m": 5.0}]})
                inputs.append({"path": log, "sha256": f"{k:064x}", "kind": "log"})
                for signal in ("measured", "filtered"):
                    records.append({
                        "source": "flight", "log": log, "model": None, "controller": ctrl,
                        "load_kg": load, "scenario": "flight", "signal": signal, "release_t_s": rel,
                        "reference_m": 5.0, "max_error_m": float(rng.uniform(0.2, 1.4)),
                        "steady_state_error_m": float(rng.uniform(0.0, 1.0)),
                        "compensation_time_s": None if (ctrl == "pid" and j == 2 and load == 0.4)
                        else float(rng.uniform(0.3, 5.0)),
                        "overshoot_pct": float(rng.uniform(0, 25)), "iae": float(rng.uniform(1, 3)),
                        "ise": 1.0, "itae": 2.0, "control_effort": 0.5, "step_time_us": None,
                        "stable": True, "diverged_at_s": None, "note": ""})
    t = np.arange(0, 20, 0.1)
    for ctrl in CONTROLLERS:
        for rep in range(4):
            records.append({
                "source": "replay", "log": "/nonexistent/pid_0.3_0.bin", "model": "m.json",
                "controller": ctrl, "load_kg": 0.3, "scenario": "drop", "signal": "simulated",
                "release_t_s": 5.0, "reference_m": 5.0, "max_error_m": 0.3, "steady_state_error_m": 0.01,
                "compensation_time_s": 1.5, "overshoot_pct": 3.0, "iae": 0.4, "ise": 0.1, "itae": 0.9,
                "control_effort": 0.2, "step_time_us": {"pid": 10.0, "mrac": 15.0, "admc": 80.0,
                                                        "admc-smooth": 85.0}[ctrl] + rep,
                "stable": True, "diverged_at_s": None, "note": ""})
        y = 5.0 + 0.4 * np.exp(-(t - 5) / (1 + CONTROLLERS.index(ctrl))) * (t >= 5)
        traces.append({"log": "/nonexistent/pid_0.3_0.bin", "controller": ctrl, "scenario": "drop",
                       "load_kg": 0.3, "t_s": t.tolist(), "reference_m": [5.0] * t.size,
                       "output_m": y.tolist(), "command_m": (10 - y).tolist()})
    payload = {"logtool_version": "0.1.0", "command": ["logtool", "evaluate", "x.bin"],
               "inputs": inputs, "config": {"pid": {"kp": 1.25, "ki": 0.5}, "replay": {"noise_m": 0.02}},
               "records": records, "flights": flights, "traces": traces,
               "skipped": ["/nonexistent/x.bin: no load-release event in the log (skipped)"]}
    return write_json(folder / name, payload, "logtool.results", 1)


def make_model(folder: Path, name: str = "model.json") -> Path:
    """A model file with the seed's plant (eq. 2.54-2.55) and made-up diagnostics."""
    n = 300
    t = np.arange(n) * 0.02
    lags = np.arange(0, 26)
    rng = np.random.default_rng(2)
    auto = np.r_[1.0, rng.normal(0, 0.03, 25)]
    cross_lags = np.arange(-25, 26)
    step_t = np.arange(60) * 0.02
    step_y = 1 - np.exp(-np.maximum(step_t - 0.05, 0) / 0.144)
    rls_t = np.arange(0, 60, 0.1)
    a1 = np.where(rls_t < 30, -1.8, -1.7)
    payload = {
        "source": {"logs": [{"path": "/nonexistent/flight.bin", "sha256": "ab" * 32}],
                   "input": "CTUN.DAlt", "output": "CTUN.Alt", "segments": [[10.0, 50.0]],
                   "ts_s": 0.02, "options": {}},
        "arx": {"na": 2, "nb": 2, "nk": 1, "a": [-1.8, 0.81], "b": [0.0, 0.01], "ts_s": 0.02, "offset": 0.0},
        "refined": {"na": 2, "nb": 2, "nk": 1, "a": [-1.8, 0.81], "b": [0.0, 0.01], "ts_s": 0.02,
                    "offset": 0.0},
        "fit_percent": {"estimation": 91.5, "validation": 88.12, "validation_static_baseline": 10.0},
        "residuals": {"autocorrelation": {"lags": lags.tolist(), "values": auto.tolist(),
                                          "bound": 0.1, "pass": True},
                      "cross_correlation": {"lags": cross_lags.tolist(),
                                            "values": rng.normal(0, 0.03, 51).tolist(),
                                            "bound": 0.1, "pass": True}},
        "foptd": {"K": 1.002, "tau_s": 0.14436, "delay_s": 0.0484, "method": "two-point"},
        "dmc_tuning": {"p": 78, "c": 5, "k": 3, "ts_s": 0.02},
        "step_response": {"t_s": step_t.tolist(), "y": step_y.tolist()},
        "rls": {"lam": 0.98, "rho": 1000.0, "t_s": rls_t.tolist(), "a1": a1.tolist(),
                "a2": (-a1 - 1.0).tolist(), "b1": [0.0] * rls_t.size, "b2": [0.01] * rls_t.size,
                "releases": [{"t_s": 30.0, "a1_before": -1.8, "a1_after": -1.7, "delta_a1": 0.1}]},
        "validation_data": {"t_s": t.tolist(), "y_measured": np.sin(t).tolist(),
                            "y_simulated": (0.95 * np.sin(t)).tolist()},
    }
    return write_json(folder / name, payload, "logtool.model", 1)


def _tables(html_text: str) -> dict[str, pd.DataFrame]:
    ids = re.findall(r'<table id="([^"]+)"', html_text)
    frames = pd.read_html(StringIO(html_text), attrs=None)
    # read_html keeps table order; map ids onto the tables that have one
    all_ids = re.findall(r"<table(?: id=\"([^\"]*)\")?>", html_text)
    assert len(all_ids) == len(frames)
    return {i: f for i, f in zip(all_ids, frames) if i and i in ids}


def report_pages(folder: Path) -> dict[str, str]:
    """Every page of a report folder: name relative to it -> HTML (the index first)."""
    names = ["index.html"] + sorted(str(p.relative_to(folder)) for p in folder.rglob("*.html")
                                    if p.name != "index.html" or p.parent != folder)
    return {n: (folder / n).read_text() for n in names}


def report_text(folder: Path) -> str:
    """All the pages' HTML, one after the other (what a reader of the whole report sees)."""
    return "\n".join(report_pages(folder).values())


def report_tables(folder: Path) -> dict[str, pd.DataFrame]:
    """The tables with an id of every page (ids are unique across the report)."""
    out: dict[str, pd.DataFrame] = {}
    for name, text in report_pages(folder).items():
        if "<table" not in text:
            continue
        for i, frame in _tables(text).items():
            assert i not in out or name.startswith("flights/"), f"table id {i} twice in the report ({name})"
            out.setdefault(i, frame)
    return out


def _mean_of(cell: str) -> float | None:
    m = re.match(r"\s*(-?\d+\.\d+)", str(cell))
    return float(m.group(1)) if m else None


# --------------------------------------------------------------------------- figures
def test_box_plot_has_one_box_per_controller_and_load():
    values = {(c, l): [0.1 * i + l, 0.2 * i + l, 0.3] for i, c in enumerate(CONTROLLERS) for l in LOADS}
    values[("dmc", 0.3)] = [0.5]  # a controller with only one load
    values[("pid", 0.4)] = [1.0, None, 1.2]  # one flight without the index
    fig = F.box_plot(values, "steady_state_error_m")
    ax = fig.axes[0]
    boxes = sorted(p.get_gid() for p in ax.patches if (p.get_gid() or "").startswith("box|"))
    expected = sorted(f"box|{c}|{l:g}" for c, l in values)
    assert boxes == expected
    pts = {c.get_gid(): len(c.get_offsets()) for c in ax.collections if (c.get_gid() or "").startswith("points|")}
    assert pts["points|pid|0.4"] == 2 and pts["points|dmc|0.3"] == 1
    # each box's mean is a marker on it: one point, no line across the (categorical) controllers
    means = [l for l in ax.lines if (l.get_gid() or "").startswith("mean|")]
    assert sorted(l.get_gid() for l in means) == sorted(f"mean|{c}|{l:g}" for c, l in values)
    assert all(len(l.get_xdata()) == 1 and l.get_linestyle() == "None" for l in means)
    # no trend line: no line reaches from one controller's group (0.8 wide, 1 apart) to another's
    assert max(np.ptp(np.asarray(l.get_xdata(), float)) for l in ax.lines) < 0.8
    # pid's 0.4 kg mean is over its two finite flights
    m04 = next(l for l in means if l.get_gid() == "mean|pid|0.4")
    assert np.isclose(m04.get_ydata()[0], 1.1)
    assert ax.get_ylabel() == "Steady-state error E_SS (m)"
    # tick labels in the seed's order, dmc before admc
    labels = [t.get_text().split("\n")[0] for t in ax.get_xticklabels()]
    assert labels == ["pid", "mrac", "dmc", "admc", "admc-smooth"]
    # box colour is the controller's colour everywhere
    box = next(p for p in ax.patches if p.get_gid() == "box|mrac|0.3")
    assert np.allclose(box.get_facecolor()[:3], to_rgba(F.controller_colour("mrac"))[:3])


def test_every_figure_has_axis_labels_with_units():
    t = np.linspace(0, 60, 600)
    y = 5 + 0.5 * (t > 30)
    figs = [
        F.flight_panels(t, y, y, 1000 + 800 * (t > 30), 1500 + 0 * t, release_t_s=30.0, reference_m=5.0,
                        controller="pid"),
        F.release_zoom(t, y, release_t_s=30.0, reference_m=5.0, max_error_m=0.5, steady_state_error_m=0.5,
                       compensation_time_s=1.0),
        F.validation_fit(t, y, y, fit_percent=90.0),
        F.residual_correlations(np.arange(5), np.ones(5), 0.1, np.arange(-2, 3), np.zeros(5), 0.1),
        F.foptd_step(t[:50] / 10, 1 - np.exp(-t[:50] / 10), K=1.0, tau_s=0.144, delay_s=0.05),
        F.rls_trajectories(t, {"a1": -1.8 + 0 * t, "a2": 0.8 + 0 * t, "b1": 0 * t, "b2": 0.01 + 0 * t},
                           release_times_s=[30.0]),
        F.replay_responses([{"controller": c, "t_s": t, "reference_m": 5 + 0 * t, "output_m": y,
                             "command_m": y} for c in CONTROLLERS], release_t_s=30.0),
        F.box_plot({("pid", 0.3): [1.0]}, "compensation_time_s"),
    ]
    for fig in figs:
        for ax in fig.axes:
            assert re.search(r"\(.+\)", ax.get_ylabel()), (fig, ax.get_ylabel())
        # the box plot's x axis is categorical (controllers); every other x axis is a time or lag
        assert any(re.search(r"\(.+\)", ax.get_xlabel()) or ax.get_xlabel() == "Controller"
                   for ax in fig.axes)
        png = F.to_png(fig, dpi=50)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_replay_uses_the_controller_colours():
    t = np.linspace(0, 10, 50)
    fig = F.replay_responses([{"controller": c, "t_s": t, "reference_m": t, "output_m": t, "command_m": t}
                              for c in ["admc", "pid"]])
    lines = {l.get_label(): l.get_color() for ax in fig.axes for l in ax.lines}
    assert lines["pid"] == F.CONTROLLER_COLOURS["pid"] and lines["admc"] == F.CONTROLLER_COLOURS["admc"]


def test_release_zoom_marks_the_indices():
    # A step of +0.6 m at the release, settling: E_SS 0.6 m above the reference.
    t = np.arange(20, 45, 0.05)
    y = 5 + 0.6 * (1 - np.exp(-np.clip(t - 30, 0, None) / 0.5)) + 0.2 * np.exp(-((t - 31) ** 2))
    fig = F.release_zoom(t, y, release_t_s=30.0, reference_m=5.0, max_error_m=0.75,
                         steady_state_error_m=0.6, compensation_time_s=2.5)
    ax = fig.axes[0]
    texts = " ".join(tx.get_text() for tx in ax.texts)
    assert "E_M=0.75 m" in texts and "E_SS=0.60 m" in texts and "T_C=2.50 s" in texts
    # the band is +/-0.15 m around the steady-state level 5.6 m
    band = next(c for c in ax.collections if "band" in str(c.get_label()))
    ys = band.get_paths()[0].vertices[:, 1]
    assert np.isclose(ys.min(), 5.45) and np.isclose(ys.max(), 5.75)


def test_png_is_small_and_deterministic():
    t = np.linspace(0, 60, 3000)
    fig = F.flight_panels(t, np.sin(t), np.sin(t), np.cos(t), np.cos(t), release_t_s=30.0, reference_m=0.0)
    a, b = F.to_png(fig), F.to_png(fig)
    assert a == b
    assert len(a) < 120_000, len(a)


# --------------------------------------------------------------------------- the page
@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> tuple[Path, Path, Path]:
    """``(results file, model file, index.html)``: the report of a results file (flights without their
    logs, replays, traces) and a model file, built once for the tests that only read it (about 5 s)."""
    folder = tmp_path_factory.mktemp("whole")
    res, model = make_results(folder), make_model(folder)
    return res, model, build_report([res, model], folder / "rep", dpi=40)


def test_report_tables_equal_the_results(whole):
    res, model, index = whole
    tmp_path = index.parent.parent
    text = report_text(index.parent)
    doc = json.loads(res.read_text())
    tables = report_tables(index.parent)

    # Table 4.3: the mean of each cell equals the mean over the measured flight records
    t43 = tables["table-4-3"]
    measured = [r for r in doc["records"] if r["source"] == "flight" and r["signal"] == "measured"]
    assert len(t43) == len(CONTROLLERS) * len(LOADS)
    for _, row in t43.iterrows():
        ctrl = row["Controller"].strip()
        recs = [r for r in measured if r["controller"] == ctrl and r["load_kg"] == row["Load (kg)"]]
        assert row["Flights"] == len(recs) == 3
        for metric, header in [("max_error_m", "E_M (m)"), ("steady_state_error_m", "E_SS (m)"),
                               ("compensation_time_s", "T_C (s)"), ("overshoot_pct", "O_V (%)")]:
            vals = [r[metric] for r in recs if r[metric] is not None]
            np.testing.assert_allclose(_mean_of(row[header]), np.mean(vals), atol=6e-4,
                                       err_msg=f"{ctrl} {row['Load (kg)']} {metric}")
            sd = re.search(r"\u00b1\s*(\d+\.\d+)", row[header])
            np.testing.assert_allclose(float(sd.group(1)), np.std(vals, ddof=1), atol=6e-4)
    pid04 = t43[(t43["Controller"].str.strip() == "pid") & (t43["Load (kg)"] == 0.4)]
    assert "(1 n/a)" in pid04["T_C (s)"].iloc[0]

    # Flights and releases
    fl = tables["flights"]
    # flights in the seed's controller order (pid, mrac, dmc, admc, admc-smooth), then load
    order = {c: i for i, c in enumerate(F.CONTROLLER_ORDER)}
    doc["flights"].sort(key=lambda f: (order[f["controller"]], f["load_kg"], Path(f["log"]).name))
    assert list(fl["Flight log"]) == [Path(f["log"]).name for f in doc["flights"]]
    np.testing.assert_allclose(fl["Duration (s)"], [f["duration_s"] for f in doc["flights"]])
    np.testing.assert_allclose(fl["Release (s)"], [f["release_events"][0]["t_s"] for f in doc["flights"]])
    np.testing.assert_allclose(fl["PWM after (us)"], [f["release_events"][0]["pwm_after"] for f in doc["flights"]])
    np.testing.assert_allclose(fl["Altitude at release (m)"],
                               [f["release_events"][0]["altitude_m"] for f in doc["flights"]])

    # Indices of every flight and signal: one row per flight record, the record's numbers
    fi = tables["flight-indices"]
    frecs = [r for r in doc["records"] if r["source"] == "flight"]
    assert len(fi) == len(frecs)
    names = fi["Flight log"].where(fi["Flight log"].notna()).ffill()
    for (_, row), name in zip(fi.iterrows(), names):
        rec = next(r for r in frecs if Path(r["log"]).name == name and r["signal"] == row["Signal"])
        np.testing.assert_allclose(row["E_M (m)"], rec["max_error_m"], atol=6e-4)
        np.testing.assert_allclose(row["E_SS (m)"], rec["steady_state_error_m"], atol=6e-4)
        if rec["compensation_time_s"] is None:
            assert pd.isna(row["T_C (s)"])  # "n/a" in the page
        else:
            np.testing.assert_allclose(float(row["T_C (s)"]), rec["compensation_time_s"], atol=6e-4)

    # Replays: the Table 4.3 layout over the model files
    rs = tables["replay-summary"]
    replays = [r for r in doc["records"] if r["source"] == "replay"]
    assert len(rs) == len({(r["scenario"], r["controller"], r["load_kg"]) for r in replays})
    for _, row in rs.iterrows():
        recs = [r for r in replays if r["controller"] == row["Controller"].strip()
                and r["scenario"] == row["Scenario"]]
        assert row["Replays"] == len(recs) and row["Stable"] == sum(r["stable"] for r in recs)
        np.testing.assert_allclose(_mean_of(row["E_M (m)"]), np.mean([r["max_error_m"] for r in recs]),
                                   atol=6e-4)
    assert len(tables["replays"]) == len(replays)

    # What evaluate skipped and the controller parameters it used
    assert "no load-release event in the log" in tables["skipped"].iloc[0, 1]
    cfg = tables["controller-config"]
    assert list(cfg["Controller"].str.strip()) == ["pid"]  # "replay" is not a controller
    assert cfg["Parameters used"].iloc[0] == "kp=1.25, ki=0.5"

    # Compute cost: median per controller, ratio to PID (Table 4.4 layout)
    cost = tables["compute-cost"]
    med = {c: np.median([r["step_time_us"] for r in doc["records"] if r["controller"] == c
                         and r["step_time_us"] is not None]) for c in CONTROLLERS}
    for _, row in cost.iterrows():
        c = row["Controller"].strip()
        np.testing.assert_allclose(row["Median time per step (us)"], med[c], atol=6e-4)
        np.testing.assert_allclose(row["Ratio to PID"], med[c] / med["pid"], atol=6e-4)

    # Identification: fits and the DMC horizons of the model file
    fits = tables["fits-0"]
    assert dict(zip(fits["Fit"], fits["Percent"]))["validation"] == pytest.approx(88.12, abs=6e-4)
    models = tables["models"]
    mdoc = json.loads(model.read_text())
    assert models["Fit, validation (%)"].iloc[0] == pytest.approx(mdoc["fit_percent"]["validation"], abs=6e-4)
    assert models["K (m/m)"].iloc[0] == pytest.approx(mdoc["foptd"]["K"], abs=6e-4)
    assert models["tau (s)"].iloc[0] == pytest.approx(mdoc["foptd"]["tau_s"], abs=6e-4)
    dmc = tables["dmc-0"]
    assert (dmc["p"].iloc[0], dmc["c"].iloc[0]) == (78, 5)  # seed's Table 3.1

    # Footer: version, command, hashes of both inputs
    assert D.sha256_file(res) in text and D.sha256_file(model) in text
    assert "logtool report" in text and "logtool evaluate x.bin" in text

    # Figures: files beside the page, the same bytes embedded
    files = sorted(p.name for p in (tmp_path / "rep" / "figures").glob("*.png"))
    for name in ["boxplot_steady_state_error_m.png", "boxplot_max_error_m.png",
                 "boxplot_compensation_time_s.png", "model0_model_validation.png",
                 "model0_model_residuals.png", "model0_model_step.png", "model0_model_rls.png"]:
        assert name in files
    assert any(n.startswith("replay_") for n in files)
    # every figure file is on a page, once (the box plots' PNGs in <noscript> under their interactive row)
    srcs = re.findall(r'<img src="([^"]+)"', text)
    assert len(set(srcs)) == len(files) and len(srcs) == len(files)
    index = (tmp_path / "rep" / "index.html").read_text()
    noscript = "".join(re.findall(r"<noscript>(.*?)</noscript>", index, flags=re.S))
    assert all(f"figures/boxplot_{m}.png" in noscript for m in ("steady_state_error_m", "max_error_m",
                                                                  "compensation_time_s"))

    # CSV of the records
    csv = pd.read_csv(tmp_path / "rep" / "results.csv")
    assert len(csv) == len(doc["records"])
    t43csv = pd.read_csv(tmp_path / "rep" / "table_4_3.csv")
    assert len(t43csv) == len(t43)


def test_flight_without_its_log_keeps_its_rows(whole):
    _, _, index = whole  # 3 flights of each controller and load, none of whose logs is there
    text = index.read_text()
    assert text.count("no longer at its recorded path") == 3 * len(CONTROLLERS) * len(LOADS)
    tables = _tables(text)
    assert len(tables["flights"]) == 3 * len(CONTROLLERS) * len(LOADS)
    assert (tables["flights"]["Log found"].str.startswith("no")).all()
    assert (index.parent / "figures" / "boxplot_max_error_m.png").exists()


@pytest.mark.long  # every sample flight's figures drawn (about a minute); test_flight_figure_from_a_real_log is its fast form
def test_flight_figures_when_the_log_is_there(tmp_path):
    """Full figures for the first flight of each controller x load, every flight in the grid."""
    from types import SimpleNamespace

    logs = [tmp_path / f"f{i}.bin" for i in range(3)]
    for p in logs:
        p.write_bytes(b"never read: the series reader below stands for the log")
    t = np.arange(0, 60, 0.05)

    def fake_series(path):
        ch = lambda v, src: SimpleNamespace(t_s=t, values=v, source=src)  # noqa: E731
        alt = 5 + 0.6 * (1 - np.exp(-np.clip(t - 30, 0, None) / 0.5))
        return {"altitude": ch(alt, "RFND.Dist"), "filtered": ch(alt, "CTUN.Alt"),
                "load": ch(1100 + 800 * (t > 30), "RCOU.C9"), "pilot": None}

    res = make_results(tmp_path, n_per_group=2, log_paths=logs, controllers=["pid", "admc"])
    index = build_report([res], tmp_path / "rep", dpi=40, series_reader=fake_series)
    names = {p.name for p in (tmp_path / "rep" / "figures").glob("*.png")}
    groups = 2 * len(LOADS)
    assert sum(n.startswith("flight_") for n in names) == groups
    assert sum(n.startswith("release_") and n != "release_windows.png" for n in names) == groups
    assert "release_windows.png" in names
    text = index.read_text()
    assert "no pilot throttle in this log" not in text  # drawn into the PNG, not the page
    assert "no longer at its recorded path" not in text
    # a page per flight (the same log in two flights: two pages), each with its interactive panels and
    # release window; the static figures (for print, no JavaScript) on the first flight of each group
    flight_pages = {n: t for n, t in report_pages(index.parent).items() if n.startswith("flights/")}
    assert len(flight_pages) == 2 * groups
    assert all(t.count("data-root-id=") == 2 for t in flight_pages.values())
    assert sum("<noscript>" in t for t in flight_pages.values()) == groups
    for name in flight_pages:
        assert f'href="{name}"' in text  # the index links to every flight page

    res = make_results(tmp_path, n_per_group=2, log_paths=logs, controllers=["pid"], name="one.json")
    index = build_report([res], tmp_path / "rep_all", all_flights=True, dpi=40, series_reader=fake_series)
    names = {p.name for p in (tmp_path / "rep_all" / "figures").glob("*.png")}
    assert sum(n.startswith("flight_") for n in names) == len(LOADS) * 2
    assert "release_windows.png" in names


@pytest.mark.long  # a whole report built with its logs counted (about 30 s)
def test_each_log_is_decoded_once(tmp_path):
    """Flights of several results files that share a log: the log is read once."""
    from collections import Counter
    from types import SimpleNamespace

    logs = [tmp_path / f"f{i}.bin" for i in range(3)]
    for p in logs:
        p.write_bytes(b"never read: the counting reader below stands for the log")
    t = np.arange(0, 60, 0.05)
    reads = Counter()

    def fake_series(path):
        reads[Path(path).resolve()] += 1
        ch = lambda v, src: SimpleNamespace(t_s=t, values=v, source=src)  # noqa: E731
        alt = 5 + 0.6 * (1 - np.exp(-np.clip(t - 30, 0, None) / 0.5))
        return {"altitude": ch(alt, "CTUN.Alt"), "filtered": None, "load": None, "pilot": None}

    a = make_results(tmp_path, n_per_group=2, log_paths=logs, controllers=["pid"], name="a.json")
    b = make_results(tmp_path, n_per_group=2, log_paths=logs, controllers=["admc"], name="b.json")
    build_report([a, b], tmp_path / "rep", dpi=40, series_reader=fake_series)
    assert reads == Counter({p.resolve(): 1 for p in logs})


def test_models_only(tmp_path):
    index = build_report([make_model(tmp_path)], tmp_path / "rep", dpi=40)
    text = index.read_text()
    assert "Identification" in text and "Box plots" not in text


@pytest.mark.long  # reports built and failed (about 10 s); test_output_safety's half-write cases are its fast form
def test_report_replaces_a_good_report_only_on_success(tmp_path):
    res = make_results(tmp_path, n_per_group=1)
    out = tmp_path / "rep"
    build_report([res], out, dpi=40)
    before = (out / "index.html").read_bytes()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "logtool.results", "schema_version": 99}))
    with pytest.raises(SchemaError):
        build_report([res, bad], out)
    assert (out / "index.html").read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".rep")]




@pytest.mark.long  # a real log's figures (about 6 s); test_shared_corpus's fast form reports one real log
@pytest.mark.filterwarnings("ignore::logtool.errors.LogDamageWarning")
def test_flight_figure_from_a_real_log(tmp_path):
    """The reader path end to end on a real ALT_HOLD log (no release in it: no zoom, a note)."""
    from conftest import real_log

    log = real_log("copter-3.3-althold.bin")
    series = D.flight_series(log)
    # ../shared/logs/README.md: BARO 2396, CTUN 2396, RCIN 2395 messages, RCMAP_THROTTLE=3.
    # The measured altitude is the channel evaluate scores (channels.get's default source).
    from logtool import channels, read_log

    src = channels.get(read_log(log), "altitude").source
    assert series["altitude"].source == src and len(series["altitude"].t_s) == 2396
    assert series["filtered"].source == f"{src}, 1 Hz low-pass"
    # the low-pass keeps the level and removes the barometer's sample-to-sample noise
    assert abs(np.mean(series["filtered"].values) - np.mean(series["altitude"].values)) < 0.05
    assert np.std(np.diff(series["filtered"].values)) < np.std(np.diff(series["altitude"].values))
    assert series["pilot"].source == "RCIN.C3" and len(series["pilot"].t_s) == 2395
    assert series["load"] is None
    res = make_results(tmp_path, n_per_group=1, log_paths=[log], controllers=["pid"])
    doc = json.loads(res.read_text())
    for f in doc["flights"]:
        f["release_events"] = []
    for r in doc["records"]:
        r["release_t_s"] = None
    write_json(res, {k: v for k, v in doc.items() if k not in ("schema", "schema_version")},
               "logtool.results", 1)
    index = build_report([res], tmp_path / "rep", dpi=40)
    text = (index.parent / "flights" / "copter-3.3-althold.html").read_text()
    assert "no release in this flight" in text
    assert (tmp_path / "rep" / "figures" / "flight_copter-3.3-althold.png").exists()


def test_release_grid_has_one_panel_per_flight():
    t = np.arange(20, 45, 0.1)
    panels = [{"row": f"{c}, {l} kg", "name": f"{c}_{l}_{j}", "controller": c, "t_s": t,
               "altitude_m": 5 + 0.3 * (t > 30), "release_t_s": 30.0, "reference_m": 5.0,
               "steady_state_error_m": 0.3, "compensation_time_s": 1.0 + j}
              for c in ["pid", "admc"] for l in LOADS for j in range(3 if c == "pid" else 2)]
    fig = F.release_grid(panels)
    named = [ax for ax in fig.axes if (ax.get_gid() or "").startswith("release|")]
    assert sorted(ax.get_gid() for ax in named) == sorted(f"release|{p['name']}" for p in panels)
    # 4 rows x 3 columns, the two empty admc cells switched off
    assert len(fig.axes) == 12 and sum(not ax.axison for ax in fig.axes) == 2
    # the band is +/-0.15 m around E_SS above the reference (the data settle above it)
    ax = next(ax for ax in named if ax.get_gid() == "release|pid_0.3_0")
    band = [c for c in ax.collections if c.get_alpha() == 0.15][0]
    xy = band.get_paths()[0].vertices
    np.testing.assert_allclose([xy[:, 1].min(), xy[:, 1].max()], [0.15, 0.45], atol=1e-9)
    np.testing.assert_allclose(xy[:, 0].min(), 1.0, err_msg="band starts at T_C")
    assert "T_C=1.0 s" in ax.get_title()


def test_unknown_load_is_its_own_group(tmp_path):
    """Flights without a load label (no sidecar, no --load) are grouped as 'n/a', not as 0 kg."""
    fig = F.box_plot({("unknown", None): [0.2, 0.3], ("pid", 0.0): [0.1]}, "max_error_m")
    boxes = sorted(p.get_gid() for p in fig.axes[0].patches if (p.get_gid() or "").startswith("box|"))
    assert boxes == ["box|pid|0", "box|unknown|n/a"]
    rows = D.table_4_3([{"controller": "unknown", "load_kg": None, "max_error_m": 0.2},
                        {"controller": "pid", "load_kg": 0.0, "max_error_m": 0.1}])
    assert [(r["controller"], r["load_kg"]) for r in rows] == [("pid", 0.0), ("unknown", None)]


def test_locate_log_relative_to_where_evaluate_ran(tmp_path, monkeypatch):
    (tmp_path / "sample_logs").mkdir()
    log = tmp_path / "sample_logs" / "a.bin"
    log.write_bytes(b"x")
    results = tmp_path / "reports" / "demo-data" / "results.json"
    results.parent.mkdir(parents=True)
    monkeypatch.chdir(results.parent)  # another folder than the one evaluate ran in
    assert D.locate_log("sample_logs/a.bin", results) == log
    assert D.locate_log("sample_logs/missing.bin", results) is None
    assert D.locate_log(str(log), results) == log


def test_pages_are_well_formed_and_reach_nothing_outside_the_folder(whole):
    """Every element closed in order on every page; nothing fetched from anywhere but the report folder
    (no http; scripts only BokehJS in static/ and the page's own embed script); every link between the
    pages reaches a page that is there, and every page links back to the index."""
    from html.parser import HTMLParser

    index = whole[2]

    class Check(HTMLParser):
        void = {"meta", "link", "img", "br", "hr", "input"}

        def __init__(self):
            super().__init__()
            self.stack, self.errors, self.srcs, self.scripts = [], [], [], []

        def handle_starttag(self, tag, attrs):
            self.srcs += [v for k, v in attrs if k in ("src", "href") and v]
            if tag == "script":
                self.scripts.append(dict(attrs).get("src"))
            if tag not in self.void:
                self.stack.append(tag)

        def handle_endtag(self, tag):
            if not self.stack or self.stack[-1] != tag:
                self.errors.append((tag, self.getpos()))
            else:
                self.stack.pop()

    pages = report_pages(index.parent)
    assert any(n.startswith("flights/") for n in pages) and any(n.startswith("models/") for n in pages)
    assert "replay.html" in pages
    for name, text in pages.items():
        c = Check()
        c.feed(text)
        assert not c.errors and not c.stack, (name, c.errors[:3], c.stack)
        assert "http://" not in text and "https://" not in text, name
        for src in c.srcs:
            if src.startswith(("data:", "#")):
                continue
            target = (index.parent / name).parent / src.split("#")[0]
            assert target.resolve().is_relative_to(index.parent.resolve()), (name, src)
            assert target.is_file(), (name, src)
        for src in filter(None, c.scripts):
            assert "/static/bokeh-" in f"/{src}".replace("../", ""), (name, src)
        if name != "index.html":
            assert any(s.split("#")[0].endswith("index.html") for s in c.srcs), name
    index_links = set(re.findall(r'href="([^"#]+\.html)', pages["index.html"]))
    assert set(pages) - {"index.html"} <= index_links


def test_one_replay_figure_per_scenario_and_load():
    groups = [{"log": f"m{i}", "scenario": sc, "load_kg": l}
              for i, (sc, l) in enumerate([("dropoff", 0.3), ("dropoff", 0.3), ("dropoff", 0.4),
                                           ("step", 0.3), ("dropoff", 0.4)])]
    assert [g["log"] for g in D.pick_replays(groups, 6)] == ["m0", "m2", "m3"]
    assert [g["log"] for g in D.pick_replays(groups, 2)] == ["m0", "m2"]


def test_replay_figure_keeps_stable_curves_readable_when_one_diverges():
    t = np.linspace(0, 10, 101)
    traces = [{"controller": "pid", "t_s": t, "reference_m": 5 + 0 * t, "output_m": 5 + 0.1 * np.sin(t),
               "command_m": 5 + 0 * t, "stable": True},
              {"controller": "dmc", "t_s": t, "reference_m": 5 + 0 * t, "output_m": 5 + np.exp(t),
               "command_m": None, "stable": False, "diverged_at_s": 4.2}]
    fig = F.replay_responses(traces)
    lo, hi = fig.axes[0].get_ylim()
    assert 4.8 < lo < 5.0 and 5.0 < hi < 5.2, (lo, hi)
    # small multiples: altitude panels of pid and dmc (one y axis), then their command panels
    assert [ax.get_title() for ax in fig.axes[:2]] == ["pid", "dmc (diverged at 4.2 s)"]
    assert fig.axes[1].get_ylim() == (lo, hi)
    labels = [l.get_label() for ax in fig.axes for l in ax.lines]
    assert "dmc (diverged at 4.2 s)" in labels
    assert len(fig.axes[2].lines) == 1 and not fig.axes[3].lines  # no command recorded for dmc


def test_a_damaged_log_gets_a_note(tmp_path):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(range(256)) * 8)  # binary garbage
    res = make_results(tmp_path, n_per_group=1, log_paths=[bad], controllers=["pid"])
    index = build_report([res], tmp_path / "rep", dpi=40)
    text = index.read_text()
    assert text.count("time-series figure not drawn") == len(LOADS)
    assert "bad.bin: " in text  # the reader's message names the file


def test_lines_break_at_gaps():
    from logtool.report import figures as F

    t = np.concatenate([np.arange(0, 10, 0.1), np.arange(40, 50, 0.1)])  # a 30-s gap
    y = np.sin(t)
    tb, yb = F.broken_at_gaps(t, y)
    assert tb.size == t.size + 1 and np.isnan(tb[100]) and np.isnan(yb[100])
    fig = F.validation_fit(t, y, y, fit_percent=90.0)
    line = fig.axes[0].get_lines()[0]
    assert np.isnan(np.asarray(line.get_xdata(), float)).sum() == 1  # no straight line across the gap
    tb, yb = F.broken_at_gaps(np.arange(0, 10, 0.1), np.arange(100))
    assert not np.isnan(tb).any()


def _channel(t, v, source="X.Y"):
    from types import SimpleNamespace

    return SimpleNamespace(t_s=np.asarray(t, float), values=np.asarray(v, float), source=source)


def test_decimated_keeps_spikes_and_breaks_at_gaps():
    from logtool.report import flightview as V

    t = np.concatenate([np.arange(0, 100, 0.01), np.arange(130, 200, 0.01)])  # 17,000 samples, a 30-s gap
    y = np.zeros_like(t)
    y[1234] = 7.0  # a one-sample spike
    td, yd = V.decimated(t, y)
    assert td.dtype == np.float32 and td.size <= V.MAX_POINTS + 3, td.size  # + the gap's NaN and its two sides
    assert np.nanmax(yd) == 7.0  # the min/max buckets keep it
    k = np.flatnonzero(np.isnan(td))
    assert k.size == 1 and td[k[0] - 1] < 100 <= 130 <= td[k[0] + 1], td[k[0] - 1: k[0] + 2]
    ts, ys = V.decimated(np.arange(50.0), np.arange(50.0))  # short: kept whole
    np.testing.assert_array_equal(ts, np.arange(50.0))


def test_flight_panels_share_one_time_axis_and_mark_the_timeline():
    """Every panel and the time-line strip share the x range (zoom one, zoom all); a logging gap is shaded on
    every panel and is a bar of the strip; the identification stretch's reason is in the strip's data."""
    from bokeh.models import BoxAnnotation, ColumnDataSource, Span

    from logtool.report import flightview as V

    t = np.arange(0, 60, 0.1)
    series = {"altitude": _channel(t, 5 + np.sin(t), "CTUN.Alt"), "desired": _channel(t, 5 + 0 * t, "CTUN.DAlt"),
              "climb": _channel(t, np.cos(t)), "thrust": None, "load": _channel(t, 1000 + 800 * (t > 30), "RCOU.C9"),
              "pilot": None, "desired_climb": None, "sources": {"BARO.Alt": _channel(t, 5.1 + np.sin(t))},
              "timeline": {"modes": [(0.0, 20.0, "STABILIZE"), (20.0, 60.0, "ALT_HOLD")],
                           "gaps": [(40.0, 42.0, "no sample for 2.0 s")], "events": [(25.0, "EV", "LAND_COMPLETE")]}}
    stretch = {"row": "identification", "t_start_s": 21.0, "t_end_s": 39.0, "what": "velocity loop",
               "why": "rejected: residuals not white", "status": "rejected"}
    grid = V.flight_panels(series, stretches=[stretch], releases=[30.0])
    figs = [child[0] for child in grid.children]
    assert len(figs) == 4  # the strip, altitude, climb, load: no thrust panel without thrust
    assert len({id(f.x_range) for f in figs}) == 1
    for fig in figs[1:]:
        gaps = [a for a in fig.center if isinstance(a, BoxAnnotation) and (a.left, a.right) == (40.0, 42.0)]
        assert len(gaps) == 1
        assert [s.location for s in fig.center if isinstance(s, Span)] == [30.0]
    strip = [r.data_source.data for r in figs[0].renderers if isinstance(r.data_source, ColumnDataSource)]
    assert "rejected: residuals not white" in strip[0]["why"] and "logging gap" in strip[0]["what"]
    assert strip[1]["what"] == ["EV"]
    labels = [item.label.value for item in figs[1].legend[0].items]
    assert labels == ["measured (CTUN.Alt)", "commanded (CTUN.DAlt)", "BARO.Alt"]


def test_interactive_box_plot_has_a_box_per_group_and_no_line():
    """One box per (controller, load) with numpy's quartiles; each flight a point that links to its page; the
    groups are categories: no line joins them (issue 23)."""
    from bokeh.models import GlyphRenderer, Line, OpenURL, TapTool

    from logtool.report import flightview as V

    vals = {("pid", "0.3 kg"): [0.1, 0.2, 0.4], ("pid", "0.4 kg"): [0.3, None], ("admc", "0.3 kg"): [0.05]}
    points = [{"controller": c, "load": l, "value": v, "flight": f"{c}-{l}-{i}", "href": f"flights/{c}{i}.html"}
              for (c, l), vs in vals.items() for i, v in enumerate(vs)]
    fig = V.box_plot(points, title="E_SS", y_label="E_SS (m)", colours={"pid": "#000000", "admc": "#0072B2"})
    assert list(fig.x_range.factors) == list(vals)
    glyphs = [r for r in fig.renderers if isinstance(r, GlyphRenderer)]
    assert not [r for r in glyphs if isinstance(r.glyph, Line)]
    box = glyphs[1].data_source.data
    assert box["x"] == list(vals)
    np.testing.assert_allclose(box["q1"], [np.percentile([0.1, 0.2, 0.4], 25), 0.3, 0.05])
    np.testing.assert_allclose(box["q2"], [0.2, 0.3, 0.05])
    assert box["missing"] == [0, 1, 0] and box["n"] == [3, 1, 1]
    dots = glyphs[-1].data_source.data
    assert len(dots["y"]) == 5 and [x[:2] for x in dots["x"]][3] == ("pid", "0.4 kg")
    assert dots["href"][0] == "flights/pid0.html"
    tap = [t for t in fig.tools if isinstance(t, TapTool)]
    assert len(tap) == 1 and isinstance(tap[0].callback, OpenURL)
