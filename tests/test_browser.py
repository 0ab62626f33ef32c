"""The report as a person sees it: opened in headless Chromium (Debian's chromium + chromedriver).

Issue 23's browser test: the index, a flight page, an identification page and the fleet
dashboard of the demo report (``reports/demo``, written by ``make demo``) are opened from
``file://``; each must log no console error, load every image, draw its plots (Bokeh's
canvases exist and hold ink), show a value when the mouse hovers a plot, and request nothing
that is not ``file://`` (Chromium's network log). A report made here from synthetic results
and model files is always opened too.
Skipped with the reason when chromium or chromedriver is not installed
(``apt-get install -y chromium chromium-driver``; .ci/run does it). Screenshots go to the
test's temporary folder; ``make demo``'s are written by ``scripts/screenshots.py``.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import pytest

from logtool.report import build_report

from test_report import make_model, make_results

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "reports" / "demo"
# the local schemes a page of an offline report may load from (data: and blob: are made in the page)
LOCAL = ("file:", "data:", "blob:", "about:")

# Every <canvas> under a node, through the shadow roots Bokeh draws in; per canvas its size, how
# many of a sample of its pixels have ink (alpha > 0), and its box on the screen.
_CANVASES = """
const node = arguments[0] || document;
const out = [];
const walk = (root) => root.querySelectorAll('*').forEach(e => {
    if (e.tagName === 'CANVAS') out.push(e);
    if (e.shadowRoot) walk(e.shadowRoot); });
walk(node);
return out.map(c => {
    let ink = 0;
    try {
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        for (let i = 3; i < d.length; i += 4 * 7) if (d[i] > 0) ink++;
    } catch (e) { ink = -1; }
    const r = c.getBoundingClientRect();
    return [c.width, c.height, ink, r.left + window.scrollX, r.top + window.scrollY, r.width, r.height];
});
"""
# The text of the visible tooltips' values (Bokeh's .bk-tooltip-row-value), through shadow roots.
_TOOLTIPS = """
const out = [];
const walk = (root) => root.querySelectorAll('*').forEach(e => {
    if (e.classList && e.classList.contains('bk-tooltip-row-value') && e.offsetParent !== null)
        out.push(e.textContent);
    if (e.shadowRoot) walk(e.shadowRoot); });
walk(document);
return out;
"""


def _binaries():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not chromium or not driver:
        pytest.skip("no headless browser: install Debian's chromium and chromium-driver "
                    f"(found chromium={chromium}, chromedriver={driver})")
    try:
        import selenium  # noqa: F401
    except ImportError:
        pytest.skip("selenium is not installed (pip install -e '.[test]')")
    return chromium, driver


def make_driver(profile: str):
    """Headless Chromium at 1400 px that keeps the console and the network log."""
    chromium, driver_path = _binaries()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", f"--user-data-dir={profile}", "--window-size=1400,1000",
                 "--force-device-scale-factor=1"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    drv = webdriver.Chrome(service=Service(executable_path=driver_path), options=opts)
    drv.set_page_load_timeout(60)
    return drv


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    drv = make_driver(tempfile.mkdtemp(prefix="chromium-profile-", dir=tmp_path_factory.mktemp("browser")))
    try:
        yield drv
    finally:
        drv.quit()


def _requests(drv) -> list[str]:
    """The URLs the report's pages requested since the last call (Chromium's Network.requestWillBeSent events
    of documents opened from file://; the browser's own start page, chrome://, is not the report's)."""
    urls = []
    for entry in drv.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            params = msg["params"]
            if str(params.get("documentURL", "")).startswith("file:"):
                urls.append(params["request"]["url"])
    return urls


def _open(drv, page: Path) -> None:
    drv.get_log("browser")  # drop what an earlier page logged
    _requests(drv)
    drv.get(page.resolve().as_uri())
    assert drv.execute_script("return document.readyState") == "complete"


def _roots(drv) -> list:
    return drv.find_elements("css selector", "[data-root-id]")


def _wait_for_canvases(drv, n_roots: int, timeout_s: float = 30.0) -> list:
    """Each Bokeh root's canvases, once every root has drawn one with ink (or the time is up)."""
    end = time.monotonic() + timeout_s
    while True:
        per_root = [drv.execute_script(_CANVASES, r) for r in _roots(drv)]
        if (len(per_root) == n_roots and all(any(c[2] > 0 for c in cs) for cs in per_root)) \
                or time.monotonic() > end:
            return per_root
        time.sleep(0.25)


