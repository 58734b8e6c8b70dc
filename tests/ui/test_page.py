"""The design page in a real browser: headless Chromium driven by Playwright.

The system's Chromium (``shutil.which("chromium")``) through ``executable_path``;
without it (or without Playwright) the tests are skipped, except under CI
(``CI=true``), where they fail. The page is served in-process on a free port
(:func:`scanvib.ui.server.server`, threaded). Expected numbers come from the
command line (:func:`scanvib.cli.main`), not from the page's code.

:func:`screenshot` (run by hand: ``python tests/ui/test_page.py``) writes
``docs/images/ui.png``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from scanvib.cli import main

ON_CI = os.environ.get("CI") == "true"
CHROMIUM = shutil.which("chromium")
ROOT = Path(__file__).resolve().parents[2]
WAIT_MS = 90_000  # first session: numba compiles in the worker
SHORT = "3"  # s: 3 s scans keep the background runs short


def _missing(what: str) -> None:
    if ON_CI:
        pytest.fail(f"{what} is missing under CI (.ci/run installs it)")
    pytest.skip(f"{what} is not installed")


try:
    from playwright.sync_api import Page, sync_playwright
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None  # type: ignore[assignment]
    Page = Any  # type: ignore[assignment,misc]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[int, list]]:
    if sync_playwright is None:
        _missing("playwright")
    if CHROMIUM is None:
        _missing("chromium")
    pytest.importorskip("panel")
    from scanvib.ui.server import server, worker_pool
    from scanvib.ui.state import rig_from_preset

    port, pages, pool = free_port(), [], worker_pool()  # the runs in processes, as scanvib ui
    thread = server(rig_from_preset("mems"), port, threaded=True, pages=pages, pool=pool)
    time.sleep(0.5)
    yield port, pages
    thread.stop()
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.fixture(scope="module")
def page(served: tuple[int, list]) -> Iterator[Page]:
    from scanvib.ui.server import url

    port, _ = served
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        pg = browser.new_page(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
        pg.set_default_timeout(WAIT_MS)
        pg.goto(url(port))
        pg.locator(".sv-dominant pre").wait_for()
        yield pg
        browser.close()


def text(pg: Page, name: str) -> str:
    return pg.locator(f".sv-{name} pre").first.inner_text()


def analyses(pg: Page) -> int:
    return int(re.search(r"#(\d+)", text(pg, "timing")).group(1))


def enter(pg: Page, name: str, value: str) -> None:
    """Type ``value`` into the field of control ``name`` and press Enter."""
    box = pg.locator(f".sv-{name} input").first
    box.fill(value)
    box.press("Enter")


def wait_analysis(pg: Page, after: int) -> float:
    """Wait for analysis number ``after + 1`` on the page; the seconds it took to show."""
    start = time.perf_counter()
    pg.locator(".sv-timing pre", has_text=f"#{after + 1} ").wait_for()
    return time.perf_counter() - start


def cli_dominant(capsys, *flags: str) -> str:
    """``scanvib analyze``'s dominant-pole line, from its JSON file (the server logs to stdout)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "analysis.json"
        assert main(["analyze", "--preset", "mems", *flags, "--json", str(path)]) == 0
        capsys.readouterr()
        dom = json.loads(path.read_text(encoding="utf-8"))["dominant_pole"]
    return f"dominant pole: {dom['re']:.4g}{dom['im']:+.4g}j rad/s, damping {dom['damping']:.3g}"


def cli_error(capsys, *argv: str) -> str:
    assert main(list(argv)) == 2
    return capsys.readouterr().err.strip()


def test_page_loads_with_the_cli_numbers(page: Page, capsys) -> None:
    assert "design page" in page.content()
    assert text(page, "dominant") == cli_dominant(capsys)  # β = 160, the preset's
    n = analyses(page)
    enter(page, "duration", SHORT)
    wait_analysis(page, n)
    page.locator(".sv-status pre", has_text="done: flat, 3 s").wait_for()


