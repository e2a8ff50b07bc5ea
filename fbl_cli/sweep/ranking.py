"""Selecting a configuration: a weighted ranking of the metrics' differences that matter, and the Pareto set.

Ranking (weights in the study's ``sweep.ranking``, defaults in ``schema.RankingWeights``): for
each objective, a configuration's distance from the best value seen, divided by the largest
value seen (``scale``; residual vibration and drift by at least the largest peak deflection: a
magnitude that does not vanish with the spread, so a 2 nm spread of vibrations beside 30 um of
deflection weighs nothing, not as much as a 3.5x torque difference as min-max scaling made it);
a distance below the objective's resolution (``RESOLUTION``: 1 g of mass, 0.1 % of the largest
torque or energy, 1 nm of deflection, 1 ms) is a tie and scores 0; a nan (e.g. a settling time
never reached) scores 1, the worst. The score is the weighted mean of these, lowest best; ties
go to the earlier configuration. Every objective is minimised and ranked on unrounded values.

Pareto set: the configurations that no other beats on every objective with a positive
weight (at least as good on all, strictly better on one).

Feasibility: a configuration that breaks a hard motor limit (``feasible [-]`` 0: peak torque,
speed or voltage, see ``fbl_cli.dynamics.motor_sizing``) or whose feasibility could not be computed
(nan) is not ranked, normalised or in the Pareto set; ``Ranking.infeasible`` lists it with
its reason. A table without the column (not sized) counts as feasible.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from fbl_cli.schema import RankingWeights

THESIS_CHOICE = "FFR-RR"

# ranking weight name -> summary column (all minimised)
OBJECTIVES: dict[str, str] = {
    "rigid_mass": "rigid_mass [kg]",
    "peak_torque": "peak_torque [N m]",
    "residual_vibration": "residual_vibration [m]",
    "rms_torque": "rms_torque [N m]",
    "time_over_limit": "time_over_limit [s]",
    "energy": "energy [J]",
    "peak_deflection": "peak_deflection [m]",
    "settling_time": "settling_time [s]",
    "control_settling_time": "control_settling_time [s]",
    "control_peak_torque": "control_peak_torque [N m]",
    "quasi_static_drift": "quasi_static_drift [m]",
}


FEASIBLE, REASON = "feasible [-]", "infeasible_reason [-]"


def infeasible_reasons(table: pd.DataFrame) -> pd.Series:
    """Index label -> reason, for the rows that are not feasible (``feasible [-]`` other than 1)."""
    if FEASIBLE not in table.columns:
        return pd.Series(dtype=object)
    bad = table[FEASIBLE].to_numpy(float) != 1.0
    reasons = table[REASON] if REASON in table.columns else pd.Series("", index=table.index)
    text = [r if isinstance(r, str) and r else "feasibility not computed" for r in reasons[bad]]
    return pd.Series(text, index=table.index[bad], dtype=object)


def rigid_mass_note(rigid_builds: bool) -> str:
    """What the rigid_mass objective measures, given whether the study gives links a rigid build of their own."""
    if rigid_builds:
        return "rigid_mass: mass of the links built rigid, each as its `rigid:` build"
    return ("rigid_mass: mass of the links that must be built rigid; the study gives no `rigid:` build, so a "
            "link weighs the same rigid or flexible (the thesis's reasoning: what cannot be built light)")


# objective -> (resolution, "abs" in its unit | "rel" to the largest value): differences below it are ties
RESOLUTION: dict[str, tuple[float, str]] = {
    "rigid_mass": (1e-3, "abs"),  # 1 g
    "peak_torque": (1e-3, "rel"),  # 0.1 % of the largest
    "residual_vibration": (1e-9, "abs"),  # 1 nm
    "rms_torque": (1e-3, "rel"),
    "time_over_limit": (1e-3, "abs"),  # 1 ms
    "energy": (1e-3, "rel"),
    "peak_deflection": (1e-9, "abs"),
    "settling_time": (1e-3, "abs"),
    "control_settling_time": (1e-3, "abs"),
    "control_peak_torque": (1e-3, "rel"),
    "quasi_static_drift": (1e-9, "abs"),
}


def resolution(name: str, values: np.ndarray) -> float:
    """The smallest difference of objective ``name`` that counts, in its unit, over ``values``."""
    size, kind = RESOLUTION[name]
    finite = np.abs(np.asarray(values, float))
    finite = finite[np.isfinite(finite)]
    return size * float(finite.max()) if kind == "rel" and finite.size else size


# deflection-like objectives judged against how far the links deflect at all: a 2 nm vibration beside a
# 30 um peak deflection is nothing, however small the other configurations' vibrations are
SCALED_BY_DEFLECTION = ("residual_vibration", "quasi_static_drift")


def scale(name: str, table: pd.DataFrame) -> float:
    """The magnitude objective ``name``'s distances are divided by: its largest |value| over ``table``, and for
    residual vibration and drift at least the largest peak deflection (a magnitude that does not vanish)."""
    columns = [OBJECTIVES[name]] + (["peak_deflection [m]"] if name in SCALED_BY_DEFLECTION else [])
    values = np.abs(np.concatenate([table[c].to_numpy(float) for c in columns if c in table.columns]))
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size else 0.0


def normalise(values: np.ndarray, tie_below: float = 0.0, magnitude: float | None = None) -> np.ndarray:
    """Distance from the smallest value over ``magnitude`` (default the largest |value|), 0 best; a distance
    below ``tie_below`` -> 0; nan -> 1 (the worst).

    Examples
    --------
    >>> normalise(np.array([2.0, 4.0, 3.0])).tolist()
    [0.0, 0.5, 0.25]
    >>> normalise(np.array([6.95e-10, 5.80e-10]), tie_below=1e-9).tolist()   # sub-nm apart: a tie
    [0.0, 0.0]
    """
    v = np.asarray(values, float)
    out = np.ones_like(v)
    ok = np.isfinite(v)
    if ok.any():
        distance = v[ok] - v[ok].min()
        size = float(np.abs(v[ok]).max()) if magnitude is None else max(magnitude, float(np.abs(v[ok]).max()))
        out[ok] = np.where(distance < tie_below, 0.0, distance / size if size > 0 else 0.0)
    return np.minimum(out, 1.0)


def active_objectives(weights: RankingWeights, table: pd.DataFrame | None = None) -> dict[str, float]:
    """Objectives with a positive weight, in OBJECTIVES order; with ``table`` only those it has a column of
    (a generic study's summary has no motor-limit column, nor a torque one when driven along a slide)."""
    w = weights.model_dump()
    return {name: float(w[name]) for name in OBJECTIVES
            if w[name] > 0 and (table is None or OBJECTIVES[name] in table.columns)}


def contributions(table: pd.DataFrame, weights: RankingWeights) -> pd.DataFrame:
    """Per row and active objective: weight * normalised value / sum of weights (they add up to the score)."""
    active = active_objectives(weights, table)
    total = sum(active.values())
    columns = {}
    for name, w in active.items():
        values = table[OBJECTIVES[name]].to_numpy(float)
        columns[name] = w / total * normalise(values, resolution(name, values), scale(name, table))
    return pd.DataFrame(columns, index=table.index)


def pareto_mask(points: np.ndarray, tie_below: np.ndarray | None = None) -> np.ndarray:
    """True for the rows of ``points`` (n, k), all minimised, that no other row dominates; nan counts as worst.

    A row dominates another when it is no worse on every column and better on one by at least that
    column's ``tie_below`` (default 0): a difference under the resolution is a tie, as in the ranking.
    """
    p = np.where(np.isfinite(points), points, np.inf)
    tie = np.zeros(p.shape[1]) if tie_below is None else np.asarray(tie_below, float)
    n = len(p)
    mask = np.ones(n, bool)
    for i in range(n):
        no_worse = np.all(p <= p[i] + tie, axis=1)
        better = np.any(p < p[i] - tie, axis=1)
        if np.any(no_worse & better):
            mask[i] = False
    return mask


@dataclass
class Ranking:
    """Scores, ranks (1 = best) and Pareto membership of the successful rows of a summary table."""

    success: bool
    message: str
    index: pd.Index
    score: np.ndarray
    rank: np.ndarray
    pareto: np.ndarray
    contributions: pd.DataFrame
    infeasible: pd.Series = field(default_factory=lambda: pd.Series(dtype=object))  # label -> reason

    @property
    def best(self):
        """Index label of the rank-1 row (None if nothing ranked)."""
        return self.index[int(np.argmin(self.rank))] if len(self.index) else None

    def to_frame(self) -> pd.DataFrame:
        out = pd.DataFrame({"score [-]": self.score, "rank [-]": self.rank, "pareto [-]": self.pareto},
                           index=self.index)
        return out.join(self.contributions.add_prefix("contribution_"))


def rank(table: pd.DataFrame, weights: RankingWeights) -> Ranking:
    """Rank the feasible rows of ``table`` (successful configurations, in a stable order) by weighted score."""
    excluded = infeasible_reasons(table)
    table = table.drop(index=excluded.index)
    if table.empty:
        empty = np.array([])
        why = (f"no feasible configuration to rank: all {len(excluded)} break a hard motor limit" if len(excluded)
               else "no successful configuration to rank")
        return Ranking(False, why, table.index, empty, empty.astype(int), empty.astype(bool),
                       pd.DataFrame(index=table.index), excluded)
    contrib = contributions(table, weights)
    score = contrib.sum(axis=1).to_numpy(float)
    order = np.lexsort((np.arange(len(score)), score))
    ranks = np.empty(len(score), int)
    ranks[order] = np.arange(1, len(score) + 1)
    names = list(active_objectives(weights, table))
    points = table[[OBJECTIVES[name] for name in names]].to_numpy(float)
    pareto = pareto_mask(points, [resolution(name, points[:, k]) for k, name in enumerate(names)])
    skipped = f"; {len(excluded)} infeasible, not ranked" if len(excluded) else ""
    return Ranking(True, f"{len(score)} configurations ranked on {', '.join(names)}{skipped}",
                   table.index, score, ranks, pareto, contrib, excluded)
