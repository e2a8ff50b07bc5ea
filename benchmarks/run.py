"""The speed table of issue 15: every user-facing figure of fbl on this machine, one run each, as whole commands.

    python benchmarks/run.py            # the full table (3-5 minutes on 2 idle cores), written to benchmarks/results.md
    python benchmarks/run.py --quick    # start-up, validate, simulate, a 4-pattern sweep, one controller (CI)

Each row times the command as a user runs it (a fresh process, from a copy of the repository's studies,
outputs in a temporary folder), best of ``--repeat`` runs for the short ones; the model size is in each row,
the machine's load before and after in the heading (the figures mean little on a busy machine). The README's
performance section is benchmarks/results.md (``python docs/regenerate.py --performance`` copies it in).

Figures, not a test: nothing fails on a time. The run fails (exit 1, naming it) only on a wrong result: a
command's exit code other than the one the README states, a file it must write missing, a resumed sweep or
a sweep on one job whose summary.csv differs from the first sweep's.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
STUDY = "studies/thesis.yaml"
FBL = [sys.executable, "-m", "fbl_cli.cli"]
QUICK_PATTERNS = "RRR-RR,FFR-RR,FFF-RR,FFF-FF"
FIGURES = ("torque", "deflection_heatmap", "pareto", "ranking")


def timed(args: list[str], cwd: Path, repeat: int = 1) -> tuple[float, int]:
    """Best wall time [s] of ``repeat`` runs of the command, and the last exit code."""
    best, code = float("inf"), 0
    for _ in range(repeat):
        start = time.perf_counter()
        code = subprocess.run(args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
        best = min(best, time.perf_counter() - start)
    return best, code


def worker_phases(folder: Path) -> tuple[int, float, dict[str, float]]:
    """(configurations, mean wall time [s] in the worker, mean time [s] per phase) of a stored sweep: its
    result.json files and the phase sums of its manifest.json."""
    times = [json.loads(p.read_text())["wall_time [s]"] for p in folder.glob("configs/*/result.json")]
    if not times:
        return 0, float("nan"), {}
    from fbl_cli.sweep.worker import PHASES  # their order

    totals = json.loads((folder / "manifest.json").read_text()).get("phase_time [s]", {})
    return len(times), sum(times) / len(times), {k: totals[k] / len(times) for k in PHASES if k in totals}


def figure_times(folder: Path, jobs: int) -> tuple[float, float]:
    """(one after the other, in ``jobs`` processes) [s]: the four sweep figures redrawn from the stored sweep
    ``folder`` by ``benchmarks/sweep.py --plots``, in a fresh process."""
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sweep.py"), "--plots", str(folder),
                          "--jobs", str(jobs)], capture_output=True, text=True, cwd=ROOT, check=False)
    one = re.search(r"one after the other ([\d.]+) s", out.stdout)
    par = re.search(r"write_plots, \d+ jobs ([\d.]+) s", out.stdout)
    if out.returncode or not one or not par:
        raise SystemExit(f"benchmarks/sweep.py --plots {folder}: exit {out.returncode}\n{out.stdout}{out.stderr}")
    return float(one.group(1)), float(par.group(1))


class Table:
    """The rows, and what came out wrong (a result, never a time)."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str]] = []
        self.wrong: list[str] = []

    def add(self, what: str, model: str, figure: str) -> None:
        self.rows.append((what, model, figure))
        print(f"  {what}: {figure}", flush=True)

    def expect(self, ok: bool, what: str) -> bool:
        if not ok:
            self.wrong.append(what)
        return ok


def _summary(folder: Path) -> bytes:
    path = folder / "summary.csv"
    return path.read_bytes() if path.is_file() else b""


