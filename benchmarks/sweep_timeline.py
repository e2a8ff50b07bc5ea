"""Where `fbl sweep`'s wall time goes: a timeline of the command's process, its workers and its figure processes.

    python benchmarks/sweep_timeline.py [--jobs N] [--study FILE] [--tasks]   # a fresh sweep into a temporary folder

Runs `fbl sweep STUDY --no-resume` in a child process with probes put on its functions as their modules load
(nothing of fbl is changed): when the workers' server is started, when the pool starts, each worker's creation
and first and last configuration, the figures' module import, the summary, the torque series read, each
figure's start and end in its process, the manifest, the end, and each full garbage collection of the
command's process. Prints the events in time order (seconds from the process's creation), then per worker
its busy time; ``--tasks`` adds each configuration's end with its phases. Figures, not a test.
"""

from __future__ import annotations

import argparse
import importlib.abc
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOG = os.environ.get("FBL_TIMELINE_DIR", "")
PARENT = os.getpid()


def log(event: str, **data) -> None:
    """One event of this process, appended to its own file (processes never share a file)."""
    with open(Path(LOG) / f"{os.getpid()}.jsonl", "a", encoding="utf-8") as f:
        f.write(json.dumps({"t": time.time(), "pid": os.getpid(), "event": event, **data}) + "\n")


class TimedWriter:
    """The sweep's worker (``sweep_store.SeriesWriter``) with its configurations' start and end logged."""

    created = False

    def __init__(self, out) -> None:
        self.out = out

    def __call__(self, task):
        from fbl_cli.output.sweep_store import SeriesWriter

        if not TimedWriter.created:
            TimedWriter.created = True
            log("worker created", at=_created())
        log("task start", key=task.key)
        result = SeriesWriter(self.out)(task)
        log("task end", key=task.key, phases=result.phases)
        return result


def _created() -> float:
    """This process's creation time [s since the epoch] (Linux: /proc; else now)."""
    try:
        ticks = int(Path(f"/proc/{os.getpid()}/stat").read_text().rsplit(")", 1)[1].split()[19])
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime"))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return time.time()


def _timed(module, name: str, event: str) -> None:
    original = getattr(module, name)

    def wrapper(*args, **kwargs):
        log(f"{event} start")
        try:
            return original(*args, **kwargs)
        finally:
            log(f"{event} end")

    setattr(module, name, wrapper)


def _probe_plots(module) -> None:
    draw = module._draw_one

    def one(name, *args, **kwargs):
        log("figure start", key=name)
        try:
            return draw(name, *args, **kwargs)
        finally:
            log("figure end", key=name)

    module._draw_one = one
    _timed(module, "write_plots", "figures")


def _probe_store(module) -> None:
    module.SeriesWriter = TimedWriter
    for name, event in (("summary_table", "summary"), ("read_torques", "torque series read"),
                        ("write_manifest", "manifest")):
        _timed(module, name, event)


PROBES = {"fbl_cli.sweep.forkserver": lambda m: _timed(m, "context", "workers' server"),
          "fbl_cli.sweep.executors": lambda m: _timed(m, "_pool_pass", "pool"),
          "fbl_cli.output.sweep_plots": _probe_plots, "fbl_cli.output.sweep_store": _probe_store}


class _Probes(importlib.abc.MetaPathFinder):
    """Puts the probes on a module as it is imported in the command's process (never in a worker)."""

    def find_spec(self, name, path, target=None):
        if name not in PROBES:
            return None
        sys.meta_path.remove(self)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            if os.getpid() == PARENT:
                PROBES[name](module)
                log("imported", key=name)

        spec.loader.exec_module = exec_module
        return spec


def child(args: list[str]) -> None:
    """The command, probed: `fbl sweep ARGS` in this process."""
    import gc

    log("process created", at=_created())
    sys.meta_path.insert(0, _Probes())
    started = [0.0]

    def collections(phase, info):
        if phase == "start":
            started[0] = time.perf_counter()
        elif info["generation"] == 2:
            log("full collection", seconds=time.perf_counter() - started[0])

    gc.callbacks.append(collections)
    import fbl_cli.cli

    log("command start")
    try:
        fbl_cli.cli.main(["sweep", *args], standalone_mode=False)
    finally:
        log("command end")


def show(folder: Path, tasks: bool) -> None:
    events = [json.loads(line) for f in folder.glob("*.jsonl") for line in f.read_text().splitlines()]
    parent = next(e for e in events if e["event"] == "process created")
    t0, names = parent["at"], {parent["pid"]: "command"}
    workers = sorted({e["pid"] for e in events if e["event"] == "worker created"})
    figures = sorted({e["pid"] for e in events if e["event"] == "figure start"})
    names.update({p: f"worker {k}" for k, p in enumerate(workers)})
    names.update({p: f"figures {k}" for k, p in enumerate(figures)})
    print(f"{'t [s]':>7}  {'process':9} event")
    for e in sorted(events, key=lambda e: e["t"]):
        if e["event"] == "task start" or (e["event"] == "task end" and not tasks):
            continue
        note = e.get("key", "")
        if "at" in e:
            note = f"(created at {e['at'] - t0:.3f} s)"
        if e["event"] == "full collection":
            note = f"{e['seconds']:.3f} s"
        if e["event"] == "task end":
            note += " " + " ".join(f"{k} {v:.3f}" for k, v in e["phases"].items())
        print(f"{e['t'] - t0:7.3f}  {names.get(e['pid'], e['pid']):9} {e['event']} {note}")
    for pid in workers:
        mine = [e for e in events if e["pid"] == pid and e["event"] in ("task start", "task end")]
        starts, ends = [e["t"] for e in mine if e["event"] == "task start"], [e["t"] for e in mine
                                                                              if e["event"] == "task end"]
        busy = sum(b - a for a, b in zip(starts, ends))
        print(f"{names[pid]}: {len(ends)} configurations, first started {starts[0] - t0:.3f} s, last ended "
              f"{ends[-1] - t0:.3f} s, busy {busy:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--study", type=Path, default=ROOT / "studies" / "thesis.yaml")
    parser.add_argument("--tasks", action="store_true", help="each configuration's end and phases too")
    parser.add_argument("--child", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        child(args.child)
        return
    work = Path(tempfile.mkdtemp(prefix="fbl-sweep-timeline-"))
    (work / "log").mkdir()
    env = {**os.environ, "FBL_TIMELINE_DIR": str(work / "log"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "benchmarks"), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(args.study), "--no-resume",
           "--jobs", str(args.jobs), "-o", str(work / "sweep")]
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise SystemExit(f"fbl sweep exited {run.returncode}:\n{run.stderr[-2000:]}")
    print(f"fbl sweep {args.study.name} --jobs {args.jobs}, run folder {work / 'sweep'}")
    show(work / "log", args.tasks)


if __name__ == "__main__":
    main()
