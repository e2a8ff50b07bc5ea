"""The sweep's deflection heatmaps: per configuration and link, peak deflection, residual vibration and
quasi-static drift, each on its own colour scale."""

from __future__ import annotations

import math
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize
from matplotlib.patches import Rectangle

from fbl_cli.output.dynamics_report import si_unit
from fbl_cli.output.files import keep_layout
from fbl_cli.output.sweep_labels import COLOURS, _scale, axis_columns, short_label
from fbl_cli.schema import LINK_NAMES
from fbl_cli.sweep.ranking import THESIS_CHOICE

ANNOTATED_ROWS = 40  # heatmap cells carry their values up to this many configurations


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


# the heatmap's fixed layout [in]: laid out once here, not by the layout engine's two passes over every tick label
# (0.6 s of the figure's 0.9 s): from the top the title and the panel titles, the panels, their x labels, a
# colour bar under each, its unit, the legend
_TOP, _BELOW_PANELS, _BAR, _BAR_TEXT, _LEGEND, _GAP, _RIGHT = 0.62, 0.34, 0.11, 0.42, 0.30, 0.28, 0.12


def _panels(row_labels: list[str], count: int):
    """The figure, its ``count`` panels side by side (one row, sharing y; as ``plt.subplots(squeeze=False)``
    returns them) and a horizontal colour-bar axes under each, placed by ``_TOP`` .. ``_RIGHT`` and the widest
    row label (measured with the figure's renderer)."""
    n = len(row_labels)
    width, height = 13.0, min(13.0, 1.9 + 0.24 * max(1, n))
    fig = plt.figure(figsize=(width, height))
    keep_layout(fig)  # written as placed: drawn once, no tight bounding box
    renderer = fig.canvas.get_renderer()
    size = 6 if n > 20 else 7
    probe = fig.text(0, 0, "", fontsize=size)
    widest = 0.0
    for label in set(row_labels):
        probe.set_text(label)
        widest = max(widest, probe.get_window_extent(renderer).width / fig.dpi)
    probe.remove()
    left = widest + 0.25  # the tick (3.5 pt), its pad (3.5 pt) and room for hinting at the written dpi
    bottom = _LEGEND + _BAR_TEXT + _BAR + _BELOW_PANELS
    panel_w = (width - left - _RIGHT - (count - 1) * _GAP) / count
    panel_h = max(0.2, height - _TOP - bottom)
    axs, bars = [], []
    for k in range(count):
        x = left + k * (panel_w + _GAP)
        ax = fig.add_axes((x / width, bottom / height, panel_w / width, panel_h / height),
                          sharey=axs[0] if axs else None)
        if axs:
            ax.tick_params(labelleft=False)
        axs.append(ax)
        bars.append(fig.add_axes(((x + 0.05 * panel_w) / width, (_LEGEND + _BAR_TEXT) / height, 0.9 * panel_w / width,
                                  _BAR / height)))
    return fig, np.array([axs]), bars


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
    row_labels = [short_label(row, axes) for _, row in ok.iterrows()]
    fig, axs, bar_axes = _panels(row_labels, len(HEATMAP_METRICS))
    missing = False
    panels = [np.array([[float(row.get(f"{metric}_{link} [m]", math.nan)) for link in links]
                        for _, row in ok.iterrows()]).reshape(n, -1) for metric, _ in HEATMAP_METRICS]
    factor, unit = common_unit([np.where(rigid, np.nan, data) for data in panels])
    for k, (ax, (metric, title), data) in enumerate(zip(axs[0], HEATMAP_METRICS, panels)):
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
        fig.colorbar(im, cax=bar_axes[k], orientation="horizontal",
                     label=f"[{unit}]" + (", log colour scale" if log else ""))
        ax.set_title(title, fontsize=9)
        for role, colour, inset in (("thesis", COLOURS["thesis"], 0.0), ("recommended", COLOURS["recommended"], 0.1)):
            rows_ = [i for i, c in enumerate(ok["config"]) if role in marked.get(c, [])
                     or (role == "thesis" and ok.iloc[i]["pattern"] == THESIS_CHOICE)]
            _outline(ax, rows_, len(links), colour, inset)
    _row_ticks(axs[0, 0], row_labels)
    handles = [Rectangle((0, 0), 1, 1, fill=False, ec=COLOURS["thesis"], lw=1.6, label=f"thesis {THESIS_CHOICE}"),
               Rectangle((0, 0), 1, 1, fill=False, ec=COLOURS["recommended"], lw=1.6, label="recommended"),
               Rectangle((0, 0), 1, 1, fc="0.93", ec="0.7", label="R: rigid link")]
    if links != list(LINK_NAMES):  # a generic study: the thesis's pattern is not one of its patterns
        handles = handles[1:]
    if missing:
        handles.append(Rectangle((0, 0), 1, 1, fc="0.93", ec="0.7", label="n/a: not computed"))
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=len(handles), fontsize=8,
               frameon=False, borderaxespad=0.2)
    fig.suptitle("Deflection from the pin-to-pin chord, per configuration and link", fontsize=10,
                 y=1 - 0.08 / fig.get_figheight(), va="top")
    return fig
