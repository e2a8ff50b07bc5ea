"""The speed table: every user-facing figure of fbl on this machine, one run each, as whole commands.

    python benchmarks/run.py            # the full table (about 2 minutes on 2 cores), also written to benchmarks/results.md
    python benchmarks/run.py --quick    # start-up, validate, simulate, a 4-pattern sweep, one controller (CI)

Each row times the command as a user runs it (a fresh process, from the repository's root, outputs in
a temporary folder), best of ``--repeat`` runs for the short ones. The model size is in each row. Figures,
not a test: compare two versions by running this on both, one after the other, on an idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY = "studies/thesis.yaml"
FBL = [sys.executable, "-m", "fbl_cli.cli"]


def timed(args: list[str], cwd: Path, repeat: int = 1) -> tuple[float, int]:
    """Best wall time [s] of ``repeat`` runs of the command, and the last exit code."""
    best, code = float("inf"), 0
    for _ in range(repeat):
        start = time.perf_counter()
        code = subprocess.run(args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
        best = min(best, time.perf_counter() - start)
    return best, code


def per_configuration(folder: Path) -> tuple[float, int]:
    """Mean wall time [s] of a configuration in the sweep's workers (its result.json files), and their count."""
    times = [json.loads(p.read_text())["wall_time [s]"] for p in folder.glob("configs/*/result.json")]
    return (sum(times) / len(times), len(times)) if times else (float("nan"), 0)


def table(quick: bool, repeat: int) -> list[tuple[str, str, str]]:
    """(what, model size, figure) rows."""
    work = Path(tempfile.mkdtemp(prefix="fbl-bench-"))
    shutil.copytree(ROOT / "studies", work / "studies")
    rows = []
    t, _ = timed(FBL + ["--version"], work, repeat)
    rows.append(("`fbl --version`", "-", f"{t:.2f} s"))
    t, _ = timed(FBL + ["validate", STUDY], work, repeat)
    rows.append(("`fbl validate studies/thesis.yaml`", "FFR-RR: 42 bodies", f"{t:.2f} s"))
    t, _ = timed(FBL + ["simulate", STUDY, "-q", "-o", "sim"], work, repeat)
    rows.append(("`fbl simulate studies/thesis.yaml`", "FFR-RR, 2 s of motion", f"{t:.2f} s"))
    patterns = ["--patterns", "RRR-RR,FFR-RR,FFF-RR,FFF-FF"] if quick else []
    size = "4 patterns x 2 s" if quick else "32 patterns x 2 s"
    t, code = timed(FBL + ["sweep", STUDY, "-o", "sweep", *patterns], work)
    rows.append((f"`fbl sweep studies/thesis.yaml`{' (4 patterns)' if quick else ''}", size,
                 f"{t:.1f} s" + ("" if code == 0 else f" (exit {code})")))
    mean, count = per_configuration(work / "sweep")
    rows.append(("per configuration, in the worker", f"{count} configurations", f"{mean:.2f} s mean"))
    t, _ = timed(FBL + ["sweep", STUDY, "-o", "sweep", *patterns], work)
    rows.append(("the same sweep, all resumed (fixed cost only)", size, f"{t:.1f} s"))
    controllers = ["-c", "designed"] if quick else []
    t, code = timed(FBL + ["control", STUDY, "-q", "-o", "control", *controllers], work)
    rows.append((f"`fbl control studies/thesis.yaml`{' -c designed' if quick else ''}",
                 "1 controller" if quick else "5 controllers", f"{t:.1f} s (exit {code})"))
    if not quick:
        total = 0.0
        for args in (["simulate", STUDY, "-q", "-o", "main/sim"], ["sweep", STUDY, "-o", "main/sweep"],
                     ["control", STUDY, "-q", "-o", "main/control"]):
            total += timed(FBL + args, work)[0]
        rows.append(("the README's main job (simulate + sweep + control)", "thesis study", f"{total:.1f} s"))
    shutil.rmtree(work, ignore_errors=True)
    return rows


def markdown(rows: list[tuple[str, str, str]], quick: bool) -> str:
    head = (f"Measured {time.strftime('%Y-%m-%d')} by `python benchmarks/run.py{' --quick' if quick else ''}` on "
            f"{os.cpu_count()} cores, Python {platform.python_version()}, {platform.machine()}; one run each "
            "(best of several for the short ones), whole commands in fresh processes.\n\n")
    lines = ["| what | model | time |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="start-up, validate, simulate, 4 patterns, 1 controller")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each short command (best kept)")
    parser.add_argument("--write", type=Path, default=None,
                        help="also write the table here (default: benchmarks/results.md for the full table)")
    args = parser.parse_args()
    text = markdown(table(args.quick, args.repeat), args.quick)
    print(text)
    out = args.write or (None if args.quick else ROOT / "benchmarks" / "results.md")
    if out is not None:
        out.write_text(text, encoding="utf-8")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
