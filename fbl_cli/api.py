"""fbl's Python API: a study file in, a result object out, the same as each ``fbl`` command computes.

A notebook session, the same as ``fbl simulate`` then ``fbl modes`` then ``fbl sweep``::

    import fbl_cli
    study = fbl_cli.load_study("studies/thesis.yaml")
    run = fbl_cli.simulate(study)                     # InverseDynamicsResult
    run.success, run.metrics["peak_torque [N m]"], run.to_frame()
    fbl_cli.modes(study, angle=1.5708).to_frame()     # ModalResult: frequencies, damping, stability
    fbl_cli.run_sweep(study, patterns=["FFR-RR", "RRR-RR"]).to_frame()   # SweepResult

Every function takes a validated ``Study`` (``load_study``, or ``Study.model_validate`` of a dict)
and returns an object with ``success``, ``message`` and ``to_frame()``; none of them raises for a
computation that fails (it says why in ``message``). Only ``report`` writes files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from fbl_cli.control.run import ControlResult, run_control
from fbl_cli.dynamics.forward import ForwardDynamicsResult, run_forward_dynamics
from fbl_cli.dynamics.inverse import InverseDynamicsResult, run_inverse_dynamics
from fbl_cli.dynamics.modes import ModalResult, run_modes
from fbl_cli.dynamics.static_load import StaticResult, run_statics
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Study
from fbl_cli.schema.load import PathLike, load_motion_table, load_study
from fbl_cli.sweep.grid import parse_axis, parse_setting
from fbl_cli.sweep.run import SweepResult

__all__ = ["ControlResult", "ForwardDynamicsResult", "InverseDynamicsResult", "ModalResult", "Study",
           "StaticResult", "SweepResult", "load_study", "modes", "report", "run_control", "run_sweep", "simulate",
           "study_reference"]


def study_reference(study: Study) -> Reference:
    """The study's reference motion (its ``reference:`` segments, or its motion table read from disk).

    Parameters
    ----------
    study : Study
        A validated study; a ``reference.table`` path is read as ``fbl`` reads it (CSV: time, angle).

    Returns
    -------
    Reference
        Motor angle, rate and acceleration against time (``evaluate(t)``), its moves and end time [s].

    Examples
    --------
    >>> ref = study_reference(load_study("studies/thesis.yaml"))
    >>> round(ref.end_time, 3), len(ref.moves)
    (2.0, 2)
    """
    table = load_motion_table(study.reference.table) if study.reference.table is not None else None
    return Reference.from_schema(study.reference, table)


def simulate(study: Study, pattern: str | None = None,
             progress: Callable[[float], None] | None = None
             ) -> InverseDynamicsResult | ForwardDynamicsResult | StaticResult:
    """The study's run, as ``fbl simulate``: inverse dynamics of a driven mechanism, else forward dynamics;
    the static equilibrium (``StaticResult``: the deformed shape) of a generic study with a ``statics:`` block.

    A six-bar (or a generic mechanism with a driver) starts from static equilibrium at the
    reference's start and its motor follows the reference; the driving torque is recorded. A
    generic mechanism without a driver moves freely from its ``initial:`` state.

    Parameters
    ----------
    study : Study
        The study (``load_study``).
    pattern : str, optional
        Rigid/flexible pattern of a six-bar, e.g. ``"FFR-RR"`` (default: the study's).
    progress : callable, optional
        Called with the simulated time [s] as the run advances.

    Returns
    -------
    InverseDynamicsResult or ForwardDynamicsResult
        ``success``, ``message``, ``metrics`` (peak and RMS torque [N m], deflections [m], ...)
        and ``to_frame()``: the time series, a column per sensor with its unit in the name.

    Examples
    --------
    >>> run = simulate(load_study("studies/thesis.yaml"), pattern="RRR-RR")
    >>> run.success, run.pattern
    (True, 'RRR-RR')
    >>> 0.1 < run.metrics["peak_torque [N m]"] < 1.0
    True
    """
    ref = study_reference(study)
    if study.statics is not None:
        return run_statics(study, ref)
    if study.mechanism is not None and not study.mechanism.drivers:
        return run_forward_dynamics(study, reference=ref, progress=progress)
    return run_inverse_dynamics(study, pattern, reference=ref, progress=progress)


def modes(study: Study, angle: float = 0.0, pattern: str | None = None, count: int | None = 6) -> ModalResult:
    """Natural frequencies, damping and stability with the motor held at ``angle``, as ``fbl modes``.

    Parameters
    ----------
    study : Study
        A six-bar study.
    angle : float, default 0.0
        Motor angle q at which the motor is held [rad]; the mechanism is trimmed to static
        equilibrium there first.
    pattern : str, optional
        Rigid/flexible pattern (default: the study's).
    count : int or None, default 6
        Lowest modes kept (None: all); the stability is judged over every pole whatever ``count``.

    Returns
    -------
    ModalResult
        ``success``, ``message``, ``modes`` (``stable``, ``unstable_poles``, frequencies [Hz],
        damping ratios) and ``to_frame()``: a row per mode.

    Examples
    --------
    >>> res = modes(load_study("studies/thesis.yaml"), angle=1.5707963, pattern="RRR-RR", count=3)
    >>> res.success, res.modes.stable
    (True, True)
    """
    return run_modes(study, pattern, angle, count=count)


def run_sweep(study: Study, patterns: str | Sequence[str] | None = None, settings: Sequence[str] = (),
              grid: Sequence[str] = (), combine: str | None = None, controller: str | None = None,
              jobs: int = 1, progress: Callable | None = None) -> SweepResult:
    """Every configuration (pattern x grid point) by inverse dynamics, in memory, as ``fbl sweep`` computes it.

    Nothing is written: ``fbl sweep`` stores the same results in a run folder and ranks them.

    Parameters
    ----------
    study : Study
        A six-bar study; its ``sweep:`` block gives the default patterns, grid and ranking.
    patterns : str or sequence of str, optional
        ``"all"``, a comma-separated list or a sequence of patterns (default: the study's sweep).
    settings : sequence of str
        ``"PATH=VALUE"`` set on every configuration, as ``--set`` (e.g. ``"links.b.width=0.03"``).
    grid : sequence of str
        Extra axes, as ``--grid`` (``"PATH=V1,V2"`` or ``"PATH=START:STOP:N"``).
    combine : {"product", "zip"}, optional
        How the axes combine (default: the study's, else product).
    controller : str, optional
        A controller of the study's ``control.controllers`` also run closed loop on every configuration.
    jobs : int, default 1
        Worker processes; 1 runs in this process (no pool).
    progress : callable, optional
        Called with a ``SweepProgress`` after each configuration.

    Returns
    -------
    SweepResult
        ``success``, ``message``, ``results`` (one ``ConfigurationResult`` each, with its time
        series) and ``to_frame()``: a row per configuration, a column per metric.

    Examples
    --------
    >>> res = run_sweep(load_study("studies/thesis.yaml"), patterns="RRR-RR,FRR-RR")
    >>> res.success, list(res.to_frame()["pattern"])
    (True, ['RRR-RR', 'FRR-RR'])
    """
    from fbl_cli.sweep.executors import run_local
    from fbl_cli.sweep.grid import define_sweep
    from fbl_cli.sweep.run import MemoryStore
    from fbl_cli.sweep.run import run_sweep as run_definition
    from fbl_cli.sweep.worker import run_configuration

    values = [parse_setting(s) for s in settings]
    definition = define_sweep(study, patterns, values, [parse_axis(g) for g in grid], combine,
                              _table(study, values), controller)

    def runner(tasks, on_result):
        if jobs == 1:
            for task in tasks:
                on_result(run_configuration(task))
        else:
            run_local(tasks, jobs, on_result)

    return run_definition(definition, MemoryStore(), runner, resume=False, progress=progress)


def _table(study: Study, values):
    from fbl_cli.sweep.grid import apply_values

    path = apply_values(study, values).reference.table  # a setting may name another motion table
    return load_motion_table(path) if path is not None else None


def report(run_dirs: Sequence[PathLike], study: PathLike | None = None, out: PathLike | None = None) -> list[Path]:
    """One self-contained HTML report (and its Markdown summary) of run folders, as ``fbl report``.

    Parameters
    ----------
    run_dirs : sequence of path
        Folders searched (with their subfolders) for run folders, known by their files:
        ``summary.csv`` + ``manifest.json`` (a sweep), ``metrics.json``, ``modes.csv``, ``control_summary.csv``.
    study : path, optional
        The study file, for the report's study section (links, model size, modes at home and target).
    out : path, optional
        The HTML file (default: ``report.html`` in the run folders' common parent).

    Returns
    -------
    list of Path
        The files written (``report.html``, ``report.md``).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp()) / "modes"
    >>> folder.mkdir()
    >>> held = modes(load_study("studies/thesis.yaml"), angle=1.5707963, pattern="RRR-RR")
    >>> held.to_frame().to_csv(folder / "modes.csv", index=False)   # a modes run folder, as fbl modes writes
    >>> [p.name for p in report([folder.parent])]
    ['report.html', 'report.md']
    """
    import os
    import shlex
    import time

    from fbl_cli.dynamics.study_facts import study_facts
    from fbl_cli.output import html, markdown
    from fbl_cli.output.run_folders import MARKERS, find_runs

    paths = [Path(d) for d in run_dirs]
    runs = find_runs(paths)
    if not runs.folders:
        raise ValueError(f"no run folder in {', '.join(map(str, paths))} (looked for {MARKERS})")
    facts = None
    if study is not None:
        st = load_study(study)
        facts = study_facts(st, Path(study), study_reference(st))
    command = shlex.join(["fbl", "report", *map(str, paths), *(["--study", str(study)] if study else []),
                          *(["--out", str(out)] if out else [])])
    out = Path(out) if out else Path(os.path.commonpath([os.path.abspath(p) for p in paths])) / "report.html"
    generated = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    page = html.html_report(runs, facts, command, generated)
    summary = markdown.markdown_report(runs, facts, command, generated, out.parent)
    return html.write_report(out, page, summary)