def test_moving_beta_shows_analyze_dominant_pole(page: Page, served, capsys) -> None:
    _, pages = served
    n = analyses(page)
    enter(page, "beta", "120")
    seconds = wait_analysis(page, n)
    assert text(page, "dominant") == cli_dominant(capsys, "--beta", "120")
    handle = page.locator(".sv-beta .noUi-handle").first  # the slider itself, by keyboard
    handle.focus()
    handle.press("ArrowRight")
    seconds = max(seconds, wait_analysis(page, n + 1))
    assert pages[-1].gains["beta"].value == 121.0
    assert text(page, "dominant") == cli_dominant(capsys, "--beta", "121")
    wall, cpu = max(pages[-1].timings[-2:]), max(pages[-1].cpu_timings[-2:])
    print(f"\nβ move → view: {1e3 * seconds:.0f} ms in the browser; on the server "
          f"{1e3 * wall:.0f} ms wall, {1e3 * cpu:.0f} ms CPU")  # fmt: skip
    assert cpu < 0.2  # the work of an update; the wall time also holds the machine's load


def test_switching_the_scenario_runs_it(page: Page, served) -> None:
    _, pages = served
    page.locator(".sv-scenario select").select_option("seams")
    page.locator(".sv-status pre", has_text="done: seams, 3 s").wait_for()
    assert pages[-1].done.scenario.name == "seams"
    cells = page.locator(".sv-metrics td").all_inner_texts()
    vib = float(cells[cells.index("vib_rms [m/s²]") + 1])
    assert vib == pytest.approx(pages[-1].run.design.metrics["vib_rms"], rel=1e-3)


def test_saved_design_loads_with_simulate(page: Page, served, tmp_path: Path, capsys) -> None:
    _, pages = served
    with page.expect_download() as download:
        page.locator(".sv-save button").first.click()
    path = tmp_path / download.value.suggested_filename
    download.value.save_as(path)
    assert path.name == "design.toml"
    from scanvib.config.sources import load_config

    assert load_config(path) == pages[-1].done.config
    assert main(["simulate", "--config", str(path)]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["vib_rms"] == pages[-1].run.design.metrics["vib_rms"]


def test_export_c_downloads_the_export_folder(page: Page, tmp_path: Path) -> None:
    with page.expect_download() as download:
        page.locator(".sv-export button").first.click()
    path = tmp_path / download.value.suggested_filename
    download.value.save_as(path)
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    assert {"scanvib_ctrl/scanvib_ctrl.c", "scanvib_ctrl/manifest.json"} <= names


def test_uploaded_toml_becomes_the_rig(page: Page, served, tmp_path: Path) -> None:
    _, pages = served
    good = tmp_path / "slow.toml"
    good.write_text("[controller]\nbeta = 140.0\n[simulation]\nduration = 3.0\n", encoding="utf-8")
    n = analyses(page)
    page.locator(".sv-upload input[type=file]").first.set_input_files(str(good))
    page.locator(".sv-rig", has_text="file slow.toml").first.wait_for()
    wait_analysis(page, n)
    assert pages[-1].done.config.controller.beta == 140.0
    assert pages[-1].gains["beta"].value == 140.0


def test_bad_value_shows_the_cli_error_and_changes_nothing(page: Page, served, capsys) -> None:
    _, pages = served
    before, beta = text(page, "dominant"), pages[-1].gains["beta"].value
    enter(page, "beta", "-5")
    expected = cli_error(capsys, "simulate", "--preset", "mems", "--beta", "-5")
    page.locator(".sv-error", has_text=expected).first.wait_for()  # the whole line, on the page
    assert pages[-1].gains["beta"].value == beta and text(page, "dominant") == before
    assert pages[-1].done.choice.beta == beta


def test_malformed_upload_shows_the_cli_error(page: Page, served, tmp_path: Path, capsys) -> None:
    _, pages = served
    before, rig = text(page, "dominant"), pages[-1].rig
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\nbeta = 1\n", encoding="utf-8")
    page.locator(".sv-upload input[type=file]").first.set_input_files(str(bad))
    expected = cli_error(capsys, "simulate", "--config", str(bad)).replace(str(bad), "bad.toml")
    page.locator(".sv-error", has_text=expected).first.wait_for()
    assert pages[-1].rig is rig and text(page, "dominant") == before
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (300 * 1024))  # over the 256 kB limit, refused before parsing
    page.locator(".sv-upload input[type=file]").first.set_input_files(str(big))
    page.locator(".sv-error", has_text="'big.toml' is 307200 bytes").first.wait_for()
    assert pages[-1].rig is rig


