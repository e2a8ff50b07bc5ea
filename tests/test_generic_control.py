"""`fbl control` on generic studies (control/generic.py, the rigid table ``rigid.tabulate_joint``, the plant
``plant.build_joint_plant``), each figure against a reference computed here, with nothing of fbl in it:

- the flexible arm's rigid inertia about the hub, m L^2/3 + hub, and its gravity torque m g L/2 cos(q);
- the crank-rocker four-bar's rocker and joint-B angles, J(q) and V'(q) from its closed-form kinematics (circle
  intersection, velocities by central differences of the closed-form positions);
- the PD on the rigid arm against the continuous closed loop J s^2 q = Kp (r - q) - Kd N s/(s + N) q (the
  second-order wn = sqrt(Kp/J), zeta = Kd/(2 sqrt(Kp J)) as N -> infinity);
- the tip's ringing after a move under a stiff PD against Euler-Bernoulli beam theory: a beam pinned at a hub
  of inertia J_h held by a rotational spring Kp, free at the tip (its characteristic determinant);
- the branch check: the four-bar's crossed branch (the other circle intersection) is flagged;
- the linear plant PD-LQR designs on: the beam pinned on a free hub (beam theory).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner
from scipy import signal
from scipy.optimize import brentq

from fbl_cli.cli.main import main
from fbl_cli.control.generic import (generic_metrics, joint_operating_point, joint_plant, joint_tables,
                                     run_generic_control)
from fbl_cli.control.rigid import tabulate_joint
from fbl_cli.schema.control import PDController, PDLQRController
from fbl_cli.schema.load import load_study

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "studies" / "flexible_arm.yaml"
FOURBAR = ROOT / "studies" / "fourbar_control.yaml"
L, EI, RHO_A, J_HUB = 10.0, 14000.0, 1.2, 20.0  # the arm as the study gives it
ROTOR = 5.0e-3 * 100.0 ** 2  # the arm study's rotor_inertia * gear_ratio^2 [kg m^2]
O2, O4 = np.array([0.0, 0.0]), np.array([0.15, 0.0])  # the four-bar's ground pivots
A0, B0 = np.array([0.0, 0.05]), np.array([0.166296, 0.118888])  # its build pose


def _runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def _with_control(study, **update):
    return study.model_copy(update={"control": study.control.model_copy(update=update)})


# --- the rigid table ---------------------------------------------------------------------------------------


def test_arm_rigid_inertia_is_m_l2_over_3_plus_the_hub():
    table = tabulate_joint(load_study(ARM), "hub", -1.0, 2.0)
    assert table.success, table.message
    q = np.linspace(-0.9, 1.9, 7)
    assert table.inertia(q) == pytest.approx(RHO_A * L * L ** 2 / 3 + J_HUB, rel=1e-9)
    assert np.max(np.abs(table.gravity_torque(q))) < 1e-9  # the study's plane is horizontal


def test_arm_rigid_gravity_torque_is_m_g_l_over_2_cos_q():
    arm = load_study(ARM)
    table = tabulate_joint(arm.model_copy(update={"gravity": (0.0, -9.81)}), "hub", -1.0, 2.0, ("tip_y",))
    q = np.linspace(-0.9, 1.9, 7)
    weight = RHO_A * L * 9.81  # the hub's 5 kg sits on the axis
    assert table.gravity_torque(q) == pytest.approx(weight * L / 2 * np.cos(q), rel=1e-6)
    assert table.potential(q) == pytest.approx(weight * L / 2 * np.sin(q), rel=1e-6, abs=1e-9)
    assert table.at("tip_y", q) == pytest.approx(L * np.sin(q), rel=1e-9, abs=1e-12)


def _circle_b(a: np.ndarray, branch: float) -> np.ndarray:
    """Joint B of the four-bar with A at ``a``: the intersection of |B - A| = 0.18 and |B - O4| = 0.12 on the
    side ``branch`` (+1 or -1) of the line A -> O4."""
    b, c = np.linalg.norm(B0 - A0), np.linalg.norm(B0 - O4)
    d = np.linalg.norm(O4 - a)
    along = (b ** 2 - c ** 2 + d ** 2) / (2 * d)
    e = (O4 - a) / d
    return a + along * e + branch * math.sqrt(b ** 2 - along ** 2) * np.array([-e[1], e[0]])


def _fourbar_pose(q: float, branch: float = None):
    """(A, B) at crank angle q from the build pose, on the build pose's branch unless ``branch`` is given."""
    a = 0.05 * np.array([math.cos(math.pi / 2 + q), math.sin(math.pi / 2 + q)])
    if branch is None:
        branch = 1.0 if np.linalg.norm(_circle_b(A0, 1.0) - B0) < 1e-5 else -1.0
    return a, _circle_b(a, branch)


def _angle(p, r):
    return math.atan2(r[1] - p[1], r[0] - p[0])


def _fourbar_closed_form(q: float, masses: dict, h: float = 1e-6):
    """Rocker angle and joint-B angle from the build pose, J(q) and V'(q) from the closed-form kinematics:
    J = sum m |v_c|^2 + I w^2, V' = d/dq sum m g y_c, rates per unit crank rate by central differences."""
    def centres(x):
        a, b = _fourbar_pose(x)
        return {"crank": (a / 2, _angle(O2, a)), "coupler": ((a + b) / 2, _angle(a, b)),
                "rocker": ((O4 + b) / 2, _angle(O4, b))}
    up, down, here = centres(q + h), centres(q - h), centres(q)
    J = V = 0.0
    for name, (m, inertia) in masses.items():
        v = (up[name][0] - down[name][0]) / (2 * h)
        w = (up[name][1] - down[name][1]) / (2 * h)
        J += m * float(v @ v) + inertia * w ** 2
        V += m * 9.81 * v[1]
    rocker0, coupler0 = _angle(O4, B0), _angle(A0, B0)
    rocker, coupler = here["rocker"][1], here["coupler"][1]
    return rocker - rocker0, (rocker - coupler) - (rocker0 - coupler0), J, V


def _fourbar_masses(study) -> dict:
    """(mass, inertia) of each link of the study's rigid version (one body per link), the crank's without the
    rotor's J N^2: what ``_fourbar_closed_form`` takes."""
    rigid = joint_plant(study.model_copy(update={"mechanism": study.mechanism.with_pattern("RRR")})).built.model
    masses = {b.name: (b.mass, b.inertia) for b in rigid.bodies}  # one body per rigid link
    assert set(masses) == {"crank", "coupler", "rocker"}
    masses["crank"] = (masses["crank"][0], masses["crank"][1] - study.motor.reflected_inertia())  # the rotor's
    return masses


def _fourbar_slopes(q: float, masses: dict, h: float = 1e-4) -> tuple[float, float]:
    """(V''(q) [N m/rad], d rocker/dq [-]) of the closed-form four-bar, by central differences."""
    (r_up, _, _, v_up), (r_dn, _, _, v_dn) = (_fourbar_closed_form(q + x, masses) for x in (h, -h))
    return (v_up - v_dn) / (2 * h), (r_up - r_dn) / (2 * h)


