"""Sweep figures that answer at a glance: torque overlay, deflection heatmaps, Pareto fronts, ranking.

Each marks the recommended configuration and the thesis's FFR-RR wherever they appear, reads
at one configuration and at hundreds (a band for the many, labels that never overlap: one
that would is left out and counted), and gives every axis its unit, the SI prefix chosen
from the data (nm for the oscillatory residual vibration, um for the quasi-static drift).
The torque overlay and the ranking are drawn here, the heatmaps in ``sweep_heatmap``, the Pareto
fronts in ``sweep_pareto``, the labels and roles they share in ``sweep_labels``; ``write_plots``
draws and writes them all.
"""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.ticker import MaxNLocator

from fbl_cli.output.decimate import decimate_minmax, minmax_indices, pixel_columns
from fbl_cli.output.figure_pool import draw_in_processes
from fbl_cli.output.files import save_figure
from fbl_cli.output.sweep_heatmap import (ANNOTATED_ROWS, HEATMAP_METRICS, cell_text, common_unit,  # noqa: F401
                                          plot_deflection_heatmap, table_links)
from fbl_cli.output.sweep_labels import (COLOURS, FIGURES, LOG_SPAN, _axis_name, _number, _role_text,  # noqa: F401
                                         _scale, _thesis_rows, axis_columns, group_label, roles, short_label)
from fbl_cli.output.sweep_pareto import LABEL_GAP, PARETO_PANELS, merge_points, place_labels, plot_pareto  # noqa: F401
from fbl_cli.schema import Motor
from fbl_cli.sweep.ranking import THESIS_CHOICE, Ranking

FAINT_LINES = 60  # above this many other configurations the overlay shows their band only
LISTED_BARS = 40  # ranking: every bar up to this many, else the best, the thesis's and the worst


# ---------------------------------------------------------------- torque overlay


def torque_limit_lines(motor: Motor) -> dict[str, float]:
    """Output torque limit [N m] under each reading of ``torque_limit``, labelled, the study's first.

    The study's: 'motor limit, the study's (0.45 N m at the motor shaft)'; the other reading is named
    as what it is, an if: 'if 0.45 N m were read at the output (not the study's)'.
    """
    readings = sorted(("motor_shaft", "output"), key=lambda r: r != motor.torque_limit_at)
    out = {}
    for reading in readings:
        value = motor.output_torque_limit(reading)
        where = "at the motor shaft" if reading == "motor_shaft" else "at the output"
        if reading == motor.torque_limit_at:
            out[f"motor limit, the study's ({motor.torque_limit:.3g} N m {where})"] = value
        else:
            out[f"if {motor.torque_limit:.3g} N m were read {where} (not the study's reading)"] = value
    return out


