"""Ranking and Pareto set on hand-made tables with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from fbl_cli.sweep.ranking import normalise, pareto_mask, rank, resolution, rigid_mass_note
from fbl_cli.schema import RankingWeights


def _table(**cols):
    n = len(next(iter(cols.values())))
    base = {"rigid_mass [kg]": np.zeros(n), "peak_torque [N m]": np.zeros(n), "residual_vibration [m]": np.zeros(n),
            "rms_torque [N m]": np.zeros(n), "time_over_limit [s]": np.zeros(n), "energy [J]": np.zeros(n),
            "peak_deflection [m]": np.zeros(n), "settling_time [s]": np.zeros(n)}
    base.update({k: np.asarray(v, float) for k, v in cols.items()})
    return pd.DataFrame(base)


def test_normalise_distance_over_largest_constant_nan_and_ties():
    assert normalise(np.array([2.0, 4.0, 3.0])).tolist() == [0.0, 0.5, 0.25]  # (v - 2) / 4
    assert normalise(np.array([5.0, 5.0])).tolist() == [0.0, 0.0]
    assert normalise(np.array([1.0, np.nan, 3.0])).tolist() == [0.0, 1.0, 2 / 3]
    assert normalise(np.array([0.0, 0.0])).tolist() == [0.0, 0.0]  # all zero (every link flexible): no 0/0
    assert normalise(np.array([1.0, 1.0004, 1.2]), tie_below=1e-3).tolist() == [0.0, 0.0, pytest.approx(0.2 / 1.2)]


def test_resolution_absolute_and_relative():
    assert resolution("residual_vibration", np.array([6.95e-10, 5.80e-10])) == 1e-9  # 1 nm whatever the values
    assert resolution("peak_torque", np.array([0.5, 0.9, np.nan])) == pytest.approx(0.9e-3)  # 0.1 % of the largest


def test_noise_in_one_objective_does_not_decide():
    """The issue's case: two patterns whose residual vibrations (6.95e-10, 5.80e-10 m) differ by noise under
    1 nm, the first lighter and lower in torque: it wins on what matters, whatever the vibration says."""
    t = _table(**{"rigid_mass [kg]": [0.040, 0.077], "peak_torque [N m]": [0.257, 0.890],
                  "residual_vibration [m]": [6.95e-10, 5.80e-10]})
    r = rank(t, RankingWeights())
    assert r.best == 0 and r.rank.tolist() == [1, 2]
    assert r.contributions["residual_vibration"].tolist() == [0.0, 0.0]  # a tie on it
    # the contributions are the physical distances over the largest value, weights 1/3 each
    assert r.contributions.loc[1, "rigid_mass"] == pytest.approx((0.077 - 0.040) / 0.077 / 3)
    assert r.contributions.loc[1, "peak_torque"] == pytest.approx((0.890 - 0.257) / 0.890 / 3)
    # swapped noise, same ranking; a vibration 5 nm apart (above the resolution) counts again
    swapped = t.assign(**{"residual_vibration [m]": [5.80e-10, 6.95e-10]})
    assert rank(swapped, RankingWeights()).rank.tolist() == [1, 2]
    apart = t.assign(**{"residual_vibration [m]": [6.0e-9, 1.0e-9]})
    assert rank(apart, RankingWeights()).contributions.loc[0, "residual_vibration"] == pytest.approx(5 / 6 / 3)


def test_vibration_is_judged_against_the_peak_deflection():
    """0 against 2 nm of residual vibration (over the 1 nm resolution) beside 30 um of peak deflection:
    the distance is 2 nm / 30 um of the weight, not the whole weight as the vibrations' own largest would make it."""
    t = _table(**{"rigid_mass [kg]": [0.1, 0.1], "peak_torque [N m]": [0.9, 0.9],
                  "residual_vibration [m]": [0.0, 2e-9], "peak_deflection [m]": [3e-5, 1e-5]})
    r = rank(t, RankingWeights())
    assert r.contributions.loc[1, "residual_vibration"] == pytest.approx(2e-9 / 3e-5 / 3)
    assert r.best == 0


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


def test_infeasible_rows_are_not_ranked_and_say_why():
    t = _table(**{"rigid_mass [kg]": [0.0, 1.0, 0.5], "peak_torque [N m]": [0.0, 1.0, 0.5],
                  "feasible [-]": [0.0, 1.0, 1.0]})
    t["infeasible_reason [-]"] = ["peak torque 0.4549 N m > limit 0.45 N m at the output", "", ""]
    r = rank(t, RankingWeights())
    assert r.success and list(r.index) == [1, 2]  # row 0 would score 0, the best
    assert r.best == 2 and r.rank.tolist() == [2, 1]
    assert r.score == pytest.approx([1 / 3, 0.0])  # (1 - 0.5) / 1 on mass and torque, over the feasible rows only
    assert r.infeasible.to_dict() == {0: "peak torque 0.4549 N m > limit 0.45 N m at the output"}
    assert "1 infeasible, not ranked" in r.message
    none = rank(t.assign(**{"feasible [-]": [0.0, 0.0, np.nan]}), RankingWeights())
    assert not none.success and none.best is None and "no feasible configuration" in none.message
    assert none.infeasible[2] == "feasibility not computed"


def test_recommendation_never_names_an_infeasible_configuration():
    """The best score breaks the limit: the next feasible one is recommended and the reason is printed."""
    from fbl_cli.sweep.worker import ConfigurationResult
    from fbl_cli.output.sweep_store import summary_table
    from fbl_cli.output.sweep_text import recommendation

    why = "peak torque 0.4549 N m > limit 0.45 N m at the output (torque_limit read at the output)"
    rows = [("FRF-FF", 0.01, 0.4549, 0.0, why), ("RRR-RR", 0.2, 0.30, 1.0, ""), ("FFR-RR", 0.1, 0.25, 1.0, "")]
    results = [ConfigurationResult(f"k{i}", i, p, (), f"h{i}", True, "ok",
                                   {"rigid_mass [kg]": m, "peak_torque [N m]": tq, "residual_vibration [m]": 0.0,
                                    "feasible [-]": ok, "infeasible_reason [-]": reason})
               for i, (p, m, tq, ok, reason) in enumerate(rows)]
    table, ranking = summary_table(results, RankingWeights())
    assert ranking.best == 2 and table.loc[0, "rank [-]"] is pd.NA
    text = recommendation(table, ranking, RankingWeights(), rigid_mass_note(rigid_builds=False))
    assert text.splitlines()[0].startswith("recommended: FFR-RR  [k2]")
    assert f"FRF-FF  [k0]: {why}" in text and "not ranked, infeasible (1)" in text
    assert "agrees with the thesis" in text and "must be built rigid" in text
    other = recommendation(table, ranking, RankingWeights(), thesis_study=False)  # issue 16.6: another mechanism
    assert "agrees with the thesis" not in other and "the thesis chose FFR-RR for its own mechanism" in other
