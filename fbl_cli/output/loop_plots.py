"""loop_margins.png: each controller's sampled loop at each analysed pose, as a control engineer reads it.

Per controller a column: the loop gain's Bode magnitude and phase (broken at the torque command, the
critical -180 deg and 0 dB marked), |S| and |T| with the peak sensitivity, and a Nyquist view of L
near -1 (with the Ms circle of the worst stable pose). Unstable poses are drawn dashed and named, with the
loop's ``margin_note`` (margins not defined, how many closed-loop poles are unstable) in the legend.

Twenty panels for five controllers: the layout is fixed in inches (``MARGINS``), not measured, and the
frequency axes have their decades only (no minor ticks, whose hundreds of tick artists were most of the
drawing), so the figure is drawn once, when it is written.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from fbl_cli.output.glyphs import drawable

MARGINS = {"left": 0.95, "right": 0.15, "bottom": 0.6, "top": 0.45, "column_gap": 1.0, "row_gap": 0.6,
           "title_line": 0.2}
"""The figure's margins and gaps between panels [in]: room for the tick and axis labels, the column titles
and each line of the figure's title (``top`` plus ``title_line`` per line)."""


def plot_loop_margins(analysis):
    """The figure of a ``control.loop_analysis.LoopAnalysis``."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullLocator

    names = list(dict.fromkeys(m.controller for m in analysis.margins))
    fig, axes = plt.subplots(4, max(len(names), 1), figsize=(3.6 * max(len(names), 1), 11.5), squeeze=False)
    poses = list(dict.fromkeys(m.pose for m in analysis.margins))
    colour = {p: f"C{k}" for k, p in enumerate(poses)}
    for col, name in enumerate(names):
        ax_m, ax_p, ax_s, ax_n = axes[:, col]
        worst = None
        for m in (m for m in analysis.margins if m.controller == name):
            ls = "-" if m.stable else "--"
            w, L = m.omega, m.L
            S = 1 / (1 + L)
            tag = (f"{m.pose}: DM {1e3 * m.delay_margin:.2g} ms, Ms {m.peak_sensitivity:.2g}" if m.stable
                   else f"{m.pose}: UNSTABLE, margins\n{m.margin_note}")
            ax_m.semilogx(w, 20 * np.log10(np.abs(L)), ls, color=colour[m.pose], lw=1, label=tag)
            ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(L))), ls, color=colour[m.pose], lw=1)
            ax_s.semilogx(w, 20 * np.log10(np.abs(S)), ls, color=colour[m.pose], lw=1)
            ax_s.semilogx(w, 20 * np.log10(np.abs(L * S)), ":", color=colour[m.pose], lw=1)
            near = np.abs(L + 1) < 3
            ax_n.plot(L.real[near], L.imag[near], ".", ms=1.5, color=colour[m.pose])
            if m.stable and (worst is None or m.peak_sensitivity > worst.peak_sensitivity):
                worst = m
        ax_m.axhline(0, color="k", lw=0.6)
        ax_m.set_title(drawable(name), fontsize=10)
        ax_m.legend(fontsize=6.5, loc="lower left")
        ax_m.set_ylabel("|L| [dB]")
        low, high = ax_p.get_ylim()
        for k in range(math.ceil((low + 180) / 360), math.floor((high + 180) / 360) + 1):
            ax_p.axhline(-180 + 360 * k, color="0.6", lw=0.5)  # the critical phases within the plotted range
        ax_p.set_ylabel("arg L [deg]")
        ax_s.set_ylabel("|S| solid, |T| dotted [dB]")
        ax_s.set_xlabel("ω [rad/s] (to the Nyquist frequency)")
        ax_n.plot([-1], [0], "r+", ms=10)
        if worst is not None and math.isfinite(worst.peak_sensitivity):
            r = 1 / worst.peak_sensitivity
            t = np.linspace(0, 2 * math.pi, 200)
            ax_n.plot(-1 + r * np.cos(t), r * np.sin(t), "r:", lw=0.8, label=f"1/Ms ({worst.pose})")
            ax_n.legend(fontsize=6.5, loc="upper right")
        ax_n.set_xlim(-3.5, 1.5)
        ax_n.set_ylim(-2.5, 2.5)
        ax_n.set_aspect("equal")
        ax_n.set_xlabel("Re L")
        ax_n.set_ylabel("Im L (|L + 1| < 3)")
        for ax in (ax_m, ax_p, ax_s, ax_n):
            ax.grid(alpha=0.3)
        for ax in (ax_m, ax_p, ax_s):
            ax.xaxis.set_minor_locator(NullLocator())
    title = ("sampled loops linearised along the move: L = -W K P broken at the torque command "
             "(ZOH, filters, lead, estimator, delays); DM: delay margin by eigenvalues")
    # about 45 characters of 10 pt text per 3.6 in column: wrapped where fewer columns would clip it
    title = textwrap.fill(title, width=45 * axes.shape[1])
    fig.suptitle(title, fontsize=10, y=1 - 0.12 / fig.get_figheight(), va="top")
    _fixed_layout(fig, axes.shape, title.count("\n") + 1)
    return fig


def _fixed_layout(fig, shape: tuple[int, int], title_lines: int) -> None:
    """Place the panels by ``MARGINS`` (inches) and keep that layout when the figure is written (a layout engine
    that does nothing: ``output.files.save_figure`` then writes the figure as it is, without measuring it)."""
    from fbl_cli.output.files import keep_layout

    rows, cols = shape
    width, height = fig.get_size_inches()
    top = MARGINS["top"] + MARGINS["title_line"] * title_lines
    panel_w = (width - MARGINS["left"] - MARGINS["right"] - (cols - 1) * MARGINS["column_gap"]) / cols
    panel_h = (height - MARGINS["bottom"] - top - (rows - 1) * MARGINS["row_gap"]) / rows
    fig.subplots_adjust(left=MARGINS["left"] / width, right=1 - MARGINS["right"] / width,
                        bottom=MARGINS["bottom"] / height, top=1 - top / height,
                        wspace=MARGINS["column_gap"] / panel_w, hspace=MARGINS["row_gap"] / panel_h)
    keep_layout(fig)
