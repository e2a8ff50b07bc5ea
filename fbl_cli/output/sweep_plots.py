"""Sweep figures that answer at a glance: torque overlay, deflection heatmaps, Pareto fronts, ranking.

Each marks the recommended configuration and the thesis's FFR-RR wherever they appear, reads
at one configuration and at hundreds (a band for the many, labels that never overlap: one
that would is left out and counted), and gives every axis its unit, the SI prefix chosen
from the data (nm for the oscillatory residual vibration, um for the quasi-static drift).
"""

from __future__ import annotations

import gc
import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator
from matplotlib.transforms import Bbox

from fbl_cli.sweep.ranking import THESIS_CHOICE, Ranking
import matplotlib.pyplot as plt
from fbl_cli.output.decimate import decimate_minmax, minmax_indices, pixel_columns
from fbl_cli.output.dynamics_report import si_unit
from fbl_cli.output.files import lay_out, save_figure
from fbl_cli.schema import LINK_NAMES, Motor

LABEL_GAP = (5.0, 1.5)  # pt between two point labels, across and up
FAINT_LINES = 60  # above this many other configurations the overlay shows their band only
ANNOTATED_ROWS = 40  # heatmap cells carry their values up to this many configurations
LISTED_BARS = 40  # ranking: every bar up to this many, else the best, the thesis's and the worst
LOG_SPAN = 30.0  # positive values spanning more than this ratio get a log scale
COLOURS = {"recommended": "C2", "thesis": "C3", "highest peak torque": "C1", "lowest peak torque": "C0"}


# ---------------------------------------------------------------- labels and roles


def axis_columns(table: pd.DataFrame) -> list[str]:
    """The grid axes' columns (between pattern and status; the --set columns, the same on every row, left out)."""
    start, stop = list(table.columns).index("pattern") + 1, list(table.columns).index("status")
    return [c for c in list(table.columns)[start:stop] if not c.startswith("set ")]


def _number(v) -> str:
    return f"{v:.3g}" if isinstance(v, (float, np.floating)) else str(v)


def _axis_name(column: str) -> str:
    """'stiffness' for 'r1_spring.stiffness [N/m]': the last path element, no unit."""
    return column.split(" [")[0].split(".")[-1]


def short_label(row: pd.Series, axes: Sequence[str]) -> str:
    """'FFR-RR' or 'FFR-RR, stiffness=1e+07'."""
    extra = ", ".join(f"{_axis_name(a)}={_number(row[a])}" for a in axes)
    return row["pattern"] + (f", {extra}" if extra else "")


def group_label(rows: Sequence[pd.Series], axes: Sequence[str]) -> str:
    """One short label for configurations drawn on one spot: 'FRR-RR, RRF-RR (stiffness=1e+06..1e+07)';
    more than three patterns name two and count the rest."""
    patterns = list(dict.fromkeys(r["pattern"] for r in rows))
    names = patterns if len(patterns) <= 3 else patterns[:2] + [f"{len(patterns) - 2} more"]
    parts = []
    for a in axes:
        vals = list(dict.fromkeys(r[a] for r in rows))
        if len(vals) == 1:
            parts.append(f"{_axis_name(a)}={_number(vals[0])}")
        elif all(isinstance(v, (int, float, np.integer, np.floating)) for v in vals):
            parts.append(f"{_axis_name(a)}={_number(min(vals))}..{_number(max(vals))}")
        else:
            parts.append(f"{_axis_name(a)}: {len(vals)} values")
    return ", ".join(names) + (f" ({', '.join(parts)})" if parts else "")


def roles(table: pd.DataFrame, ranking: Ranking) -> dict[str, list[str]]:
    """config -> what it stands for: recommended, thesis (the best-ranked FFR-RR), highest/lowest peak torque."""
    ok = table[table["status"] == "ok"]
    out: dict[str, list[str]] = {}
    if ranking.success:
        out.setdefault(table.loc[ranking.best, "config"], []).append("recommended")
    thesis = _thesis_rows(ok)
    if len(thesis):
        ranked = thesis[thesis["rank [-]"].notna()]
        pick = ranked.loc[ranked["rank [-]"].astype(float).idxmin()] if len(ranked) else thesis.iloc[0]
        out.setdefault(pick["config"], []).append("thesis")
    torque = ok["peak_torque [N m]"].astype(float)
    if len(ok) > 1 and torque.notna().any():
        out.setdefault(ok.loc[torque.idxmax(), "config"], []).append("highest peak torque")
        out.setdefault(ok.loc[torque.idxmin(), "config"], []).append("lowest peak torque")
    return out