def test_fourbar_rigid_table_matches_the_closed_form_kinematics():
    study = load_study(FOURBAR)
    table = joint_tables(study)
    masses = _fourbar_masses(study)
    for q in (-0.25, 0.0, 0.4, 0.9, 1.25):
        rocker, b_angle, J, V = _fourbar_closed_form(q, masses)
        assert table.at("O4_angle", q) == pytest.approx(rocker, abs=2e-6)
        assert table.at("B_angle", q) == pytest.approx(b_angle, abs=2e-6)
        assert table.at("coupler_angle", q) == pytest.approx(rocker, abs=2e-6)  # control.sensor, as read
        assert table.inertia(q) == pytest.approx(J, rel=1e-5)
        assert table.gravity_torque(q) == pytest.approx(V, rel=1e-5, abs=1e-8)


# --- the closed loop ---------------------------------------------------------------------------------------


def test_pd_on_the_rigid_arm_is_the_closed_form_loop():
    """Arm rigid, one step 0 -> 1 rad, PD on the hub angle (derivative on the measurement, filter N): the run
    against the continuous loop q/r = Kp (s + N) / (J s^3 + J N s^2 + (Kd N + Kp) s + Kp N), J = 420 + 50."""
    arm = load_study(ARM)
    pd_spec = arm.control.controllers[0].model_copy(update={"derivative_filter": 20.0})
    study = arm.model_copy(update={"mechanism": arm.mechanism.with_pattern("R"),
                                   "integrator": arm.integrator.model_copy(update={"step": 1e-3})})
    study = _with_control(study, controllers=(pd_spec,), steps=arm.control.steps[:1], duration=8.0)
    plant = joint_plant(study)
    J = RHO_A * L ** 3 / 3 + J_HUB + ROTOR
    assert plant.motor_link_inertia() + plant.reflected_inertia == pytest.approx(J, rel=1e-12)
    run = run_generic_control(study).runs[0]
    assert run.status == "ok", run.reason
    t = run.frame["time [s]"].to_numpy(float)
    q = run.frame["motor_angle [rad]"].to_numpy(float)
    kp, kd, N = pd_spec.kp, pd_spec.kd, pd_spec.derivative_filter
    _, closed = signal.step(signal.lti([kp, kp * N], [J, J * N, kd * N + kp, kp * N]), T=t)
    assert np.max(np.abs(q - closed)) < 6e-3  # the sampled loop (1 ms) against the continuous one
    overshoot = 100 * (closed.max() - 1.0)
    assert run.metrics["step1_overshoot [%]"] == pytest.approx(overshoot, abs=0.6)
    wn, zeta = math.sqrt(kp / J), kd / (2 * math.sqrt(kp * J))  # the N -> infinity limit: 1 rad/s, 0.5
    assert (wn, zeta) == pytest.approx((1.0, 0.5))
    assert overshoot == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), abs=1.5)


def hub_spring_roots(J: float, k: float, count: int) -> np.ndarray:
    """Natural frequencies [rad/s] of a uniform beam pinned at a hub of inertia J held by a rotational spring k,
    free at the tip: phi = A (cosh - cos) + B sinh + D sin (beta x), phi(0) = 0; the hub
    EI phi''(0) = (k - J w^2) phi'(0); the free tip phi''(L) = phi'''(L) = 0."""
    def det(w):
        b = (w * w * RHO_A / EI) ** 0.25
        x, stiff = b * L, k - J * w * w
        return np.linalg.det(np.array([[2 * EI * b * b, -stiff * b, -stiff * b],
                                       [math.cosh(x) + math.cos(x), math.sinh(x), -math.sin(x)],
                                       [math.sinh(x) - math.sin(x), math.cosh(x), -math.cos(x)]]))
    ws = np.linspace(0.2, 40.0, 4000)
    v = [det(w) for w in ws]
    roots = [brentq(det, ws[i], ws[i + 1]) for i in range(len(ws) - 1) if np.sign(v[i]) != np.sign(v[i + 1])]
    return np.array(roots[:count])


def test_hub_spring_roots_reach_the_clamped_and_pinned_free_beams():
    """The reference itself: k = 0, J = 0 is the pinned-free beam (beta L 3.9266), J -> infinity clamped-free."""
    scale = math.sqrt(EI / (RHO_A * L ** 4))
    assert hub_spring_roots(0.0, 0.0, 1)[0] == pytest.approx(3.926602 ** 2 * scale, rel=1e-5)
    assert hub_spring_roots(1e9, 0.0, 1)[0] == pytest.approx(1.875104 ** 2 * scale, rel=1e-5)


def test_tip_rings_down_at_the_beam_frequency_after_a_move():
    """Flexible arm, stiff PD (Kp 4700, Kd 300), 0 -> 0.1 rad: after the move the tip's deflection from the hub's
    line rings at the first mode of the beam on a hub of J_hub + rotor held by Kp (2.485 rad/s), and decays."""
    arm = load_study(ARM)
    stiff = PDController(name="stiff", kp=4700.0, kd=300.0, derivative_filter=200.0, derivative_on="measurement",
                         gravity_compensation="none")
    study = _with_control(arm, controllers=(stiff,), duration=12.0,
                          steps=(arm.control.steps[0].model_copy(update={"target": 0.1}),))
    run = run_generic_control(study).runs[0]
    assert run.success, run.message
    f = run.frame
    t, hub = f["time [s]"].to_numpy(float), f["motor_angle [rad]"].to_numpy(float)
    tip = -f["tip_x [m]"].to_numpy(float) * np.sin(hub) + f["tip_y [m]"].to_numpy(float) * np.cos(hub)
    after = t > 4.0
    ring = tip[after] - tip[after].mean()
    crossings = t[after][1:][np.sign(ring[1:]) != np.sign(ring[:-1])]
    measured = math.pi / float(np.mean(np.diff(crossings)))
    expected = hub_spring_roots(J_HUB + ROTOR, stiff.kp, 1)[0]
    assert expected == pytest.approx(2.485, abs=2e-3)
    assert measured == pytest.approx(expected, rel=0.01)  # 10 LPM units, damped by Kd
    half = len(ring) // 2
    assert np.max(np.abs(ring[half:])) < 0.7 * np.max(np.abs(ring[:half]))


def _damped_arm(alpha: float):
    arm = load_study(ARM)
    links = tuple(x.model_copy(update={"damping": alpha}) for x in arm.mechanism.links)
    return arm.model_copy(update={"mechanism": arm.mechanism.model_copy(update={"links": links})})


def _pd_lqr(study, **update):
    base = study.control.controllers[0]
    spec = PDLQRController(name="pd_lqr", **{**base.model_dump(exclude={"type", "name"}), "operating_angle": 0.5,
                                              "outputs": ("motor_angle", "arm_tip_deflection"), **update})
    return _with_control(study, controllers=(base, spec))


def test_pd_lqr_linearisation_of_the_arm_is_the_beam_on_a_free_hub():
    """The generic plant PD-LQR designs on, released at the hub (lightly damped): its lowest poles are the rigid
    rotation (a double pole at 0) and the pinned-free beam on a hub of J_hub + rotor (beam theory)."""
    op = joint_operating_point(_damped_arm(1e-4), 0.5, ["motor_angle", "arm_tip_deflection"])
    assert op.success, op.message
    poles = np.linalg.eigvals(np.asarray(op.linear.state_space().A))
    assert np.sum(np.abs(poles) < 1e-4) == 2
    frequencies = np.sort(np.abs(poles.imag[poles.imag > 1e-3]))[:2]
    assert frequencies == pytest.approx(hub_spring_roots(J_HUB + ROTOR, 0.0, 2), rel=1e-2)  # 0.07 %, 0.8 %


