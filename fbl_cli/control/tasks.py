"""Closed-loop runs as tasks on the sweep's worker pool (issue 15 item 4): a controller of ``fbl control``, or a
controller on one uncertainty case (``control.uncertainty``).

A task carries the nominal study, the pattern, the controller's name, the plant's perturbation and the
controller already built on the nominal study (feedforward, gravity tables, gains and the PD-LQR design made
once, in the calling process, and pickled to the workers). Each worker process builds
the nominal study's plant and tables once (``_setup``) and reuses them for every task of that study. The worker
function ``run_control_task`` never raises: a failure is the task's ``error`` result saying why.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fbl_cli.schema import Study
from fbl_cli.schema.control import PlantPerturbation


@dataclass(frozen=True)
class ControlTask:
    """One closed-loop run to do: ``controller`` of ``study`` on the plant ``perturbation`` makes."""

    key: str  # unique in its batch: the controller's name, or <case key>-<controller>
    order: int
    study: Study  # the nominal study: what the controllers are built from and judged on
    pattern: str
    controller: str
    perturbation: PlantPerturbation  # the plant's difference from the nominal study (control.plant's form)
    built: object = None  # the controller built on the nominal study (pickled), or None: built in the worker
    series: bool = True  # keep the run's time series (False: metrics only, per-step peak torque added)
    hash: str = ""  # of everything the run depends on (uncertainty cases: what a stored run is checked against)
    tables: object = None  # the nominal study's rigid tables (control.plant.PoseTables) when made already, or None


@dataclass
class ControlTaskResult:
    """A task's outcome: its key and order, and the controller's run (``control.run.ControllerRun``)."""

    key: str
    order: int
    run: object  # ControllerRun
    cpu_time: float = 0.0  # [s] of the process that ran it


_SETUPS: dict = {}  # in each worker process: (study hash, pattern) -> NominalSetup


def _setup(study: Study, pattern: str, tables=None):
    from fbl_cli.control.run import NominalSetup
    from fbl_cli.schema.load import study_hash

    key = (study_hash(study), pattern)
    if key not in _SETUPS:
        _SETUPS.clear()  # one study at a time in a worker
        _SETUPS[key] = NominalSetup.of(study, pattern, tables)
    return _SETUPS[key]


def remember_setup(setup) -> None:
    """Take ``setup`` (a ``NominalSetup`` built here) as this process's, for tasks run in this process."""
    from fbl_cli.schema.load import study_hash

    _SETUPS.clear()
    _SETUPS[(study_hash(setup.study), setup.pattern)] = setup


def step_peak_torques(t: np.ndarray, torque: np.ndarray, steps, duration: float) -> dict[str, float]:
    """``step<k>_peak_applied_torque [N m]``: the largest |applied torque| from step k to the next step (the
    end of the run for the last); nan for a step the record does not reach."""
    out = {}
    for k, s in enumerate(steps, start=1):
        end = steps[k].at if k < len(steps) else duration
        w = (t >= s.at) & (t <= end)
        out[f"step{k}_peak_applied_torque [N m]"] = float(np.max(np.abs(torque[w]))) if np.any(w) else math.nan
    return out


def run_control_task(task: ControlTask) -> ControlTaskResult:
    """Run one task (the pool's worker function); any exception becomes the run's ``error`` status."""
    from fbl_cli.control.perturb import plant_study
    from fbl_cli.control.run import run_controller

    cpu = time.process_time()
    if task.study.links is None:  # a generic study's controller: as its serial run (control.generic)
        return _generic_task(task, cpu)
    try:
        setup = _setup(task.study, task.pattern, task.tables)
        spec = next(c for c in task.study.control.controllers if c.name == task.controller)
        case = task.study.model_copy(update={"control": task.study.control.model_copy(
            update={"plant": task.perturbation})})
        real = plant_study(case)
        real = setup.study if real is case else real  # nothing changed: the nominal plant
        plant = setup.plant_for(task.perturbation, real)
        built = copy.deepcopy(task.built)  # a fresh one each run, as a pool's worker unpickles it
        run = _metrics_only(run_controller(setup, spec, real, plant, task.perturbation, ctl=built), task)
    except Exception as exc:  # a worker reports, never raises
        return failed_task(task, f"{type(exc).__name__}: {' '.join(str(exc).split())}")
    return ControlTaskResult(task.key, task.order, run, time.process_time() - cpu)


