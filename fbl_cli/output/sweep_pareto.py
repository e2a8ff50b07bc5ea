"""The sweep's Pareto fronts: peak torque against each deflection measure, the front drawn, the marked
configurations labelled where their labels fit."""

from __future__ import annotations

from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.transforms import Bbox

from fbl_cli.output.dynamics_report import si_unit
from fbl_cli.output.files import keep_layout, lay_out
from fbl_cli.output.sweep_heatmap import ANNOTATED_ROWS, table_links
from fbl_cli.output.sweep_labels import COLOURS, _scale, axis_columns, group_label
from fbl_cli.schema import LINK_NAMES
from fbl_cli.sweep.ranking import THESIS_CHOICE

LABEL_GAP = (5.0, 1.5)  # pt between two point labels, across and up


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
    keep_layout(fig)  # written as laid out (the labels stay inside their axes): drawn once, no tight box measured
    return fig
