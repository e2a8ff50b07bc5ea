"""Speed of `fbl sweep` on the thesis study: all 32 patterns, its full motion and discretisation.

    python benchmarks/sweep.py [--jobs N] [--out DIR]

Prints wall time, CPU time (this process and its worker processes) and the peak memory
of the whole process tree (proportional set size: pages shared by forked workers counted once), then the recommendation. Target: <= 15 s wall on a
2-core machine, < 1 GiB. Not a timed test.
"""

from __future__ import annotations

import argparse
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
from fbl_cli.output import sweep_store as sr  # noqa: E402
from fbl_cli.output import sweep_text  # noqa: E402
from fbl_cli.sweep.grid import define_sweep  # noqa: E402
from fbl_cli.sweep.executors import open_runner  # noqa: E402
from fbl_cli.sweep.run import run_sweep  # noqa: E402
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=None, help="run folder (default: a temporary one)")
    args = parser.parse_args()
    study = load_study(ROOT / "studies" / "thesis.yaml")
    sweep = define_sweep(study, "all")
    tasks = sweep.tasks
    out = args.out or Path(tempfile.mkdtemp(prefix="fbl-sweep-bench-"))
    cpu0 = time.process_time()
    with TreeMonitor() as mon:
        t0 = time.perf_counter()
        with open_runner("local", args.jobs) as runner:
            outcome = run_sweep(sweep, sr.SweepFolder(out), runner, resume=False)
        t_sweep = time.perf_counter() - t0
        table, ranking = sr.summary_table(outcome.results, sweep.weights)
        sr.write_summary(table, out / "summary.csv")
        sweep_plots.write_plots(out, table, ranking, study.motor, sr.read_torques(out, table))
        t_all = time.perf_counter() - t0
    me = os.getpid()
    cpu_children = sum(v for pid, v in mon.cpu.items() if pid != me)
    cpu = time.process_time() - cpu0 + cpu_children
    print(f"thesis study, {len(tasks)} configurations, {args.jobs} jobs, {os.cpu_count()} cores: {outcome.message}")
    print(f"  wall time   {t_sweep:6.1f} s sweep, {t_all:6.1f} s with summary and plots")
    print(f"  CPU time    {cpu:6.1f} s (this process + workers; per configuration "
          f"{sum(r.cpu_time for r in outcome.results) / len(tasks):.2f} s mean)")
    print(f"  peak memory {mon.peak / 2**20:6.0f} MiB (PSS of the process tree)")
    print(f"  results in {out}")
    print(sweep_text.recommendation(table, ranking, sweep.weights))


if __name__ == "__main__":
    main()