def sweep_rows(tab: Table, work: Path, quick: bool, cores: int) -> None:
    """The sweep on every core, resumed, per configuration (with its phases), its figures, and on one job."""
    patterns = ["--patterns", QUICK_PATTERNS] if quick else []
    count = 4 if quick else 32
    size = f"{count} patterns x 2 s"
    name = f"`fbl sweep studies/thesis.yaml`{' --patterns ' + QUICK_PATTERNS if quick else ''}"
    t_all, code = timed(FBL + ["sweep", STUDY, "-o", "sweep", "--jobs", str(cores), *patterns], work)
    first = _summary(work / "sweep")
    tab.expect(code == 0, f"fbl sweep: exit {code} (0 expected)")
    tab.expect(first.count(b",ok,") == count, f"fbl sweep: {first.count(b',ok,')} of {count} configurations ok")
    tab.add(f"{name}, {cores} jobs", size, f"{t_all:.1f} s")
    n, mean, phases = worker_phases(work / "sweep")
    tab.expect(n == count, f"fbl sweep: {n} result.json files for {count} configurations")
    tab.add("per configuration, in the worker", f"{n} configurations", f"{mean:.2f} s mean")
    if phases:
        tab.add("per configuration, by phase (manifest.json)", f"{n} configurations",
                ", ".join(f"{k} {v:.3f}" for k, v in phases.items()) + " s")
    t, code = timed(FBL + ["sweep", STUDY, "-o", "sweep", *patterns], work)
    tab.expect(code == 0 and _summary(work / "sweep") == first, "the resumed sweep's summary.csv differs")
    tab.add("the same sweep, all resumed (fixed cost only)", size, f"{t:.1f} s")
    tab.expect(all((work / "sweep" / f"{f}.png").is_file() for f in FIGURES), "a sweep figure is missing")
    one, par = figure_times(work / "sweep", cores)
    tab.add("the four sweep figures, from the stored sweep", f"{count} torque series",
            f"{one:.2f} s one after the other, {par:.2f} s in {cores} processes")
    t1, code = timed(FBL + ["sweep", STUDY, "-o", "sweep1", "--jobs", "1", *patterns], work)
    tab.expect(code == 0 and _summary(work / "sweep1") == first, "the sweep on 1 job: summary.csv differs")
    tab.add(f"the sweep on 1 job, against {cores}", size, f"{t1:.1f} s: {t1 / t_all:.2f}x speed-up on {cores}")


def _script(name: str, args: list[str]) -> str:
    """The printed output of ``benchmarks/<name>`` run in a fresh process; exit 1 naming it if it fails."""
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / name), *args], capture_output=True, text=True,
                         cwd=ROOT, check=False)
    if out.returncode:
        raise SystemExit(f"benchmarks/{name} {' '.join(args)}: exit {out.returncode}\n{out.stdout}{out.stderr}")
    return out.stdout


def exudyn_row(tab: Table) -> None:
    """Integration alone, fbl against Exudyn (a C++ engine, same model, same integrator and step) on FFF-RR at
    N = 20, at the study's step, whose peak torque error against a 4x smaller step is what makes it the row's
    step (<= 1 %). Skipped, and said so, when exudyn is not installed (``pip install '.[bench]'``)."""
    what, model = "integration vs Exudyn at <= 1 % peak torque error", "FFF-RR, N = 20: 66 bodies, 198 coordinates"
    if importlib.util.find_spec("exudyn") is None:
        tab.add(what, model, "not measured: exudyn is not installed (`pip install '.[bench]'`)")
        return
    args = ["--patterns", "FFF-RR", "--units", "20"]
    both = re.search(r"^FFF-RR\s+20\s+66\s+198\s+\S+\s+(\S+)\s+(\S+)(?:\s+\S+){8}\s+(\S+)",
                     _script("exudyn_compare.py", args + ["--no-checks"]), re.MULTILINE)
    alone = re.search(r"^FFF-RR\s+20\s+66\s+198(?:\s+\S+){6}\s+([\d.]+)%", _script("simulate.py", args),
                      re.MULTILINE)
    if not both or not alone:
        raise SystemExit("benchmarks/exudyn_compare.py or benchmarks/simulate.py: no FFF-RR N = 20 row printed")
    fbl, exu, diff = (float(x) for x in both.groups())
    error = float(alone.group(1))
    tab.expect(error <= 1.0, f"FFF-RR N = 20 peak torque error {error} % against a 4x smaller step (<= 1 % expected)")
    tab.expect(diff <= 1e-3, f"fbl and Exudyn torques differ by {diff:.1e} of the peak (<= 1e-3 expected)")
    tab.add(what, model, f"fbl {fbl:.3f} s, Exudyn {exu:.3f} s per simulated second: {fbl / exu:.2f} of Exudyn's "
            f"time (peak torque error {error:.2f} % against a 4x smaller step; the engines' torques within "
            f"{diff:.0e} of the peak)")