def test_upload_names_are_never_paths(page: Page, served) -> None:
    _, pages = served
    n = analyses(page)
    page.locator(".sv-upload input[type=file]").first.set_input_files(
        {"name": "..", "mimeType": "application/toml", "buffer": b"[controller]\nbeta = 150.0\n"}
    )  # the browser's name of the file is only a name: no IsADirectoryError, no traceback
    page.locator(".sv-rig", has_text="file upload.toml").first.wait_for()
    wait_analysis(page, n)
    assert pages[-1].done.config.controller.beta == 150.0
    from scanvib.gateway.reading import parse_toml

    deep = "[plant]\nks_ms = " + "[" * 3000 + "]" * 3000 + "\n"
    with pytest.raises(ValueError) as refused:  # the one reader's refusal of that text
        parse_toml(deep, what="config file 'deep.toml'")
    rig = pages[-1].rig
    page.locator(".sv-upload input[type=file]").first.set_input_files(
        {"name": "deep.toml", "mimeType": "application/toml", "buffer": deep.encode()}
    )
    page.locator(".sv-error", has_text=f"scanvib: error: {refused.value}").first.wait_for()
    assert pages[-1].rig is rig


def test_a_refused_run_is_shown_and_the_page_lives_on(page: Page, served) -> None:
    """Issue 23: β = 10000000 broke the worker pool for every user (BrokenProcessPool)."""
    _, pages = served
    from scanvib.sim.simulate import simulate
    from scanvib.ui.state import error_line

    n = analyses(page)
    enter(page, "beta", "10000000")
    wait_analysis(page, n)
    assert pages[-1].done.choice.beta == 10_000_000.0
    with pytest.raises(ValueError) as refused:  # the library's refusal of that design
        simulate(pages[-1].done.config)
    page.locator(".sv-status pre", has_text=error_line(refused.value)).wait_for()
    assert pages[-1].run is None  # the traces of the design before were cleared
    enter(page, "beta", "120")
    done = f"done: {pages[-1].done.scenario.name}, {pages[-1].done.config.simulation.duration:g} s"
    page.locator(".sv-status pre", has_text=done).wait_for()
    assert pages[-1].shown.choice.beta == 120.0 and pages[-1].run is not None


def screenshot(out: Path = ROOT / "docs" / "images" / "ui.png") -> Path:
    """Serve the page, let its first run finish, and save a screenshot to ``out``."""
    from scanvib.ui.server import server, url
    from scanvib.ui.state import rig_from_preset

    port = free_port()
    thread = server(rig_from_preset("mems"), port, threaded=True)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True)
            pg = browser.new_page(viewport={"width": 1500, "height": 1100})
            pg.set_default_timeout(WAIT_MS)
            pg.goto(url(port))
            pg.locator(".sv-status pre", has_text="done: flat, 30 s").wait_for()
            pg.locator(".sv-kind select").select_option("rig")  # the rig controller, designed
            pg.locator(".sv-timing pre", has_text="#2 ").wait_for()
            pg.locator(".sv-status pre", has_text="done: flat, 30 s").wait_for()
            time.sleep(1.0)
            out.parent.mkdir(parents=True, exist_ok=True)
            pg.screenshot(path=str(out), full_page=True)
            browser.close()
    finally:
        thread.stop()
    return out


if __name__ == "__main__":  # pragma: no cover - run by hand
    sys.exit(print(screenshot()))
