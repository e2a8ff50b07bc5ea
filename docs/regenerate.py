"""Regenerate the README's control table and docs/report_control.png from a current run, so neither goes stale.

    python docs/regenerate.py                  # run the thesis study's control comparison (about 30-90 s),
                                               # rewrite README.md's table, docs/control_summary.csv and
                                               # docs/report_control.png
    python docs/regenerate.py --check          # the same run, compared: exit 1 if README.md's table differs
    python docs/regenerate.py --run DIR        # take an existing `fbl control` folder instead of running one
    python docs/regenerate.py --root COPY      # write into COPY/README.md and COPY/docs/ (a checkout's copy)
    python docs/regenerate.py --no-screenshot  # the table only (no Chromium needed)
    python docs/regenerate.py --performance    # only the README's performance section, from benchmarks/results.md
                                               # (no run; with --check: exit 1 if it differs)

Steps, as a user would take them: ``fbl control studies/thesis.yaml`` into a temporary
``results/thesis/FFR-RR/control`` (its exit 1, a controller that failed or missed the targets, is
a result, not an error); the table between ``<!-- control-table:start -->`` and
``<!-- control-table:end -->`` in README.md rendered from its control_summary.csv
(``fbl_cli.output.readme.control_table``), the summary copied to docs/control_summary.csv (what
tests/test_regenerate.py checks the README's table against); ``fbl report results/thesis --study
studies/thesis.yaml`` and a headless-Chromium screenshot (selenium, chromedriver: the test
extra) of its control section, 1280 x 957 px, into docs/report_control.png.
"""

from __future__ import annotations

import argparse
import difflib
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parent.parent
STUDY = "studies/thesis.yaml"
RUN = Path("results") / "thesis" / "FFR-RR" / "control"  # as the report shows it, relative to the work folder
SHOT = (1280, 957)  # px: the screenshot's size (the section's head, its table and the top of the tracking plot)
FBL = [sys.executable, "-c", "import sys; from fbl_cli.cli import main; sys.exit(main())"]  # this interpreter's fbl


def _fbl(args: list[str], cwd: Path, ok=(0,)) -> None:
    res = subprocess.run(FBL + args, cwd=cwd, capture_output=True, text=True)
    if res.returncode not in ok:
        sys.stderr.write(res.stdout + res.stderr)
        raise SystemExit(f"fbl {' '.join(args)}: exit {res.returncode}")


def control_run(work: Path, given: Path | None) -> Path:
    """The control folder under ``work``: a copy of ``given``, else a fresh `fbl control` of the thesis study."""
    folder = work / RUN
    if given is not None:
        shutil.copytree(given, folder)
    else:
        folder.parent.mkdir(parents=True)
        print(f"fbl control {STUDY} (about 30-90 s) ...", flush=True)
        _fbl(["control", str(REPO / STUDY), "-o", str(folder), "-q"], work, ok=(0, 1))  # 1: a controller failed
    if not (folder / "control_summary.csv").is_file():
        raise SystemExit(f"{folder}: no control_summary.csv")
    return folder


def screenshot(work: Path, path: Path) -> None:
    """`fbl report` of the run and a headless-Chromium shot of its control section."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    _fbl(["report", str(RUN.parent.parent), "--study", str(REPO / STUDY), "-o", "report.html"], work)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    if not chromium or not driver_path:
        raise SystemExit("no chromium or chromedriver on PATH (Debian: apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--force-device-scale-factor=1",
                 f"--window-size={SHOT[0]},{SHOT[1]}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        driver.get((work / "report.html").as_uri())
        inner = driver.execute_script("return [window.innerWidth, window.innerHeight]")
        driver.set_window_size(2 * SHOT[0] - inner[0], 2 * SHOT[1] - inner[1])  # the viewport, not the window
        driver.execute_script("document.getElementById('control').scrollIntoView(true)")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.png")
        if not driver.save_screenshot(str(tmp)):
            raise SystemExit("the screenshot failed")
        tmp.replace(path)
    finally:
        driver.quit()


def compared(now: str, block: str, source: str, same: str) -> int:
    """0 and ``same`` printed if the README's ``now`` is ``block``, else 1 and their difference printed."""
    if now == block:
        print(same)
        return 0
    sys.stdout.writelines(difflib.unified_diff((now + "\n").splitlines(True), (block + "\n").splitlines(True),
                                               "README.md", source))
    return 1


def performance(root: Path, check: bool) -> int:
    """The README's section between ``<!-- performance:start -->`` and ``<!-- performance:end -->`` made
    benchmarks/results.md's table (``fbl_cli.output.readme.performance_block``), or with ``check`` compared."""
    from fbl_cli.output.readme import (PERFORMANCE_END, PERFORMANCE_START, block_of, performance_block,
                                       replace_block)

    readme = root / "README.md"
    block = performance_block((root / "benchmarks" / "results.md").read_text(encoding="utf-8"))
    text = readme.read_text(encoding="utf-8")
    if check:
        return compared(block_of(text, PERFORMANCE_START, PERFORMANCE_END), block, "benchmarks/results.md",
                        f"{readme}: the performance section is benchmarks/results.md")
    readme.write_text(replace_block(text, block, PERFORMANCE_START, PERFORMANCE_END), encoding="utf-8")
    print(f"wrote {readme}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from fbl_cli.output.readme import block_of, control_table, replace_block

    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--root", type=Path, default=REPO, help="the checkout whose README.md and docs/ are written")
    ap.add_argument("--run", type=Path, help="an existing `fbl control` folder of the thesis study (no rerun)")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if README.md's table differs")
    ap.add_argument("--no-screenshot", action="store_true", help="leave docs/report_control.png alone")
    ap.add_argument("--performance", action="store_true",
                    help="only the README's performance section, copied from benchmarks/results.md")
    a = ap.parse_args(argv)
    root = a.root.resolve()
    if a.performance:
        return performance(root, a.check)
    readme = root / "README.md"
    with tempfile.TemporaryDirectory(prefix="fbl-regenerate-") as tmp:
        work = Path(tmp)
        folder = control_run(work, a.run.resolve() if a.run else None)
        table = control_table(pd.read_csv(folder / "control_summary.csv"))
        text = readme.read_text(encoding="utf-8")
        if a.check:
            return compared(block_of(text), table, "regenerated", f"{readme}: the control table is the run's")
        readme.write_text(replace_block(text, table), encoding="utf-8")
        (root / "docs").mkdir(exist_ok=True)
        shutil.copyfile(folder / "control_summary.csv", root / "docs" / "control_summary.csv")
        written = [readme, root / "docs" / "control_summary.csv"]
        if not a.no_screenshot:
            screenshot(work, root / "docs" / "report_control.png")
            written.append(root / "docs" / "report_control.png")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(main())
