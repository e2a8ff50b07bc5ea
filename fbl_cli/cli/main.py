"""The ``fbl`` group: version, --debug, the guarded error handling, and its commands (a module each)."""

from __future__ import annotations

import click

from fbl_cli import __version__
from fbl_cli.cli.animate import animate
from fbl_cli.cli.common import _Guarded
from fbl_cli.cli.control import control
from fbl_cli.cli.modes import modes
from fbl_cli.cli.report import report
from fbl_cli.cli.simulate import simulate
from fbl_cli.cli.sweep import sweep
from fbl_cli.cli.validate import validate


@click.group(cls=_Guarded, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fbl")
@click.option("--debug", is_flag=True, help="Show the Python traceback of an unexpected failure (for a bug report).")
def main(debug):
    """fbl: dynamics and control studies of flexible-link planar mechanisms.

    A study file (YAML) describes the mechanism, which links are flexible, the motor,
    the reference motion and the solver. Start with `fbl validate studies/thesis.yaml`,
    then `fbl simulate studies/thesis.yaml`. Units are SI throughout.

    Bad input (a study field, a file, an option, an output folder) is refused with one line
    naming it, exit code 2, nothing written; a computation that fails (divergence, no
    equilibrium) says when and why in one line, exit code 1.
    """


for _command in (validate, simulate, modes, sweep, control, report, animate):
    main.add_command(_command)
