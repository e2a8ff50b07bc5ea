"""`fbl report`: one HTML (and Markdown) report of run folders."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import click

from fbl_cli.cli.common import EXIT_BAD_INPUT, _closed, _reference, _study


@click.command()
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path(file_okay=False), metavar="RUN_DIR...")
@click.option("--study", "-s", type=click.Path(dir_okay=False), default=None,
              help="The study file the runs were made from: its links, model size and modes at the home and "
                   "target poses go into the report, and its hash is checked against the sweep's.")
@click.option("--out", "-o", type=click.Path(dir_okay=False), default=None,
              help="HTML file. Default: report.html in the RUN_DIRs' common folder; report.md beside it.")
def report(run_dirs, study, out):
    """One self-contained HTML report of run folders (figures embedded, no network) and a Markdown summary.

    Looks inside each RUN_DIR (and its subfolders) for sweep folders (summary.csv + manifest.json),
    simulations (metrics.json), modes (modes.csv) and control runs (control_summary.csv), and
    writes: the study (pattern legend; with --study its links, model size and modes at the home
    and target poses), the sweep (summary table sortable in the page, plots, the recommendation
    beside the thesis's FFR-RR, infeasible configurations and why), a section per simulated
    configuration (torque, deflection, modes, animation if the folder has one), the control
    comparison beside the thesis's targets, and the provenance (hashes, versions, times, failures).
    """
    import shlex

    from fbl_cli.dynamics.study_facts import study_facts
    from fbl_cli.output import html as html_report
    from fbl_cli.output import markdown as markdown_report
    from fbl_cli.output.run_folders import MARKERS, find_runs, hash_mismatches

    for d in run_dirs:
        if not Path(d).is_dir():
            click.echo(f"error: RUN_DIR: not a folder: {d}", err=True)
            sys.exit(EXIT_BAD_INPUT)
    runs = find_runs([Path(d) for d in run_dirs])
    if not runs.folders and runs.problems:  # the files are there: say which cannot be read, and why
        more = f" (and {len(runs.problems) - 1} more)" if len(runs.problems) > 1 else ""
        click.echo(f"error: RUN_DIR: no readable run folder in {', '.join(run_dirs)}: {runs.problems[0]}{more}",
                   err=True)
        sys.exit(EXIT_BAD_INPUT)
    if not runs.folders:
        click.echo(f"error: RUN_DIR: no run folder in {', '.join(run_dirs)} (looked for {MARKERS})", err=True)
        sys.exit(EXIT_BAD_INPUT)
    facts = None
    if study is not None:
        st = _study(study)
        ref = _reference(st, study)
        _closed(st, st.pattern if st.links is not None else None, study, ref)
        facts = study_facts(st, Path(study), ref)
        for line in hash_mismatches(runs, facts.hash):  # also in the report's provenance; said here too
            click.echo(f"warning: {line}", err=True)
    command = shlex.join(["fbl", "report", *run_dirs, *(["--study", study] if study else []),
                          *(["--out", out] if out else [])])
    out = Path(out) if out else Path(os.path.relpath(os.path.commonpath([os.path.abspath(d) for d in run_dirs]))) \
        / "report.html"
    generated = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    page = html_report.html_report(runs, facts, command, generated)
    summary = markdown_report.markdown_report(runs, facts, command, generated, out.parent)
    written = html_report.write_report(out, page, summary)
    for line in runs.problems:
        click.echo(f"warning: {line}", err=True)
    kinds = ", ".join(f"{len(runs.of(k))} {k}" for k in ("sweep", "simulate", "modes", "control") if runs.of(k))
    click.echo(f"report of {kinds} run folder(s); wrote {written[0]} ({len(page) / 1e6:.2f} MB), {written[1]}")
