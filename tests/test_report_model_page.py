"""The identification page (logtool.report.model_page): what it draws against independent references.

The loops are identified by logtool.sysid.loops on simulated data of known
dynamics (one per verdict); the page's numbers are recomputed from the model
file's loop sections by logtool.sysid.loop_views and checked against scipy's
and python-control's frequency responses, numpy.roots, scipy's step response
and the residual tests identify wrote.
"""

from __future__ import annotations

import re
from io import StringIO

import control
import numpy as np
import pandas as pd
import pytest
from scipy import signal

from logtool._jsonio import write_json
from logtool.formats.model import LoopSection
from logtool.report import data as D
from logtool.report import html as H
from logtool.report import interactive as I
from logtool.report import model_page as MP
from logtool.report.build import _Figures
from logtool.sysid import loop_views as LV
from logtool.sysid import loops as L

TS = 0.1
N = 1500


def _loop(kind: str, seed: int = 1) -> dict:
    """One loop section of the given verdict, identified on simulated data:
    accepted ``y = 0.1 q^-1 / (1 - 0.9 q^-1) u`` (DC gain 1) with white noise; tracks ``y = u``;
    rejected the same plant with gain -1; caution a coloured disturbance (AR(1), 0.95) ten times larger;
    refused a command that hardly moves."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * TS
    u = np.repeat(rng.normal(size=N // 20 + 1), 20)[:N]
    loop = "position"
    if kind == "accepted":
        y = signal.lfilter([0, 0.1], [1, -0.9], u) + 0.01 * rng.normal(size=N)
    elif kind == "tracks":
        y = u + 0.01 * rng.normal(size=N)
    elif kind == "rejected":
        y = signal.lfilter([0, -0.1], [1, -0.9], u) + 0.01 * rng.normal(size=N)
    elif kind == "caution":
        loop = "velocity"
        y = signal.lfilter([0, 0.1], [1, -0.9], u) + signal.lfilter([1], [1, -0.95], 0.1 * rng.normal(size=N))
    else:
        loop, u, y = "thrust", 0.001 * np.sin(t), np.zeros(N)
    r = L.identify_loop(L.LoopData(loop, "CTUN.DAlt", "CTUN.Alt", TS, t, u + 5, y + 3)).to_dict()
    assert r["verdict"] == kind, (kind, r["verdict"], r["verdict_reasons"])
    return r


@pytest.fixture(scope="module")
def loops() -> dict:
    return {k: _loop(k) for k in ("accepted", "caution", "rejected", "tracks", "refused")}


def _model_file(folder, loops: list[dict], name: str = "loops.model.json") -> D.InputFile:
    doc = {"ts_s": TS, "preferred": "arx",
           "arx": {"na": 1, "nb": 1, "nk": 1, "a": [-0.9], "b": [0.1], "offset": 0.0},
           "verdict": "accepted", "verdict_reasons": ["made by the test"],
           "loops": loops, "preferred_loop": "position"}
    path = write_json(folder / name, doc, "logtool.model", 3)
    inputs = D.load_inputs([path])
    return inputs.models[0]


def _views(lp: dict):
    sec = LoopSection.from_dict(lp, "loop")
    return sec, MP.loop_views(sec)


@pytest.fixture(scope="module")
def drawn(loops):
    """``drawn(kind)``: ``(section, views, figures)`` of the loop of verdict ``kind``, built once for the module
    (the tests only read the figures; building Bokeh figures is the slow part)."""
    cache: dict = {}

    def get(kind: str) -> tuple:
        if kind not in cache:
            sec, v = _views(loops[kind])
            cache[kind] = (sec, v, MP.loop_figures(sec, v))
        return cache[kind]

    return get


def _source(model, name: str) -> dict:
    src = model.select_one({"name": name})
    assert src is not None, name
    return {k: np.asarray(v) for k, v in src.data.items()}


def _positive_powers(a, b, nk: int) -> tuple[np.ndarray, np.ndarray]:
    """``z^-nk B(z^-1) / A(z^-1)`` as numerator and denominator in descending powers of z (times z^n)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(a.size, nk + b.size - 1)
    return np.concatenate((b, np.zeros(n - nk - b.size + 1))), np.concatenate(([1.0], a, np.zeros(n - a.size)))