def table(quick: bool, repeat: int) -> Table:
    """Every row of the speed table, each command in a fresh process in a temporary folder."""
    work = Path(tempfile.mkdtemp(prefix="fbl-bench-"))
    shutil.copytree(ROOT / "studies", work / "studies")
    cores = os.cpu_count() or 1
    tab = Table()
    # byte-compiled, as `pip install .` leaves a package: an editable install under PYTHONDONTWRITEBYTECODE would
    # otherwise compile fbl's own modules from source in every command (60-70 ms of validate's time)
    package = subprocess.run([sys.executable, "-c", "import fbl_cli; print(fbl_cli.__path__[0])"], cwd=work,
                             capture_output=True, text=True, check=True).stdout.strip()  # the one the commands run
    subprocess.run([sys.executable, "-m", "compileall", "-q", package], check=True, stdout=subprocess.DEVNULL)
    t, code = timed(FBL + ["--version"], work, repeat)
    tab.expect(code == 0, f"fbl --version: exit {code}")
    tab.add("`fbl --version`", "-", f"{t:.2f} s")
    t, code = timed(FBL + ["validate", STUDY], work, repeat)
    tab.expect(code == 0, f"fbl validate: exit {code}")
    tab.add("`fbl validate studies/thesis.yaml`", "FFR-RR: 42 bodies, 126 coordinates", f"{t:.2f} s")
    t, code = timed(FBL + ["simulate", STUDY, "-q", "-o", "sim"], work, repeat)
    tab.expect(code == 0 and (work / "sim" / "metrics.json").is_file(), f"fbl simulate: exit {code} or no metrics.json")
    tab.add("`fbl simulate studies/thesis.yaml`", "FFR-RR, 2 s of motion", f"{t:.2f} s")
    sweep_rows(tab, work, quick, cores)
    controllers = ["-c", "designed"] if quick else []
    t, code = timed(FBL + ["control", STUDY, "-q", "-o", "control", *controllers], work)
    tab.expect(code == 0 and (work / "control" / "control_summary.csv").is_file(),
               f"fbl control: exit {code} (0 expected) or no control_summary.csv")
    tab.add(f"`fbl control studies/thesis.yaml`{' -c designed' if quick else ''}",
            "FFR-RR, 1 controller" if quick else "FFR-RR, 5 controllers", f"{t:.1f} s")
    if not quick:
        total = 0.0
        for args in (["simulate", STUDY, "-q", "-o", "main/sim"], ["sweep", STUDY, "-o", "main/sweep"],
                     ["control", STUDY, "-q", "-o", "main/control"]):
            t, code = timed(FBL + args, work)
            tab.expect(code == 0, f"the main job: fbl {args[0]} exit {code}")
            total += t
        tab.add("the README's main job (simulate + sweep + control)", "thesis study", f"{total:.1f} s")
    exudyn_row(tab)
    shutil.rmtree(work, ignore_errors=True)
    return tab


def markdown(rows: list[tuple[str, str, str]], quick: bool, load: tuple[float, float]) -> str:
    """The table as Markdown with a heading naming the machine, the date and its load."""
    head = (f"Measured {time.strftime('%Y-%m-%d')} by `python benchmarks/run.py{' --quick' if quick else ''}` on "
            f"{os.cpu_count()} cores ({platform.machine()}, Python {platform.python_version()}), load average "
            f"{load[0]:.1f} before and {load[1]:.1f} after (shared with other work when above 0.5); one run each "
            "(best of several for the short ones), whole commands in fresh processes, fbl byte-compiled as "
            "`pip install .` leaves it.\n\n")
    lines = ["| what | model | time |", "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return head + "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="start-up, validate, simulate, 4 patterns, 1 controller")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each short command (best kept)")
    parser.add_argument("--write", type=Path, default=None,
                        help="also write the table here (default: benchmarks/results.md for the full table)")
    args = parser.parse_args()
    before = os.getloadavg()[0]
    tab = table(args.quick, args.repeat)
    text = markdown(tab.rows, args.quick, (before, os.getloadavg()[0]))
    print(text)
    out = args.write or (None if args.quick else ROOT / "benchmarks" / "results.md")
    if out is not None:
        out.write_text(text, encoding="utf-8")
        print(f"wrote {out}")
    if tab.wrong:
        print("wrong results (not times):\n  " + "\n  ".join(tab.wrong), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
