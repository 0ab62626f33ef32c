"""The fleet dashboard as a person uses it: opened in headless Chromium (Debian's chromium + chromedriver).

On the made-up dataset of ``test_fleet_report`` (4 vehicles, 8 days, two drifts made on purpose):
the page loads with no console error and no request outside ``file://``, every chart draws on
its canvas, hovering a point shows its value, clicking it opens its flight's page, and a click
on a column's header sorts the drift table.  Skipped with the reason when chromium,
chromedriver or selenium is absent (as ``tests/test_browser.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from logtool.fleet import metrics as M
from logtool.report import fleet_charts as C
from logtool.report.fleet import build_fleet_report

from test_browser import make_driver
from test_fleet_report import NEVER_LOGGED, _write_dataset

# a fleet dataset written and its dashboard opened in Chromium (about a minute for the module):
# make test-long; make test checks the dashboard's pages without a browser (test_fleet_report.py)
pytestmark = pytest.mark.long

CHARTS = [m.name for m in M.FLEET_METRICS if m.name != NEVER_LOGGED]  # the never-logged metric has no chart

#: The canvases of one chart (Bokeh draws inside shadow roots), each as its count of pixels that are
#: neither transparent nor near-white: a chart that drew nothing has none.
INK_JS = """
const out = [];
function walk(root) {
  root.querySelectorAll('*').forEach(e => {
    if (e.shadowRoot) walk(e.shadowRoot);
    if (e.tagName === 'CANVAS' && e.width > 0 && e.height > 0) {
      const px = e.getContext('2d').getImageData(0, 0, e.width, e.height).data;
      let n = 0;
      for (let i = 0; i < px.length; i += 4) if (px[i + 3] > 0 && Math.min(px[i], px[i + 1], px[i + 2]) < 230) n++;
      out.push(n);
    }
  });
}
walk(document.getElementById(arguments[0]));
return out;
"""

#: Where on the screen a vehicle's first point of a chart is drawn, and that flight's log hash.
POINT_JS = """
const [chart, vehicle] = arguments;
for (const pv of Object.values(Bokeh.index)) {
  if (pv.model.name !== chart || !pv.renderer_views) continue;
  pv.el.scrollIntoView({block: 'center'});
  const box = pv.canvas_view.el.getBoundingClientRect();
  for (const rv of pv.renderer_views.values()) {
    const f = rv.model.view && rv.model.view.filter;
    if (!f || f.group !== vehicle || !rv.glyph.sx) continue;
    const rows = [...rv.model.view.indices];
    return {x: box.left + rv.glyph.sx[0], y: box.top + rv.glyph.sy[0],
            log_hash: rv.model.data_source.data.log_hash[rows[0]]};
  }
}
return null;
"""

#: The text of the tooltips shown (each a shadow root; its style sheets left out).
TOOLTIP_JS = """
const out = [];
function walk(root) {
  root.querySelectorAll('*').forEach(e => {
    if (!e.shadowRoot) return;
    if (e.classList.contains('bk-Tooltip'))
      out.push([...e.shadowRoot.children].filter(c => !['STYLE', 'LINK'].includes(c.tagName))
               .map(c => c.innerText).join(' '));
    walk(e.shadowRoot);
  });
}
walk(document);
return out;
"""


@pytest.fixture(scope="module")
def dashboard(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fleetdash")
    build_fleet_report(_write_dataset(root / "ds"), root / "report")
    return root / "report" / "index.html"


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    # the report's browser (tests/test_browser.py): headless Chromium at 1400 px with its console and network log
    drv = make_driver(str(tmp_path_factory.mktemp("chromium-profile")))
    try:
        yield drv
    finally:
        drv.quit()


def _open(drv, index: Path) -> None:
    """Load the dashboard and wait until Bokeh has drawn every chart's points."""
    from selenium.webdriver.support.ui import WebDriverWait

    drv.get(index.as_uri())
    drawn = ("return !!window.Bokeh && Object.values(Bokeh.index).filter(pv => pv.renderer_views && "
             "[...pv.renderer_views.values()].some(rv => rv.glyph && rv.glyph.sx && rv.glyph.sx.length)).length")
    WebDriverWait(drv, 60, poll_frequency=0.2).until(lambda d: d.execute_script(drawn) == len(CHARTS))


