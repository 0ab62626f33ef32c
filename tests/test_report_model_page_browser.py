"""The identification page in headless Chromium (Debian's chromium + chromedriver, as tests/test_browser.py).

The page of a model file with an accepted and a refused loop, written as the report
lays it out (``models/``, ``static/``, ``figures/``), opened from ``file://``: no
console error, every figure drawn (its canvas not blank), a hover shows the value
under the pointer, and nothing is requested from outside the folder.  Skipped with
the reason when chromium, chromedriver or selenium is missing.
"""

from __future__ import annotations

import time

import pytest

from logtool.report import interactive as I
from logtool.report import model_page as MP
from logtool.report.build import _Figures
from test_browser import browser  # noqa: F401  (the fixture)
from tests.test_report_model_page import _loop, _model_file

# How much of a figure's canvas is not the background: well above nothing, so a figure whose glyphs did not
# draw (only its frame and axes would then be there, about 2 %) fails.
INKED = 0.03


@pytest.fixture
def page(tmp_path):
    mf = _model_file(tmp_path, [_loop("accepted"), _loop("refused")])
    figs = _Figures(dpi=40)
    html = MP.render_model_page(mf, 0, figs)
    out = tmp_path / "report"
    I.write_static(out)
    (out / "figures").mkdir()
    for name, png in figs.files.items():
        (out / "figures" / name).write_bytes(png)
    path = out / MP.page_href(mf, 0)
    path.parent.mkdir()
    path.write_text(html, encoding="utf-8")
    return path


def _wait_for_bokeh(drv, roots: int, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if drv.execute_script("return !!(window.Bokeh && Bokeh.index && Bokeh.index.roots.length >= arguments[0])",
                              roots):
            return
        time.sleep(0.25)
    raise AssertionError(f"Bokeh did not render {roots} roots in {timeout_s} s")


def _hover(drv, title: str, source: str, x: str, y: str, i: int) -> list[str]:
    """Move the pointer onto sample ``i`` of data source ``source`` in the figure titled ``title``...; the
    tooltips then shown."""
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    pos = drv.execute_script("""
        const [title, name, xk, yk, i] = arguments;
        const v = Array.from(Bokeh.index.query(v => v.model.type == "Figure" && v.model.title
                                                    && v.model.title.text.startsWith(title)))[0];
        v.el.scrollIntoView();
        const src = Bokeh.documents[0].get_model_by_name(name);
        const r = v.el.getBoundingClientRect();
        return [r.left + v.frame.x_scale.compute(src.data[xk][i]), r.top + v.frame.y_scale.compute(src.data[yk][i])];
        """, title, source, x, y, i)
    action = ActionBuilder(drv)
    action.pointer_action.move_to_location(int(pos[0]), int(pos[1]))
    action.perform()
    time.sleep(0.5)
    return drv.execute_script("""
        const out = [];
        for (const h of Bokeh.index.query(v => v.model.type == "HoverTool"))
            for (const [, tt] of (h.ttmodels || new Map()))
                if (tt.position) out.push(tt.content.textContent);
        return out;""")


def test_the_identification_page_in_a_browser(browser, page):  # noqa: F811
    drv = browser
    drv.set_window_size(1400, 1000)
    drv.get(page.as_uri())
    _wait_for_bokeh(drv, 4)  # the accepted loop's Bode, pole-zero, step and residual figures
    errors = [e for e in drv.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, f"console errors: {errors}"
    # every figure drawn: the share of its canvas's pixels that are not white
    inked = drv.execute_script("""
        return Array.from(Bokeh.index.query(v => v.model.type == "Figure")).map(v => {
            const c = v.export("png").canvas, d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
            let n = 0;
            for (let k = 0; k < d.length; k += 4) if (d[k] < 240 || d[k + 1] < 240 || d[k + 2] < 240) n++;
            return [v.model.title ? v.model.title.text : "", n / (d.length / 4)];
        });""")
    assert len(inked) == 7, inked  # gain, phase, coherence; pole-zero; step; two correlations
    assert all(share > INKED for _, share in inked), inked
    # a hover shows the value under the pointer, on a stem plot and on the step (a vline over a step glyph)
    r = drv.execute_script("return Bokeh.documents[0].get_model_by_name('autocorrelation').data.r[3]")
    shown = _hover(drv, "Residual autocorrelation", "autocorrelation", "lag", "r", 3)
    assert any("lag: 4" in s and f"r: {r:.3f}" in s for s in shown), (shown, r)
    y = drv.execute_script("return Bokeh.documents[0].get_model_by_name('step').data.y[10]")
    shown = _hover(drv, "Unit-step", "step", "t_s", "y", 10)
    assert any(f"y: {y:.4f}" in s and "95 %" in s for s in shown), (shown, y)
    # nothing outside the folder: every script, image and link of the page is a file:// path (or inline data)
    urls = drv.execute_script("""
        return Array.from(document.querySelectorAll("[src],[href]")).map(e => e.src || e.href)
            .concat(performance.getEntriesByType("resource").map(e => e.name));""")
    assert urls and all(u.startswith(("file://", "data:")) for u in urls), [u for u in urls if not u.startswith(("file://", "data:"))]