# ---------------------------------------------------------------------- Bode
@pytest.mark.parametrize("kind", ["accepted", "caution", "rejected", "tracks"])
def test_bode_data_equal_scipy_and_python_control(drawn, kind):
    sec, v, figs = drawn(kind)
    model = _source(figs[0], "bode-model")
    a, b, nk = np.asarray(sec.a), np.asarray(sec.b), sec.nk
    f = model["f_hz"]
    # scipy.signal.freqz evaluates B(e^-jw) / A(e^-jw) in powers of z^-1 (the delay as leading zeros of B)
    _, h_scipy = signal.freqz(np.concatenate((np.zeros(nk), b)), np.concatenate(([1.0], a)), worN=f, fs=1 / TS)
    # python-control: the same model in positive powers of z, evaluated on the unit circle
    h_control = control.tf(*_positive_powers(a, b, nk), TS)(np.exp(2j * np.pi * f * TS))
    for ref in (h_scipy, h_control):
        np.testing.assert_allclose(model["gain_db"], 20 * np.log10(np.abs(ref)), rtol=0, atol=1e-9)
        np.testing.assert_allclose(model["phase_deg"], np.degrees(np.unwrap(np.angle(ref))), rtol=0, atol=1e-9)
    assert f[-1] == pytest.approx(0.5 / TS) and np.all(np.diff(f) > 0)


def test_bode_shades_the_files_band_and_shows_the_coherence(loops, drawn):
    sec, v, figs = drawn("accepted")
    bode = figs[0]
    bands = [m for m in bode.select({"name": "coherent-band"})]
    assert len(bands) == 3 and all((m.left, m.right) == tuple(sec.coherent_band_hz) for m in bands)
    # the threshold the band is drawn from: logtool.sysid.loops.COHERENCE_MIN
    (threshold,) = bode.select({"name": "coherence-threshold"})
    assert threshold.location == L.COHERENCE_MIN
    etfe = _source(bode, "bode-etfe")
    assert np.all((etfe["coherence"] >= 0) & (etfe["coherence"] <= 1 + 1e-12))
    # the ETFE is the stored validation data's: Welch cross- over auto-spectrum, the deviations from the file's
    # offsets, segments of min(256, max(16, n // 8)) samples (as logtool.sysid.loops.coherent_band)
    u = np.asarray(sec.validation_u) - sec.u_offset
    y = np.asarray(sec.validation_y) - sec.y_offset
    nper = min(256, max(16, u.size // 8))
    f, puy = signal.csd(u, y, fs=1 / TS, nperseg=nper)
    _, puu = signal.welch(u, fs=1 / TS, nperseg=nper)
    _, coh = signal.coherence(u, y, fs=1 / TS, nperseg=nper)
    keep = f > 0
    np.testing.assert_allclose(etfe["f_hz"], f[keep], rtol=1e-12)
    np.testing.assert_allclose(etfe["gain_db"], 20 * np.log10(np.abs(puy / puu))[keep], rtol=0, atol=1e-9)
    np.testing.assert_allclose(etfe["coherence"], coh[keep], rtol=0, atol=1e-9)
    # where the data are most coherent the ETFE is near the truth y = 0.1 q^-1 / (1 - 0.9 q^-1) u
    best = etfe["coherence"] > 0.95
    truth = 20 * np.log10(np.abs(L.model_response([-0.9], [0.1], 1, etfe["f_hz"][best], TS)))
    assert best.sum() >= 3 and np.max(np.abs(etfe["gain_db"][best] - truth)) < 2.0


# ---------------------------------------------------------------------- pole-zero, step
@pytest.mark.parametrize("kind", ["accepted", "rejected", "tracks"])
def test_pole_zero_points_equal_numpy_roots(drawn, kind):
    sec, v, figs = drawn(kind)
    pz = figs[1]
    poles, zeros = _source(pz, "poles"), _source(pz, "zeros")
    ref_p = np.roots(np.concatenate(([1.0], sec.a)))
    ref_z = np.roots(sec.b) if len(sec.b) > 1 else np.zeros(0)
    key = lambda z: np.lexsort((np.round(np.imag(z), 9), np.round(np.real(z), 9)))  # noqa: E731
    for got, ref in ((poles, ref_p), (zeros, ref_z)):
        z = got["re"] + 1j * got["im"]
        np.testing.assert_allclose(z[key(z)], ref[key(ref)], rtol=0, atol=1e-12)
    # and they are the poles identify wrote into the file
    filed = np.array([complex(re, im) for re, im in sec.poles])
    np.testing.assert_allclose(np.sort_complex(filed), np.sort_complex(ref_p), atol=1e-12)
    # the unit circle is drawn
    assert any(len(getattr(r.data_source, "data", {}).get("x", [])) == 241 for r in pz.renderers)


@pytest.mark.parametrize("kind", ["accepted", "caution", "rejected", "tracks"])
def test_step_band_contains_the_nominal_step(drawn, kind):
    sec, v, figs = drawn(kind)
    step = figs[2]
    y, band = _source(step, "step"), _source(step, "step-band")
    assert np.all(band["low"] <= y["y"]) and np.all(y["y"] <= band["high"])
    assert np.all(band["high"][sec.nk:] - band["low"][sec.nk:] > 0)  # a band, not a line, once the step acts
    # the nominal step is scipy's step response of the model
    _, (ref,) = signal.dstep((*_positive_powers(sec.a, sec.b, sec.nk), TS), n=y["y"].size)
    np.testing.assert_allclose(y["y"], ref[:, 0], rtol=0, atol=1e-9)


def test_the_covariance_keeps_each_coefficients_interval(loops):
    sec, v = _views(loops["accepted"])
    cov = LV.coefficient_covariance(v["model"], sec)
    sd = np.array([(hi - lo) / (2 * LV.Z95) for lo, hi in sec.coefficient_ci95])
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), sd, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(cov) > -1e-12 * np.max(sd) ** 2)  # a covariance (positive semi-definite)
    # the band at the end of the step brackets the DC gain's interval midpoint (truth: 1)
    st = v["step"]
    assert st["low"][-1] < 1.0 < st["high"][-1] or abs(st["y"][-1] - 1.0) < 0.01