def test_pd_lqr_on_the_damped_arm_runs_and_damps_the_tip():
    runs = run_generic_control(_pd_lqr(_damped_arm(1e-3), order=4)).runs
    assert runs[1].status in ("ok", "degraded") and runs[1].success, runs[1].message  # bounded to the end
    assert runs[1].metrics["linear_closed_loop_stable [-]"]
    assert runs[1].metrics["peak_deflection_arm [m]"] < 0.6 * runs[0].metrics["peak_deflection_arm [m]"]


def test_pd_lqr_on_the_undamped_arm_says_why_in_one_line():
    """Every mode of the undamped arm is neutral: nothing for the balanced reduction to reduce."""
    run = run_generic_control(_pd_lqr(load_study(ARM), order=4)).runs[1]
    assert run.status == "error" and "no stable part to reduce" in run.reason and "\n" not in run.reason


# --- PD-LQR on the four-bar: why it runs away (README, generic control) ------------------------------------

FOURBAR_OUTPUTS = ("motor_angle", "coupler_angle", "coupler_mid_deflection")


def _fourbar_lqr(study, operating_angle: float = 0.5, outputs=FOURBAR_OUTPUTS, state_weight: float = 1e-9):
    """The four-bar's crank PD (the study's pd_crank) with an LQR and Kalman estimator on top."""
    pd_spec = study.control.controllers[0]
    return PDLQRController(name="lqr", **{**pd_spec.model_dump(exclude={"type", "name"}), "outputs": outputs,
                                          "operating_angle": operating_angle, "state_weight": state_weight,
                                          "sample_time": 5e-4})


def _fourbar_loop(study, spec, steps, duration: float, zero_gain: bool = False):
    """Run ``spec`` (a PD or PD-LQR) closed loop on the four-bar from its build pose; the PD-LQR's estimate
    x_hat[k|k] at each sample is recorded. Returns (frame, estimates, controller, trajectory)."""
    from fbl_cli.control.closed_loop import simulate_closed_loop
    from fbl_cli.control.controllers import step_reference
    from fbl_cli.control.generic import _controller
    from fbl_cli.control.plant import Actuator
    from fbl_cli.control.run import RUNAWAY, with_sample_time
    from fbl_cli.multibody import SolverOptions

    spec = with_sample_time(spec, study)
    cfg, tables, plant = study.control, joint_tables(study), joint_plant(study)
    limit = Actuator(study.motor, cfg.command, cfg.command_filter).limit
    ref = step_reference(steps)
    ctl = _controller(spec, study, tables, ref, plant, limit, {})
    estimates = []
    if spec.type == "pd_lqr":
        if zero_gain:  # the LQR's gain and feedforward set to zero: what is left must be the PD
            ctl.regulator.K[:] = 0.0
            ctl.regulator.Nu[:] = 0.0
        update = ctl.regulator.update

        def recorded(dy, du, r=0.0):
            out = update(dy, du, r)
            estimates.append(ctl.regulator.state.copy())
            return out
        ctl.regulator.update = recorded
    res = simulate_closed_loop(plant, ctl, Actuator(study.motor, cfg.command, cfg.command_filter),
                               lambda t: float(ref.evaluate(float(t))[0]), duration,
                               SolverOptions.of(study.integrator), bounds={"motor_angle": RUNAWAY})
    assert res.success, res.message
    return res.to_frame(plant), np.array(estimates), ctl, res.trajectory


def _reduced_state(study, spec, trajectory):
    """The reduced model's state of the plant's trajectory: the balanced reduction's ``left`` on the full linear
    model's state [z, z'] at the operating point, z = N^T (q - q_op) (N the linearisation's orthonormal basis)."""
    from fbl_cli.control.pd_lqr import reduced_plant

    red = reduced_plant(study, "", spec, study.motor.reflected_inertia())[4]
    op = joint_operating_point(study, spec.operating_angle, list(spec.outputs))
    N, q_op = op.linear.basis, op.equilibrium.q
    return np.array([red.left @ np.r_[N.T @ (q - q_op), N.T @ v] for q, v in zip(trajectory.q, trajectory.v)])


def test_fourbar_pd_lqr_with_zero_lqr_gain_is_the_pd_sample_by_sample():
    """With K = 0 the PD-LQR's PD part, gravity compensation, sensors and sample clock are the plain PD's: the
    two loops give the same torque and motor angle at every sample, bit for bit (no offset from the operating
    point, no sensor on the wrong channel)."""
    study = load_study(FOURBAR)
    steps = study.control.steps[:1]
    pd_frame = _fourbar_loop(study, study.control.controllers[0], steps, 0.3)[0]
    lqr_frame = _fourbar_loop(study, _fourbar_lqr(study), steps, 0.3, zero_gain=True)[0]
    assert len(lqr_frame) == len(pd_frame) == 601
    for col in ("applied_torque [N m]", "command [-]", "motor_angle [rad]", "coupler_mid_deflection [m]"):
        np.testing.assert_array_equal(lqr_frame[col].to_numpy(), pd_frame[col].to_numpy(), err_msg=col)
    assert np.all(lqr_frame["lqr [N m]"].to_numpy() == 0.0)


def test_fourbar_linear_model_at_the_operating_point_is_the_closed_form_four_bar():
    """The model PD-LQR designs on, released at the crank: its slow poles are +-sqrt(-V''/J) and its static
    gains q/T = 1/V'', rocker/T = (d rocker/dq)/V'' of the closed-form rigid four-bar (V'' and d rocker/dq by
    central differences of the closed form, J with the rotor), and the mid-span deflection's static gain is the
    nonlinear statics' finite difference (trims at q +- h, their holding torques)."""
    study = load_study(FOURBAR)
    masses = _fourbar_masses(study)
    for q in (0.0, 0.5, 1.0):
        op = joint_operating_point(study, q, list(FOURBAR_OUTPUTS))
        A, B, C = op.linear.state_matrices()[:3]
        J = _fourbar_closed_form(q, masses)[2] + study.motor.reflected_inertia()
        stiffness, ratio = _fourbar_slopes(q, masses)
        assert stiffness < 0  # the crank points up: gravity tips the released four-bar over
        poles = np.linalg.eigvals(A)
        slow = np.sort(poles[np.abs(poles) < 100].real)
        assert slow == pytest.approx([-math.sqrt(-stiffness / J), math.sqrt(-stiffness / J)], rel=1e-4)
        static = -(C @ np.linalg.solve(A, B))[:, 0]
        assert static[0] == pytest.approx(1 / stiffness, rel=1e-4)
        assert static[1] == pytest.approx(ratio / stiffness, rel=1e-4)
        mid = []
        for x in (q + 1e-3, q - 1e-3):
            plant = joint_plant(study, x)
            sensor = next(s for s in plant.built.sensors if s.name == "coupler_mid_deflection")
            mid.append((sensor.value(plant.built.model, plant.q0, 0 * plant.q0, plant.multipliers),
                        plant.holding_torque))
        assert static[2] == pytest.approx((mid[0][0] - mid[1][0]) / (mid[0][1] - mid[1][1]), rel=1e-3)


