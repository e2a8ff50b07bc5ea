"""The loop analysis done as the runs come back (fbl_cli.control.loop_queue, and analyse_loops' ``cache``): the same
table, message and Bode data as one analysis of every controller after the runs."""

import pandas as pd
import pytest
from small_study import small_study_dict

from fbl_cli.control import loop_analysis as la
from fbl_cli.control.loop_queue import LoopQueue
from fbl_cli.control.perturb import plant_study
from fbl_cli.control.run import ControllerRun, NominalSetup, prebuilt
from fbl_cli.dynamics.trim import operating_point
from fbl_cli.schema import Study


@pytest.fixture(scope="module")
def small():
    """The small six-bar with two controllers, their controllers built on it, and a rest near its target (the
    released plant's equilibrium under its holding torque there, as a bounded run ends)."""
    data = small_study_dict()
    data["control"] = {"duration": 0.12, "steps": [{"at": 0.0, "target": 0.3}, {"at": 0.06, "target": 0.0}],
                       "controllers": [{"name": "designed", "type": "designed"},
                                       {"name": "pd_coupler", "type": "pd", "feedback": "coupler"}]}
    study = Study.model_validate(data)
    setup = NominalSetup.of(study, study.pattern)
    built = {spec.name: prebuilt(setup, spec) for spec in study.control.controllers}
    op = operating_point(study, study.pattern, 0.3, None, setup.plant.reflected_inertia)
    assert op.success, op.message
    return study, setup, built, op.equilibrium.q.copy(), op.holding_torque


def _frames_equal(a, b) -> None:
    pd.testing.assert_frame_equal(a.to_frame(), b.to_frame(), check_exact=True)
    pd.testing.assert_frame_equal(a.bode_frame(), b.bode_frame(), check_exact=True)
    assert a.message == b.message and a.success == b.success and a.model_states == b.model_states


def test_controllers_analysed_one_at_a_time_into_a_cache_are_one_analysis(small):
    """analyse_loops with one controller at a time into one cache, then all of them: the table of one call
    without a cache, row for row and bit for bit, its pose labels included ("home" once a rest is given)."""
    study, setup, built, q, torque = small
    rests = {"designed": la.Rest(setup.plant.built, q, torque)}
    rotor = study.motor.reflected_inertia()
    whole = la.analyse_loops(study, study.pattern, built, rotor, rests=rests)
    outputs = tuple(dict.fromkeys(n for c in built.values() for n in c.measures))
    cache: dict = {}
    first = la.analyse_loops(study, study.pattern, {"pd_coupler": built["pd_coupler"]}, rotor, outputs=outputs,
                             cache=cache)
    assert {m.pose for m in first.margins} >= {"home/return"}  # no rest given: the toggle is the return
    la.analyse_loops(study, study.pattern, {"designed": built["designed"]}, rotor, rests=rests, outputs=outputs,
                     cache=cache)
    filled = len(cache)
    together = la.analyse_loops(study, study.pattern, built, rotor, rests=rests, cache=cache)
    assert len(cache) == filled  # nothing trimmed, linearised or analysed again
    _frames_equal(together, whole)
    assert next(m.pose for m in together.margins if m.controller == "pd_coupler") == "home"


@pytest.mark.parametrize("background", [True, False])
def test_the_queue_gives_the_analysis_after_every_run(small, background):
    """LoopQueue fed the runs as they end (in a thread, or all at once when asked) is analyse_loops of the
    controllers that ran, each with its rest; a run in error is left out, as one after the runs leaves it out."""
    study, setup, built, q, torque = small
    real = plant_study(study)
    runs = [ControllerRun("pd_coupler", "pd", True, "ran", rest=(q, torque)),
            ControllerRun("designed", "designed", False, "design: raised", status="error")]
    loops = LoopQueue(setup, built, setup.plant, real, background=background)
    for run in reversed(runs):  # the pool's order, not the study's
        loops.add(run)
    found = loops.result(runs)
    assert loops.failure == ""
    expected = la.analyse_loops(study, study.pattern, {"pd_coupler": built["pd_coupler"]},
                                study.motor.reflected_inertia(),
                                rests={"pd_coupler": la.Rest(setup.plant.built, q, torque)}, plant_study=real)
    _frames_equal(found, expected)
    assert {m.controller for m in found.margins} == {"pd_coupler"}
    assert LoopQueue(setup, built, setup.plant, real, background).result(runs[1:]) is None  # nothing ran
