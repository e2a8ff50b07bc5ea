"""``run_sweep``: a sweep's configurations on an executor, each stored as it finishes, resumable.

Nothing here touches the disk: the caller gives a store (``fbl_cli.output.sweep_store.SweepFolder`` keeps
one on disk, ``MemoryStore`` in memory) and a runner (``sweep.open_runner``). A notebook::

    sweep = define_sweep(study, patterns="FFR-RR,RRR-RR")
    with open_runner("local", jobs=2) as runner:
        result = run_sweep(sweep, MemoryStore(), runner)
    result.success, result.message, result.to_frame()
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import pandas as pd

from fbl_cli.sweep.grid import SweepDefinition, SweepTask, axis_header, setting_header
from fbl_cli.sweep.executors import Runner
from fbl_cli.sweep.size import expected_seconds
from fbl_cli.sweep.worker import CONTROL_COLUMNS, ConfigurationResult, metric_columns, summary_columns


class SweepStore(Protocol):
    """Where finished configurations are kept, so an interrupted sweep resumes."""

    def load(self, task: SweepTask) -> ConfigurationResult | None:
        """The stored result of ``task`` if computed from the same inputs (hash), else None."""

    def save(self, result: ConfigurationResult) -> None:
        """Keep one finished configuration."""


class MemoryStore:
    """A store in memory (a notebook's sweep without files); results keep their time series."""

    def __init__(self) -> None:
        self._results: dict[str, ConfigurationResult] = {}

    def load(self, task: SweepTask) -> ConfigurationResult | None:
        res = self._results.get(task.key)
        return res if res is not None and res.hash == task.hash else None

    def save(self, result: ConfigurationResult) -> None:
        self._results[result.key] = result


@dataclass(frozen=True)
class SweepProgress:
    """How far a sweep is: configurations done (resumed included), failed, resumed, seconds since start."""

    done: int
    total: int
    failed: int
    skipped: int
    elapsed: float

    @property
    def finished(self) -> bool:
        return self.done >= self.total

    def line(self) -> str:
        """'12/32 configurations, 1 failed, 3 resumed, 9 s elapsed, ETA 7 s' (ETA from those computed here)."""
        computed, left = self.done - self.skipped, self.total - self.done
        eta = (f"ETA {self.elapsed / computed * left:.0f} s" if computed > 0 and left else
               "done" if not left else "ETA ?")
        extra = f", {self.skipped} resumed" if self.skipped else ""
        return f"{self.done}/{self.total} configurations, {self.failed} failed{extra}, {self.elapsed:.0f} s elapsed, {eta}"


def results_frame(results: Sequence[ConfigurationResult], settings: Sequence[tuple[str, object]] = (),
                  value: Callable[[float | str], float | str] = lambda v: v,
                  columns: Sequence[str] | None = None) -> pd.DataFrame:
    """One row per configuration (sweep order): config, pattern, axis values, settings, status, metrics, message.

    ``value`` maps each metric (e.g. rounding as a file shows it); a failed configuration's metrics are nan.
    ``columns``: the metric columns (``worker.summary_columns`` of the study; default the six-bar's).
    """
    metrics = list(columns) if columns is not None else metric_columns()
    metrics += [c for c in CONTROL_COLUMNS if any(c in r.metrics for r in results)]  # `--control` ran
    rows = []
    for r in sorted(results, key=lambda r: r.order):
        row = {"config": r.key, "pattern": r.pattern}
        row.update({axis_header(p): v for p, v in r.values})
        row.update({setting_header(p): v for p, v in settings})
        row["status"] = r.status
        row.update({m: value(r.metrics.get(m, math.nan)) if r.success else math.nan for m in metrics})
        row["message"] = "" if r.success else r.message
        rows.append(row)
    return pd.DataFrame(rows)


@dataclass
class SweepResult:
    """Every configuration's result in sweep order (re-read from the store), which ran now, and the times."""

    success: bool
    message: str
    definition: SweepDefinition
    results: list[ConfigurationResult]
    computed: set[str] = field(default_factory=set)
    started: float = 0.0  # time.time() at the start
    wall_time: float = 0.0
    interrupted: bool = False

    @property
    def failed(self) -> list[ConfigurationResult]:
        return [r for r in self.results if not r.success]

    @property
    def kept(self) -> int:
        """Configurations stored ok: a re-run (resume) does not compute them again."""
        return sum(r.success for r in self.results)

    def to_frame(self) -> pd.DataFrame:
        """One row per configuration (see ``results_frame``), metrics unrounded, no ranking."""
        return results_frame(self.results, self.definition.settings,
                             columns=summary_columns(self.definition.study))


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``run_sweep``: the workers are stopped; ``result`` holds what was kept."""

    def __init__(self, result: SweepResult) -> None:
        super().__init__(result.message)
        self.result = result


NOT_STORED = "no result was stored"


def _collect(sweep: SweepDefinition, store: SweepStore, computed: set[str], started: float, t0: float,
             interrupted: bool) -> SweepResult:
    """The result of every configuration as the store has it; a missing one is a failure naming why."""
    why = "not run: the sweep was interrupted" if interrupted else NOT_STORED
    loaded = [store.load(task) for task in sweep.tasks]
    results = [res if res is not None else ConfigurationResult(t.key, t.order, t.pattern, t.values, t.hash, False, why)
               for t, res in zip(sweep.tasks, loaded)]
    ok = sum(r.success for r in results)
    if interrupted:
        failed = sum(res is not None and not res.success for res in loaded)
        msg = f"interrupted: {ok} of {len(results)} configurations kept" + (
            f" ({failed} failed, run again on resume)" if failed else "")
    else:
        msg = f"{ok} of {len(results)} configurations ok"
    return SweepResult(ok == len(results) and not interrupted, msg, sweep, results, computed, started,
                       time.perf_counter() - t0, interrupted)


def run_sweep(sweep: SweepDefinition, store: SweepStore, runner: Runner, resume: bool = True,
              progress: Callable[[SweepProgress], None] | None = None) -> SweepResult:
    """Run the configurations not already stored ok (with ``resume``), storing each as it finishes; they are
    handed out longest first (``sweep.size.expected_seconds``), the results come back in sweep order.

    On Ctrl-C the runner stops its workers and ``SweepInterrupted`` is raised with the result
    of what was kept; the stored configurations stay, so the same call resumes.
    """
    started, t0 = time.time(), time.perf_counter()
    tasks = sweep.tasks
    stored = {t.key: store.load(t) for t in tasks} if resume else {}
    todo = [t for t in tasks if not (stored.get(t.key) and stored[t.key].success)]
    todo.sort(key=expected_seconds, reverse=True)  # the longest first; results are kept in sweep order
    skipped = len(tasks) - len(todo)
    counts = {"done": skipped, "failed": 0}

    def report(result: ConfigurationResult) -> None:
        store.save(result)
        counts["done"] += 1
        counts["failed"] += 0 if result.success else 1
        if progress is not None:
            progress(SweepProgress(counts["done"], len(tasks), counts["failed"], skipped, time.perf_counter() - t0))

    computed = {t.key for t in todo}
    try:
        if progress is not None:
            progress(SweepProgress(skipped, len(tasks), 0, skipped, 0.0))
        if todo:
            runner(todo, report)
    except KeyboardInterrupt:
        raise SweepInterrupted(_collect(sweep, store, computed, started, t0, interrupted=True)) from None
    return _collect(sweep, store, computed, started, t0, interrupted=False)
