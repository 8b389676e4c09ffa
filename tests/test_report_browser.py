"""The comparison report as a reader sees it: Debian's headless Chromium, driven by Playwright,
opens the index.html of a tiny comparison (tests/conftest.py) at 1400 x 900 px.

Skips, saying why, where Chromium or Playwright is missing (``.ci/run`` installs Debian's
``chromium``; Playwright comes with the ``dev`` extra and never downloads a browser here).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
VIEWPORT = {"width": 1400, "height": 900}

pytestmark = [
    pytest.mark.skipif(
        not Path(CHROMIUM).is_file(),
        reason="no Chromium at /usr/bin/chromium (Debian package 'chromium'; .ci/run installs it)",
    ),
]


@pytest.fixture(scope="module")
def page_report(tiny_comparison: Path, tmp_path_factory):
    """What the page did when loaded: its console errors, failed requests, measures and a
    screenshot (in the test's tmp dir)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    screenshot = tmp_path_factory.mktemp("browser") / "index.png"
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=list(FLAGS))
        try:
            page = browser.new_page(viewport=VIEWPORT)
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.on("requestfailed", lambda r: errors.append(f"failed to load {r.url}"))
            page.goto((tiny_comparison / "index.html").as_uri(), wait_until="load")
            page.wait_for_function(
                "Array.from(document.querySelectorAll('video'))"
                ".every(v => v.readyState >= 2 || v.error)",
                timeout=30_000,
            )
            measures = page.evaluate(
                """() => ({
                    images: Array.from(document.images).map(i => [i.complete, i.naturalWidth]),
                    videos: Array.from(document.querySelectorAll('video')).map(
                        v => [v.readyState, v.error ? v.error.code : 0, v.videoWidth,
                              v.duration]),
                    scrollWidth: document.documentElement.scrollWidth,
                    clientWidth: document.documentElement.clientWidth,
                    verdict: document.getElementById('verdict-matrix')
                        .getBoundingClientRect().toJSON(),
                    verdictBox: (box => [box.clientWidth, box.scrollWidth])(
                        document.getElementById('verdict-matrix').parentElement),
                    verdictHead: Array.from(
                        document.querySelectorAll('#verdict-matrix tr:first-child th'))
                        .map(th => th.textContent),
                    tables: Array.from(document.querySelectorAll('table')).map(t => {
                        const box = t.parentElement;
                        return [t.getBoundingClientRect().right,
                                getComputedStyle(box).overflowX,
                                box.getBoundingClientRect().right];
                    }),
                    header: (h => [h.textContent, h.getBoundingClientRect().bottom])(
                        document.querySelector('details.header summary')),
                    headerRows: Array.from(document.querySelectorAll('details.header th'))
                        .map(th => th.textContent),
                    ids: Array.from(document.querySelectorAll('[id]')).map(e => e.id),
                    innerHeight: window.innerHeight,
                })"""
            )
            page.screenshot(path=str(screenshot))
        finally:
            browser.close()
    return errors, measures, screenshot


def test_no_console_errors_and_nothing_fails_to_load(page_report) -> None:
    errors, _, _ = page_report
    assert errors == []


def test_every_image_and_video_loads(page_report) -> None:
    _, measures, _ = page_report
    assert len(measures["images"]) >= 6
    assert all(complete and width > 0 for complete, width in measures["images"])
    assert len(measures["videos"]) == 1  # one scenario: its four runs side by side
    for ready, error, width, duration in measures["videos"]:
        assert error == 0 and ready >= 2
        assert width == 4 * 256 and duration > 3.0  # four tiles; 3.4 s of simulated time


def test_the_verdict_matrix_is_in_the_first_screen(page_report) -> None:
    _, measures, _ = page_report
    verdict = measures["verdict"]  # the matrix itself, not its section's heading
    assert 0 <= verdict["top"] < measures["innerHeight"] / 2
    assert verdict["height"] > 100  # a header row, the scenario's row and a row per run
    assert len(measures["ids"]) == len(set(measures["ids"])), "an element id is not unique"


def test_no_horizontal_scroll_at_1400_px(page_report) -> None:
    _, measures, _ = page_report
    assert measures["scrollWidth"] <= measures["clientWidth"] <= VIEWPORT["width"]


def test_the_verdict_matrix_fits_and_counts_the_failures(page_report) -> None:
    _, measures, _ = page_report
    client, scroll = measures["verdictBox"]
    assert scroll <= client, "the verdict matrix is cut off: it scrolls in its box"
    assert "fallback / saturated / outside-K steps" in measures["verdictHead"]


def test_no_table_is_cut_off(page_report) -> None:
    """A table wider than the page scrolls inside its own box, which fits the page."""
    _, measures, _ = page_report
    width = measures["clientWidth"]
    assert len(measures["tables"]) >= 4  # the matrix, events, metrics, runs (and the header)
    for right, overflow, box_right in measures["tables"]:
        assert right <= width or (overflow in ("auto", "scroll") and box_right <= width)


def test_the_report_is_headed_by_versions_date_and_machine(page_report) -> None:
    _, measures, _ = page_report
    summary, bottom = measures["header"]
    assert bottom < measures["verdict"]["top"]  # above the answer, in the first screen
    found = re.fullmatch(
        r"wbc \S+, commit ([0-9a-f]{10}|unknown), (\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00), "
        r"(.+) \((\d+|None) cores\): versions and machine",
        summary,
    )
    assert found, summary
    assert found.group(3).strip()  # the CPU model ("unknown" where the system hides it)
    for row in ("wbc", "git commit", "date (UTC)", "python", "numpy", "mujoco", "platform"):
        assert row in measures["headerRows"], row
    assert {"CPU", "logical cores"} <= set(measures["headerRows"])


def test_the_screenshot_is_saved_and_shows_the_page(page_report) -> None:
    _, _, screenshot = page_report
    image = matplotlib.image.imread(screenshot)
    assert image.shape[:2] == (VIEWPORT["height"], VIEWPORT["width"])
    assert np.std(image[..., :3]) > 0.05  # not a blank page