def test_fourbar_reduced_model_keeps_the_static_compliance():
    """The balanced reduction PD-LQR designs on (10 states -> 4: the unstable rigid pole kept exactly, the stable
    rigid pole and the first bending pair balanced): its static gain from the crank torque is the closed-form
    four-bar's compliance 1/V'' at q = 0.5 to 2e-4 (the rocker's (d rocker/dq)/V'' too), each channel's error is
    within the H-infinity bound 2 sum of the discarded Hankel values, and untruncated it is the full model's."""
    from fbl_cli.control.pd_lqr import reduced_plant

    study = load_study(FOURBAR)
    masses = _fourbar_masses(study)
    stiffness, ratio = _fourbar_slopes(0.5, masses)

    def static(m):
        A, B, C, D = (np.asarray(x) for x in (m.A, m.B, m.C, m.D))
        return (D - C @ np.linalg.solve(A, B))[:, 0]

    spec = _fourbar_lqr(study)
    full, red = reduced_plant(study, "", spec, study.motor.reflected_inertia())[3:]
    assert (full.nstates, red.reduced.nstates, red.unstable_order) == (10, 4, 1)
    reduced = static(red.reduced)
    assert reduced[:2] == pytest.approx([1 / stiffness, ratio / stiffness], rel=2e-4)
    assert np.all(np.abs(reduced - static(full)) <= red.error_bound)
    whole = reduced_plant(study, "", spec.model_copy(update={"order": 10}), study.motor.reflected_inertia())[4]
    assert static(whole.reduced) == pytest.approx(static(full), rel=1e-8)


def test_fourbar_kalman_estimate_is_the_reduced_state_on_a_small_step():
    """A 0.02 rad step about the operating point (q = 0, the build pose), the LQR gain zero: the estimator's
    rigid-mode states (the stable rigid pole and the unstable one kept exactly) follow the reduced state of
    the plant's own trajectory to 3 % of their size."""
    study = load_study(FOURBAR)
    spec = _fourbar_lqr(study, operating_angle=0.0)
    steps = (study.control.steps[0].model_copy(update={"target": 0.02}),)
    _, est, _, traj = _fourbar_loop(study, spec, steps, 0.15, zero_gain=True)
    true = _reduced_state(study, spec, traj)
    rigid = slice(2, 4)  # kept stable states: the first bending pair (1344 rad/s), then the rigid pole -5.35
    after = slice(10, None)  # the first samples: the estimator starting from the prior
    size = np.max(np.abs(true[after, rigid]), axis=0)
    assert np.all(np.max(np.abs(est[after, rigid] - true[after, rigid]), axis=0) < 0.03 * size)


def test_fourbar_coupler_deflection_is_the_quasi_static_beam_under_its_velocity_squared_load():
    """The deflection PD-LQR's estimator reads, against Euler-Bernoulli: over the crank PD's 1 rad step the coupler's
    mid-span deflection is the quasi-static pinned-pinned beam (mid-span deflection 5 L^4 / (384 EI) times the mean
    of a load linear along it) under gravity and the rigid four-bar's transverse acceleration at its midpoint,
    (d mid/dq) q'' + (d^2 mid/dq^2) q'^2 (closed-form kinematics); the q'^2 part, which no linearisation about rest
    holds, reaches 14 um at the peak rate (23 rad/s) against the 6.4 um gravity sag, and leaving it out makes the
    error 4x larger."""
    study = load_study(FOURBAR)
    pd_spec = study.control.controllers[0]
    frame = _fourbar_loop(study, pd_spec, study.control.steps[:1], 0.3)[0]
    t, q, rate = (frame[c].to_numpy(float) for c in ("time [s]", "motor_angle [rad]", "motor_rate [rad/s]"))
    measured = frame["coupler_mid_deflection [m]"].to_numpy(float)
    link = next(x for x in study.mechanism.links if x.name == "coupler")
    L = float(np.linalg.norm(B0 - A0))
    rho_a, EI = link.density * link.width * link.thickness, link.youngs_modulus * link.thickness * link.width ** 3 / 12
    k = 5 * L ** 4 * rho_a / (384 * EI)  # [m per m/s^2 of mean transverse load per unit mass]

    def midpoint(x):
        a, b = _fourbar_pose(x)
        return (a + b) / 2

    h, gravity, inertial, centripetal = 1e-4, [], [], []
    for x in q:
        a, b = _fourbar_pose(x)
        normal = np.array([a[1] - b[1], b[0] - a[0]]) / L
        first = (midpoint(x + h) - midpoint(x - h)) / (2 * h)
        second = (midpoint(x + h) - 2 * midpoint(x) + midpoint(x - h)) / h ** 2
        gravity.append(k * -9.81 * normal[1])
        inertial.append(-k * first @ normal)
        centripetal.append(-k * second @ normal)
    gravity, inertial, centripetal = (np.array(v) for v in (gravity, inertial, centripetal))
    acceleration = np.gradient(rate, t)
    beam = gravity + inertial * acceleration + centripetal * rate ** 2
    assert measured[0] == pytest.approx(gravity[0], rel=0.05)  # the sag at rest: 4 LPM units against the beam
    peak = int(np.argmax(np.abs(rate)))
    assert rate[peak] == pytest.approx(23.3, abs=0.5)
    assert centripetal[peak] * rate[peak] ** 2 > 2 * abs(gravity[peak])
    error = np.sqrt(np.mean((measured - beam) ** 2))
    assert error < 0.2 * np.std(measured)  # 0.69 um against 4.85 um; the rest is the 214 Hz ringing
    assert np.sqrt(np.mean((measured - beam + centripetal * rate ** 2) ** 2)) > 4 * error


def test_fourbar_kalman_estimate_misreads_the_fast_move_through_the_deflection():
    """Why PD-LQR runs away on the four-bar (README): mid-move on the 1 rad step (crank at 11 rad/s, 23 at most) the
    coupler's mid-span deflection carries a velocity-squared (centripetal) part that the linear model about
    rest has not; the estimator, trusting that channel, gets the unstable rigid state's sign wrong, so the
    LQR's (near-zero Q: mirror-image) feedback on it pushes with the motion. Measuring the angles alone, the
    estimate is the reduced state of the trajectory to 5 %."""
    study = load_study(FOURBAR)
    steps = study.control.steps[:1]
    estimates = {}
    for outputs in (FOURBAR_OUTPUTS, FOURBAR_OUTPUTS[:2]):
        spec = _fourbar_lqr(study, outputs=outputs)
        frame, est, _, traj = _fourbar_loop(study, spec, steps, 0.05, zero_gain=True)
        estimates[outputs] = est[-1, -1], _reduced_state(study, spec, traj)[-1, -1]
    assert frame["motor_rate [rad/s]"].iloc[-1] > 10.0
    with_deflection, angles_only = estimates[FOURBAR_OUTPUTS], estimates[FOURBAR_OUTPUTS[:2]]
    assert angles_only[0] == pytest.approx(angles_only[1], rel=0.05)
    assert np.sign(with_deflection[0]) == -np.sign(with_deflection[1])


@pytest.fixture(scope="module")
def fourbar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fourbar") / "control"
    result = _runner().invoke(main, ["control", str(FOURBAR), "-o", str(out), "-j", "1", "-q"])
    return result, out