def _hover_value(drv, canvases: list, tries: int = 6) -> list[str]:
    """Move the mouse across the largest canvases (up to ``tries``), row by row; the tooltip values
    shown on the way (a plot's hover answers only over its glyphs: a line, the points of one day)."""
    for *_, left, top, cw, ch in sorted(canvases, key=lambda c: -c[5] * c[6])[:tries]:
        drv.execute_script("window.scrollTo(0, arguments[0]);", max(0, top - 200))
        y0 = drv.execute_script("return window.scrollY;")
        for yfrac in (0.5, 0.35, 0.65, 0.2, 0.8, 0.1, 0.9):
            for frac in (0.5, 0.3, 0.7, 0.4, 0.6, 0.2, 0.8, 0.1, 0.9):
                x, y = left + frac * cw, top - y0 + yfrac * ch
                drv.execute_cdp_cmd("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y})
                time.sleep(0.05)
                shown = [t for t in drv.execute_script(_TOOLTIPS) if t.strip()]
                if shown:
                    return shown
    return []


def check_page(drv, page: Path, shots: Path | None = None, *, interactive: bool = True, plots: bool = True,
               hover: bool = True) -> dict:
    """Open ``page`` and check it as issue 23's browser test asks; what was found.

    Every Bokeh root must draw a canvas with ink and a hover over its plots must show a value;
    ``interactive``: the page must have one. A page without (a synthetic report's, or one still drawn
    as PNGs) must show its plots as loaded images or inline SVG, unless not ``plots``.
    """
    _open(drv, page)
    images = drv.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.src]);")
    broken = [alt for alt, complete, width, _ in images if not complete or width <= 0]
    assert not broken, f"{page.name}: images that did not load: {broken}"
    n_roots = len(_roots(drv))
    assert n_roots or not interactive, f"{page.name}: no interactive plot (no Bokeh root)"
    per_root = _wait_for_canvases(drv, n_roots) if n_roots else []
    blank = [i for i, cs in enumerate(per_root) if not any(c[0] > 0 and c[1] > 0 and c[2] > 0 for c in cs)]
    assert not blank, f"{page.name}: Bokeh roots {blank} of {n_roots} drew no canvas with ink"
    shown = _hover_value(drv, [c for cs in per_root for c in cs]) if per_root and hover else []
    if n_roots:
        assert not hover or any(re.search(r"\d", t) for t in shown), (
            f"{page.name}: hovering a plot showed no value ({shown})")
    elif plots:
        svgs = drv.execute_script("return Array.from(document.querySelectorAll('svg')).filter("
                                  "s => s.childElementCount > 0).length;")
        assert images or svgs, f"{page.name}: no plot (no Bokeh root, no image, no SVG)"
    errors = [e for e in drv.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, f"{page.name}: console errors: {errors}"
    outside = [u for u in _requests(drv) if not u.startswith(LOCAL)]
    assert not outside, f"{page.name}: requests that leave file://: {outside}"
    if shots is not None:
        shots.mkdir(parents=True, exist_ok=True)
        assert drv.save_screenshot(str(shots / f"{page.stem}.png"))
    return {"images": len({src for *_, src in images}), "roots": n_roots, "hover": shown}


def _demo_pages() -> dict[str, Path]:
    """The four pages of the demo report, by scripts/screenshots.py's rule (the index's first links)."""
    if not (DEMO / "index.html").exists():
        pytest.skip(f"{DEMO}/index.html is absent: run `make demo` to make it")
    if not (DEMO / "flights").is_dir():
        pytest.skip(f"{DEMO} is the one-page report of before issue 23: run `make demo` to remake it")
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from screenshots import pages_of
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    return pages_of(DEMO, DEMO / "fleet")


@pytest.mark.long  # a whole synthetic report built and opened in Chromium (about 12 s); the demo pages' browser tests are its fast form
def test_synthetic_report_in_browser(browser, tmp_path):
    index = build_report([make_results(tmp_path, n_per_group=1), make_model(tmp_path)], tmp_path / "rep")
    info = check_page(browser, index, tmp_path / "screenshots")  # the box plots: interactive
    assert info["roots"] == 1  # the three box plots in one row
    assert "post-flight review" in browser.find_element("tag name", "h1").text
    # every page (a flight's without its log has no plot): no error, nothing from outside
    for page in sorted((tmp_path / "rep").rglob("*.html")):
        check_page(browser, page, interactive=False, plots=False)


def test_the_network_check_sees_a_request_that_leaves_file(browser, tmp_path):
    """The check above can fail: a page that asks the network for an image is caught (port 9, discard:
    refused on this machine, so nothing leaves it)."""
    page = tmp_path / "outside.html"
    page.write_text('<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
                    '<img src="http://127.0.0.1:9/x.png" alt="x"></body></html>')
    _open(browser, page)
    time.sleep(0.5)
    assert "http://127.0.0.1:9/x.png" in _requests(browser)


# The four pages issue 23 names, all interactive. The identification page's and the fleet dashboard's
# hovers answer only over a glyph (a Bode line, the points of the demo's one day): a sweep of the mouse
# misses them, so their hover values are checked at a glyph's own screen position by
# tests/test_report_model_page_browser.py and tests/test_fleet_dashboard_browser.py.
@pytest.mark.parametrize("key, hover", [("index", True), ("flight", True), ("identification", False),
                                        ("fleet", False)])
def test_demo_report_in_browser(browser, tmp_path, key, hover):
    pages = _demo_pages()
    assert key in pages, f"the demo report has no {key} page ({sorted(pages)})"
    check_page(browser, pages[key], tmp_path / "screenshots", interactive=True, hover=hover)
