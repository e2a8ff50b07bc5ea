"""The sweep's words: the recommendation `fbl sweep` prints (and `fbl report` repeats), beside the thesis's choice."""

from __future__ import annotations

import math
from typing import Sequence

import pandas as pd

from fbl_cli.output.sweep_labels import axis_columns
from fbl_cli.output.sweep_store import _fmt, phase_totals
from fbl_cli.schema import RankingWeights
from fbl_cli.sweep.ranking import OBJECTIVES, THESIS_CHOICE, Ranking, resolution


def _label(row: pd.Series, axes: Sequence[str]) -> str:
    extra = ", ".join(f"{a.split(' [')[0]}={_fmt(row[a])}" for a in axes)
    return f"{row['pattern']}" + (f" ({extra})" if extra else "")


def _runner_up(table: pd.DataFrame, ranking: Ranking) -> pd.Series | None:
    second = [i for i, r in zip(ranking.index, ranking.rank) if r == 2]
    return table.loc[second[0]] if second else None


SIZING_ROWS = ("peak_torque_with_rotor [N m]", "peak_motor_speed [rad/s]", "peak_voltage [V]",
               "continuous_torque_ratio [-]")
MAX_LISTED = 10  # infeasible configurations named one by one in the recommendation


def _infeasible_lines(table: pd.DataFrame, ranking: Ranking, axes: Sequence[str]) -> list[str]:
    """The configurations left out of the ranking for breaking a hard motor limit, with the reasons."""
    reasons = ranking.infeasible
    if not len(reasons):
        return []
    lines = [f"not ranked, infeasible ({len(reasons)}): they break a hard motor limit"]
    for label, why in list(reasons.items())[:MAX_LISTED]:
        row = table.loc[label]
        lines.append(f"  {_label(row, axes)}  [{row['config']}]: {why}")
    if len(reasons) > MAX_LISTED:
        lines.append(f"  ... and {len(reasons) - MAX_LISTED} more (summary.csv, column infeasible_reason)")
    return lines


def _sizing_warning(row: pd.Series, axes: Sequence[str]) -> list[str]:
    """A line when the configuration's RMS motor torque is above the continuous rating (a warning, not a limit)."""
    ratio = float(row.get("continuous_torque_ratio [-]", math.nan))
    if not ratio > 1.0:
        return []
    return [f"  warning: {_label(row, axes)} needs an RMS motor torque {ratio:.3g} x the continuous rating "
            f"({_fmt(row['rms_motor_torque [N m]'])} N m at the shaft) if the motion repeats back to back"]


def recommendation(table: pd.DataFrame, ranking: Ranking, weights: RankingWeights, mass_note: str = "",
                   thesis_study: bool = True, six_bar: bool | None = None) -> str:
    """The recommended configuration, the metrics that decided it, and the thesis's FFR-RR beside it.

    Infeasible configurations (a hard motor limit broken) are never recommended: they are
    listed with their reasons. ``mass_note`` says what the rigid_mass column measures. Only the
    thesis's own study (``thesis_study``: named ``thesis``) is said to agree or disagree with the
    thesis; beside any other the thesis's FFR-RR is a reference. A generic study (not ``six_bar``; None: read
    from the table, whose ``motor_sizing [-]`` column only a generic study's summary has) has no FFR-RR
    pattern: nothing is said of the thesis's choice. Objectives without a column in ``table`` (a
    generic study's motor limit) are left out.
    """
    axes = axis_columns(table) if len(table) else []
    if not ranking.success:
        return "\n".join([f"no recommendation: {ranking.message}"] + _infeasible_lines(table, ranking, axes))
    best = table.loc[ranking.best]
    lines = [f"recommended: {_label(best, axes)}  [{best['config']}], rank 1 of {len(ranking.score)}, "
             f"score {best['score [-]']:.3f} (0 best, 1 worst; {ranking.message})"]
    thesis = table[(table["pattern"] == THESIS_CHOICE) & (table["status"] == "ok")]
    ranked = thesis[thesis["rank [-]"].notna()]
    tb = ranked.loc[ranked["rank [-]"].astype(float).idxmin()] if len(ranked) else None
    head = f"  {'metric':<30}{'weight':>7}{'recommended':>14}"
    lines.append(head + (f"{'thesis ' + THESIS_CHOICE:>16}" if tb is not None else ""))
    w = weights.model_dump()
    for name, col in OBJECTIVES.items():
        if col not in table.columns or w[name] <= 0 and name not in (
                "rigid_mass", "peak_torque", "residual_vibration", "quasi_static_drift", "peak_deflection"):
            continue
        line = f"  {col:<30}{w[name]:>7.3g}{_fmt(best[col]):>14}"
        lines.append(line + (f"{_fmt(tb[col]):>16}" if tb is not None else ""))
    for col in (c for c in SIZING_ROWS if c in table.columns):
        line = f"  {col:<30}{'-':>7}{_fmt(best[col]):>14}"
        lines.append(line + (f"{_fmt(tb[col]):>16}" if tb is not None else ""))
    lines += _sizing_warning(best, axes)
    other = tb if tb is not None and tb["pattern"] != best["pattern"] else _runner_up(table, ranking)
    if other is not None:
        lines.append(f"  decided by ({_label(other, axes)} minus the recommended, and the score it costs): "
                     + decided_by(table, ranking, other.name))
    if mass_note:
        lines.append(f"  ({mass_note})")
    lines += _infeasible_lines(table, ranking, axes)
    if not (six_bar if six_bar is not None else "motor_sizing [-]" not in table.columns):
        return "\n".join(lines)
    verdict = _thesis_verdict(table, ranking, weights, best, tb, thesis, axes)
    if not thesis_study:  # the thesis chose FFR-RR for its own mechanism: beside another, a reference only
        verdict = [line.replace("the simulation disagrees with the thesis: ",
                                f"for comparison (the thesis chose {THESIS_CHOICE} for its own mechanism): ")
                       .replace("the simulation agrees with the thesis: ",
                                f"for comparison (the thesis chose {THESIS_CHOICE} for its own mechanism): ")
                   for line in verdict]
    lines += verdict
    return "\n".join(lines)