def test_fbl_control_runs_the_fourbar_end_to_end(fourbar_run):
    result, out = fourbar_run
    assert result.exit_code == 0, result.output
    summary = pd.read_csv(out / "control_summary.csv")
    assert list(summary["controller"]) == ["pd_crank", "pd_rocker", "designed"]
    assert (summary["status"] == "ok").all(), summary["message"].tolist()
    assert summary["right_branch [-]"].all()
    assert (summary["branch_error [rad]"].abs() < 1e-3).all()  # back at the build pose, on its branch
    for name in summary["controller"]:
        frame = pd.read_csv(out / f"{name}_timeseries.csv")
        assert {"O4_angle [rad]", "B_angle [rad]", "coupler_mid_deflection [m]"} <= set(frame.columns)
        # the controllers' second angle is the study's O4_angle, written once under its own name (not as a
        # "coupler_angle" column that would read as the coupler link's), its reference after it
        assert "coupler_angle [rad]" not in frame.columns and "coupler_angle_reference [rad]" not in frame.columns
        assert "O4_angle_reference [rad]" in frame.columns
    pd_rocker = pd.read_csv(out / "pd_rocker_timeseries.csv")
    tracked = pd_rocker["O4_angle_reference [rad]"] - pd_rocker["O4_angle [rad]"]
    assert np.allclose(pd_rocker["error [rad]"], tracked, atol=1e-9)  # what pd_rocker feeds back
    assert {"tracking.png", "torque.png", "control.json"} <= {p.name for p in out.iterdir()}


def test_the_branch_check_flags_the_crossed_fourbar(fourbar_run):
    """The run's final joint-B angle replaced by the crossed branch's (the other circle intersection, closed
    form) at the final crank angle: the branch check says so."""
    _, out = fourbar_run
    study = load_study(FOURBAR)
    frame = pd.read_csv(out / "pd_crank_timeseries.csv")
    q = float(frame["motor_angle [rad]"].iloc[-1])
    a, b = _fourbar_pose(q)
    _, crossed = _fourbar_pose(q, branch=-1.0 if np.linalg.norm(_circle_b(A0, 1.0) - B0) < 1e-5 else 1.0)
    bend = lambda bb: _angle(O4, bb) - _angle(a, bb)  # noqa: E731
    frame.loc[frame.index[-1], "B_angle [rad]"] = float(frame["B_angle [rad]"].iloc[-1]) + bend(crossed) - bend(b)
    tables = joint_tables(study)
    limit = study.motor.output_torque_limit()
    assert generic_metrics(pd.read_csv(out / "pd_crank_timeseries.csv"), study, tables, limit)["right_branch [-]"]
    bad = generic_metrics(frame, study, tables, limit)
    assert not bad["right_branch [-]"] and abs(bad["branch_error [rad]"]) > 0.5


def test_fbl_control_runs_the_flexible_arm_end_to_end(tmp_path):
    out = tmp_path / "arm"
    result = _runner().invoke(main, ["control", str(ARM), "-o", str(out), "-j", "1", "-q"])
    assert result.exit_code == 0, result.output
    summary = pd.read_csv(out / "control_summary.csv").set_index("controller")
    assert (summary["status"] == "ok").all()
    # the shaped move with its rigid feedforward rings the beam less than the PD's step response
    assert summary.loc["designed", "peak_deflection_arm [m]"] < 0.5 * summary.loc["pd_hub", "peak_deflection_arm [m]"]
    assert summary.loc["pd_hub", "step1_overshoot [%]"] == pytest.approx(15.0, abs=1.0)  # zeta 0.5, filtered


# --- bad input: one line, exit 2, nothing written ------------------------------------------------------------


def _edited(tmp_path: Path, path: Path, edit) -> Path:
    data = yaml.safe_load(path.read_text())
    edit(data)
    out = tmp_path / path.name
    out.write_text(yaml.safe_dump(data))
    return out


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["control"].update(joint="O9"), "control.joint: no revolute joint 'O9'"),
    (lambda d: d["control"].update(joint="O4"), "control.joint: 'O4' is not the joint the study's driver moves"),
    (lambda d: d["control"].update(sensor="rocker_angle"), "control.sensor: no sensor 'rocker_angle'"),
    (lambda d: d["control"].update(branch_joint="C"), "control.branch_joint: no revolute joint 'C'"),
    (lambda d: d["control"].update(branch_joint="O2"), "control.branch_joint: 'O2' is the driven joint"),
    (lambda d: ([x.update(flexible=False) for x in d["mechanism"]["links"]],
                d["control"]["controllers"].append({"name": "lqr", "type": "pd_lqr"})),
     "this pattern has no flexible link"),
    (lambda d: d["control"]["controllers"].append({"name": "lqr", "type": "pd_lqr", "outputs": ["tip_angle"]}),
     "no sensor tip_angle"),
    (lambda d: d["control"]["controllers"][0].update(gravity_compensation="thesis"), "'thesis' is the six-bar's"),
    (lambda d: d["control"].update(duration=1e7), "control.duration: too long a run"),
    (lambda d: d["control"].update(plant={"payloads": [{"link": "b", "mass": 0.01}]}),
     "control.plant.payloads[0].link: no link 'b'; the study's are crank, coupler, rocker"),
    (lambda d: d["control"].update(plant={"fields": {"mechanism.nope": 1.0}}), "control.plant.fields.mechanism.nope"),
    (lambda d: d["control"].update(disturbance={"at": 0.5, "link": "b", "force": [0.0, -1.0]}),
     "control.disturbance.link: no link 'b'; the study's are crank, coupler, rocker"),
])
def test_a_bad_generic_control_block_is_one_line_exit_2(tmp_path, edit, words):
    study = _edited(tmp_path, FOURBAR, edit)
    out = tmp_path / "out"
    result = _runner().invoke(main, ["control", str(study), "-o", str(out), "-j", "1", "-q"])
    assert result.exit_code == 2, result.output
    lines = [x for x in (result.stderr or result.output).splitlines() if x.startswith("error:")]
    assert len(lines) == 1 and words in lines[0], lines
    assert not out.exists()


def test_a_generic_study_without_a_control_block_loads_and_dumps_as_before():
    """A generic study that gives no `control:` or `motor:` dumps without them (its study hash unchanged)."""
    fourbar = load_study(ROOT / "studies" / "fourbar.yaml")
    assert "control" not in fourbar.model_dump() and "motor" not in fourbar.model_dump()
    assert "control" in load_study(FOURBAR).model_dump()


def test_the_six_bar_refuses_the_generic_control_fields(tmp_path):
    study = _edited(tmp_path, ROOT / "studies" / "thesis.yaml",
                    lambda d: d.setdefault("control", {}).update(joint="O_r"))
    result = _runner().invoke(main, ["validate", str(study)])
    assert result.exit_code == 2
    assert "joint, sensor and branch_joint are for a generic" in (result.stderr or result.output)


def test_fbl_validate_checks_a_generic_control_block_for_the_pattern(tmp_path):
    """PD-LQR with every link rigid (-p RRR) is refused by `fbl validate` as by `fbl control`; with the study's
    pattern (a flexible coupler) it is valid; a generic study without a control block is not checked."""
    study = _edited(tmp_path, FOURBAR, lambda d: d["control"]["controllers"].append({"name": "lqr", "type": "pd_lqr"}))
    assert _runner().invoke(main, ["validate", str(study)]).exit_code == 0
    result = _runner().invoke(main, ["validate", str(study), "-p", "RRR"])
    assert result.exit_code == 2 and "this pattern has no flexible link" in (result.stderr or result.output)
    assert _runner().invoke(main, ["validate", str(ROOT / "studies" / "fourbar.yaml")]).exit_code == 0


# --- `fbl sweep --control` on a generic study --------------------------------------------------------------

