"""The report as a person sees it: opened in headless Chromium (Debian's chromium + chromedriver).

Checks that every image loaded (naturalWidth > 0), that the page logged no
console error, and saves screenshots (the whole page, and the overview at the
top).  The report is the committed demo report (reports/demo/index.html) when
there is one, and always one made here from synthetic results and model files.
Skipped with the reason when chromium or chromedriver is not installed
(``apt-get install -y chromium chromium-driver``; .ci/run does it).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest

from logtool.report import build_report

from test_report import make_model, make_results

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "reports" / "demo" / "index.html"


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


@pytest.fixture
def browser(tmp_path):
    chromium, driver_path = _binaries()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    profile = tempfile.mkdtemp(prefix="chromium-profile-", dir=tmp_path)
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", f"--user-data-dir={profile}", "--window-size=1280,1000"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(executable_path=driver_path), options=opts)
    drv.set_page_load_timeout(60)
    try:
        yield drv
    finally:
        drv.quit()


def _check_page(drv, index: Path, shots: Path, stem: str) -> dict:
    drv.get(index.resolve().as_uri())
    assert drv.execute_script("return document.readyState") == "complete"
    images = drv.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.src]);")
    assert images, "the report has no image"
    broken = [alt for alt, complete, width, _ in images if not complete or width <= 0]
    assert not broken, f"images that did not load: {broken}"
    errors = [e for e in drv.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, f"console errors: {errors}"
    title = drv.find_element("tag name", "h1").text
    assert "post-flight review" in title
    shots.mkdir(parents=True, exist_ok=True)
    drv.set_window_size(1280, 1000)
    assert drv.save_screenshot(str(shots / f"{stem}_overview.png"))
    height = drv.execute_script("return document.body.scrollHeight")
    drv.set_window_size(1280, min(int(height), 16000))
    assert drv.save_screenshot(str(shots / f"{stem}_full.png"))
    return {"images": len({src for *_, src in images})}


def test_synthetic_report_in_browser(browser, tmp_path):
    index = build_report([make_results(tmp_path, n_per_group=1), make_model(tmp_path)], tmp_path / "rep")
    info = _check_page(browser, index, tmp_path / "screenshots", "synthetic")
    assert info["images"] == len(list((tmp_path / "rep" / "figures").glob("*.png")))


def test_demo_report_in_browser(browser, tmp_path):
    if not DEMO.exists():
        pytest.skip(f"{DEMO} is absent: run `make demo` to make it")
    info = _check_page(browser, DEMO, tmp_path / "screenshots", "demo")
    assert info["images"] == len(list((DEMO.parent / "figures").glob("*.png")))
