"""`fbl animate`: an animation of a run folder's motion or mode shapes."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from fbl_cli.cli.common import EXIT_BAD_INPUT


@click.command()
@click.argument("run_dir", type=click.Path(file_okay=False))
@click.option("--pattern", "-p", default=None, metavar="P",
              help="In a sweep folder: the configuration, by pattern or by key (summary.csv's config). "
                   "Default: the recommended one.")
@click.option("--magnify", "-k", type=click.FloatRange(min=0, min_open=True), default=None, metavar="K",
              help="Draw each node's deflection from its link's chord K times. Default: a round K drawing the "
                   "largest deflection at 5 % of the mechanism's size. Stated in the title.")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="Animation file, .gif or .mp4 (needs ffmpeg); an .html of the same name is written beside it. "
                   "Default: animation.gif (mode_shapes.gif) beside the run's data.")
@click.option("--frames", type=click.IntRange(2, 2000), default=60, show_default=True,
              help="Frames: equally spaced over the run (a cycle, for mode shapes), 15 a second.")
def animate(run_dir, pattern, magnify, out, frames):
    """Animate a run folder: the mechanism moving, every LPM node drawn, deflection magnified.

    RUN_DIR is an `fbl simulate` folder (its coordinates.npz), an `fbl modes` folder (its
    mode_shapes.npz: each mode swinging about the held pose) or an `fbl sweep` folder (the
    configuration --pattern names, by default the recommended one). Shows the time and the
    driving torque; writes a GIF (or MP4) and an HTML page with every frame embedded.
    """
    from fbl_cli.output import animation

    try:
        result = animation.animate_run(Path(run_dir), pattern, magnify, Path(out) if out else None, frames)
    except animation.AnimateError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    click.echo(result.message)
    click.echo("wrote " + ", ".join(str(p) for p in result.paths))
