"""Forward dynamics of generic mechanisms from initial conditions, against closed forms and energy balance."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.special import ellipk

from fbl_cli.dynamics.forward import run_forward_dynamics
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.dynamics.forward import initial_state, mechanical_energy
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism import build_generic
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
G = 9.81


def _hold(seconds: float) -> dict:
    """A reference that only sets the time span."""
    return {"start": 0.0, "segments": [{"target": 0.0, "duration": 0.0, "hold": seconds, "profile": "step"}]}


def _study(data: dict, initial: dict | None = None, **changes) -> Study:
    data = copy.deepcopy(data)
    data.pop("initial", None)
    if initial is not None:
        data["initial"] = initial
    data.update(changes)
    return Study.model_validate(data)


def _crossings(t: np.ndarray, x: np.ndarray, level: float) -> np.ndarray:
    """Times x falls through level, linearly interpolated."""
    d = x - level
    k = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0]
    return t[k] + (t[k + 1] - t[k]) * d[k] / (d[k] - d[k + 1])


# ----------------------------------------------------------------------------------- pendulum

def test_pendulum_released_from_horizontal_has_the_elliptic_period_and_keeps_its_energy():
    """studies/pendulum.yaml: released at rest from the horizontal, it swings to the other horizontal.

    Exact period T = 4 sqrt(J/(m g d)) K(k^2), k = sin(theta0/2), theta0 = pi/2: 1.072086 s.
    Generalized-alpha is second order: 1.7e-5 relative at h = 1 ms, 4.4e-6 at 0.5 ms (measured);
    the energy error oscillates without drift, at most 9.3e-6 J = 4.7e-5 m g d at 1 ms.
    """
    study = load_study(STUDIES / "pendulum.yaml")
    body = study.mechanism.bodies[0]
    d = np.hypot(*body.position)
    J = body.inertia + body.mass * d ** 2
    period = 4 * np.sqrt(J / (body.mass * G * d)) * ellipk(np.sin(np.pi / 4) ** 2)
    res = run_forward_dynamics(study)
    assert res.success, res.message
    assert res.start == "given" and res.adjusted == ()
    f = res.frame
    t, angle = f["time [s]"].to_numpy(), f["pivot_angle [rad]"].to_numpy()
    assert angle[0] == 0.0 and f["pivot_rate [rad/s]"].iloc[0] == 0.0  # at rest, horizontal
    bottom = _crossings(t, angle, -np.pi / 2)  # falling through the hanging pose, once a period
    assert len(bottom) == 2
    assert bottom[1] - bottom[0] == pytest.approx(period, rel=5e-5)
    energy = f["mechanical_energy [J]"].to_numpy()
    assert energy[0] == pytest.approx(0.0, abs=1e-15)  # at rest at the pivot's height
    assert np.max(np.abs(energy - energy[0])) < 1e-4 * body.mass * G * d
    assert angle.min() == pytest.approx(-np.pi, abs=1e-5)  # reaches the other horizontal, no higher


def test_equilibrium_start_reproduces_the_driverless_inverse_run():
    """No `initial` block, or `from: equilibrium`: today's start (static equilibrium, at rest) and trajectory."""
    raw = yaml.safe_load((STUDIES / "pendulum.yaml").read_text())
    raw["reference"] = _hold(0.3)
    before = run_inverse_dynamics(_study(raw))
    assert before.success
    for initial in (None, {"from": "equilibrium"}):
        res = run_forward_dynamics(_study(raw, initial))
        assert res.success and res.start == "equilibrium"
        for column in before.frame.columns.drop("motor_angle_reference [rad]"):
            np.testing.assert_array_equal(res.frame[column], before.frame[column])
    assert res.frame["pivot_angle [rad]"].to_numpy() == pytest.approx(-np.pi / 2, abs=1e-12)  # hangs still


# ------------------------------------------------------------------------------------ no gravity

def _rod(joints: list, initial: dict, position=(0.2, 0.0)) -> Study:
    return Study.model_validate({
        "name": "rod", "gravity": [0.0, 0.0], "reference": _hold(1.0),
        "mechanism": {"bodies": [{"name": "rod", "mass": 0.5, "inertia": 0.01, "position": list(position),
                                  "angle": 0.3}], "joints": joints},
        "initial": initial})


def test_free_rod_without_gravity_keeps_its_velocity_and_rate():
    """No joints, no loads: the centre moves in a straight line, the rotation grows linearly (exact)."""
    res = run_forward_dynamics(_rod([], {"from": "given", "bodies": {"rod": {"velocity": [0.3, -0.2],
                                                                             "rate": 4.0}}}, (0.0, 0.0)))
    assert res.success, res.message
    f = res.frame
    t = f["time [s]"].to_numpy()
    np.testing.assert_allclose(f["rod_rotation [rad]"], 4.0 * t, atol=1e-12)
    np.testing.assert_allclose(f["rod_x [m]"], 0.3 * t, atol=1e-12)
    np.testing.assert_allclose(f["rod_y [m]"], -0.2 * t, atol=1e-12)
    assert f["mechanical_energy [J]"].to_numpy() == pytest.approx(0.5 * 0.5 * 0.13 + 0.5 * 0.01 * 16.0, rel=1e-12)


