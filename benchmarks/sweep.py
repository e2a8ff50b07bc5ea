"""Speed of `fbl sweep` on the thesis study: all 32 patterns, its full motion and discretisation.

    python benchmarks/sweep.py [--jobs N] [--out DIR]
    python benchmarks/sweep.py --plots DIR    # only the four sweep figures, redrawn from a stored sweep's DIR
    python benchmarks/sweep.py --study benchmarks/fourbar_slider_flexible.yaml   # another study (a generic one: 16 patterns)
    python benchmarks/sweep_timeline.py       # where the wall time goes: the command, each worker, each figure

Prints wall time, CPU time (this process and its worker processes) and the peak memory
of the whole process tree (proportional set size: pages shared by forked workers counted once), then the recommendation. Target: <= 15 s wall on a
2-core machine, < 1 GiB. Not a timed test.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fbl_cli.cli  # noqa: E402,F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)
from fbl_cli.output import sweep_plots  # noqa: E402
from fbl_cli.output.files import save_figure
from fbl_cli.output import sweep_store as sr  # noqa: E402
from fbl_cli.output import sweep_text  # noqa: E402
from fbl_cli.sweep.grid import define_sweep  # noqa: E402
from fbl_cli.sweep.executors import open_runner  # noqa: E402
from fbl_cli.sweep.run import run_sweep  # noqa: E402
from fbl_cli.sweep.worker import summary_columns  # noqa: E402
from fbl_cli.schema.load import load_study  # noqa: E402


class TreeMonitor:
    """Samples the RSS of this process and all its descendants; keeps each process's last CPU times."""

    def __init__(self, interval: float = 0.2):
        self.interval, self.peak, self.cpu = interval, 0, {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        me = psutil.Process()
        while not self._stop.is_set():
            total = 0
            for proc in [me] + me.children(recursive=True):
                try:
                    total += proc.memory_full_info().pss  # shared pages counted once
                    c = proc.cpu_times()
                    self.cpu[proc.pid] = c.user + c.system
                except psutil.Error:
                    pass
            self.peak = max(self.peak, total)
            self._stop.wait(self.interval)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def figure_times(folder: Path, repeat: int = 1, jobs: int = 2) -> dict[str, float]:
    """figure -> best wall time [s] over ``repeat`` runs of drawing and writing it (PNG) from the stored sweep in
    ``folder`` (its configs/ and the thesis study), into a temporary folder; 'one after the other' the four in
    a row, and 'write_plots, N jobs' the sweep's own call drawing them in ``jobs`` processes."""
    study = load_study(ROOT / "studies" / "thesis.yaml")
    stored = json.loads((folder / "manifest.json").read_text())["definition"]["patterns"]
    sweep = define_sweep(study, ",".join(stored))
    store = sr.SweepFolder(folder)
    results = [store.load(t) for t in sweep.tasks]
    if any(r is None for r in results):
        raise SystemExit(f"{folder}: not a stored sweep of the thesis study (a configuration is missing)")
    table, ranking = sr.summary_table(results, sweep.weights)
    series = sr.read_torques(folder, table)
    marked = sweep_plots.roles(table, ranking)
    limits = sweep_plots.torque_limit_lines(study.motor)
    draw = {"torque": lambda: sweep_plots.plot_torque_overlay(table, series, limits, marked),
            "deflection_heatmap": lambda: sweep_plots.plot_deflection_heatmap(table, marked),
            "pareto": lambda: sweep_plots.plot_pareto(table, marked, study.motor.output_torque_limit()),
            "ranking": lambda: sweep_plots.plot_ranking(table, ranking, marked)}
    out = Path(tempfile.mkdtemp(prefix="fbl-plot-bench-"))
    best = {name: float("inf") for name in draw}
    best["one after the other"] = best[f"write_plots, {jobs} jobs"] = float("inf")
    for _ in range(repeat):
        t1 = time.perf_counter()
        for name, make in draw.items():
            t0 = time.perf_counter()
            save_figure(make(), out / name)
            best[name] = min(best[name], time.perf_counter() - t0)
        best["one after the other"] = min(best["one after the other"], time.perf_counter() - t1)
        if "jobs" in inspect.signature(sweep_plots.write_plots).parameters:  # an older version draws one by one
            t0 = time.perf_counter()
            sweep_plots.write_plots(out, table, ranking, study.motor, series, jobs=jobs)
            best[f"write_plots, {jobs} jobs"] = min(best[f"write_plots, {jobs} jobs"], time.perf_counter() - t0)
    print(f"the four sweep figures from {folder} ({len(series)} torque series), PNG, best of {repeat}, into {out}:")
    print("  " + ", ".join(f"{name} {t:.2f} s" for name, t in best.items()))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=None, help="run folder (default: a temporary one)")
    parser.add_argument("--plots", type=Path, default=None,
                        help="only time the four figures, redrawn from the stored sweep in this folder")
    parser.add_argument("--repeat", type=int, default=1, help="with --plots: runs of each figure (best kept)")
    parser.add_argument("--study", type=Path, default=ROOT / "studies" / "thesis.yaml",
                        help="the study swept over all its patterns (a six-bar or a generic one)")
    args = parser.parse_args()
    if args.plots is not None:
        import matplotlib

        matplotlib.use("Agg")
        warm = sweep_plots.plt.figure()  # matplotlib's fonts loaded before the clock starts
        warm.text(0.5, 0.5, "warm-up")
        warm.canvas.draw()
        sweep_plots.plt.close(warm)
        figure_times(args.plots, args.repeat, args.jobs)
        return
    study = load_study(args.study)
    sweep = define_sweep(study, "all")
    tasks = sweep.tasks
    out = args.out or Path(tempfile.mkdtemp(prefix="fbl-sweep-bench-"))
    cpu0 = time.process_time()
    with TreeMonitor() as mon:
        t0 = time.perf_counter()
        with open_runner("local", args.jobs, worker=sr.SeriesWriter(out)) as runner:
            outcome = run_sweep(sweep, sr.SweepFolder(out), runner, resume=False)
        t_sweep = time.perf_counter() - t0
        table, ranking = sr.summary_table(outcome.results, sweep.weights, columns=summary_columns(study))
        sr.write_summary(table, out / "summary.csv")
        motor = study.motor if study.links is not None else None
        sweep_plots.write_plots(out, table, ranking, motor, sr.read_torques(out, table))
        t_all = time.perf_counter() - t0
    me = os.getpid()
    cpu_children = sum(v for pid, v in mon.cpu.items() if pid != me)
    cpu = time.process_time() - cpu0 + cpu_children
    print(f"{study.name} study, {len(tasks)} configurations, {args.jobs} jobs, {os.cpu_count()} cores: {outcome.message}")
    print(f"  wall time   {t_sweep:6.1f} s sweep, {t_all:6.1f} s with summary and plots")
    print(f"  CPU time    {cpu:6.1f} s (this process + workers; per configuration "
          f"{sum(r.cpu_time for r in outcome.results) / len(tasks):.2f} s mean)")
    print(f"  per configuration: {sum(r.wall_time for r in outcome.results) / len(tasks):.3f} s wall mean, "
          f"model of {study.model_bodies()} bodies with every link flexible")
    print(f"  peak memory {mon.peak / 2**20:6.0f} MiB (PSS of the process tree)")
    print(f"  results in {out}")
    print(sweep_text.recommendation(table, ranking, sweep.weights, six_bar=study.links is not None))


if __name__ == "__main__":
    main()