def _short_fourbar(tmp_path: Path) -> Path:
    """The four-bar example with one 0.5 rad step held 0.3 s (a short closed loop)."""
    data = yaml.safe_load(FOURBAR.read_text())
    data["control"].update(steps=[{"at": 0.0, "target": 0.5}], duration=0.3)
    data["reference"]["segments"] = [{"target": 0.5, "duration": 0.1, "hold": 0.05, "profile": "quintic"}]
    path = tmp_path / "fourbar_short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_fbl_sweep_control_on_the_fourbar_gives_what_fbl_control_gives(tmp_path):
    """`fbl sweep --control pd_crank` over RRR and RFR: each configuration's control_* columns are the figures of
    `fbl control -p P -c pd_crank` on the same pattern (a separate run through the control command)."""
    study = _short_fourbar(tmp_path)
    runner = _runner()
    swept = runner.invoke(main, ["sweep", str(study), "--patterns", "RRR,RFR", "--control", "pd_crank", "-j", "1",
                                 "-o", str(tmp_path / "sweep")])
    assert swept.exit_code == 0, swept.output
    summary = pd.read_csv(tmp_path / "sweep" / "summary.csv").set_index("pattern")
    for pattern in ("RRR", "RFR"):
        ran = runner.invoke(main, ["control", str(study), "-p", pattern, "-c", "pd_crank", "-q", "--no-margins",
                                   "-o", str(tmp_path / pattern)])
        assert ran.exit_code == 0, ran.output
        alone = pd.read_csv(tmp_path / pattern / "control_summary.csv").iloc[0]
        row = summary.loc[pattern]  # summary.csv shows 7 significant digits (sweep_store), hence rel=1e-6
        assert row["control_status [-]"] == alone["status"] == "ok"
        assert row["control_rise_time [s]"] == pytest.approx(alone["step1_rise_time [s]"], rel=1e-6)
        assert row["control_settling_time [s]"] == pytest.approx(alone["step1_settling_time [s]"], rel=1e-6)
        assert row["control_peak_torque [N m]"] == pytest.approx(alone["peak_applied_torque [N m]"], rel=1e-6)
        assert row["control_right_branch [-]"] == float(alone["right_branch [-]"])
    # the rigid pattern has no flexible link to time: 0 s; the flexible coupler's ringing is timed
    assert summary.loc["RRR", "control_vibration_suppression_time [s]"] == 0.0
    assert summary.loc["RFR", "control_vibration_suppression_time [s]"] > 0.0


def test_fbl_sweep_control_refuses_a_controller_no_pattern_can_run(tmp_path):
    """PD-LQR over the all-rigid pattern alone: refused before the sweep in one line (exit 2, nothing written);
    with a flexible pattern beside it, the rigid one says why in its control_status."""
    from fbl_cli.sweep.grid import SweepError, define_sweep

    data = yaml.safe_load(_short_fourbar(tmp_path).read_text())
    data["control"]["controllers"].append({"name": "lqr", "type": "pd_lqr", "outputs": ["motor_angle"],
                                           "gravity_compensation": "exact"})
    path = tmp_path / "with_lqr.yaml"
    path.write_text(yaml.safe_dump(data))
    result = _runner().invoke(main, ["sweep", str(path), "--patterns", "RRR", "--control", "lqr", "-j", "1",
                                     "-o", str(tmp_path / "out")])
    assert result.exit_code == 2 and not (tmp_path / "out").exists()
    errors = [ln for ln in (result.stderr if hasattr(result, "stderr") else result.output).splitlines() if ln]
    assert len(errors) == 1 and "--control lqr" in errors[0] and "no flexible link" in errors[0]
    assert define_sweep(load_study(path), ["RRR", "RFR"], controller="lqr").tasks  # RFR can run it
    with pytest.raises(SweepError):
        define_sweep(load_study(path), ["RRR"], controller="lqr")


def test_tracking_plot_has_one_panel_when_the_study_names_no_sensor():
    """No control.sensor: the second angle the controllers read is q's own copy, so the tracking plot draws q
    alone (one panel); with a sensor, the second panel shows it."""
    import matplotlib

    matplotlib.use("Agg")
    from fbl_cli.control.run import ControllerRun, ControlResult
    from fbl_cli.output.control_report import plot_tracking

    t = np.linspace(0.0, 1.0, 11)
    frame = pd.DataFrame({"time [s]": t, "reference [rad]": np.ones_like(t), "motor_angle [rad]": 1 - np.exp(-5 * t),
                          "coupler_angle [rad]": 1 - np.exp(-5 * t), "applied_torque [N m]": 0 * t})
    runs = [ControllerRun("pd_hub", "pd", True, "", frame)]
    alone = plot_tracking(ControlResult("F", 1.0, "output", runs, second_angle="hub_angle", second_measured=False))
    both = plot_tracking(ControlResult("F", 1.0, "output", runs, second_angle="O4_angle"))
    assert len(alone.axes) == 1 and alone.axes[0].get_ylabel() == "motor angle q [rad]"
    assert len(both.axes) == 2 and both.axes[1].get_ylabel() == "O4_angle [rad]"


# --- the loop analysis of generic loops (--margins) --------------------------------------------------------

def _rigid_arm(tmp_path: Path, **plant) -> Path:
    """The arm study built rigid (its rigid equivalent: J = 470 kg m^2 about the hub, rotor included, no gravity,
    no command filter), one 1 rad step held 3 s; ``plant``: a ``control.plant`` block."""
    data = yaml.safe_load(ARM.read_text())
    data["mechanism"]["links"][0]["flexible"] = False
    data["control"].update(steps=[{"at": 0.0, "target": 1.0}], duration=3.0)
    if plant:
        data["control"]["plant"] = plant
    path = tmp_path / "arm_rigid.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _pd_on_j_s2(omega, kp, kd, n, ts, delay_samples=0, rotor=ROTOR):
    """L(e^jwTs) of a PD (Kp + Kd N (z - 1)/(z - e^-N Ts): the filtered derivative, exact for held samples) on
    1/(J s^2) behind a zero-order hold (Ts^2 (z + 1)/(2 J (z - 1)^2)), with z^-d of delay; J the rigid arm's
    m L^2/3 + hub + ``rotor``."""
    z = np.exp(1j * np.asarray(omega, float) * ts)
    a = math.exp(-n * ts)
    J = L * L * RHO_A * L / 3 + J_HUB + rotor
    return (kp + kd * n * (z - 1) / (z - a)) * ts ** 2 * (z + 1) / (2 * J * (z - 1) ** 2) * z ** -delay_samples


def _closed_form_margins(kp, kd, n, ts, delay_samples=0, rotor=ROTOR):
    """Phase margin [deg] and crossover [rad/s] where |L| = 1, and Ms = max |1/(1 + L)|, of ``_pd_on_j_s2``."""
    f = lambda w: abs(_pd_on_j_s2(w, kp, kd, n, ts, delay_samples, rotor)) - 1.0
    wc = brentq(f, 0.1, math.pi / ts * (1 - 1e-9), xtol=1e-13)
    pm = math.degrees(math.pi + float(np.angle(_pd_on_j_s2(wc, kp, kd, n, ts, delay_samples, rotor))))
    w = np.logspace(-1, math.log10(math.pi / ts), 200001)
    return pm, wc, float(np.max(np.abs(1 / (1 + _pd_on_j_s2(w, kp, kd, n, ts, delay_samples, rotor)))))