def _metrics_only(run, task: ControlTask):
    """``run`` as the task keeps it: whole, or (``series`` False) its metrics with the per-step peak torques."""
    if task.series:
        return run
    cfg = task.study.control
    if not run.frame.empty:
        run.metrics.update(step_peak_torques(run.frame["time [s]"].to_numpy(float),
                                             run.frame["applied_torque [N m]"].to_numpy(float),
                                             cfg.steps, cfg.duration))
    run.frame = run.frame.iloc[0:0]
    run.design = {}
    return run


def _generic_task(task: ControlTask, cpu: float) -> ControlTaskResult:
    """``run_control_task`` of a generic study: ``run_generic_control`` of the one controller on the task's plant
    (the study with ``control.plant`` the task's perturbation; its plant and rigid table built here, the
    controller from the nominal study, as the serial run builds them), so its run is the serial run's."""
    from fbl_cli.control.generic import run_generic_control

    cfg = task.study.control
    case = task.study.model_copy(update={"control": cfg.model_copy(update={"plant": task.perturbation,
                                                                           "uncertainty": None})})
    try:
        run = _metrics_only(run_generic_control(case, [task.controller]).runs[0], task)
    except Exception as exc:  # a worker reports, never raises
        return failed_task(task, f"{type(exc).__name__}: {' '.join(str(exc).split())}")
    return ControlTaskResult(task.key, task.order, run, time.process_time() - cpu)


def failed_task(task: ControlTask, message: str) -> ControlTaskResult:
    """The task's run as an ``error`` (it could not be run), saying why."""
    from fbl_cli.control.run import ControllerRun

    kind = next((c.type for c in task.study.control.controllers if c.name == task.controller), "")
    return ControlTaskResult(task.key, task.order, ControllerRun(task.controller, kind, False, message,
                                                                 status="error", reason=message))


LONGEST_FIRST = ("pd_lqr",)
"""Controller types whose runs take longest (an estimator updated every sample): their tasks are sent first, so that
the shorter ones fill the workers at the end rather than one long run keeping a worker busy alone."""


def run_tasks(study: Study, pattern: str, names: Sequence[str], runner,
              progress: Callable[[str, float], None] | None = None, tables=None, built: dict | None = None,
              on_run: Callable[[object], None] | None = None) -> list:
    """``fbl control``'s controllers as tasks on ``runner`` (``sweep.executors.open_runner``), the longest first
    (``LONGEST_FIRST``); their runs in the order of ``names``. ``progress`` is called with (name, the run's duration)
    as each finishes, ``on_run`` with its ``ControllerRun``; ``tables``: the study's rigid tables, made here, which
    the workers then need not make; ``built``: name -> the controller built here on the nominal study (None: built
    in the worker), its design not made again there."""
    kinds = {c.name: c.type for c in study.control.controllers}
    tasks = [ControlTask(name, k, study, pattern, name, study.control.plant, tables=tables,
                         built=(built or {}).get(name)) for k, name in enumerate(names)]
    done: dict[str, object] = {}

    def on_result(res: ControlTaskResult) -> None:
        done[res.key] = res.run
        if progress is not None:
            progress(res.key, study.control.duration)
        if on_run is not None:
            on_run(res.run)

    runner(sorted(tasks, key=lambda t: kinds.get(t.controller) not in LONGEST_FIRST), on_result)
    return [done[n] if n in done else failed_task(t, "no result came back from the worker").run
            for n, t in zip(names, tasks)]