def _thesis_rows(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["pattern"] == THESIS_CHOICE]


def _role_text(names: Sequence[str]) -> str:
    return ", ".join(names)


def _scale(values: np.ndarray) -> str:
    """'log' if the positive values span more than LOG_SPAN, else 'linear'."""
    pos = values[np.isfinite(values) & (values > 0)]
    return "log" if pos.size > 1 and pos.max() / pos.min() > LOG_SPAN else "linear"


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


# ---------------------------------------------------------------- deflection heatmaps

HEATMAP_METRICS = (("peak_deflection", "peak transverse deflection"),
                   ("residual_vibration", "residual vibration (oscillatory part, peak in the holds)"),
                   ("quasi_static_drift", "quasi-static drift (range within a hold)"))


def _row_ticks(ax, labels: list[str]) -> None:
    """Row labels, thinned to at most ~60 so they never overlap."""
    every = max(1, math.ceil(len(labels) / 60))
    ticks = list(range(0, len(labels), every))
    ax.set_yticks(ticks, [labels[i] for i in ticks], fontsize=6 if len(labels) > 20 else 7)


def _outline(ax, rows: Sequence[int], width: int, colour: str, inset: float = 0.0) -> None:
    """A frame around each run of consecutive rows (``inset`` [cells] inside the cells' edge)."""
    rows = sorted(rows)
    starts = [r for k, r in enumerate(rows) if k == 0 or rows[k - 1] != r - 1]
    ends = [r for k, r in enumerate(rows) if k == len(rows) - 1 or rows[k + 1] != r + 1]
    for a, b in zip(starts, ends):
        ax.add_patch(Rectangle((-0.5 + inset, a - 0.5 + inset), width - 2 * inset, b - a + 1.0 - 2 * inset,
                               fill=False, ec=colour, lw=1.6, zorder=4))


def common_unit(panels: Sequence[np.ndarray]) -> tuple[float, str]:
    """(factor, unit) shared by every panel: the SI prefix of the panel with the smallest values (so none reads
    0.00x: nm for the thesis's residual vibration, its 30 um peak deflection then 30000 nm)."""
    tops = [float(np.nanmax(np.abs(p))) for p in panels if np.any(np.isfinite(p) & (p != 0))]
    return si_unit([min(tops)]) if tops else (1.0, "m")


def cell_text(v: float) -> str:
    """3 significant digits without an exponent below a million: '30000', '1.35', '0.0389'."""
    if not math.isfinite(v) or v == 0 or abs(v) < 1000 or abs(v) >= 1e6:
        return f"{v:.3g}"
    return f"{round(v, 2 - math.floor(math.log10(abs(v)))):.0f}"


def table_links(table: pd.DataFrame) -> list[str]:
    """The links a summary table has per-link columns of (``peak_deflection_<link> [m]``), in its column order:
    the six-bar's a, b, c, r, r1, or a generic study's links in the order given (a pattern's letter order)."""
    head, tail = "peak_deflection_", " [m]"
    found = [c[len(head):-len(tail)] for c in table.columns if c.startswith(head) and c.endswith(tail)]
    return found or list(LINK_NAMES)


