"""How fast the design page follows a slider, against Panel's own floor, in the same run.

Two pages are served in this process on 127.0.0.1 and driven in the system's
headless Chromium (Playwright):

* the design page of ``scanvib ui`` (:func:`scanvib.ui.server.server`, the
  ``mems`` rig of the long-scan suite, 3 s scans), and
* a floor page: one Panel slider whose callback writes its value into a text
  pane, nothing else; its round trip is what any Panel page costs on this
  machine (the keyboard event, the websocket both ways, the redraw).

For each page the β slider (the floor's only slider) is moved by one step
with the keyboard ``--moves`` times, and the time from the key press to the
new text in the page is taken (checked on every animation frame, so the
wait adds at most one frame; Playwright's own ``wait_for`` polls at 100 ms
steps, too coarse here). The first move is a warm-up.
The server's own time for each design-page update (its "analysis #N updated in
… ms" line) is read off the page object. Printed: medians and 90th percentiles,
and the design page's median as a ratio to the floor's.

Usage: ``python bench/ui_latency.py [--moves 20] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import shutil
import socket
import statistics
import sys
import time
from typing import Any

import numpy as np
import panel as pn
from playwright.sync_api import Page, sync_playwright

from scanvib.ui.server import server, url, worker_pool
from scanvib.ui.state import rig_from_preset
from scanvib.version import __version__


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def floor_app() -> Any:
    """The floor: a slider and the text its callback writes."""
    slider = pn.widgets.IntSlider(name="beta", start=0, end=10_000, value=100,
                                  css_classes=["fl-beta"])  # fmt: skip
    shown = pn.pane.Markdown("value 100", css_classes=["fl-text"])
    slider.param.watch(lambda e: setattr(shown, "object", f"value {e.new}"), "value")
    return pn.Column(slider, shown)


#: Whether the element of class ``cls`` (searched through the shadow roots Bokeh renders
#: into) shows ``text``; polled on every animation frame, so the wait adds at most a frame.
SHOWS = """([cls, text]) => {
    const find = (root) => {
        for (const el of root.querySelectorAll("*")) {
            if (el.classList && el.classList.contains(cls)) return el;
            if (el.shadowRoot) { const hit = find(el.shadowRoot); if (hit) return hit; }
        }
        return null;
    };
    const host = find(document);
    if (!host) return false;
    return (host.shadowRoot || host).textContent.includes(text);
}"""


def move_and_wait(pg: Page, handle: str, shown: str, expected: str) -> float:
    """Press ArrowRight on the slider ``handle``; seconds until class ``shown`` has ``expected``."""
    key = pg.locator(handle).first
    key.focus()
    start = time.perf_counter()
    key.press("ArrowRight")
    pg.wait_for_function(SHOWS, arg=[shown, expected], polling="raf")
    return time.perf_counter() - start


def shown_analyses(pg: Page) -> int:
    """The number of the last analysis the design page shows (its timing line)."""
    found = re.search(r"#(\d+)", pg.locator(".sv-timing pre").first.inner_text())
    return int(found.group(1)) if found else 0


def summary(seconds: list[float]) -> dict[str, float]:
    ms = np.array(seconds[1:]) * 1e3  # the first move warms up
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "moves": int(ms.size)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=20)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    chromium = shutil.which("chromium")
    if chromium is None:
        print("ui_latency: error: chromium is not installed", file=sys.stderr)
        return 2
    design_port, floor_port = free_port(), free_port()
    pages: list[Any] = []
    pool = worker_pool()
    design = server(rig_from_preset("mems"), design_port, threaded=True, pages=pages, pool=pool)
    floor = pn.serve(floor_app, port=floor_port, address="127.0.0.1", show=False,
                     threaded=True, start=True, verbose=False,
                     websocket_origin=[f"127.0.0.1:{floor_port}"])  # fmt: skip
    time.sleep(0.5)
    browser_s: dict[str, list[float]] = {"design": [], "floor": []}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, headless=True)
            pg = browser.new_page(viewport={"width": 1500, "height": 1100})
            pg.set_default_timeout(120_000)
            pg.goto(f"http://127.0.0.1:{floor_port}/")
            pg.locator(".fl-text", has_text="value 100").wait_for()
            for k in range(args.moves):
                browser_s["floor"].append(
                    move_and_wait(pg, ".fl-beta .noUi-handle", "fl-text", f"value {101 + k}")
                )
            pg.goto(url(design_port))
            pg.locator(".sv-dominant pre").wait_for()
            n = shown_analyses(pg)
            box = pg.locator(".sv-duration input").first
            box.fill("3")
            box.press("Enter")
            pg.locator(".sv-timing pre", has_text=f"#{n + 1} ").wait_for()
            page = pages[-1]
            for _ in range(args.moves):
                n = shown_analyses(pg)
                browser_s["design"].append(
                    move_and_wait(pg, ".sv-beta .noUi-handle", "sv-timing", f"#{n + 1} ")
                )
            server_s = page.timings[-args.moves :]
            browser.close()
    finally:
        design.stop()
        floor.stop()
        pool.shutdown(wait=True, cancel_futures=True)
    out = {
        "design_browser": summary(browser_s["design"]),
        "design_server": summary(server_s),
        "floor_browser": summary(browser_s["floor"]),
        "python": platform.python_version(), "machine": platform.machine(),
        "panel": pn.__version__, "scanvib_version": __version__,
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }  # fmt: skip
    ratio = out["design_browser"]["median_ms"] / out["floor_browser"]["median_ms"]
    out["design_over_floor"] = ratio
    for name in ("design_browser", "design_server", "floor_browser"):
        row = out[name]
        print(f"{name:15s} median {row['median_ms']:6.0f} ms  p90 {row['p90_ms']:6.0f} ms  "
              f"({row['moves']} moves)")  # fmt: skip
    print(
        f"design page / floor page (browser medians): {ratio:.2f}×; "
        f"server share of the design page's median: "
        f"{statistics.median(server_s[1:]) / statistics.median(browser_s['design'][1:]):.0%}"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