def _band(series: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, min, max) over the series: on their shared time base, else interpolated at the finest step."""
    first = series[0][0]
    if all(len(t) == len(first) and np.array_equal(t, first) for t, _ in series):
        stack = np.vstack([y for _, y in series])
        return first, stack.min(0), stack.max(0)
    lo, hi = min(t[0] for t, _ in series), max(t[-1] for t, _ in series)
    step = min(float(np.median(np.diff(t))) for t, _ in series if len(t) > 1)
    grid = np.linspace(lo, hi, int(min(20000, max(2, (hi - lo) / step + 1))))
    stack = np.vstack([np.interp(grid, t, y, left=np.nan, right=np.nan) for t, y in series])
    return grid, np.nanmin(stack, 0), np.nanmax(stack, 0)


# role -> (line width, style, zorder): the thesis's and the recommended wide underneath, the extremes thin
# and dashed on top, so a line that coincides with another (the lowest torque with the recommended's) shows
MARKED_STYLE = {"thesis": (3.0, "-", 3), "recommended": (1.9, "-", 4), "highest peak torque": (1.1, (0, (5, 2)), 5),
                "lowest peak torque": (1.1, (0, (5, 2)), 6)}
ROLE_PRIORITY = ("recommended", "thesis", "highest peak torque", "lowest peak torque")  # a line's colour: its first


def _top_role(names: Sequence[str]) -> str:
    return min(names, key=ROLE_PRIORITY.index)


def broken_axis(ax, linear: float, far: Sequence[float]) -> dict[float, float]:
    """A y axis to scale within +-``linear`` and, past a break (marked on both spines, the rest shaded), a band
    per value of ``far`` (ascending), each at a drawn height labelled with its value; returns value -> height.

    Every curve stays on the affine linear part: nothing drawn slower than on a plain axis.
    """
    step = 0.3 * linear
    heights = {v: linear + step * (k + 1) for k, v in enumerate(sorted(far))}
    edge = linear + step * (len(heights) + 0.5)
    ax.set_ylim(-edge, edge)
    ticks = [v for v in MaxNLocator(7, symmetric=True).tick_values(-linear, linear) if abs(v) <= linear]
    positions = ticks + [sign * h for h in heights.values() for sign in (1, -1)]
    labels = [f"{v:.3g}" for v in ticks] + [f"{sign * v:.3g}" for v in heights for sign in (1, -1)]
    ax.set_yticks(positions, labels)
    cut = linear + 0.5 * step
    spine = ax.get_yaxis_transform()  # x in axes fraction, y in data
    for sign in (1, -1):
        lo, hi = sorted((sign * cut, sign * edge))
        ax.axhspan(lo, hi, color="0.92", lw=0, zorder=0)
        ax.plot([0, 1], [sign * cut] * 2, transform=spine, ls="none", marker=[(-1, -0.6), (1, 0.6)], ms=9, mew=1.0,
                color="k", clip_on=False, zorder=5)
    return heights


def plot_torque_overlay(table: pd.DataFrame, series: dict[str, tuple[np.ndarray, np.ndarray]],
                        limits: dict[str, float], marked: dict[str, list[str]]):
    """Driving torque: the ``marked`` configurations (config -> roles) strong, the rest as a faint band.

    ``limits``: label -> output torque limit [N m], each drawn as a line; one far above every curve (more than
    twice the highest peak) past a break of the y axis (``broken_axis``), labelled with its value.
    """
    fig, ax = plt.subplots(figsize=(10, 5.6), layout="constrained")
    columns = pixel_columns(fig)
    drawn = {c: decimate_minmax(*series[c], columns) for c in series}  # what the pixels show, peaks kept
    axes = axis_columns(table)
    rows = {row["config"]: row for _, row in table.iterrows()}
    others = [c for c in series if c not in marked]
    thesis_others = [c for c in others if rows[c]["pattern"] == THESIS_CHOICE]
    if len(others) > 1:
        t, lo, hi = _band([series[c] for c in others])
        keep = np.union1d(minmax_indices(t, lo, columns), minmax_indices(t, hi, columns))
        ax.fill_between(t[keep], lo[keep], hi[keep], color="0.6", alpha=0.3, lw=0,
                        label=f"range of the other {len(others)}")
    if len(others) <= FAINT_LINES:
        for k, c in enumerate(others):
            ax.plot(*drawn[c], color="0.45", lw=0.5, alpha=0.35, label="each of the others" if k == 0 else None)
    for k, c in enumerate(thesis_others[:FAINT_LINES]):
        ax.plot(*drawn[c], color=COLOURS["thesis"], lw=0.7, ls="--", alpha=0.6,
                label=f"thesis {THESIS_CHOICE}, its other grid points" if k == 0 else None)
    for c in sorted((c for c in marked if c in series), key=lambda c: MARKED_STYLE[_top_role(marked[c])][2]):
        role = _top_role(marked[c])
        lw, ls, z = MARKED_STYLE[role]
        peak = float(np.max(np.abs(series[c][1]))) if len(series[c][1]) else math.nan
        ax.plot(*drawn[c], color=COLOURS[role], lw=lw, ls=ls, zorder=z,
                label=f"{_role_text(marked[c])}: {short_label(rows[c], axes)} (peak {peak:.3g} N m)")
    top = max((float(np.max(np.abs(y))) for _, y in series.values() if len(y)), default=0.0)
    linear = 1.15 * top
    far = [value for value in limits.values() if top and value > 2.0 * top]
    heights = broken_axis(ax, linear, far) if far else {}  # a limit far above the curves: past a break
    for j, (label, value) in enumerate(limits.items()):
        at = heights.get(value, value)
        for sign in (1, -1):
            ax.axhline(sign * at, color="k" if j == 0 else "0.35", ls="-" if j == 0 else ":",
                       lw=1.1 if j == 0 else 0.9, zorder=2,
                       label=f"{label}: \u00b1{value:.3g} N m at the output" if sign > 0 else None)
        if value in heights:  # on the shaded band, clear of every curve: named where it is drawn
            ax.annotate(f"{label.split(' (')[0]}: \u00b1{value:.3g} N m (past the axis break)", (0.005, at),
                        xycoords=("axes fraction", "data"), xytext=(0, 2), textcoords="offset points", va="bottom",
                        fontsize=7.5)
    if not series:
        ax.text(0.5, 0.5, "no successful configuration", ha="center", transform=ax.transAxes)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("driving torque [N m]" + (f"\n(to scale within \u00b1{linear:.3g}; the axis broken beyond)"
                                             if far else ""))
    ax.grid(alpha=0.3)
    note = "; the limits apply to the torque with the rotor's J N\u00b2 q\u0308 added" if limits else ""  # no motor: none
    ax.set_title(f"Driving torque of {len(series)} configuration{'s' if len(series) != 1 else ''} (inverse dynamics"
                 f"{note})", fontsize=9)
    fig.legend(loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    return fig


# ---------------------------------------------------------------- ranking


def _listed(order: np.ndarray, keep: set[int]) -> list[int | None]:
    """Bar positions to show: all, or the best, the ``keep`` ones and the worst with a gap (None) between."""
    if len(order) <= LISTED_BARS:
        return list(order)
    head, tail = list(order[:LISTED_BARS - 10]), list(order[-5:])
    middle = [i for i in order[LISTED_BARS - 10:-5] if i in keep]
    out: list[int | None] = head
    for i in middle:
        if out[-1] is not None:
            out.append(None)
        out.append(i)
    return out + [None] + tail


def plot_ranking(table: pd.DataFrame, ranking: Ranking, marked: dict[str, list[str]] | None = None):
    """Scores, best at the top, as stacked contributions of each weighted objective; the thesis's bars marked,
    and below them the configurations left out as infeasible (the thesis's always, others up to ten)."""
    marked = marked or {}
    ok = table.loc[ranking.index] if ranking.success else table.iloc[:0]
    axes = axis_columns(table)
    order = np.argsort(ranking.rank) if ranking.success else np.array([], int)
    thesis = {i for i in range(len(ok)) if ok.iloc[i]["pattern"] == THESIS_CHOICE}
    shown = _listed(order, thesis)
    reasons = ranking.infeasible
    left_out = sorted(reasons.index, key=lambda lab: table.loc[lab, "pattern"] != THESIS_CHOICE)
    left_out = [lab for k, lab in enumerate(left_out) if k < 10 or table.loc[lab, "pattern"] == THESIS_CHOICE]
    rows = len(shown) + len(left_out)
    fig, ax = plt.subplots(figsize=(9, min(13.0, 1.6 + 0.24 * max(1, rows))), layout="constrained")
    contrib = ranking.contributions
    for pos, i in enumerate(shown):
        if i is None:
            hidden = int(ranking.rank[shown[pos + 1]] - ranking.rank[shown[pos - 1]] - 1)
            ax.text(0.0, pos, f"  ... {hidden} more ...", va="center", fontsize=7, color="0.4")
            continue
        left = 0.0
        for k, name in enumerate(contrib.columns):
            v = float(contrib[name].iloc[i])
            ax.barh(pos, v, left=left, color=f"C{k}", label=name if pos == 0 else None, height=0.75)
            left += v
        row = ok.iloc[i]
        tags = [t for t in ("recommended",) if t in marked.get(row["config"], [])] + (
            [f"thesis {THESIS_CHOICE}"] if i in thesis else [])
        ax.text(left, pos, f" {left:.3f}" + ("  \u25c0 " + ", ".join(tags) if tags else ""), va="center", fontsize=7,
                color=COLOURS["thesis"] if i in thesis else (COLOURS["recommended"] if tags else "k"),
                fontweight="bold" if tags else "normal")
        if i in thesis:
            ax.barh(pos, left, fill=False, ec=COLOURS["thesis"], lw=1.5, height=0.75)
    for pos, lab in enumerate(left_out, start=len(shown)):
        colour = COLOURS["thesis"] if table.loc[lab, "pattern"] == THESIS_CHOICE else "0.35"
        ax.text(0.0, pos, f"  infeasible, not ranked: {reasons[lab]}", va="center", fontsize=7, color=colour)
    labels = ["" if i is None else f"{int(ranking.rank[i])}. {short_label(ok.iloc[i], axes)}" for i in shown]
    labels += [f"\u2013 {short_label(table.loc[lab], axes)}" for lab in left_out]
    ax.set_yticks(range(rows), labels, fontsize=6 if rows > 20 else 7)
    thesis_rows = {p for p, i in enumerate(shown) if i is not None and i in thesis}
    thesis_rows |= {p for p, lab in enumerate(left_out, start=len(shown)) if table.loc[lab, "pattern"] == THESIS_CHOICE}
    for pos, tick in enumerate(ax.get_yticklabels()):
        if pos in thesis_rows:
            tick.set_color(COLOURS["thesis"])
    ax.set_ylim(max(rows, 1) - 0.5, -0.5)
    top = float(ranking.score.max()) if len(order) else 1.0
    ax.set_xlim(0, 1.4 * top if top > 0 else 1.0)
    ax.set_xlabel("score [-] (weighted mean of each metric's distance from the best, over its largest value; 0 best)")
    ax.grid(alpha=0.3, axis="x")
    more = len(reasons) - len(left_out)
    note = (f"; {len(reasons)} infeasible, not ranked (a hard motor limit)" if len(reasons) else "") + (
        f", {more} of them not listed (summary.csv)" if more else "")
    ax.set_title(f"Ranking of {len(order)} configurations{note}", fontsize=10)
    if len(order):
        fig.legend(loc="outside upper center", ncol=len(contrib.columns), fontsize=8, frameon=False,
                   title="contribution of each weighted objective", title_fontsize=8)
    elif not left_out:
        ax.text(0.5, 0.5, f"nothing ranked: {ranking.message}", ha="center", transform=ax.transAxes, fontsize=8)
    return fig


def warm_up() -> None:
    """Fill, in this process, what every process that draws a sweep figure fills first and the processes forked
    to draw would each fill again: the plot font looked up and loaded, and the mathtext parser (its grammar is
    built on first use: the log axes' and log colour bars' tick labels are mathtext) with its fonts. Measured on
    the first figure drawn in a fresh child: pareto 1.29M -> 1.08M calls, heatmap 2.47M -> 2.26M."""
    from matplotlib import font_manager
    from matplotlib.mathtext import MathTextParser

    from fbl_cli.output.files import FIGURE_DPI

    font = font_manager.FontProperties()
    font_manager.get_font(font_manager.findfont(font))
    MathTextParser("agg").parse(r"$\mathdefault{10^{-2}}$", dpi=FIGURE_DPI, prop=font)


LONGEST_FIRST = ("deflection_heatmap", "pareto", "ranking", "torque")  # drawn in parallel: the longest started first


def _draw_one(name: str, out: Path, table: pd.DataFrame, ranking: Ranking, motor: Motor | None,
              series: dict[str, tuple[np.ndarray, np.ndarray]], svg: bool, marked: dict[str, list[str]]) -> list[Path]:
    """Draw and write one sweep figure; the files written."""
    if name == "torque":
        fig = plot_torque_overlay(table, series, torque_limit_lines(motor) if motor else {}, marked)
    elif name == "deflection_heatmap":
        fig = plot_deflection_heatmap(table, marked)
    elif name == "pareto":
        fig = plot_pareto(table, marked, motor.output_torque_limit() if motor else None)
    else:
        fig = plot_ranking(table, ranking, marked)
    return save_figure(fig, out / name, svg)


def write_plots(out: Path, table: pd.DataFrame, ranking: Ranking, motor: Motor | None,
                series: dict[str, tuple[np.ndarray, np.ndarray]], svg: bool = False, jobs: int = 1) -> list[Path]:
    """The sweep figures, PNG (and with ``svg`` SVG), into ``out``; ``series``: config -> (time, driving torque); the torque
    plot marks ``motor``'s limit under both readings. With ``jobs`` > 1 the figures are drawn in that many
    processes at once (the same files as drawn one after the other).

    Nothing is drawn without a successful configuration; a figure of an earlier run that this
    one did not draw is removed, so the folder shows this run only. Returns the files written.
    """
    ok = table[table["status"] == "ok"]
    names = (["torque"] if series else []) + (["deflection_heatmap", "pareto", "ranking"] if len(ok) else [])
    marked = roles(table, ranking)
    order = sorted(names, key=LONGEST_FIRST.index)
    files = draw_in_processes([partial(_draw_one, name, out, table, ranking, motor, series, svg, marked)
                               for name in order], jobs)
    drawn = dict(zip(order, files))
    paths = [path for name in names for path in drawn[name]]
    for stale in (out / f"{name}.{ext}" for name in FIGURES for ext in ("png", "svg")):
        if stale not in paths:
            stale.unlink(missing_ok=True)
    return paths
