"""Selecting a configuration: a weighted ranking of normalised metrics, and the Pareto set.

Ranking (weights in the study's ``sweep.ranking``, defaults in ``schema.RankingWeights``):
each objective's values over the successful configurations are scaled to [0, 1] by
min-max (0 = the best value seen, 1 = the worst; a metric equal everywhere scores 0; a
nan, e.g. a settling time never reached, scores 1); the score is the weighted mean of
these, lowest best; ties go to the earlier configuration. Every objective is minimised.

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


def normalise(values: np.ndarray) -> np.ndarray:
    """Min-max scale to [0, 1] (0 best = smallest); constant -> 0; nan -> 1."""
    v = np.asarray(values, float)
    finite = v[np.isfinite(v)]
    out = np.ones_like(v)
    if finite.size:
        lo, hi = finite.min(), finite.max()
        span = hi - lo
        ok = np.isfinite(v)
        out[ok] = (v[ok] - lo) / span if span > 0 else 0.0
    return out


def active_objectives(weights: RankingWeights) -> dict[str, float]:
    """Objectives with a positive weight, in OBJECTIVES order."""
    w = weights.model_dump()
    return {name: float(w[name]) for name in OBJECTIVES if w[name] > 0}


def contributions(table: pd.DataFrame, weights: RankingWeights) -> pd.DataFrame:
    """Per row and active objective: weight * normalised value / sum of weights (they add up to the score)."""
    active = active_objectives(weights)
    total = sum(active.values())
    return pd.DataFrame({name: w / total * normalise(table[OBJECTIVES[name]].to_numpy(float))
                         for name, w in active.items()}, index=table.index)


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """True for the rows of ``points`` (n, k), all minimised, that no other row dominates; nan counts as worst."""
    p = np.where(np.isfinite(points), points, np.inf)
    n = len(p)
    mask = np.ones(n, bool)
    for i in range(n):
        no_worse = np.all(p <= p[i], axis=1)
        better = np.any(p < p[i], axis=1)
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
    cols = [OBJECTIVES[name] for name in active_objectives(weights)]
    pareto = pareto_mask(table[cols].to_numpy(float))
    skipped = f"; {len(excluded)} infeasible, not ranked" if len(excluded) else ""
    return Ranking(True, f"{len(score)} configurations ranked on {', '.join(active_objectives(weights))}{skipped}",
                   table.index, score, ranks, pareto, contrib, excluded)