def _mouse(drv, kind: str, x: float, y: float) -> None:
    drv.execute_cdp_cmd("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left",
                                                     "clickCount": 1 if kind != "mouseMoved" else 0})


def test_the_dashboard_renders_offline_with_no_console_error(driver, dashboard):
    driver.get_log("performance")  # the events so far: only this load's requests are read below
    _open(driver, dashboard)
    errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, f"console errors: {errors}"
    for metric in CHARTS:
        ink = driver.execute_script(INK_JS, f"chart-{metric}")
        assert ink and max(ink) > 1000, (metric, ink)  # axes, grid, lines and points on its main canvas
    urls = [json.loads(e["message"])["message"]["params"]["request"]["url"] for e in driver.get_log("performance")
            if '"Network.requestWillBeSent"' in e["message"]]
    assert urls and all(u.startswith(("file://", "data:")) for u in urls), [
        u for u in urls if not u.startswith(("file://", "data:"))]
    assert any(u.endswith(".min.js") for u in urls)  # BokehJS, from static/


def test_a_point_shows_its_value_and_opens_its_flight(driver, dashboard):
    _open(driver, dashboard)
    p = driver.execute_script(POINT_JS, "trend|battery_res_ohm", "v2")
    assert p, "no point of v2 on the battery resistance chart"
    _mouse(driver, "mouseMoved", p["x"], p["y"])
    from selenium.webdriver.support.ui import WebDriverWait

    tips = WebDriverWait(driver, 10, poll_frequency=0.2).until(
        lambda d: [t for t in d.execute_script(TOOLTIP_JS) if t.strip()])
    # v2's first flight: 0.03 Ohm, day 0 at 10:00 UTC (test_fleet_report's _value and _log_rows)
    assert any("v2" in t and "0.03 Ohm" in t and "2026-03-02 10:00 UTC" in t and "v2-d0.bin" in t
               for t in tips), tips
    _mouse(driver, "mousePressed", p["x"], p["y"])
    _mouse(driver, "mouseReleased", p["x"], p["y"])
    page = dashboard.parent / C.FLIGHT_URL.replace("@log_hash", p["log_hash"])
    WebDriverWait(driver, 20, poll_frequency=0.2).until(lambda d: d.current_url == page.as_uri())
    assert "v2-d0.bin" in driver.find_element("tag name", "h1").text


def _column(drv, table_id: str, i: int) -> list[str]:
    return drv.execute_script(f"return [...document.getElementById('{table_id}').tBodies[0].rows]"
                              f".map(r => r.cells[{i}].textContent.trim())")


def test_a_click_on_a_header_sorts_the_drift_table(driver, dashboard):
    _open(driver, dashboard)
    headers = driver.find_elements("css selector", "#drift thead th")
    names = [h.text for h in headers]
    slope = names.index("slope per day")
    assert _column(driver, "drift", names.index("flagged"))[:2] == ["yes", "yes"]  # as written: flagged first
    driver.execute_script("arguments[0].click()", headers[slope])
    up = [float(v) for v in _column(driver, "drift", slope)]
    assert up == sorted(up) and up[-1] == pytest.approx(5.0, rel=1e-3)  # v3's +5 us/day, the steepest
    driver.execute_script("arguments[0].click()", headers[slope])
    assert [float(v) for v in _column(driver, "drift", slope)] == sorted(up, reverse=True)
    driver.execute_script("arguments[0].click()", headers[names.index("vehicle")])
    vehicles = _column(driver, "drift", names.index("vehicle"))
    assert vehicles == sorted(vehicles) and set(vehicles) == {"v1", "v2", "v3", "v4"}