def plot_deflection_heatmap(table: pd.DataFrame, marked: dict[str, list[str]] | None = None):
    """Per configuration and link (``table_links``): peak deflection, residual vibration and quasi-static drift, each
    on its own colour scale (log where the values span decades), all in one unit (``common_unit``); R marks a
    rigid link."""
    links = table_links(table)
    ok = table[table["status"] == "ok"]
    marked = marked or {}
    axes = axis_columns(table)
    n = len(ok)
    letters = [row["pattern"].replace("-", "") for _, row in ok.iterrows()]
    rigid = np.array([[lt[j] == "R" for j in range(len(links))] for lt in letters]).reshape(n, -1)
    fig, axs = plt.subplots(1, len(HEATMAP_METRICS), figsize=(13, min(13.0, 1.9 + 0.24 * max(1, n))), sharey=True,
                            squeeze=False, layout="constrained")
    missing = False
    panels = [np.array([[float(row.get(f"{metric}_{link} [m]", math.nan)) for link in links]
                        for _, row in ok.iterrows()]).reshape(n, -1) for metric, _ in HEATMAP_METRICS]
    factor, unit = common_unit([np.where(rigid, np.nan, data) for data in panels])
    for ax, (metric, title), data in zip(axs[0], HEATMAP_METRICS, panels):
        shown = np.where(rigid, np.nan, data) / factor
        pos = shown[np.isfinite(shown) & (shown > 0)]
        log = _scale(pos) == "log"
        norm = (LogNorm(pos.min(), pos.max()) if log else Normalize(0.0, pos.max() if pos.size else 1.0))
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.93", under="0.8")
        im = ax.imshow(np.ma.masked_invalid(np.where(shown > 0, shown, np.nan) if log else shown), aspect="auto",
                       cmap=cmap, norm=norm, interpolation="nearest")
        for i in range(n if n <= ANNOTATED_ROWS else 0):
            for j in range(len(links)):
                v = shown[i, j]
                if rigid[i, j]:
                    text, colour = "R", "0.45"
                elif not np.isfinite(data[i, j]):
                    text, colour, missing = "n/a", "k", True
                else:
                    rgb = np.array(cmap(norm(v))[:3]) if v > 0 else np.ones(3)
                    text, colour = cell_text(v), "w" if rgb @ [0.299, 0.587, 0.114] < 0.5 else "k"
                ax.text(j, i, text, ha="center", va="center", fontsize=6, color=colour, in_layout=False)  # in its cell
        ax.set_xticks(range(len(links)), [f"link {n_}" for n_ in links], fontsize=8)
        fig.colorbar(im, ax=ax, location="bottom", shrink=0.9, pad=0.01,
                     label=f"[{unit}]" + (", log colour scale" if log else ""))
        ax.set_title(title, fontsize=9)
        for role, colour, inset in (("thesis", COLOURS["thesis"], 0.0), ("recommended", COLOURS["recommended"], 0.1)):
            rows_ = [i for i, c in enumerate(ok["config"]) if role in marked.get(c, [])
                     or (role == "thesis" and ok.iloc[i]["pattern"] == THESIS_CHOICE)]
            _outline(ax, rows_, len(links), colour, inset)
    _row_ticks(axs[0, 0], [short_label(row, axes) for _, row in ok.iterrows()])
    handles = [Rectangle((0, 0), 1, 1, fill=False, ec=COLOURS["thesis"], lw=1.6, label=f"thesis {THESIS_CHOICE}"),
               Rectangle((0, 0), 1, 1, fill=False, ec=COLOURS["recommended"], lw=1.6, label="recommended"),
               Rectangle((0, 0), 1, 1, fc="0.93", ec="0.7", label="R: rigid link")]
    if links != list(LINK_NAMES):  # a generic study: the thesis's pattern is not one of its patterns
        handles = handles[1:]
    if missing:
        handles.append(Rectangle((0, 0), 1, 1, fc="0.93", ec="0.7", label="n/a: not computed"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle("Deflection from the pin-to-pin chord, per configuration and link", fontsize=10)
    return fig


# ---------------------------------------------------------------- Pareto fronts


def place_labels(ax, points: np.ndarray, texts: Sequence[str], marks: np.ndarray, radii: np.ndarray,
                 loose: Sequence[bool] | None = None, fontsize: float = 6.5) -> int:
    """Label points (data coordinates) in the given order, each at the first offset where it overlaps no
    placed label and no marker (``marks``, data coordinates, ``radii`` [pt]) and stays inside the axes,
    beside the point or farther out with a leader line; a label that fits nowhere is left out. A ``loose``
    label may cover the small markers (radius under 4 pt: dominated points) where no other spot is free.
    Labels keep LABEL_GAP [pt] apart, so two never read as one. Returns how many were left out.
    The figure must have been drawn (its layout done) before."""
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    px = fig.dpi / 72.0
    centres, reach = ax.transData.transform(marks), np.asarray(radii, float) * px
    big = np.asarray(radii) >= 4.0
    placed, left_out = [], 0
    pad_x, pad_y = LABEL_GAP[0] * px, LABEL_GAP[1] * px
    for k, ((x, y), text) in enumerate(zip(points, texts)):
        here = ax.transData.transform((x, y))
        own = float(reach[np.argmin(np.hypot(*(centres - here).T))]) / px if len(centres) else 3.0
        probe = ax.annotate(text, (x, y), fontsize=fontsize)
        size = probe.get_window_extent(renderer)
        probe.remove()
        w, h = size.width, size.height
        # every marker an obstacle first; a loose label tries again over the small ones
        passes = [np.ones(len(centres), bool)] + ([big] if loose is not None and loose[k] else [])
        spot = next((found for obstacles in passes
                     if (found := _free_spot(here, w, h, own, px, frame, placed, centres, reach, obstacles))), None)
        if spot is None:
            left_out += 1
            continue
        dx, dy, ha, va, lead, box = spot
        ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points", ha=ha, va=va, fontsize=fontsize,
                    zorder=6, arrowprops={"arrowstyle": "-", "color": "0.45", "lw": 0.5, "shrinkB": own}
                    if lead else None)
        placed.append(Bbox.from_extents(box.x0 - pad_x, box.y0 - pad_y, box.x1 + pad_x, box.y1 + pad_y))
    return left_out


def _free_spot(here, w, h, own, px, frame, placed, centres, reach, obstacles):
    """The first offset (dx, dy, ha, va, leader, box) whose box stays in the frame, clear of the placed labels
    and of the ``obstacles`` markers; None if there is none."""
    for dx, dy, ha, va, lead in _offsets(own + 1.5):
        x0 = here[0] + dx * px - {"left": 0.0, "center": w / 2, "right": w}[ha]
        y0 = here[1] + dy * px - {"bottom": 0.0, "center": h / 2, "top": h}[va]
        box = Bbox.from_bounds(x0, y0, w, h)
        inside = box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0 and box.y1 <= frame.y1
        if not inside or any(box.overlaps(b) for b in placed):
            continue
        # nearest point of the box to each marker centre, against the marker's radius
        nx = np.clip(centres[:, 0], box.x0, box.x1) - centres[:, 0]
        ny = np.clip(centres[:, 1], box.y0, box.y1) - centres[:, 1]
        if np.any((np.hypot(nx, ny) < reach) & obstacles):
            continue
        return dx, dy, ha, va, lead, box
    return None


def _offsets(gap: float) -> list[tuple[float, float, str, str, bool]]:
    """Candidate label offsets [pt] around a marker of radius ``gap``: beside it, then farther out with a leader."""
    out = []
    for g, lead in ((gap, False), (2.2 * gap + 4, False), (gap + 22, True), (gap + 40, True)):
        out += [(g, 0, "left", "center", lead), (-g, 0, "right", "center", lead), (0, g, "center", "bottom", lead),
                (0, -g, "center", "top", lead), (0.7 * g, 0.7 * g, "left", "bottom", lead),
                (-0.7 * g, -0.7 * g, "right", "top", lead), (0.7 * g, -0.7 * g, "left", "top", lead),
                (-0.7 * g, 0.7 * g, "right", "bottom", lead)]
    return out


def merge_points(ax, x: np.ndarray, y: np.ndarray, pixels: float = 4.0) -> list[tuple[float, float, list[int]]]:
    """Points drawn within ``pixels`` of each other as one group (x, y, indices), for one label.
    The figure must have been drawn (its layout done) before."""
    screen = ax.transData.transform(np.column_stack([x, y]))
    groups: list[list[int]] = []
    for i, p in enumerate(screen):
        for g in groups:
            if np.hypot(*(screen[g[0]] - p)) <= pixels:
                g.append(i)
                break
        else:
            groups.append([i])
    return [(x[g[0]], y[g[0]], g) for g in groups]


STAR_SIZE, RING_SIZE = 150.0, 400.0  # scatter sizes [pt^2]: the star's box 12 pt wide, the ring 20 pt across
PARETO_PANELS = (("residual_vibration [m]", "residual vibration", "oscillatory part, peak in the holds"),
                 ("quasi_static_drift [m]", "quasi-static drift", "static bending, range within a hold"),
                 ("peak_torque [N m]", "peak driving torque", "inverse dynamics, without the rotor"))


def _pareto_panel(ax, x: np.ndarray, raw: np.ndarray, panel: tuple[str, str, str], m: dict[str, np.ndarray],
                  torque_limit: float | None) -> np.ndarray:
    """One panel: rigid mass against one metric, in its unit (log where it spans decades, zeros on a floor line);
    returns the y values as drawn."""
    col, what, means = panel
    factor, unit = si_unit(raw) if col.endswith("[m]") else (1.0, col.split("[")[1].rstrip("]"))
    y = raw / factor
    log = _scale(y) == "log"
    zeros = log and bool(np.any(y <= 0))
    if log:
        floor = y[y > 0].min() / 3.0
        y = np.where(y <= 0, floor, y)
        ax.set_yscale("log")
        if zeros:
            ax.axhline(floor, color="0.6", lw=0.6, ls=":")
    ranked, pareto = m["ranked"], m["pareto"]
    ax.scatter(x[ranked & ~pareto], y[ranked & ~pareto], s=18, color="0.6", label="dominated", zorder=3)
    ax.scatter(x[pareto], y[pareto], s=34, color="C3", marker="D", label="Pareto set", zorder=3)
    if not ranked.all():
        ax.scatter(x[~ranked], y[~ranked], s=26, color="0.3", marker="x", label="infeasible (motor limit)", zorder=3)
    # the ring wider than the star and under it: where the thesis is the recommended, both show
    ax.scatter(x[m["best"]], y[m["best"]], s=RING_SIZE, marker="o", fc="none", ec=COLOURS["recommended"], lw=1.6,
               label="recommended", zorder=4)
    ax.scatter(x[m["thesis"]], y[m["thesis"]], s=STAR_SIZE, marker="*", fc="none", ec=COLOURS["thesis"], lw=1.3,
               label=f"thesis {THESIS_CHOICE}", zorder=5)
    if col == "peak_torque [N m]" and torque_limit and np.nanmax(y, initial=0) * 2 > torque_limit:
        ax.axhline(torque_limit, color="k", ls="--", lw=0.8, label=f"motor limit {torque_limit:.3g} N m (study)")
    ax.set_xlabel("mass of the rigid links [kg]")
    ax.set_ylabel(f"{what} [{unit}]" + (", log scale" if log else "") + f"\n({means}"
                  + ("; 0 on the dotted line)" if zeros else ")"))
    ax.grid(alpha=0.3)
    ax.margins(0.12)
    ax.set_title(" ", fontsize=7)  # room for the note of unlabelled points: the layout must not move later
    return y


def _label_panel(ax, x: np.ndarray, y: np.ndarray, rows: list[pd.Series], axes: Sequence[str],
                 m: dict[str, np.ndarray]) -> None:
    """Labels by priority (recommended, thesis, Pareto set, other thesis points, the rest if few), coincident
    points as one; says how many points went unlabelled."""
    ring = 0.5 * RING_SIZE ** 0.5 + 1.0
    radii = np.where(m["best"], ring, np.where(m["thesis"], 7.0, np.where(m["pareto"], 4.0, 3.0)))
    groups = merge_points(ax, x, y)

    keys = ("best", "chosen_thesis", "pareto", "thesis")
    priority = sorted((next((p for p, key in enumerate(keys) if m[key][g].any()), len(keys)), k)
                      for k, (_, _, g) in enumerate(groups))
    chosen = [(p, groups[k]) for p, k in priority if p < 4 or len(x) <= ANNOTATED_ROWS]
    left = place_labels(ax, np.array([[g[0], g[1]] for _, g in chosen]).reshape(-1, 2),
                        [group_label([rows[i] for i in g[2]], axes) for _, g in chosen], np.column_stack([x, y]),
                        radii, loose=[p < 2 for p, _ in chosen])
    unlabelled = len(groups) - len(chosen) + left
    if unlabelled:
        ax.set_title(f"{unlabelled} point{'s' if unlabelled > 1 else ''} unlabelled where crowded (all in "
                     "summary.csv)", fontsize=7, color="0.35")


def plot_pareto(table: pd.DataFrame, marked: dict[str, list[str]] | None = None, torque_limit: float | None = None):
    """Rigid mass against vibration, drift and peak torque: Pareto set, thesis and recommended marked, labelled."""
    ok = table[table["status"] == "ok"]
    marked = marked or {}
    ranked = ok["rank [-]"].notna().to_numpy()  # the rest break a hard motor limit
    m = {"ranked": ranked, "pareto": ok["pareto [-]"].fillna(False).astype(bool).to_numpy() & ranked,
         "thesis": (ok["pattern"] == THESIS_CHOICE).to_numpy(),
         "best": np.array(["recommended" in marked.get(c, []) for c in ok["config"]], bool),
         "chosen_thesis": np.array(["thesis" in marked.get(c, []) for c in ok["config"]], bool)}
    panels = [p for p in PARETO_PANELS if p[0] in ok.columns]
    fig, axs = plt.subplots(1, len(panels), figsize=(5.0 * len(panels), 5.0), squeeze=False, layout="constrained")
    x = ok["rigid_mass [kg]"].to_numpy(float)
    drawn = [(ax, _pareto_panel(ax, x, ok[p[0]].to_numpy(float), p, m, torque_limit)) for ax, p in zip(axs[0], panels)]
    handles, labels = [], []
    # a generic study's patterns are over its own links: the thesis's FFR-RR is none of them
    unused = set() if table_links(table) == list(LINK_NAMES) else {f"thesis {THESIS_CHOICE}"}
    for ax in axs[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels and lab not in unused:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(6, len(labels)), fontsize=8, frameon=False)
    fig.suptitle("Mass of the links built rigid against vibration, drift and torque (Pareto set over the weighted "
                 "objectives; flexible links may be built light)", fontsize=10)
    lay_out(fig)  # the layout, once: label placement works in screen coordinates
    rows = [row for _, row in ok.iterrows()]
    for ax, y in drawn:
        _label_panel(ax, x, y, rows, axis_columns(table), m)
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


FIGURES = ("torque", "deflection_heatmap", "pareto", "ranking")
LONGEST_FIRST = ("deflection_heatmap", "pareto", "ranking", "torque")  # drawn in parallel: the longest started first
_DRAWING: dict[str, object] = {}  # the figures' inputs, inherited by the drawing processes (fork), never pickled


def _draw_one(name: str) -> list[Path]:
    """Draw and write one sweep figure from ``_DRAWING``; the files written."""
    d = _DRAWING
    table, marked, motor = d["table"], d["marked"], d["motor"]
    if name == "torque":
        fig = plot_torque_overlay(table, d["series"], torque_limit_lines(motor) if motor else {}, marked)
    elif name == "deflection_heatmap":
        fig = plot_deflection_heatmap(table, marked)
    elif name == "pareto":
        fig = plot_pareto(table, marked, motor.output_torque_limit() if motor else None)
    else:
        fig = plot_ranking(table, d["ranking"], marked)
    return save_figure(fig, d["out"] / name, d["svg"])


def _draw_all(names: Sequence[str], jobs: int) -> dict[str, list[Path]]:
    """name -> files of each figure, drawn in up to ``jobs`` processes forked from this one (matplotlib and the
    data already loaded: nothing to import or send), or here one after the other where fork is not available."""
    import multiprocessing as mp

    jobs = min(jobs, len(names), os.cpu_count() or 1)
    if jobs < 2 or "fork" not in mp.get_all_start_methods():
        return {name: _draw_one(name) for name in names}
    from concurrent.futures import ProcessPoolExecutor

    order = sorted(names, key=LONGEST_FIRST.index)
    gc.freeze()  # the children's collector leaves the inherited objects alone: their pages stay shared, uncopied
    try:
        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("fork")) as pool:
            return dict(zip(order, pool.map(_draw_one, order)))
    finally:
        gc.unfreeze()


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
    _DRAWING.update(out=out, table=table, ranking=ranking, motor=motor, series=series, svg=svg,
                    marked=roles(table, ranking))
    try:
        drawn = _draw_all(names, jobs)
    finally:
        _DRAWING.clear()
    paths = [path for name in names for path in drawn[name]]
    for stale in (out / f"{name}.{ext}" for name in FIGURES for ext in ("png", "svg")):
        if stale not in paths:
            stale.unlink(missing_ok=True)
    return paths