def phase_line(results: Sequence) -> str:
    """Where a configuration's time goes, one line: each phase's mean over the configurations that recorded
    it ('time per configuration, mean of 32: build 0.026 s, trim 0.021 s, integration 0.66 s, ...'), or a
    line saying none did (a folder stored before phases were recorded)."""
    timed = [r for r in results if r.phases]
    if not timed:
        return "time per configuration: no phase times recorded"
    parts = [f"{name} {total / len(timed):.2g} s" for name, total in phase_totals(timed).items()]
    total = sum(phase_totals(timed).values()) / len(timed)
    return (f"time per configuration, mean of {len(timed)}: " + ", ".join(parts)
            + f" (sum {total:.2g} s; each in result.json, summed in manifest.json)")


def decided_by(table: pd.DataFrame, ranking: Ranking, other) -> str:
    """The physical difference of each weighted objective between row ``other`` and the best, largest score first.

    E.g. 'peak_torque +0.633 N m (+0.237), rigid_mass +0.037 kg (+0.160), residual_vibration tie (< 1e-09 m)'.
    """
    gap = (ranking.contributions.loc[other] - ranking.contributions.loc[ranking.best]).sort_values(ascending=False)
    parts = []
    for name, score in gap.items():
        col = OBJECTIVES[name]
        unit = col.split(" [")[1].rstrip("]") if " [" in col else ""
        diff = float(table.loc[other, col]) - float(table.loc[ranking.best, col])
        if score == 0.0 and not math.isnan(diff):
            tie = resolution(name, table.loc[ranking.index, col].to_numpy(float))
            parts.append(f"{name} tie (< {tie:.3g} {unit})")
        else:
            parts.append(f"{name} {diff:+.3g} {unit} ({score:+.3g})")
    return ", ".join(parts)


def _thesis_verdict(table: pd.DataFrame, ranking: Ranking, weights: RankingWeights, best: pd.Series,
                    tb: pd.Series | None, thesis: pd.DataFrame, axes: Sequence[str]) -> list[str]:
    """Whether the sweep agrees with the thesis's FFR-RR, and why not."""
    if tb is None:
        if len(thesis):
            return [f"the simulation disagrees with the thesis: {THESIS_CHOICE} is infeasible (see above)"]
        return [f"the thesis's choice {THESIS_CHOICE} was not in this sweep (or failed)"]
    if tb["pattern"] == best["pattern"]:
        return [f"the simulation agrees with the thesis: {THESIS_CHOICE} ranks first"]
    w = weights.model_dump()
    worse = [f"{col.split(' [')[0]} {_fmt(tb[col])} vs {_fmt(best[col])}"
             for name, col in OBJECTIVES.items() if w[name] > 0 and float(tb[col]) > float(best[col])]
    pareto = "on" if bool(tb["pareto [-]"]) else "not on"
    return [f"the simulation disagrees with the thesis: {THESIS_CHOICE} ranks {int(tb['rank [-]'])} of "
            f"{len(ranking.score)} (score {tb['score [-]']:.3f}) and is {pareto} the Pareto set; "
            f"it is worse on " + ("; ".join(worse) if worse else "no weighted metric")] + _sizing_warning(tb, axes)
