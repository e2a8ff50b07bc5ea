"""`fbl sweep`: every rigid/flexible pattern (and grid point) by inverse dynamics, ranked."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import click

from fbl_cli.cli.common import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, MAX_SHOWN, _lock, _output_folder,
                                _study, _sweep_options, command_line, svg_option)


@click.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--patterns", default=None,
              help="'all' (the six-bar's 32; every R/F combination of a generic study's links) or a comma list, "
                   "e.g. FFR-RR,FRF-RR, or for a generic study one letter per link (RF,FF) or flexible link names "
                   "joined by + (rod+crank). Default: the study's sweep.patterns, else all.")
@click.option("--set", "settings", multiple=True, metavar="PATH=VALUE",
              help="Set a study field for every configuration, e.g. --set links.a.lpm_units=4 (repeatable).")
@click.option("--grid", "grids", multiple=True, metavar="PATH=V1,V2,..|START:STOP:N",
              help="A sweep axis over a study field, e.g. --grid r1_spring.stiffness=1e6:1e8:3 (repeatable; "
                   "adds to or replaces the study's sweep.grid).")
@click.option("--combine", type=click.Choice(["product", "zip"]), default=None,
              help="Axes full-factorial or element-wise. Default: the study's sweep.combine, else product.")
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=None,
              help="Worker processes (local) or LocalCluster workers (dask). Default: all cores.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="local: a process pool here; dask: a Dask distributed cluster.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Dask scheduler address (tcp://host:8786); without it a LocalCluster is started.")
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Run folder. Default: results/<study name>/sweep-<hash of the patterns, grid and --set values>")
@click.option("--resume/--no-resume", default=True, show_default=True,
              help="Skip configurations already stored in the run folder with the same inputs.")
@click.option("--force", is_flag=True,
              help="Replace the results of another sweep definition in --out (without it such a folder is refused).")
@click.option("--max-configurations", type=click.IntRange(min=1), default=None, show_default=MAX_SHOWN,
              metavar="N", help="Refuse, before anything is prepared, a sweep of more configurations.")
@click.option("--control", "controller", default=None, metavar="NAME",
              help="Also run this controller of the study's `control.controllers` closed loop on every "
                   "configuration; its metrics become control_* columns (and objectives in sweep.ranking).")
@svg_option
def sweep(study, patterns, settings, grids, combine, jobs, executor, scheduler, out, resume, force,
          max_configurations, controller, svg):
    """Inverse dynamics of every configuration (pattern x grid axes), ranked, in parallel and resumable.

    Each configuration's result is stored as it finishes under <out>/configs/; an interrupted
    sweep re-run with the same inputs computes only what is missing. Each sweep definition
    (patterns, grid, --set values) has its own default run folder. Writes summary.csv (a row
    per configuration, units in the header), manifest.json and the torque, deflection heatmap,
    Pareto and ranking plots (PNG; --svg adds SVG), and prints the recommended configuration next to
    the thesis's FFR-RR (a six-bar study). A generic study's patterns are over its links, its summary
    has its links' columns and no motor sizing (motor_sizing 'n/a: no motor'). Exit code 1 if any
    configuration failed, 130 if interrupted.
    """
    # light first (the definition, whether anything is to compute); the model's modules once the forkserver loads
    from fbl_cli.output.sweep_layout import all_stored, nothing_stored
    from fbl_cli.sweep.forkserver import start_workers_early

    _sweep_options(executor, scheduler, jobs)
    if not resume or nothing_stored(Path(out) if out else None):
        start_workers_early(executor)  # surely something to compute: the workers' loading starts before the study's
    from fbl_cli.schema.load import StudyError, load_motion_table, study_hash
    from fbl_cli.sweep.grid import SweepError, apply_settings, define_sweep, parse_axis, parse_setting

    st = _study(study)
    cores = os.cpu_count() or 1
    if jobs is not None and jobs > cores and scheduler is None:
        click.echo(f"note: --jobs {jobs} is more than this machine's {cores} cores; running {cores}", err=True)
        jobs = cores
    jobs = jobs or cores
    try:
        values = [parse_setting(s) for s in settings]
        path = apply_settings(st, values).reference.table  # a --set may name another motion table
        table = load_motion_table(path) if path is not None else None
        definition = define_sweep(st, patterns, values, [parse_axis(g) for g in grids], combine, table,
                                  controller, max_configurations, jobs)
    except (SweepError, StudyError) as exc:
        click.echo(f"error: {study}: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    folder = Path(out) if out else Path("results") / st.name / definition.folder_name
    if not resume or not all_stored(folder, (t.key for t in definition.tasks)):
        start_workers_early(executor)  # something to compute: the workers' shared loading starts on another core
    from fbl_cli.output import sweep_store as sr
    from fbl_cli.output import sweep_text
    from fbl_cli.sweep.executors import open_runner, run_configuration
    from fbl_cli.sweep.ranking import rigid_mass_note
    from fbl_cli.sweep.run import SweepInterrupted, run_sweep

    # stored ok from these very inputs (hashes), the geometry passed when they ran: the model is not built again
    problem = None if resume and sr.all_stored_ok(folder, definition.tasks) else _geometry_problem(definition)
    if problem:
        click.echo(f"error: {study}: geometry: {problem}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    given = out
    out = _lock(_output_folder(out, Path("results") / st.name / definition.folder_name))
    clash = sr.definition_clash(out, definition)
    if clash and not force:
        keep = "give another --out, or leave --out out (each definition has its own folder under results/)"
        click.echo(f"error: {'-o ' if given else 'run folder '}{out}: {clash}; to keep both, {keep}; to replace "
                   "it, add --force", err=True)
        sys.exit(EXIT_BAD_INPUT)
    if clash:
        click.echo(f"note: --force: {out}: {clash}; replacing it", err=True)
        sr.clear_sweep(out)
    tasks, pats = definition.tasks, definition.patterns
    click.echo(f"sweep of {len(tasks)} configurations ({len(pats)} patterns x {len(tasks) // len(pats)} grid "
               f"points) on {executor}, {jobs} jobs, into {out}", err=True)

    tty, last = sys.stderr.isatty(), [0.0]

    def progress(p):
        if p.done > p.skipped == 0:  # a fresh sweep's workers run: the figures' modules load meanwhile
            sr.load_figure_modules_early()
        if tty:  # one line, rewritten in place
            click.echo(f"\r{p.line()}   ", nl=False, err=True)
        elif time.monotonic() - last[0] > 2.0 or p.finished:  # logs: a line every 2 s
            last[0] = time.monotonic()
            click.echo(p.line(), err=True)

    try:
        # local workers write their own series; Dask's (maybe on other machines) send them back whole
        worker = sr.SeriesWriter(out) if executor == "local" else run_configuration
        with open_runner(executor, jobs, scheduler, worker) as runner:
            sr.mark_definition(out, definition)  # which definition configs/ holds, should the sweep be cut short
            store = sr.SweepFolder(out, keep_torques=True)  # the torque figure's series read as they come
            result = run_sweep(definition, store, runner, resume, progress)
    except SweepError as exc:
        click.echo(f"\nerror: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except SweepInterrupted as exc:
        click.echo(f"\n{exc.result.message} in {out}; run the same command again to resume", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except KeyboardInterrupt:  # before the first configuration was handed out
        click.echo("\ninterrupted before the sweep started; nothing was run", err=True)
        sys.exit(EXIT_INTERRUPTED)
    if tty:
        click.echo("", err=True)
    table, ranking, written = sr.write_sweep(out, result, study_hash(definition.study), executor, jobs,
                                             command_line(), svg, store.torques)
    import atexit
    import gc

    atexit.unregister(gc.freeze)  # once, however many sweeps this process runs
    atexit.register(gc.freeze)  # at the interpreter's exit, the heap is not walked by its last collection (~0.1 s)
    for res in result.failed:
        click.echo(f"failed: {res.key}: {res.message}", err=True)
    rigid_builds = st.links is not None and st.links.have_rigid_builds()  # a generic link has no `rigid:` build
    click.echo(sweep_text.recommendation(table, ranking, definition.weights, rigid_mass_note(rigid_builds),
                                         thesis_study=st.name == "thesis", six_bar=st.links is not None))
    click.echo(sweep_text.phase_line(result.results))
    click.echo(f"wrote {out}/{sr.written_list(out, written)}; {result.message}")
    if not result.success:
        sys.exit(EXIT_FAILED)


def _geometry_problem(definition) -> str | None:
    from fbl_cli.dynamics.trim import geometry_problem  # the model's modules: only when something may run

    return geometry_problem(definition.study, definition.patterns[0])
