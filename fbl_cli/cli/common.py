"""Shared pieces of the ``fbl`` commands: exit codes, one-line refusals, the guarded group, common options."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import click

# Only click at import: `fbl --version` and `fbl CMD --help` load nothing else. What a helper needs
# (pydantic, numpy, the model) it imports when it runs.

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports Ctrl-C
MAX_SHOWN = "10,000"  # fbl_cli.sweep.size.MAX_CONFIGURATIONS as --help shows it (not imported: start-up; tested)


def _refuse(line: str):
    """Print one error line and exit 2 (bad input): nothing computed, nothing written."""
    click.echo(f"error: {line}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def _study(path: str, pattern: str | None = None):
    """Load the study (exit 2 with one line if it is bad); refuse --pattern on a generic study, which has none."""
    from fbl_cli.schema.load import StudyError, load_study

    try:
        st = load_study(path)
    except StudyError as exc:
        _refuse(str(exc))
    if pattern is not None and st.links is None and not st.mechanism.links:
        _refuse(f"{path}: --pattern is for a six-bar study (`links:`) or a generic `mechanism:` with `links:`; "
                "this study's mechanism has none")
    if pattern is not None:  # the callback let through what may be a generic study's pattern
        from fbl_cli.schema import parse_generic_pattern, parse_pattern

        try:
            parse_pattern(pattern) if st.links is not None else parse_generic_pattern(pattern, st.mechanism)
        except ValueError as exc:
            _refuse(f"--pattern: {str(exc).removeprefix('pattern: ')}")
    from fbl_cli.output.study_text import angle_hints

    for hint in angle_hints(st):
        click.echo(f"warning: {path}: {hint}", err=True)
    return st


def generic_pattern(study, pattern: str | None):
    """A generic study with its links' ``flexible`` set by ``pattern`` (checked by ``_study``); itself if None."""
    if not pattern:
        return study
    from fbl_cli.schema import parse_generic_pattern

    letters = parse_generic_pattern(pattern, study.mechanism)
    return study.model_copy(update={"mechanism": study.mechanism.with_pattern(letters)})


def _finite(ctx, param, value):
    """A float option must be a finite number (click's float accepts 'inf' and 'nan')."""
    if value is not None and not (abs(value) < float("inf")):
        _refuse(f"--{param.name}: must be a finite number; got {value}")
    return value


def _output_folder(option: str | None, default: Path) -> Path:
    """The output folder, refused before any computing if it cannot take the results (exit 2, naming it)."""
    from fbl_cli.output.files import output_folder_problem

    out = Path(option) if option else default
    problem = output_folder_problem(out)
    if problem:
        _refuse(f"{'-o ' if option else 'output folder '}{out}: {problem}")
    return out


def _lock(out: Path) -> Path:
    """Hold the output folder's lock until the command ends; refused (exit 2, naming the holder) if another run has it."""
    from fbl_cli.output.files import run_lock

    ctx = click.get_current_context()
    ctx.with_resource(run_lock(out, ctx.command_path))
    return out


def command_line() -> str:
    """The fbl command line being run ('fbl sweep studies/thesis.yaml -j 2'), as the group's ``main`` saw it."""
    root = click.get_current_context().find_root().command
    return getattr(root, "command_line", "fbl " + click.get_current_context().command_path.split(" ", 1)[-1])


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class _Guarded(click.Group):
    """The fbl group: an exception no command handled becomes one error line and an exit code, not a traceback.

    Input errors (a study, a file or folder that cannot be used) exit 2; anything else is a failure
    of the computation or a bug, exit 1, with the exception's type and message. ``fbl --debug``
    shows the traceback instead. Results half-written when it happened are removed.
    """

    def main(self, args=None, **kwargs):
        # the command line as given, for the run folders' provenance (``command_line``)
        self.command_line = shlex.join(["fbl", *(sys.argv[1:] if args is None else args)])
        return super().main(args, **kwargs)

    def invoke(self, ctx):
        from fbl_cli.output.files import discard_staged  # the staged folders: standard library only

        try:
            return super().invoke(ctx)
        except click.exceptions.UsageError as exc:  # a bad option or argument: one line, as every error
            discard_staged()
            click.echo(f"error: {usage_line(exc)}", err=True)
            ctx.exit(exc.exit_code)
        except KeyboardInterrupt:  # Ctrl-C outside a sweep (which says what it kept): nothing is published
            out = discard_staged()
            click.echo(f"\ninterrupted{f'; nothing was written into {out}' if out is not None else ''}", err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort, SystemExit):
            discard_staged()
            raise
        except Exception as exc:
            out = discard_staged()
            if ctx.params.get("debug"):
                raise
            name = ctx.invoked_subcommand or "fbl"
            if isinstance(exc, OSError) and out is not None:
                line = (f"{out}: cannot write the results: {exc.strerror or _one_line(exc)}"
                        f"{f' ({exc.filename})' if exc.filename else ''}; nothing was written")
                code = EXIT_BAD_INPUT
            elif isinstance(exc, OSError) and exc.filename:
                line, code = f"{exc.filename}: {exc.strerror or _one_line(exc)}", EXIT_BAD_INPUT
            elif _is_one_of(exc, INPUT_ERRORS):
                line, code = _one_line(exc), EXIT_BAD_INPUT
            elif _is_one_of(exc, FAILURES):
                line, code = f"fbl {name} failed: {_one_line(exc)}", EXIT_FAILED
            elif isinstance(exc, MemoryError):
                line, code = f"fbl {name}: out of memory", EXIT_FAILED
            else:
                line = (f"fbl {name} failed: {type(exc).__name__}: {_one_line(exc)} "
                        f"(unexpected: `fbl --debug {name} ...` shows where)")
                code = EXIT_FAILED
            click.echo(f"error: {line}", err=True)
            ctx.exit(code)


