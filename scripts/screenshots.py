"""Screenshots of the report's pages at 1400 px, in headless Chromium (``make demo`` runs it).

    python scripts/screenshots.py reports/demo [--out reports/demo] [--fleet reports/demo/fleet]

Writes ``screenshot-index.png``, ``screenshot-flight.png`` (the first flight's page),
``screenshot-identification.png`` (the first model file's page) and ``screenshot-fleet.png``
(the fleet dashboard) into ``--out``; a page the report does not have is left out with a
line saying so.  Without Debian's chromium and chromedriver, or selenium, it prints one line
and exits 0: the screenshots are a convenience of the demo, not part of the report.
It also prints how long each page took to open (``performance.timing``: navigation start
to the load event, plus the wait for Bokeh's canvases).
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

WIDTH, HEIGHT = 1400, 1000


def _driver(profile: str):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--hide-scrollbars", f"--user-data-dir={profile}", f"--window-size={WIDTH},{HEIGHT}"):
        opts.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path=shutil.which("chromedriver")), options=opts)


def pages_of(report: Path, fleet: Path | None) -> dict[str, Path]:
    """The four pages: the index, its first flight page and first model page (by the index's links), the fleet
    dashboard; a page the report lacks is not in the dict."""
    index = report / "index.html"
    out = {"index": index}
    text = index.read_text(encoding="utf-8") if index.is_file() else ""
    for key, pattern in (("flight", r'href="(flights/[^"#]+\.html)"'), ("identification", r'href="(models/[^"#]+\.html)"')):
        m = re.search(pattern, text)
        if m and (report / m.group(1)).is_file():
            out[key] = report / m.group(1)
    if fleet is not None and (fleet / "index.html").is_file():
        out["fleet"] = fleet / "index.html"
    return out


def wait_for_plots(drv, timeout_s: float = 20.0) -> int:
    """Wait until every Bokeh root on the page has drawn (its canvases exist); the number of canvases."""
    script = """
      const canvases = [];
      const walk = (root) => { root.querySelectorAll('*').forEach(e => {
          if (e.tagName === 'CANVAS') canvases.push(e);
          if (e.shadowRoot) walk(e.shadowRoot); }); };
      walk(document);
      const roots = document.querySelectorAll('[data-root-id]').length;
      return [roots, canvases.length];
    """
    end = time.monotonic() + timeout_s
    roots, n = drv.execute_script(script)
    while roots and n == 0 and time.monotonic() < end:
        time.sleep(0.2)
        roots, n = drv.execute_script(script)
    time.sleep(0.5 if roots else 0.0)  # the last paint
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--fleet", type=Path, default=None)
    args = ap.parse_args(argv)
    missing = [b for b in ("chromium", "chromedriver") if not (shutil.which(b) or shutil.which(b + "-browser"))]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium")
    if missing:
        print(f"screenshots skipped: {', '.join(missing)} not installed")
        return 0
    out = args.out or args.report
    pages = pages_of(args.report, args.fleet)
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        drv = _driver(profile)
        try:
            for key in ("index", "flight", "identification", "fleet"):
                if key not in pages:
                    print(f"screenshot-{key}.png: skipped (the report has no {key} page)")
                    continue
                t0 = time.monotonic()
                drv.get(pages[key].resolve().as_uri())
                n = wait_for_plots(drv)
                wall = time.monotonic() - t0
                load = drv.execute_script("const t = performance.timing; return t.loadEventEnd - t.navigationStart;")
                path = out / f"screenshot-{key}.png"
                drv.save_screenshot(str(path))
                print(f"{path}: {pages[key].name}, {n} canvases, load event {load / 1000:.2f} s, "
                      f"drawn in {wall:.2f} s")
        finally:
            drv.quit()
    return 0


if __name__ == "__main__":
    sys.exit(main())