# ---------------------------------------------------------------------- residual tests
@pytest.mark.parametrize("kind", ["accepted", "caution", "rejected", "tracks"])
def test_bounds_drawn_equal_the_residual_tests(drawn, kind):
    sec, v, figs = drawn(kind)
    res = figs[3]
    auto, cross = _source(res, "autocorrelation"), _source(res, "cross-correlation")
    auto_b, cross_b = _source(res, "autocorrelation-bound"), _source(res, "cross-correlation-bound")
    # the whiteness bound and the largest |r| are the ones identify tested and wrote
    np.testing.assert_allclose(auto_b["high"], sec.whiteness_bound, rtol=1e-12)
    np.testing.assert_allclose(auto_b["low"], -sec.whiteness_bound, rtol=1e-12)
    assert np.max(np.abs(auto["r"])) == pytest.approx(sec.whiteness_max_abs, rel=1e-9)
    assert np.max(np.abs(cross["r"])) == pytest.approx(sec.cross_correlation_max_abs, rel=1e-9)
    # the cross-correlation's bound: the simultaneous 99 % band over lags 0..25 (Sidak), +-z / sqrt(N)
    from logtool.sysid.residual_tests import bound_z

    n = v["residuals"]["n"]
    np.testing.assert_allclose(cross_b["high"], bound_z(26) / np.sqrt(n), rtol=1e-12)
    # identify's whiteness: every lag inside the band and Ljung-Box p >= 0.01 (logtool.sysid.loops.residuals_white)
    from logtool.sysid.loops import LJUNG_BOX_MIN_P

    inside = np.max(np.abs(auto["r"])) <= sec.whiteness_bound
    assert (inside and sec.ljung_box_p >= LJUNG_BOX_MIN_P) == sec.whiteness_pass


# ---------------------------------------------------------------------- the page
@pytest.fixture(scope="module")
def rendered(loops, tmp_path_factory) -> tuple:
    """The page of one model file with a loop of every verdict, rendered once: (model file, figures, page)."""
    mf = _model_file(tmp_path_factory.mktemp("page"), list(loops.values()))
    figs = _Figures(dpi=40)
    return mf, figs, MP.render_model_page(mf, 0, figs)


