"""`fbl simulate`: inverse dynamics of the study's configuration (or forward dynamics of a generic mechanism)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from fbl_cli.cli.common import (EXIT_FAILED, _closed, _lock, _output_folder, _reference, _study, command_line,
                                generic_pattern, pattern_option, svg_option)


@click.command()
@click.argument("study", type=click.Path(dir_okay=False))
@pattern_option
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Output folder. Default: results/<study name>/<pattern>/simulate")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@svg_option
def simulate(study, pattern, out, quiet, svg):
    """Inverse dynamics of a driven mechanism; forward dynamics of a generic one without drivers.

    Six-bar, or generic `mechanism:` with a driver: starts from static equilibrium at the
    reference's start, the motor (driver) follows the reference motion and the driving torque
    (force) is recorded; writes timeseries.csv (time, reference and every sensor, units in the
    header), coordinates.npz (for `fbl animate`), metrics.json, torque (force) and, for the
    six-bar, deflection plots (PNG; --svg adds SVG);
    prints peak and RMS torque, peak deflection per link and the residual vibration after each move,
    and for the six-bar the motor sizing (torque with the rotor, speed, current, voltage, RMS against
    the continuous rating, feasible or why not).

    Generic `mechanism:` without drivers: forward dynamics. It starts from the study's
    `initial:` block (given joint values and rates or body poses and velocities, made
    consistent with the loops, each value that had to move reported as a warning; or
    `from: equilibrium`, the default: static equilibrium at rest) and moves freely under its
    loads to the reference's end time; writes timeseries.csv (every joint's coordinate and
    rate, body positions and rotations, mechanical energy), metrics.json and a motion plot.
    """
    from fbl_cli.dynamics.forward import run_forward_dynamics
    from fbl_cli.dynamics.inverse import run_inverse_dynamics
    from fbl_cli.dynamics.motor_sizing import size_motor_run
    from fbl_cli.mechanism import build
    from fbl_cli.output import dynamics_report as report
    from fbl_cli.output import files
    from fbl_cli.output.figure_process import FigureProcess
    from fbl_cli.output.files import publish, stage_folder
    from fbl_cli.output.provenance import provenance
    from fbl_cli.schema.load import study_hash

    st = _study(study, pattern)
    ref = _reference(st, study)
    if st.links is None:  # a generic study: -p sets its links' `flexible`; their letters name the folder
        st, pattern = generic_pattern(st, pattern), None
    pat = (pattern or st.pattern) if st.links is not None else (st.mechanism.default_pattern() or "generic")
    out = _output_folder(out, Path("results") / st.name / pat / "simulate")
    _closed(st, pattern, study, ref)
    _lock(out)
    started = time.time()
    if st.statics is not None:
        _write_statics(st, ref, out, svg, started)
        return
    built = build(st, pattern, reference=ref)
    forward = st.mechanism is not None and built.driver is None
    # inverse dynamics: its figures' process loads matplotlib on another core while this one computes
    painter = None if forward else FigureProcess(("matplotlib.pyplot", "fbl_cli.output.dynamics_report"))
    bar = None if quiet else click.progressbar(length=1000, label=f"simulating {pat}", file=sys.stderr)

    def progress(t):
        if bar is not None:
            bar.update(int(1000 * t / ref.end_time) - bar.pos)

    folder = None if forward else stage_folder(out)  # results land in `out` all together, or not at all
    kinds = "png/svg" if svg else "png"
    figures = []  # their files' names

    def start_figures(series):  # the time series is there: its figures are drawn meanwhile, from it alone
        drawings = _series_figures(series, built, st, folder, svg, report.__name__)
        figures.extend(f"{d.stem.name}.{kinds}" for d in drawings)
        painter.send(drawings)

    if bar is not None:
        bar.__enter__()
    if forward:
        result = run_forward_dynamics(st, reference=ref, progress=progress)
    else:
        try:
            result = run_inverse_dynamics(st, pattern, reference=ref, progress=progress, series_ready=start_figures)
        except BaseException:
            painter.close()  # the figures' process ends before the staged folder it may be drawing into goes
            raise
    if bar is not None:
        bar.__exit__(None, None, None)
    if not result.success:
        if painter is not None:
            painter.close()
        click.echo(f"error: simulation failed: {result.message}", err=True)
        sys.exit(EXIT_FAILED)
    if forward:
        for line in result.adjusted:
            click.echo(f"warning: adjusted to close the loops: {line}", err=True)
    folder = folder or stage_folder(out)
    try:
        origin = {"study_hash": study_hash(st), **provenance(command_line(), started, time.time())}
        sizing = size_motor_run(result.frame, st.motor, ref) if st.links is not None else None
    except BaseException:
        if painter is not None:
            painter.close()  # as above: the figures sent are drawn before the staged folder goes
        raise
    if forward:
        files.write_csv(result.to_frame(), folder / "timeseries.csv")
        files.write_npz(result.history.to_arrays(), folder / "coordinates.npz")  # for `fbl animate`
        written = ["timeseries.csv", "coordinates.npz", "metrics.json"]
        files.write_json({"analysis": "forward dynamics", "initial": {"from": result.start,
                           "adjusted": list(result.adjusted)}, "metrics": result.metrics, "solver": result.stats, **origin},
                          folder / "metrics.json")
        files.save_figure(report.plot_motion(result), folder / "motion", svg)
        publish(folder)
        click.echo(report.forward_summary(result))
        click.echo(f"wrote {out}/" + ", ".join(written + [f"motion.{kinds}"]))
        return

    def tables():  # written while ``painter`` draws the figures ``start_figures`` sent
        files.write_csv(result.to_frame(), folder / "timeseries.csv")
        files.write_npz(result.history.to_arrays(), folder / "coordinates.npz")  # for `fbl animate`
        files.write_json({"pattern": result.pattern, "metrics": result.metrics, "solver": result.stats,
                          **({"motor_sizing": sizing.metrics()} if sizing is not None else {}), **origin},
                         folder / "metrics.json")

    painter.collect(tables)
    written = ["timeseries.csv", "coordinates.npz", "metrics.json"] + figures
    publish(folder)
    click.echo(report.inverse_summary(result))
    if sizing is not None:
        click.echo(report.motor_sizing_summary(sizing))
    click.echo(f"wrote {out}/" + ", ".join(written))


def _series_figures(series, built, st, folder: Path, svg: bool, report: str) -> list:
    """The figures of an inverse-dynamics run, from its time series ``series`` (a result without metrics): the
    driving torque (force) with the motor limit, and for every six-bar run (all-rigid included, so that outputs
    line up) or a mechanism with deflection sensors, the deflections."""
    from fbl_cli.output.figure_process import Figure

    drawings = []
    if built.driver is not None:
        limit = st.motor.output_torque_limit() if st.links is not None else None
        kind = "torque" if "driving_torque [N m]" in series.frame.columns else "force"
        drawings.append(Figure(report, "plot_torque", (series, limit, st.name), folder / kind, svg))
    if st.links is not None or built.deflection_sensors:
        drawings.append(Figure(report, "plot_deflections", (series, built.deflection_sensors, st.name),
                               folder / "deflection", svg))
    return drawings


def _write_statics(st, ref, out: Path, svg: bool, started: float) -> None:
    """A static study: the equilibrium under its loads; writes shape.csv, metrics.json and shape.png."""
    from fbl_cli.dynamics.static_load import run_statics
    from fbl_cli.output import files
    from fbl_cli.output.files import publish, stage_folder
    from fbl_cli.output.provenance import provenance
    from fbl_cli.output.statics_report import plot_static_shape, statics_summary
    from fbl_cli.schema.load import study_hash

    result = run_statics(st, ref)
    if not result.success:
        click.echo(f"error: static equilibrium failed: {result.message}", err=True)
        sys.exit(EXIT_FAILED)
    folder = stage_folder(out)
    files.write_csv(result.to_frame(), folder / "shape.csv")
    files.write_json({"analysis": "statics", "load_steps": st.statics.load_steps, "message": result.message,
                      "sensors": result.values, "study_hash": study_hash(st),
                      **provenance(command_line(), started, time.time())}, folder / "metrics.json")
    files.save_figure(plot_static_shape(result, st.name), folder / "shape", svg)
    publish(folder)
    click.echo(statics_summary(result))
    click.echo(f"wrote {out}/shape.csv, metrics.json, shape.{'png/svg' if svg else 'png'}")