def test_fbl_control_margins_of_the_rigid_arm_pd_are_the_closed_form_loop(tmp_path):
    """`fbl control` (margins on by default) on the rigid arm: the PD's loop_margins.csv rows (every pose: the
    rigid arm without gravity is the same plant everywhere) against the closed form PD on J s^2 behind a ZOH."""
    out = tmp_path / "out"
    result = _runner().invoke(main, ["control", str(_rigid_arm(tmp_path)), "-c", "pd_hub", "-q", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert {"loop_margins.csv", "loop_bode.csv", "loop_margins.png"} <= {p.name for p in out.iterdir()}
    rows = pd.read_csv(out / "loop_margins.csv")
    assert set(rows["pose"]) == {"home", "mid-move 1", "target 1"} and rows["stable [-]"].all()
    pm, wc, ms = _closed_form_margins(470.0, 470.0, 20.0, 5.0e-3)
    assert np.allclose(rows["phase_margin [deg]"], pm, rtol=1e-6)
    assert np.allclose(rows["crossover_frequency [rad/s]"], wc, rtol=1e-6)
    assert np.allclose(rows["peak_sensitivity [-]"], ms, rtol=1e-4)  # the grids' maxima (700 points vs 2e5)
    assert np.allclose(rows["phase_delay_margin [s]"], math.radians(pm) / wc, rtol=1e-6)
    # the upper gain margin where L is real and negative (the ZOH's and the filter's lag reach -180 deg); no
    # lower one: the open loop has no unstable pole, any smaller gain keeps the PD on J s^2 stable
    w180 = brentq(lambda w: float(_pd_on_j_s2(w, 470.0, 470.0, 20.0, 5.0e-3).imag), 10.0, 300.0, xtol=1e-12)
    upper = -20 * math.log10(abs(float(_pd_on_j_s2(w180, 470.0, 470.0, 20.0, 5.0e-3).real)))
    assert np.allclose(rows["gain_margin_upper [dB]"], upper, rtol=1e-6)
    assert (rows["gain_margin_lower [dB]"] == -math.inf).all() and (rows["open_loop_unstable_poles [-]"] == 0).all()


def test_fbl_control_margins_on_the_fourbar_and_no_margins_writes_none(tmp_path):
    """Every four-bar loop at every pose is analysed (stable, the summary's controllers); --no-margins writes none."""
    short = _short_fourbar(tmp_path)
    runner = _runner()
    out = tmp_path / "margins"
    result = runner.invoke(main, ["control", str(short), "-q", "-o", str(out)])
    assert result.exit_code == 0, result.output
    rows = pd.read_csv(out / "loop_margins.csv")
    assert set(rows["controller"]) == {"pd_crank", "pd_rocker", "designed"} and rows["stable [-]"].all()
    none = tmp_path / "none"
    assert runner.invoke(main, ["control", str(short), "-q", "--no-margins", "-o", str(none)]).exit_code == 0
    assert not (none / "loop_margins.csv").exists()


def test_control_plant_on_the_rigid_arm_changes_the_plant_not_the_pd(tmp_path):
    """control.plant on a generic study: the rotor doubled (fields, "x2": J N^2 100 kg m^2, J = 520) and a
    one-sample computation delay. The loop margins are the closed form PD (its nominal gains) on 1/(520 s^2)
    behind a ZOH with z^-1; control.json records nominal and plant values; the closed-loop step responds slower
    than the nominal one (a larger inertia under the same gains: overshoot up from the nominal run's)."""
    plant = {"fields": {"motor.rotor_inertia": "x2"}, "computation_delay": True}
    runner = _runner()
    out, nominal = tmp_path / "out", tmp_path / "nominal"
    result = runner.invoke(main, ["control", str(_rigid_arm(tmp_path, **plant)), "-c", "pd_hub", "-q",
                                  "-o", str(out)])
    assert result.exit_code == 0, result.output
    rows = pd.read_csv(out / "loop_margins.csv")
    pm, wc, _ = _closed_form_margins(470.0, 470.0, 20.0, 5.0e-3, delay_samples=1, rotor=2 * ROTOR)
    assert np.allclose(rows["phase_margin [deg]"], pm, rtol=1e-6)
    assert np.allclose(rows["crossover_frequency [rad/s]"], wc, rtol=1e-6)
    record = json.loads((out / "control.json").read_text())["plant"]
    assert record["fields"]["motor.rotor_inertia"] == {"nominal": 5.0e-3, "plant": 1.0e-2}
    assert record["computation_delay [-]"] is True
    data = yaml.safe_load((tmp_path / "arm_rigid.yaml").read_text())
    del data["control"]["plant"]
    (tmp_path / "arm_nominal.yaml").write_text(yaml.safe_dump(data))
    assert runner.invoke(main, ["control", str(tmp_path / "arm_nominal.yaml"), "-c", "pd_hub", "-q", "--no-margins",
                                "-o", str(nominal)]).exit_code == 0
    slow = pd.read_csv(out / "control_summary.csv").iloc[0]
    fast = pd.read_csv(nominal / "control_summary.csv").iloc[0]
    # the sampled loop in closed form: 10.036 % nominal, 10.558 % with J = 520 and z^-1; the runs (10.107 %,
    # 10.636 %) sit 0.07 points above both (the integrator between samples), the change agrees within 2 %
    assert fast["step1_overshoot [%]"] == pytest.approx(_sampled_pd_overshoot(470.0, False), abs=0.1)
    assert slow["step1_overshoot [%]"] == pytest.approx(_sampled_pd_overshoot(520.0, True), abs=0.1)
    change = slow["step1_overshoot [%]"] - fast["step1_overshoot [%]"]
    assert change == pytest.approx(_sampled_pd_overshoot(520.0, True) - _sampled_pd_overshoot(470.0, False), rel=0.02)


def _sampled_pd_overshoot(J, delayed, kp=470.0, kd=470.0, n=20.0, ts=5.0e-3, duration=3.0):
    """Overshoot [%] of a 1 rad step: J q'' = u held over each sample (exact), u = Kp (1 - q) + Kd N s/(s + N)
    of -q (the filtered derivative on the measurement, exact for held samples), applied a sample late if
    ``delayed``."""
    a, q, qd, x, previous, peak = math.exp(-n * ts), 0.0, 0.0, 0.0, 0.0, 0.0
    for _ in range(round(duration / ts) + 1):
        peak = max(peak, q)
        d = kd * n * (-q - x)
        x = a * x + (1 - a) * -q
        u = kp * (1.0 - q) + d
        applied, previous = (previous if delayed else u), u
        q, qd = q + ts * qd + ts * ts / (2 * J) * applied, qd + ts * applied / J
    return (peak - 1.0) * 100.0


def test_fbl_control_j2_on_the_fourbar_writes_the_serial_files(tmp_path):
    """-j 2 (each controller a task on the worker pool) writes every CSV byte for byte as -j 1 (serial here)."""
    short = _short_fourbar(tmp_path)
    runner = _runner()
    for jobs in ("1", "2"):
        result = runner.invoke(main, ["control", str(short), "-q", "-j", jobs, "-o", str(tmp_path / f"j{jobs}")])
        assert result.exit_code == 0, result.output
    serial = sorted(p.name for p in (tmp_path / "j1").glob("*.csv"))
    assert serial == sorted(p.name for p in (tmp_path / "j2").glob("*.csv")) and "loop_margins.csv" in serial
    for name in serial:
        assert (tmp_path / "j1" / name).read_bytes() == (tmp_path / "j2" / name).read_bytes(), name


def test_a_payload_on_the_rigid_arm_tip_adds_m_l2_to_the_plant(tmp_path):
    """control.plant.payloads on a generic link: 1.2 kg at the arm's tip (at 1.0) adds m L^2 = 120 kg m^2 to the
    plant only: the PD's margins are the closed form on 1/(590 s^2), its gains still the nominal ones."""
    out = tmp_path / "out"
    plant = {"payloads": [{"link": "arm", "at": 1.0, "mass": 1.2}]}
    result = _runner().invoke(main, ["control", str(_rigid_arm(tmp_path, **plant)), "-c", "pd_hub", "-q",
                                     "-o", str(out)])
    assert result.exit_code == 0, result.output
    rows = pd.read_csv(out / "loop_margins.csv")
    pm, wc, _ = _closed_form_margins(470.0, 470.0, 20.0, 5.0e-3, rotor=ROTOR + 1.2 * L ** 2)
    assert np.allclose(rows["phase_margin [deg]"], pm, rtol=1e-6)
    assert np.allclose(rows["crossover_frequency [rad/s]"], wc, rtol=1e-6)
    assert json.loads((out / "control.json").read_text())["plant"]["payloads"] == plant["payloads"]


def test_the_six_bar_refuses_a_payload_on_a_link_it_lacks(tmp_path):
    data = yaml.safe_load((ROOT / "studies" / "thesis.yaml").read_text())
    data.setdefault("control", {})["plant"] = {"payloads": [{"link": "arm", "mass": 0.01}]}
    path = tmp_path / "thesis_arm.yaml"
    path.write_text(yaml.safe_dump(data))
    result = _runner().invoke(main, ["control", str(path), "-q", "-o", str(tmp_path / "out")])
    assert result.exit_code == 2 and not (tmp_path / "out").exists()
    lines = [x for x in (result.stderr or result.output).splitlines() if x.startswith("error:")]
    assert len(lines) == 1 and "control.plant.payloads[0].link: no link 'arm'" in lines[0], lines


def test_a_disturbance_on_the_rigid_arm_tip_offsets_the_pd_by_torque_over_kp(tmp_path):
    """control.disturbance on a generic link: 8.7 N down at the tip of the rigid arm held at 1 rad, from 10 s (F L
    cos(1 rad) = 47.0 N m about the hub there). A PD has no integral action: the arm settles at 1 - d with
    Kp d = F L cos(1 - d), d = 0.1176 rad (the torque grows as the arm turns down), outside the 2 % band for good:
    recovery inf."""
    data = yaml.safe_load(_rigid_arm(tmp_path).read_text())
    data["control"].update(duration=24.0, disturbance={"at": 10.0, "link": "arm", "position": 1.0,
                                                       "force": [0.0, -8.7]})
    path = tmp_path / "arm_disturbed.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    result = _runner().invoke(main, ["control", str(path), "-c", "pd_hub", "-q", "--no-margins", "-o", str(out)])
    assert result.exit_code == 0, result.output
    row = pd.read_csv(out / "control_summary.csv").iloc[0]
    frame = pd.read_csv(out / "pd_hub_timeseries.csv")
    # the pushed arm sits at 1 - d where Kp d = F L cos(1 - d) (the force stays vertical as the arm turns)
    offset = brentq(lambda d: 470.0 * d - 8.7 * L * math.cos(1.0 - d), 0.0, 0.5, xtol=1e-14)
    before = frame[frame["time [s]"] < 10.0]["motor_angle [rad]"].iloc[-1]
    assert abs(before - 1.0) < math.exp(-0.5 * 10.0) / math.sqrt(1 - 0.5 ** 2)  # zeta 0.5, wn 1: the envelope
    assert 1.0 - frame["motor_angle [rad]"].iloc[-1] == pytest.approx(offset, rel=2e-3)  # 14 s = 7 / (zeta wn)
    assert row["disturbance_recovery_time [s]"] == math.inf
    assert row["disturbance_peak_deviation [rad]"] >= offset


def test_fbl_control_uncertainty_on_the_rigid_arm_corners_are_the_sampled_loops(tmp_path):
    """--uncertainty on a generic study: a payload of 0 to 1.2 kg at the rigid arm's tip, its two corners (J = 470
    and 590 kg m^2 under the nominal PD). Each case's overshoot is the sampled PD on J s^2 (closed form, within
    the 0.1 point the integrator between samples gives, as above); -j 2 writes the same tables as -j 1."""
    data = yaml.safe_load(_rigid_arm(tmp_path).read_text())
    data["control"]["duration"] = 12.0  # past the peak (3.6 s at wn 1 rad/s) and into the 2 % band
    data["control"]["uncertainty"] = {"method": "corners", "controllers": ["pd_hub"],
                                      "payloads": [{"link": "arm", "at": 1.0, "mass": {"low": 0.0, "high": 1.2}}]}
    path = tmp_path / "arm_uncertain.yaml"
    path.write_text(yaml.safe_dump(data))
    runner = _runner()
    for jobs in ("1", "2"):
        result = runner.invoke(main, ["control", str(path), "--uncertainty", "-q", "-j", jobs,
                                      "-o", str(tmp_path / f"j{jobs}")])
        assert result.exit_code == 0, result.output
    for name in ("uncertainty_cases.csv", "uncertainty_summary.csv"):
        assert (tmp_path / "j1" / name).read_bytes() == (tmp_path / "j2" / name).read_bytes(), name
    cases = pd.read_csv(tmp_path / "j1" / "uncertainty_cases.csv")
    assert len(cases) == 2 and (cases["status"] == "ok").all()
    mass = next(c for c in cases.columns if c.startswith("payload"))
    for _, row in cases.iterrows():
        J = 470.0 + row[mass] * L ** 2
        assert row["step1_overshoot [%]"] == pytest.approx(_sampled_pd_overshoot(J, False, duration=12.0), abs=0.1)
    assert cases["step1_overshoot [%]"].max() > cases["step1_overshoot [%]"].min() + 1.0  # the heavier tip


def test_generic_designed_run_records_its_gain_estimate_and_its_loop_is_analysed_with_it(monkeypatch):
    """The designed controller's loop-gain estimate (gain_window, on by default) on a generic study: the run
    says where it froze it (loop_gain_estimate [-]: about the torque-constant factor 0.7 the plant has) and the
    loop analysis closes the loop the run ran, the controller with that gain frozen, not the one built afresh
    with the estimate at 1 (as the six-bar's loop queue does)."""
    from fbl_cli.control import loop_analysis

    study = load_study(FOURBAR)
    designed = [c for c in study.control.controllers if c.type == "designed"]
    plant = study.control.plant.model_copy(update={"torque_constant_factor": 0.7})
    study = _with_control(study, controllers=tuple(designed), steps=study.control.steps[:1], duration=0.6,
                          plant=plant)
    seen = {}
    original = loop_analysis.analyse_loops

    def spy(study_, pattern, built, *args, **kwargs):
        seen.update(built)
        return original(study_, pattern, built, *args, **kwargs)

    monkeypatch.setattr(loop_analysis, "analyse_loops", spy)
    result = run_generic_control(study, margins=True)
    run = result.runs[0]
    gain = run.metrics["loop_gain_estimate [-]"]
    assert gain == pytest.approx(0.7, rel=0.1)
    ctl = seen[run.name]
    assert ctl.gain_estimate.frozen and ctl.gain_estimate.gain == gain
    assert result.loop_analysis is not None