def test_a_page_for_loops_of_every_verdict_works_standalone(rendered, tmp_path):
    mf, figs, page = rendered
    out = tmp_path / "report"
    I.write_static(out)
    (out / "models").mkdir()
    (out / "models" / "loops.html").write_text(page, encoding="utf-8")
    (out / "figures").mkdir()
    for name, png in figs.files.items():
        (out / "figures" / name).write_bytes(png)
    # one embed script, one div per figure: 4 for each loop with a model, none for the refused one
    inline = re.findall(r"<script(?![^>]*\bsrc=)[^>]*>", page)
    assert len(inline) == 1, inline
    assert len(re.findall(r'<div id="lt-\d+" data-root-id="m\d+"', page)) == 4 * 4
    # the scripts and images the page loads are in the folder
    for href in re.findall(r'(?:src|href)="(\.\./[^"]+)"', page):
        if href != "../index.html":
            assert (out / "models" / href).resolve().is_file(), href
    assert sorted(figs.files) and all(n.startswith("model0_loops.model_") for n in figs.files)
    assert '<a class="page" href="../index.html">Index</a>' in page
    assert "<noscript><figure><img src=\"../figures/model0_loops.model_position.png\"" in page
    # the summary: a row per loop, the refused one "no model" (nothing missing, nothing "n/a")
    (summary,) = pd.read_html(StringIO(re.search(r'<section id="summary">(.*?)</section>', page, re.S).group(1)))
    assert summary["Verdict"].tolist() == ["accepted", "caution", "rejected", "tracks", "refused"]
    assert summary["DC gain [95 %]"].tolist()[-1] == "no model" and "n/a" not in summary.to_string()


@pytest.mark.parametrize("kind", ["accepted", "caution", "rejected", "tracks", "refused"])
def test_each_loop_shows_its_verdict_and_reasons_beside_its_figures(loops, rendered, kind):
    page = rendered[2]
    lp = loops[kind]
    # three loops are "position" (accepted, tracks, rejected): this one's section is the one with its verdict
    sections = [m.group(1) for m in re.finditer(r'<section id="loop-[a-z]+">(.*?)</section>', page, re.S)]
    html = next(h for h in sections if f'<span class="{MP.VERDICT_CLASS[kind]}">{kind}</span>' in h)
    # the verdict box and the figures' divs in one flex row, the verdict first
    row = re.search(r'<div class="loop"><div class="verdict-box">(.*?)</div>(<div class="plots">.*?)?</div>', html,
                    re.S)
    assert row is not None
    assert all(H.esc(r) in html for r in lp["verdict_reasons"]), (kind, lp["verdict_reasons"])
    assert "Stretch used:" in html
    divs = re.findall(r'<div id="lt-\d+" data-root-id="m\d+"', html)
    if kind == "refused":
        assert not divs and "ARX orders" not in html  # no model: the verdict and its reasons only
    else:
        assert len(divs) == 4 and "validation on last third" in html
        assert "<noscript><figure><img" in html and "Coherent band (Hz)" in html


def test_the_page_embeds_every_figure_of_every_loop(loops, rendered):
    """Each loop with a model has its four figures' data in the page's one script (the names of ident_plots)."""
    script = re.search(r"<script>(.*?)</script>", rendered[2], re.S)
    assert script is not None
    with_model = [lp for lp in loops.values() if lp.get("a") is not None]
    with_band = [lp for lp in with_model if lp.get("coherent_band_hz") is not None]
    assert len(with_model) == 4 and with_band
    for name in ("bode-model", "bode-etfe", "poles", "zeros", "step", "step-band", "autocorrelation",
                 "autocorrelation-bound", "cross-correlation", "cross-correlation-bound"):
        assert script.group(1).count(f'"attributes":{{"name":"{name}"') == len(with_model), name
    # the band shaded on the gain, phase and coherence panels
    assert script.group(1).count('"name":"coherent-band"') == 3 * len(with_band)


def test_the_page_has_its_place_in_the_report(rendered):
    mf = rendered[0]
    assert MP.page_href(mf, 0) == "models/model0_loops.model.html" and MP.page_href(mf, 3).startswith("models/model3_")


def test_the_same_file_gives_the_same_page(loops, tmp_path):
    mf = _model_file(tmp_path, [loops["accepted"]])
    assert MP.render_model_page(mf, 0, _Figures(dpi=40), static=False) == MP.render_model_page(
        mf, 0, _Figures(dpi=40), static=False)


def test_a_model_file_without_loops_gets_its_page(tmp_path):
    from tests.test_report import make_model

    mf = D.load_inputs([make_model(tmp_path)]).models[0]
    figs = _Figures(dpi=40)
    page = MP.render_model_page(mf, 1, figs, index_href="../index.html")
    assert "no loops section" in page and "Preferred model" in page
    assert 'src="../figures/model1_model_validation.png"' in page
    assert {"model1_model_validation.png", "model1_model_residuals.png", "model1_model_step.png",
            "model1_model_rls.png"} <= set(figs.files)
    assert "data:image/png;base64" not in page  # the PNGs are files beside the page, not copies in it


