"""Ranking and Pareto set on hand-made tables with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from fbl_cli.analysis.selection import normalise, pareto_mask, rank
from fbl_cli.schema import RankingWeights


def _table(**cols):
    n = len(next(iter(cols.values())))
    base = {"rigid_mass [kg]": np.zeros(n), "peak_torque [N m]": np.zeros(n), "residual_vibration [m]": np.zeros(n),
            "rms_torque [N m]": np.zeros(n), "time_over_limit [s]": np.zeros(n), "energy [J]": np.zeros(n),
            "peak_deflection [m]": np.zeros(n), "settling_time [s]": np.zeros(n)}
    base.update({k: np.asarray(v, float) for k, v in cols.items()})
    return pd.DataFrame(base)


def test_normalise_min_max_constant_and_nan():
    assert normalise(np.array([2.0, 4.0, 3.0])).tolist() == [0.0, 1.0, 0.5]
    assert normalise(np.array([5.0, 5.0])).tolist() == [0.0, 0.0]
    assert normalise(np.array([1.0, np.nan, 3.0])).tolist() == [0.0, 1.0, 1.0]


def test_pareto_mask_two_objectives():
    pts = np.array([[1, 5], [2, 2], [5, 1], [3, 3], [2, 2], [6, 6]], float)
    # [3,3] is beaten by [2,2]; [6,6] by all; equal points do not dominate each other
    assert pareto_mask(pts).tolist() == [True, True, True, False, True, False]


def test_pareto_nan_is_worst():
    pts = np.array([[1, np.nan], [2, 2]])
    assert pareto_mask(pts).tolist() == [True, True]
    assert pareto_mask(np.array([[2, np.nan], [1, 1]])).tolist() == [False, True]


def test_default_weights_rank_known_answer():
    # mass 0..1, torque 0..1, vibration 0..1 spread so each row's score is known
    t = _table(**{"rigid_mass [kg]": [0.0, 1.0, 0.5, 1.0], "peak_torque [N m]": [1.0, 0.0, 0.5, 1.0],
                  "residual_vibration [m]": [1.0, 0.0, 0.0, 0.0]})
    r = rank(t, RankingWeights())
    assert r.success
    assert r.score == pytest.approx([2 / 3, 1 / 3, 1 / 3, 2 / 3])
    assert r.rank.tolist() == [3, 1, 2, 4]  # ties broken by order
    assert r.best == 1
    assert r.pareto.tolist() == [True, True, True, False]
    assert r.contributions.sum(axis=1).to_numpy() == pytest.approx(r.score)


def test_weights_change_the_winner_and_zero_weights_are_ignored():
    t = _table(**{"rigid_mass [kg]": [0.0, 1.0], "peak_torque [N m]": [1.0, 0.0], "energy [J]": [0.0, 9.0]})
    only_torque = RankingWeights(rigid_mass=0, residual_vibration=0, peak_torque=1)
    assert rank(t, only_torque).best == 1
    only_mass = RankingWeights(rigid_mass=1, residual_vibration=0, peak_torque=0)
    assert rank(t, only_mass).best == 0
    assert list(rank(t, only_mass).contributions.columns) == ["rigid_mass"]


def test_all_zero_weights_refused():
    with pytest.raises(ValidationError, match="at least one ranking weight"):
        RankingWeights(rigid_mass=0, peak_torque=0, residual_vibration=0)


def test_empty_table_ranks_nothing():
    r = rank(_table(**{"rigid_mass [kg]": []}), RankingWeights())
    assert not r.success and r.best is None