def test_pinned_rod_without_gravity_keeps_its_joint_rate():
    """A rod spun about a pivot: the rate stays 4 rad/s (O(h^2): 2.3e-6 relative measured at 1 ms)."""
    res = run_forward_dynamics(_rod([{"name": "pivot", "type": "revolute", "body_i": "ground", "body_j": "rod",
                                      "at": [0.0, 0.0]}], {"from": "given", "joints": {"pivot": {"rate": 4.0}}}))
    assert res.success, res.message
    f = res.frame
    assert f["pivot_rate [rad/s]"].iloc[0] == pytest.approx(4.0, rel=1e-12)  # held exactly at the start
    np.testing.assert_allclose(f["pivot_rate [rad/s]"], 4.0, rtol=1e-5)
    np.testing.assert_allclose(f["pivot_angle [rad]"], 4.0 * f["time [s]"], rtol=1e-5, atol=1e-9)


def _slider(k: float, m: float, step: float) -> Study:
    """A block on a horizontal rail, on a spring from a ground point 0.1 m behind it, pulled out 0.05 m."""
    return Study.model_validate({
        "name": "slider", "gravity": [0.0, -9.81], "reference": _hold(0.5), "integrator": {"step": step},
        "mechanism": {
            "bodies": [{"name": "block", "mass": m, "inertia": 1e-3, "position": [0.0, 0.0]}],
            "joints": [{"name": "rail", "type": "prismatic", "body_i": "ground", "body_j": "block",
                        "at": [0.0, 0.0], "axis": [1.0, 0.0]}],
            "springs": [{"name": "spring", "type": "translational", "body_i": "ground", "point_i": [-0.1, 0.0],
                         "body_j": "block", "point_j": [0.0, 0.0], "stiffness": k}]},
        "initial": {"from": "given", "joints": {"rail": {"value": 0.05}}}})


def test_slider_on_a_spring_oscillates_as_x0_cos_wt():
    """Released 0.05 m out: x = x0 cos(sqrt(k/m) t), converging at second order in the step.

    Measured: 1.69e-5 m largest error at h = 1 ms, 6.8e-7 m at 0.2 ms (25x for 5x: second order);
    energy within 7.2e-6 of its start at 1 ms.
    """
    k, m = 200.0, 0.5
    errors = []
    for step in (1e-3, 2e-4):
        res = run_forward_dynamics(_slider(k, m, step))
        assert res.success, res.message
        f = res.frame
        exact = 0.05 * np.cos(np.sqrt(k / m) * f["time [s]"].to_numpy())
        errors.append(np.max(np.abs(f["rail_slide [m]"].to_numpy() - exact)))
        energy = f["mechanical_energy [J]"].to_numpy()
        assert energy[0] == pytest.approx(0.5 * k * 0.05 ** 2, rel=1e-12)  # the spring's; gravity does no work
        assert np.max(np.abs(energy - energy[0])) < 1e-5 * energy[0]
    assert errors[0] < 2e-5
    assert errors[1] < errors[0] / 20  # second order: 25x smaller for a 5x smaller step


def test_mechanical_energy_counts_every_potential():
    """Hand-computed energy at one state: kinetic, gravity, rotational and translational springs, a torque."""
    raw = yaml.safe_load((STUDIES / "pendulum.yaml").read_text())
    raw["mechanism"]["springs"] = [
        {"name": "twist", "type": "rotational", "joint": "pivot", "stiffness": 2.0},
        {"name": "pull", "type": "translational", "body_i": "ground", "point_i": [0.2, 0.3],
         "body_j": "bob", "point_j": [0.2, 0.0], "stiffness": 50.0, "rest": 0.25}]
    raw["mechanism"]["torques"] = [{"name": "push", "body": "bob", "value": 0.7}]
    model = build_generic(_study(raw)).model
    th, w = -0.4, 1.5  # bob turned about the pivot, spinning
    q = np.array([0.2 * np.cos(th), 0.2 * np.sin(th), th])
    v = np.array([-0.2 * np.sin(th) * w, 0.2 * np.cos(th) * w, w])
    J = 1e-4 + 0.1 * 0.04
    stretch = np.hypot(q[0] - 0.2, q[1] - 0.3) - 0.25
    expected = 0.5 * J * w ** 2 + 0.1 * G * q[1] + 0.5 * 2.0 * th ** 2 + 0.5 * 50.0 * stretch ** 2 - 0.7 * th
    assert mechanical_energy(model, q, v)[0] == pytest.approx(expected, rel=1e-12)


# ------------------------------------------------------------------------- closing the loops

def _free_fourbar() -> dict:
    raw = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    raw["mechanism"]["drivers"] = []
    raw["reference"] = _hold(0.05)
    return raw


