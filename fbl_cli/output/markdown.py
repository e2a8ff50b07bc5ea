"""The Markdown summary of `fbl report` (report.md): the HTML report's tables and verdicts as text,
for terminals and repositories; figures are linked (relative paths), not embedded.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import pandas as pd

from fbl_cli.output import sweep_text
from fbl_cli.output.html import (CONTROL_KEYS, SIMULATE_KEYS, legend_text, _weights, failures, fmt, pattern_legend,
                                 provenance_rows, side_by_side, thesis_row)
from fbl_cli.dynamics.study_facts import StudyFacts
from fbl_cli.output.run_folders import FoundRun, RunSet, infeasible, mass_note, sweep_ranking

SWEEP_MD = ("rank [-]", "config", "pattern", "status", "rigid_mass [kg]", "peak_torque [N m]",
            "residual_vibration [m]", "peak_deflection [m]", "feasible [-]", "score [-]")


def md_table(frame: pd.DataFrame) -> list[str]:
    def cell(v) -> str:
        return fmt(v).replace("|", "\\|").replace("\n", " ")
    lines = ["| " + " | ".join(cell(c) for c in frame.columns) + " |", "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return lines + [""]


def _images(paths: Sequence[Path], base: Path) -> list[str]:
    return [f"![{p.stem}]({Path(os.path.relpath(p.resolve(), base.resolve())).as_posix()})" for p in paths] + [""]


def study_md(facts: StudyFacts | None) -> list[str]:
    st = facts.study if facts is not None else None
    lines = ["## Study", "", legend_text(st), ""] + md_table(pattern_legend(st))
    if facts is None:
        return lines + ["No study file given (`fbl report --study FILE`): links, model size and modes not shown.", ""]
    st = facts.study
    lines[2:2] = [f"**{st.name}** (`{facts.path}`), pattern **{facts.pattern}**. {st.description}", ""]
    lines += md_table(facts.links[["link", "in the pattern", "length [m]", "mass [kg]", "EI [N m^2]", "LPM units [-]"]])
    lines += ["Model size: " + ", ".join(f"{k} {fmt(v)}" for k, v in facts.size.items()), ""]
    rows = [{"pose": p.name, "q [rad]": p.angle, "f1..f3 [Hz]": ", ".join(f"{f:.4g}" for f in p.frequencies) or "none",
             "stability (motor held)": p.stability if p.success else p.message} for p in facts.poses]
    return lines + md_table(pd.DataFrame(rows))


def sweep_md(run: FoundRun, facts: StudyFacts | None, base: Path) -> list[str]:
    t = run.table
    lines = [f"### Sweep `{run.path}`", "", f"{len(t)} configurations, {int((t['status'] == 'ok').sum())} ok.", ""]
    cols = [c for c in SWEEP_MD if c in t.columns]
    ordered = t.assign(_r=t["rank [-]"].astype("float")).sort_values("_r", na_position="last")[cols]
    lines += md_table(ordered)
    weights = _weights(facts)
    ranking, same = sweep_ranking(t, weights)
    if same:
        lines += ["```", sweep_text.recommendation(t, ranking, weights, mass_note(facts.study if facts else None),
                                         thesis_study=run.doc.get("study") == "thesis"), "```", ""]
    else:
        lines += ["The ranks in summary.csv come from other weights; the file's recommendation:", ""]
        lines += md_table(side_by_side(t, run.doc.get("recommended")))
    bad = infeasible(t)
    lines += (["Infeasible (not ranked):", ""] + md_table(bad)) if len(bad) else [
        "Infeasible: none (every configuration within the motor's hard limits).", ""]
    return lines + _images(run.figures, base)


def configuration_md(group: list[FoundRun], base: Path) -> list[str]:
    lines = [f"### `{group[0].path.parent}`", ""]
    for run in group:
        if run.kind == "simulate":
            m = {**run.doc.get("metrics", {}), **run.doc.get("motor_sizing", {})}
            lines += [f"{run.doc.get('pattern', '')} simulate: " + ", ".join(
                f"{k} {fmt(m[k])}" for k in SIMULATE_KEYS if m.get(k, "") != ""), ""]
            lines += [f"animation: `{p}`" for p in run.animations] + ([""] if run.animations else [])
        else:
            lines += [f"modes `{run.path}`:", ""] + md_table(run.table.head(6))
        lines += _images(run.figures, base)
    return lines


def control_md(run: FoundRun, base: Path) -> list[str]:
    t = run.table
    keys = [c for c in CONTROL_KEYS if c in t.columns]
    shown = pd.concat([t[keys], pd.DataFrame([thesis_row(keys)])], ignore_index=True)
    lines = [f"### Control `{run.path}`", "", f"pattern {run.doc.get('pattern', 'n/a')}, torque limit "
             f"{fmt(run.doc.get('torque_limit [N m]'))} N m at the output; n/a: not reached or not computed.", ""]
    return lines + md_table(shown) + _images(run.figures, base)


def markdown_report(runs: RunSet, facts: StudyFacts | None, command: str, generated: str, base: Path) -> str:
    """The summary as Markdown; image links relative to ``base`` (the folder report.md is written to)."""
    name = facts.study.name if facts else ""
    lines = [f"# fbl report{': ' + name if name else ''}", "", f"Generated {generated} by `{command}`.", ""]
    lines += study_md(facts)
    lines += ["## Sweep", ""] + [x for r in runs.of("sweep") for x in sweep_md(r, facts, base)]
    lines += ["## Simulated configurations", ""] + [x for g in runs.groups() for x in configuration_md(g, base)]
    lines += ["## Closed-loop control", ""] + [x for r in runs.of("control") for x in control_md(r, base)]
    prov = provenance_rows(runs, facts)
    lines += ["## Provenance", ""]
    if facts is not None:
        lines += [f"Study `{facts.path}`, sha256 {facts.hash}.", ""]
    if len(prov):
        lines += md_table(prov[["kind", "folder", "written", "command", "study hash", "hash check"]])
    fails = failures(runs)
    lines += ["Failures:", ""] + ([f"- {f}" for f in fails] if fails else ["- none"])
    return "\n".join(lines).rstrip() + "\n"
