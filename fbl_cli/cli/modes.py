"""`fbl modes`: natural frequencies, damping and stability about a held pose."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from fbl_cli.cli.common import (EXIT_FAILED, _closed, _finite, _lock, _output_folder, _reference, _refuse, _study,
                                command_line, generic_pattern, pattern_option, svg_option)


@click.command()
@click.argument("study", type=click.Path(dir_okay=False))
@pattern_option
@click.option("--angle", "-a", type=float, default=0.0, show_default=True, callback=_finite,
              help="Motor angle q to hold the mechanism at [rad]; for a generic study the driven joint's "
                   "coordinate [rad or m] (0: the build pose).")
@click.option("--pose", type=click.Choice(["home", "target"]), default=None,
              help="Hold at the study's own pose instead of --angle: home (the reference's start) or target "
                   "(the end of its first move).")
@click.option("--count", "-n", type=click.IntRange(1, 50), default=6, show_default=True,
              help="Number of modes.")
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help="Output folder. Default: results/<study name>/<pattern>/modes")
@svg_option
def modes(study, pattern, angle, pose, count, out, svg):
    """Trim at motor angle --angle, linearize, and print and plot the lowest modes and the stability.

    Every mode comes from the eigenvalues: an oscillatory pair (natural and damped frequency,
    damping ratio) or a real pole (its growth rate; positive = unstable). Writes modes.csv
    (kind, natural and damped frequency, damping ratio, growth rate, unstable), mode-shape plots
    (as many as --count) and mode_shapes.npz (for `fbl animate`).
    """
    from fbl_cli.dynamics.modes import run_modes
    from fbl_cli.output import dynamics_report as report
    from fbl_cli.output import files
    from fbl_cli.output.animation import mode_shapes
    from fbl_cli.output.files import publish, stage_folder
    from fbl_cli.output.provenance import provenance
    from fbl_cli.schema.load import study_hash

    st = _study(study, pattern)
    if pose is not None:
        if angle != 0.0:
            _refuse("--pose: give --angle or --pose, not both")
        angle = study_pose(st, _reference(st, study), pose, study)
    if st.links is None:  # generic: -p sets the links' `flexible`; --angle is the driven joint's coordinate
        st, pattern = generic_pattern(st, pattern), None
        if angle != 0.0 and not st.mechanism.drivers:
            _refuse(f"--angle: {study} has no driver to hold at an angle; its modes are about its static "
                    "equilibrium (leave --angle out)")
    folder_name = (pattern or st.pattern) if st.links is not None else (st.mechanism.default_pattern() or "generic")
    out = _output_folder(out, Path("results") / st.name / folder_name / "modes")
    _closed(st, pattern, study)
    _lock(out)
    started = time.time()
    result = run_modes(st, pattern, angle, count)
    if not result.success:
        click.echo(f"error: {report.modes_summary(result)}", err=True)
        sys.exit(EXIT_FAILED)
    click.echo(report.modes_summary(result))
    folder = stage_folder(out)
    files.write_csv(result.to_frame(), folder / "modes.csv")
    files.save_figure(report.plot_modes(result, count), folder / "mode_shapes", svg)
    files.write_npz(mode_shapes(result, count).to_arrays(), folder / "mode_shapes.npz")  # for `fbl animate`
    files.write_json({"pattern": result.pattern, "angle [rad]": result.angle, "holding_torque [N m]":
                      result.holding_torque, "stable": bool(result.modes.stable), "study_hash": study_hash(st),
                      **provenance(command_line(), started, time.time())}, folder / "modes.json")
    publish(folder)
    click.echo(f"wrote {out}/modes.csv, modes.json, mode_shapes.{'png/svg' if svg else 'png'}, mode_shapes.npz")


def study_pose(st, ref, pose: str, path: str) -> float:
    """The held coordinate of --pose: the reference's start (home) or the end of its first move (target)."""
    from fbl_cli.dynamics.study_facts import target_angle

    if st.links is None and not st.mechanism.drivers:
        if pose == "target":
            _refuse(f"--pose target: {path} has no driver, so no target pose; its modes are about its static "
                    "equilibrium (--pose home or nothing)")
        return 0.0
    return ref.start if pose == "home" else target_angle(ref)