def _rocker_angle(crank: float) -> float:
    """O4_angle of the four-bar (0 in the build pose) for O2_angle = crank, open branch, by circle intersection.

    The lengths are those between the study's joint points, which close exactly in the build pose.
    """
    A0, B0, O4 = np.array([0.0, 0.05]), np.array([0.166296, 0.118888]), np.array([0.15, 0.0])
    coupler, rocker = np.linalg.norm(B0 - A0), np.linalg.norm(B0 - O4)
    A = 0.05 * np.array([np.cos(np.pi / 2 + crank), np.sin(np.pi / 2 + crank)])
    d = np.linalg.norm(O4 - A)
    a = (coupler ** 2 - rocker ** 2 + d ** 2) / (2 * d)
    e = (O4 - A) / d
    B = A + a * e + np.sqrt(coupler ** 2 - a ** 2) * np.array([-e[1], e[0]])  # left of A -> O4: B above
    angle = lambda p: np.arctan2(p[1] - O4[1], p[0] - O4[0])
    return angle(B0) - angle(B)  # joint O4 measures theta_ground - theta_rocker


def _start(study: Study):
    ref = Reference.from_schema(study.reference)
    built = build_generic(study, ref)
    return built, initial_state(study, built, ref)


def _joint(built, state, name: str, rate: bool = False) -> float:
    from fbl_cli import multibody as mb
    sensor = mb.JointAngle(name, joint=name, rate=True) if rate else \
        next(s for s in built.sensors if s.name == f"{name}_angle")
    return sensor.value(built.model, state.q, state.v, np.zeros(built.model.n_constraints))


def test_one_joint_of_a_four_bar_is_held_and_the_loop_closes_as_the_closed_form():
    built, state = _start(_study(_free_fourbar(), {"from": "given", "joints": {"O2": {"value": 0.5,
                                                                                         "rate": 2.0}}}))
    assert state.success and state.adjusted == ()
    assert _joint(built, state, "O2") == pytest.approx(0.5, abs=1e-12)
    assert _joint(built, state, "O4") == pytest.approx(_rocker_angle(0.5), abs=1e-9)
    ratio = (_rocker_angle(0.5 + 1e-6) - _rocker_angle(0.5 - 1e-6)) / 2e-6  # velocity ratio, finite difference
    assert _joint(built, state, "O2", rate=True) == pytest.approx(2.0, rel=1e-12)
    assert _joint(built, state, "O4", rate=True) == pytest.approx(2.0 * ratio, rel=1e-6)


def test_joint_values_the_loop_forbids_are_adjusted_and_reported():
    """O2 and O4 both given, inconsistently: O2 (first) is held, O4 moves to what the loop allows, and says so."""
    initial = {"from": "given", "joints": {"O2": {"value": 0.5, "rate": 2.0}, "O4": {"value": 0.3, "rate": 1.0}}}
    built, state = _start(_study(_free_fourbar(), initial))
    assert state.success
    rocker = _rocker_angle(0.5)
    assert _joint(built, state, "O2") == pytest.approx(0.5, abs=1e-12)
    assert _joint(built, state, "O4") == pytest.approx(rocker, abs=1e-9)
    assert len(state.adjusted) == 2
    value, rate = state.adjusted
    assert value.startswith("initial.joints.O4.value: given 0.3 rad")
    assert f"moved by {abs(0.3 - rocker):.3g} rad" in value
    assert rate.startswith("initial.joints.O4.rate: given 1 rad/s")
    res = run_forward_dynamics(_study(_free_fourbar(), initial))
    assert res.success and res.adjusted == state.adjusted
    assert res.stats["max_constraint_residual [m]"] < 1e-9


def test_consistent_redundant_values_are_not_reported():
    """O4 given at the value the loop gives for O2 (to 1e-9): held to within the tolerance, nothing reported."""
    initial = {"from": "given", "joints": {"O2": {"value": 0.5}, "O4": {"value": float(_rocker_angle(0.5))}}}
    _, state = _start(_study(_free_fourbar(), initial))
    assert state.success and state.adjusted == ()


def test_body_pose_off_the_loop_is_projected_onto_it_and_reported():
    initial = {"from": "given", "bodies": {"coupler": {"position": [0.09, 0.08]}}}
    built, state = _start(_study(_free_fourbar(), initial))
    assert state.success
    k = 3 * built.model.body_index("coupler")
    moved = np.hypot(state.q[k] - 0.09, state.q[k + 1] - 0.08)
    assert moved > 1e-3
    assert len(state.adjusted) == 1 and state.adjusted[0].startswith("initial.bodies.coupler.position")
    assert f"moved by {moved:.3g} m" in state.adjusted[0]
    # the start is a pose of the four-bar: O4 follows O2 as the closed form says
    assert _joint(built, state, "O4") == pytest.approx(_rocker_angle(_joint(built, state, "O2")), abs=1e-9)
