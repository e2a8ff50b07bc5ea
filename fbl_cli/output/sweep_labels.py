"""The sweep figures' labels, roles and scales, and their names: no matplotlib, so that the summary text and
the run folder's bookkeeping can use them without loading it (``sweep_plots`` draws the figures)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from fbl_cli.sweep.ranking import THESIS_CHOICE, Ranking

FIGURES = ("torque", "deflection_heatmap", "pareto", "ranking")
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