# ---------------------------------------------------------------------- a real log
def _text(html: str) -> str:
    return " ".join(re.sub(r"<[^>]+>", " ", re.sub(r"<script.*?</script>", "", html, flags=re.S)).split())


@pytest.mark.long  # a real log identified and its page built (about 6 s); the pages of every verdict above are its fast form
def test_a_real_logs_page_shows_every_loop_with_a_model_without_na(tmp_path):
    """copter-3.3-althold.bin: identify, then the page; a loop with a model has its four figures and every
    number (no "n/a"), a loop without one its verdict and reasons."""
    from typer.testing import CliRunner

    from logtool.cli import app
    from tests.conftest import real_log

    log = real_log("copter-3.3-althold.bin")
    out = tmp_path / "real.model.json"
    r = CliRunner().invoke(app, ["identify", str(log), "-o", str(out)])
    assert r.exit_code == 0, r.output
    mf = D.load_inputs([out]).models[0]
    page = MP.render_model_page(mf, 0, _Figures(dpi=30))
    sections = dict(re.findall(r'<section id="loop-([a-z]+)">(.*?)</section>', page, re.S))
    with_model = 0
    for lp in mf.doc["loops"]:
        html = sections[lp["loop"]]
        assert f">{lp['verdict']}</span>" in html and all(H.esc(x) in html for x in lp["verdict_reasons"])
        if lp.get("a") is not None:
            with_model += 1
            assert len(re.findall(r'<div id="lt-\d+" data-root-id="m\d+"', html)) == 4, lp["loop"]
            assert "n/a" not in _text(html), (lp["loop"], re.findall(r".{60}n/a.{20}", _text(html)))
    assert with_model >= 1  # the velocity loop of this log has a model (rejected: its DC gain is negative)
    summary = re.search(r'<section id="summary">(.*?)</section>', page, re.S).group(1)
    assert "n/a" not in _text(summary) and "no model" in _text(summary)  # its position and thrust loops refused


# ---------------------------------------------------------------------- hover and the static copy
def test_every_figure_shows_values_on_hover_and_hides_lines_from_its_legend(drawn):
    from bokeh.models import HoverTool, Legend

    for fig in drawn("accepted")[2]:
        panels = list(fig.select({"type": Legend}))
        assert panels and all(lg.click_policy == "hide" for lg in panels)
        hovers = list(fig.select({"type": HoverTool}))
        assert hovers and all(h.renderers and h.tooltips for h in hovers)


def test_the_static_copy_draws_the_same_numbers(loops):
    """The PNG inside <noscript> (ident_figures.loop_panels) plots the arrays the interactive figures do."""
    from logtool.report import ident_figures as IF

    sec, v = _views(loops["accepted"])
    fig = IF.loop_panels(v["bode"], v["etfe"], v["band_hz"], v["pz"], v["step"], v["residuals"], unit="m per m")
    gain, phase, coh, pz, step, auto, cross = fig.axes
    assert gain.get_ylabel() == "Gain (dB)" and coh.get_ylabel() == "Coherence (1)"
    model = next(l for l in gain.lines if l.get_label() == "model")
    np.testing.assert_array_equal(model.get_ydata(), v["bode"]["gain_db"])
    etfe = next(l for l in phase.lines if l.get_label() == "empirical (ETFE)")
    np.testing.assert_array_equal(etfe.get_ydata(), v["etfe"]["phase_deg"])
    poles = next(l for l in pz.lines if l.get_label() == "poles")
    np.testing.assert_array_equal(poles.get_xdata(), v["pz"]["poles"].real)
    np.testing.assert_array_equal(next(l for l in step.lines if l.get_label() == "model").get_ydata(), v["step"]["y"])
    for ax, key in ((auto, "auto"), (cross, "cross")):
        np.testing.assert_array_equal(next(l for l in ax.lines if l.get_label() == "correlation").get_ydata(),
                                      v["residuals"][key])
    # the band shaded on the three frequency panels
    assert all(any(p.get_label() == "coherent band" for p in ax.patches) for ax in (gain, phase, coh))