# "module:class" of the exceptions that mean bad input (exit 2) or a failed computation (exit 1). An
# exception's class is loaded once it is raised, so looking it up in sys.modules imports nothing.
INPUT_ERRORS = ("fbl_cli.schema.load:StudyError", "fbl_cli.sweep.grid:SweepError", "pydantic:ValidationError",
                "fbl_cli.multibody.statics:AssemblyError", "fbl_cli.output.files:OutputError",
                "fbl_cli.multibody.sensors:UnknownSensorError")
FAILURES = ("fbl_cli.multibody.integrator:SimulationError",)


def _is_one_of(exc: BaseException, names: tuple[str, ...]) -> bool:
    for name in names:
        module, cls = name.split(":")
        loaded = sys.modules.get(module)
        if loaded is not None and isinstance(exc, getattr(loaded, cls)):
            return True
    return False


_PATH_TYPE = re.compile(r"^(?:File|Directory|Path) '(.*)' is a (directory|file)$")


def usage_line(exc: click.exceptions.UsageError) -> str:
    """click's usage error as one line: the option or argument, what is wrong, where the usage is shown."""
    command = exc.ctx.command_path if exc.ctx is not None else "fbl"
    if (isinstance(exc, click.exceptions.BadParameter) and not isinstance(exc, click.exceptions.MissingParameter)
            and exc.param is not None):
        param = exc.param
        name = "/".join(param.opts) if isinstance(param, click.Option) else param.human_readable_name
        message = exc.message.rstrip(".")
        path = _PATH_TYPE.match(message)
        if path:  # click.Path: "File 'x' is a directory."
            wrong = "folder" if path.group(2) == "directory" else "file"
            message = f"{path.group(1)} is a {wrong}, not a {'file' if wrong == 'folder' else 'folder'}"
        return f"{name}: {message}"
    return f"{exc.format_message().rstrip('.')} (`{command} -h` shows the usage)"


def _pattern(ctx, param, value):
    from fbl_cli.schema import parse_pattern

    if value is None:
        return None
    try:
        return parse_pattern(value)
    except ValueError:
        return value.strip()  # a generic study's pattern (letters per link, or link names): `_study` checks it


def _reference(study, path: str):
    from fbl_cli.mechanism.motion import Reference
    from fbl_cli.schema.load import StudyError, load_motion_table
    from fbl_cli.schema.size import run_problem

    table = None
    if study.reference.table is not None:
        try:
            table = load_motion_table(study.reference.table)
        except StudyError as exc:
            _refuse(str(exc))
    ref = Reference.from_schema(study.reference, table)
    if table is not None:  # a segment reference is bounded when the study loads; a table's length is known now
        problem = run_problem(study.model_bodies(), ref.end_time, study.integrator.step,
                              study.integrator.output_step, "reference.table")
        if problem:
            _refuse(f"{path}: {problem}")
    return ref


def _closed(study, pattern, path, reference=None):
    """Refuse a geometry whose loops cannot close (bad input, exit 2), naming the joint or lengths."""
    from fbl_cli.dynamics.trim import geometry_problem

    problem = geometry_problem(study, pattern, reference)
    if problem:
        click.echo(f"error: {path}: geometry: {problem}", err=True)
        sys.exit(EXIT_BAD_INPUT)


def _sweep_options(executor: str, scheduler: str | None, jobs: int | None) -> None:
    """Refuse sweep options that would be ignored: --scheduler without dask, --jobs with a remote scheduler."""
    if scheduler is not None and executor != "dask":
        _refuse("--scheduler: applies only with --executor dask (the local executor runs a process pool here)")
    if scheduler is not None and jobs is not None:
        _refuse("--jobs: sets the workers of a local pool or LocalCluster; a cluster at --scheduler has its own")


def worker_count(jobs: int | None, scheduler: str | None) -> int:
    """``--jobs`` as run: all cores by default, capped at the machine's cores (with a note) on a local pool."""
    import os

    cores = os.cpu_count() or 1
    if jobs is not None and jobs > cores and scheduler is None:
        click.echo(f"note: --jobs {jobs} is more than this machine's {cores} cores; running {cores}", err=True)
        jobs = cores
    return jobs or cores


svg_option = click.option("--svg", is_flag=True,
                          help="Also write every figure as SVG (vector, for papers; as long again to write). "
                               "Default: PNG only.")

pattern_option = click.option("--pattern", "-p", callback=_pattern, default=None,
                              help="Rigid/flexible pattern: links a, b, c, then r, r1, e.g. FFR-RR "
                                   "(F = flexible); for a generic study one R/F letter per link in the order "
                                   "given, or the flexible links' names, e.g. rod,arm. Default: the study's.")
