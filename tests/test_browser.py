"""The report in a real browser: Debian's headless Chromium driven by selenium through chromedriver.

Loads the page from disk: no console error, no request other than the file and its data: images,
every image decoded, the animation's frame drawn; clicking a summary header sorts the rows; the
screenshot is not blank. The page is the small runs' report (tests/report_runs.py), or the file
named by FBL_REPORT_HTML (CI points it at the thesis study's report). FBL_SCREENSHOT keeps the
screenshot at that path.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1280,1600")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="no chromium or chromedriver binary on PATH (Debian: apt-get install chromium chromium-driver; "
           ".ci/run installs them)")


@pytest.fixture(scope="module")
def page_path(tmp_path_factory) -> Path:
    given = os.environ.get("FBL_REPORT_HTML")
    if given:
        return Path(given).resolve()
    from report_runs import make_runs

    from fbl_cli.cli.main import main

    study, results = make_runs(tmp_path_factory.getbasetemp() / "report_runs")
    out = tmp_path_factory.mktemp("browser") / "report.html"
    res = CliRunner().invoke(main, ["report", str(results), "--study", str(study), "-o", str(out)])
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is a test extra: pip install '.[test]'")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in FLAGS:
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def loaded(browser, page_path):
    browser.get(page_path.as_uri())
    browser.execute_script("return document.readyState")  # get() returns once the load event fired
    return browser


def test_no_console_error_no_network_and_every_image_drawn(loaded):
    errors = [e for e in loaded.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == []
    images = loaded.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight])")
    assert len(images) >= 7  # sweep (4) + control (3) at least, in both the small and the thesis report
    assert all(done and w > 0 and h > 0 for _, done, w, h in images), [i for i in images if not i[2]]
    resources = loaded.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert all(r.startswith(("data:", "file:", "about:")) for r in resources), resources


def test_the_animation_draws_its_frames(loaded):
    frames = loaded.find_elements("css selector", "iframe.animation")
    if not frames:
        pytest.skip("this report has no animation (no *animation*.html in its run folders)")
    loaded.switch_to.frame(frames[0])
    try:
        widths = loaded.execute_script("return Array.from(document.images).map(i => i.naturalWidth)")
    finally:
        loaded.switch_to.default_content()
    assert widths and all(w > 0 for w in widths)


def _column(driver, header: str) -> tuple[int, list[str]]:
    heads = [th.get_attribute("textContent") for th in driver.find_elements("css selector", "#sweep-summary thead th")]
    k = heads.index(header)
    cells = driver.find_elements("css selector", f"#sweep-summary tbody tr td:nth-child({k + 1})")
    return k, [c.get_attribute("data-value") if c.get_attribute("data-value") is not None else c.text for c in cells]


def test_clicking_a_header_sorts_the_summary(loaded):
    heads = loaded.find_elements("css selector", "#sweep-summary thead th")
    k, before = _column(loaded, "peak_torque [N m]")
    heads[k].click()
    _, asc = _column(loaded, "peak_torque [N m]")
    numbers = [float(v) for v in asc if v != ""]
    assert numbers == sorted(numbers) and sorted(asc) == sorted(before)
    assert all(v == "" for v in asc[len(numbers):])  # missing values last
    heads[k].click()
    _, desc = _column(loaded, "peak_torque [N m]")
    assert [float(v) for v in desc if v != ""] == sorted(numbers, reverse=True)
    assert heads[k].get_attribute("aria-sort") == "descending"
    p, _ = _column(loaded, "pattern")
    heads[p].click()
    _, patterns = _column(loaded, "pattern")
    assert patterns == sorted(patterns, key=str.lower) and len(set(patterns)) > 1


def test_the_summary_opens_in_rank_order_with_the_rank_in_view_at_1280_px(browser, page_path):
    browser.get(page_path.as_uri())  # as loaded, before any click sorted it
    assert browser.execute_script("return window.innerWidth") <= 1280
    k, ranks = _column(browser, "rank [-]")
    numbers = [float(v) for v in ranks if v != ""]
    assert k == 0 and numbers == sorted(numbers) and numbers[0] == 1.0
    assert all(v == "" for v in ranks[len(numbers):])
    box = browser.execute_script(
        "var r = document.querySelector('#sweep-summary thead th').getBoundingClientRect();"
        "return [r.left, r.right, window.innerWidth];")
    assert 0 <= box[0] and box[1] <= box[2]  # on screen without scrolling the table sideways


def test_screenshot_is_not_blank(loaded, tmp_path):
    path = Path(os.environ.get("FBL_SCREENSHOT") or tmp_path / "report.png")
    loaded.execute_script("window.scrollTo(0, 0)")
    assert loaded.save_screenshot(str(path))
    from PIL import Image

    pixels = np.asarray(Image.open(path).convert("L"), dtype=float)
    assert pixels.shape[0] > 500 and pixels.shape[1] > 800
    assert pixels.std() > 20.0  # text, tables and figures, not a flat page
    assert np.mean(pixels < 128) > 0.01  # a visible share of dark pixels (text, lines)


def test_a_standalone_animation_page_plays_offline(browser, tmp_path):
    """Issue 16.3: `fbl animate`'s animation.html linked Font Awesome from a CDN (blank buttons offline).
    The page as fbl writes it (``animation.page``): nothing but the file is requested, every button draws
    its icon (text in ::before), the first frame is decoded, no console error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    from fbl_cli.output.animation import page

    fig, ax = plt.subplots(figsize=(3, 2))
    (line,) = ax.plot([0, 1], [0, 0])
    anim = FuncAnimation(fig, lambda k: line.set_ydata([0, k]), frames=3)
    path = tmp_path / "animation.html"
    path.write_text(page(anim.to_jshtml(fps=5), "a test animation"), encoding="utf-8")
    plt.close(fig)
    browser.get(path.as_uri())
    resources = browser.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert all(r.startswith(("data:", "file:", "about:")) for r in resources), resources
    icons = browser.execute_script(
        "return Array.from(document.querySelectorAll('button i.fa')).map(i => "
        "[i.className, getComputedStyle(i, '::before').content, i.parentElement.getBoundingClientRect().width])")
    assert len(icons) >= 6 and all(content not in ("none", "normal", '""') and width > 0
                                   for _, content, width in icons), icons
    assert browser.execute_script("return Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)")
    assert [e for e in browser.get_log("browser") if e["level"] == "SEVERE"] == []
