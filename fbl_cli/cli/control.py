"""`fbl control`: the study's controllers closed loop on the nonlinear plant."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from fbl_cli.cli.common import (EXIT_BAD_INPUT, EXIT_FAILED, _closed, _lock, _output_folder, _study,
                                _sweep_options, command_line, generic_pattern, pattern_option, svg_option,
                                worker_count)


@click.command()
@click.argument("study", type=click.Path(dir_okay=False))
@pattern_option
@click.option("--controller", "-c", "controllers", multiple=True, metavar="NAME",
              help="Run only this controller of the study's `control.controllers` (repeatable). Default: all.")
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Output folder. Default: results/<study>/<pattern>/control.")
@click.option("--check", is_flag=True,
              help="Exit 1 unless every controller runs ok and meets the thesis's targets (for CI).")
@click.option("--quiet", "-q", is_flag=True, help="No progress line.")
@click.option("--margins/--no-margins", default=True, show_default=True,
              help="Linear analysis of every loop at the poses along the move (loop_margins.csv, loop_bode.csv, "
                   "loop_margins.png; a few seconds).")
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=None,
              help="Worker processes (local) or LocalCluster workers (dask) the controllers run on, as `fbl sweep`; "
                   "1: one after another in this process (the same numbers). Default: all cores.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="local: a process pool here; dask: a Dask distributed cluster.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Dask scheduler address (tcp://host:8786); without it a LocalCluster is started.")
@click.option("--uncertainty", is_flag=True,
              help="Run the study's `control.uncertainty` cases instead (resumable; default folder "
                   "results/<study>/<pattern>/uncertainty): per controller the fraction ok and within the targets, "
                   "the worst case, uncertainty_cases.csv and uncertainty.png.")
@svg_option
def control(study, pattern, controllers, out, check, quiet, margins, jobs, executor, scheduler, uncertainty, svg):
    """Closed-loop control of the six-bar (or of a generic study's driven joint): the study's controllers on the
    nonlinear plant with the motor.

    The plant is the pattern's flexible six-bar with the motor torque as input, the rotor's
    reflected inertia J N^2 on link r, the torque saturated at the study's limit (read at the
    motor shaft or the output, `motor.torque_limit_at`) and low-passed by the motor's 6.07 ms
    filter; controllers sample the measured angles at their sample time (zero-order hold).
    The reference is `control.steps` (thesis: 0 -> 1.57 rad at 0 s, back at 1 s). Defaults compare
    the thesis's PD on the motor angle and on the coupler angle (Kp 2.0, Kd 0.0667, N 100, gravity
    compensated), its PD-LQR (Kalman estimator, balanced-reduced model) in the deviation and the
    literal form, and this tool's designed controller. Writes <name>_timeseries.csv,
    control_summary.csv (rise, settling, overshoot and steady-state error per step, torque,
    saturation, the branch check, deflection per link, vibration suppression, meets-targets),
    control.json and tracking/torque/deflection/design plots, and (unless --no-margins) the linear analysis of
    every sampled loop at home, mid-move, target and its rest at the return: loop_margins.csv (poles, gain,
    phase and delay margins, Ms), loop_bode.csv (L, S, T) and loop_margins.png; prints each controller beside the
    thesis's rise 0.1 s, settling 0.2 s, no overshoot, and the fastest move the motor allows.
    `control.plant` makes the plant differ from the model: study fields by value or factor ("x0.7"),
    payloads, measurement delay, a one-sample computation delay (off by default), encoder counts per
    turn and a torque-constant factor; feedforward, gravity tables, gains and the PD-LQR design always
    come from the nominal study, and control.json records both. Vibration suppression is timed from
    each step, as the thesis does (the coupler's oscillatory deflection back inside its band).
    `control.disturbance` steps a force (or a payload's weight) on a link of the plant during a hold: the
    summary gets each controller's recovery time into the 2 % band and its peak deviation.
    The controllers run on a worker pool as `fbl sweep`'s (--jobs, --executor); -j 1 gives the same files.
    With --uncertainty the study's `control.uncertainty` cases run instead (see --uncertainty).

    A generic study (`mechanism:`) is controlled at `control.joint` (its driver's joint; the motor's torque
    replaces the driver), `control.sensor` is the second measurement (PD feedback 'coupler', the designed
    controller's second loop) and `control.branch_joint` the joint of the branch check; gravity compensation and
    feedforward come from its rigid version (every link rigid). The loop analysis (trims along that joint),
    `control.plant`, `control.disturbance`, --uncertainty and -j work as on the six-bar, links named as the
    mechanism names them.

    Each controller gets a status (the summary's `status`, the reason in `message`): ok (settled on
    every step, on the home branch, bounded, no limit cycle or growth in the last hold, saturated at
    most 10 % of the run), degraded (one of those not met: the reason says which), failed (ran away
    or diverged; its metrics up to there are kept) or error (could not be run, e.g. a design raised).

    Exit 0 when every controller ran and was judged, whatever the judgement (a degraded or failed,
    i.e. unstable, controller included); 1 when a controller could not be run (status error), or, with
    --check, when any controller is not ok or misses the thesis's targets; 2 for bad input (nothing
    written). The files are written in every case but bad input.
    """
    from fbl_cli.control.run import ControlError, run_control
    from fbl_cli.multibody import UnknownSensorError
    from fbl_cli.output import control_report
    from fbl_cli.output.files import publish, stage_folder
    from fbl_cli.output.provenance import provenance
    from fbl_cli.schema import flexible_links
    from fbl_cli.schema.load import study_hash
    from fbl_cli.control.tasks import failed_task, run_control_task
    from fbl_cli.sweep.executors import open_runner, start_workers_early

    _sweep_options(executor, scheduler, jobs)
    st = _study(study, pattern)
    if st.links is None:  # a generic study: the pattern is its links' `flexible` (control.generic)
        st, pattern = generic_pattern(st, pattern), None
    pat = (pattern or st.pattern) if st.links is not None else (st.mechanism.default_pattern() or "generic")
    jobs = worker_count(jobs, scheduler)
    runs = len(set(controllers)) or len(st.control.controllers)
    if executor == "local" and min(jobs, runs) > 1 and not uncertainty:
        start_workers_early(executor)  # the pool's server loads on another core while the designs are made here
    _closed(st, pattern if st.links is None else pat, study)
    if uncertainty:
        if controllers:
            click.echo("error: --controller: with --uncertainty the controllers are control.uncertainty.controllers",
                       err=True)
            sys.exit(EXIT_BAD_INPUT)
        _uncertainty(st, study, pat, out, jobs, executor, scheduler, quiet, check, svg)
        return
    out = _output_folder(out, Path("results") / st.name / pat / "control")
    _lock(out)
    started = time.time()

    tty, last = sys.stderr.isatty(), [0.0]

    def progress(name, t):  # rewritten in place on a terminal, a line every 2 s in logs (CI)
        now = time.monotonic()
        if quiet or now - last[0] < (0.2 if tty else 2.0):
            return
        last[0] = now
        line = f"{name}: t = {t:.2f} of {st.control.duration:g} s"
        click.echo(f"\r{line}" if tty else line, nl=not tty, err=True)

    try:
        if min(jobs, runs) == 1 and executor == "local":  # one controller, or -j 1: here, no pool
            result = run_control(st, pat, list(controllers) or None, progress=progress, margins=margins)
        else:
            with open_runner(executor, min(jobs, runs), scheduler, run_control_task, failed_task) as runner:
                result = run_control(st, pat, list(controllers) or None, progress=progress, margins=margins,
                                     runner=runner)
    except (ControlError, UnknownSensorError) as exc:
        click.echo(f"error: {study}: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    if not quiet and tty:
        click.echo("", err=True)
    links = [n for n, f in flexible_links(pat).items() if f] if st.links is not None else []  # generic: no midpoint
    folder = stage_folder(out)
    origin = {"study_hash": study_hash(st), **provenance(command_line(), started, time.time())}
    written = control_report.write_control(result, folder, links, origin, svg, jobs)  # figures on the cores here
    publish(folder)
    click.echo(control_report.summary_text(result, result.bounds))
    click.echo(f"wrote {out}/" + ", ".join(written))
    if not result.success:
        click.echo(f"error: {result.message}", err=True)
        sys.exit(EXIT_FAILED)
    if check and not result.meets_targets:
        missed = [r.name for r in result.runs
                  if r.status != "ok" or not r.metrics.get("meets_thesis_targets [-]")]
        click.echo(f"check: {', '.join(missed)} not ok or missing the thesis's targets", err=True)
        sys.exit(EXIT_FAILED)


def _uncertainty(st, path: str, pattern: str, out, jobs: int, executor: str, scheduler, quiet: bool, check: bool,
                 svg: bool) -> None:
    """`fbl control --uncertainty`: the cases on the worker pool, stored as they finish, then the tables and plot."""
    from fbl_cli.control.run import ControlError
    from fbl_cli.control.tasks import failed_task, run_control_task
    from fbl_cli.control.uncertainty import run_uncertainty, serial_runner
    from fbl_cli.multibody import UnknownSensorError
    from fbl_cli.output import uncertainty_report as ur
    from fbl_cli.output.provenance import provenance
    from fbl_cli.schema.load import study_hash
    from fbl_cli.sweep.executors import open_runner

    out = _lock(_output_folder(out, Path("results") / st.name / pattern / "uncertainty"))
    started, tty, last = time.time(), sys.stderr.isatty(), [0.0]

    def progress(done, total):
        now = time.monotonic()
        if quiet or (now - last[0] < (0.2 if tty else 2.0) and done < total):
            return
        last[0] = now
        click.echo(f"\r{done} of {total} case runs" if tty else f"{done} of {total} case runs", nl=not tty, err=True)

    store = ur.CaseFolder(out)
    try:
        if jobs == 1 and executor == "local":
            result = run_uncertainty(st, pattern, store, serial_runner, progress=progress)
        else:
            with open_runner(executor, jobs, scheduler, run_control_task, failed_task) as runner:
                result = run_uncertainty(st, pattern, store, runner, progress=progress)
    except (ControlError, UnknownSensorError) as exc:
        click.echo(f"error: {path}: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    if not quiet and tty:
        click.echo("", err=True)
    origin = {"study_hash": study_hash(st), "jobs": jobs, "executor": executor,
              **provenance(command_line(), started, time.time())}
    written = ur.write_uncertainty(result, out, st.control.uncertainty.model_dump(mode="json"),
                                   st.motor.output_torque_limit(),
                                   origin, svg)
    click.echo(ur.summary_text(result))
    click.echo(f"wrote {out}/" + ", ".join(written))
    if not result.success:
        sys.exit(EXIT_FAILED)
    if check and any(r["ok_and_meets_targets [-]"] < r["cases [-]"] for r in result.summary().to_dict("records")):
        click.echo("check: not every case is ok and within the thesis's targets", err=True)
        sys.exit(EXIT_FAILED)
