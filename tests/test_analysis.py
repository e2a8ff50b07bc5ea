"""Analyses on the thesis six-bar: linear plant about an operating point against the nonlinear model, and the
split of the coupler's deflection in a hold into beam bending and vibration."""

import control
import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.dynamics.inverse import COUPLER_RATE_TOL, R1_TENSION_RATE_TOL, column_values, run_inverse_dynamics
from fbl_cli.dynamics.trim import operating_point, trim_at
from fbl_cli.schema.load import load_study
from fbl_cli.schema import ReferenceMotion, Segment


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


@pytest.fixture(scope="module")
def released(thesis):
    """FFR-RR trimmed at q = 0.8 rad, then released: the motor torque is the input, held at its trim value."""
    op = operating_point(thesis, "FFR-RR", 0.8, outputs=["motor_angle", "coupler_angle"])
    assert op.success, op.message
    return op


def growth_along_unstable_mode(model, eqm, output: mb.Sensor, amplitude: float, t_end: float,
                               fit_from: float, u=None) -> float:
    """Start the nonlinear model on the linear model's fastest-growing eigenvector (``amplitude`` in
    ``output``), run to ``t_end`` and fit the growth rate of the output's deviation from ``fit_from`` on.

    Returns the nonlinear growth rate [1/s].
    """
    lin = mb.linearize(model, eqm, outputs=[output])
    A, _, C, _ = lin.state_matrices()
    nd = lin.mass.shape[0]
    w, V = np.linalg.eig(A)
    k = int(np.argmax(w.real))
    x = V[:, k].real * amplitude / (C @ V[:, k].real)[0]
    res = mb.simulate(model, t_end, step=1e-3, q0=eqm.q + lin.basis @ x[:nd], v0=lin.basis @ x[nd:],
                      rho_inf=0.6, controller=None if u is None else (lambda t, q, v: u))
    assert res.success, res.message
    dy = res.sensor(model, output) - output.value(model, eqm.q, np.zeros_like(eqm.q), eqm.lam)
    late = res.t >= fit_from
    return float(np.polyfit(res.t[late], np.log(np.abs(dy[late])), 1)[0])


def test_released_plant_pole_matches_nonlinear_growth(released):
    """The released plant at q = 0.8 rad is unstable (the motor's constant torque cannot hold it):
    one real pole at +6.249 1/s, and a 1e-5 rad nudge along its eigenvector grows at that rate in
    the nonlinear model (fit over 0.1..0.5 s: agreement 2e-6; 3e-5 with a 1e-4 rad nudge, nonlinearity)."""
    model, eqm, lin = released.built.model, released.equilibrium, released.linear
    md = mb.modes(lin)
    assert not md.stable and len(md.unstable_poles) == 1 and md.unstable_poles[0].imag == 0
    assert len(md.unstable_poles) == np.sum(md.omega_squared < 0)  # damping C >= 0: one per negative w^2
    # barely damped: the damped pole is the undamped one to the precision of that slow mode's w^2 (-39 1/s^2),
    # which shares an eigenproblem with w^2 up to 1.2e12 1/s^2: eps * 3e10 ~ 7e-6 of it before the solver's
    # own growth (measured 1.4e-5 with numpy 2.4 / scipy 1.17). The nonlinear growth below is the check at 1e-5.
    assert md.max_growth_rate == pytest.approx(np.sqrt(-md.omega_squared[0]), rel=1e-4)
    assert 6.0 < md.max_growth_rate < 6.5
    angle = next(s for s in released.built.sensors if s.name == "motor_angle")
    nonlinear = growth_along_unstable_mode(model, eqm, angle, 1e-5, 0.5, 0.1, u=np.array([released.holding_torque]))
    assert nonlinear == pytest.approx(md.max_growth_rate, rel=1e-5)


@pytest.mark.parametrize("pattern", ["RRR-RR", "FFR-RR"])
def test_toggle_with_the_motor_held_is_unstable(thesis, pattern):
    """At q = 0 (r and r1 in line) the r1 spring gives the mechanism mode no first-order stiffness and
    gravity a negative one: a real pole pair +/-8.4 (RRR-RR), +/-8.6 1/s (FFR-RR), not a zero frequency.

    RRR-RR (one degree of freedom, undamped at first order) against a nonlinear run held at the
    toggle from a 1e-7 rad nudge: growth rates agree to 8e-6.
    """
    built, eqm = trim_at(thesis, pattern, 0.0)
    assert eqm.success
    md = mb.stability(built.model, eqm)
    assert not md.stable and len(md.unstable_poles) == 1 == np.sum(md.omega_squared < 0)
    assert md.kind[0] == "real" and md.unstable[0]
    assert md.max_growth_rate == pytest.approx(np.sqrt(-md.omega_squared[0]), rel=1e-5)
    assert 8.0 < md.max_growth_rate < 9.0
    if pattern == "RRR-RR":
        coupler = next(s for s in built.sensors if s.name == "coupler_angle")
        nonlinear = growth_along_unstable_mode(built.model, eqm, coupler, 1e-7, 0.5, 0.05)
        assert nonlinear == pytest.approx(md.max_growth_rate, rel=1e-4)
        assert list(md.kind) == ["real", "real"] and md.growth_rate == pytest.approx([8.3724, -8.3724], rel=1e-4)


def test_linear_plant_matches_nonlinear_torque_step(released):
    """FFR-RR released at q = 0.8 rad: a torque step of 1 % of the holding torque, linear vs nonlinear."""
    op = released
    model, eqm = op.built.model, op.equilibrium
    sys = op.linear.state_space()
    assert sys.ninputs == 1 and sys.noutputs == 2
    du = 0.01 * op.holding_torque
    T, h = 0.06, 2e-4
    t = np.arange(0.0, T + h / 2, h)
    lin = control.forced_response(sys, t, np.full_like(t, du)).outputs[0]
    res = mb.simulate(model, T, step=h, q0=eqm.q, rho_inf=1.0,
                      controller=lambda t, q, v: np.array([op.holding_torque + du]))
    assert res.success
    angle = next(s for s in op.built.sensors if s.name == "motor_angle")
    nonlin = res.sensor(model, angle) - angle.value(model, eqm.q, np.zeros_like(eqm.q), eqm.lam)
    err = np.max(np.abs(np.interp(t, res.t, nonlin) - lin))
    assert np.max(np.abs(lin)) > 0
    assert err < 0.02 * np.max(np.abs(lin))


@pytest.mark.parametrize("pattern", ["RRR-RR", "FFR-RR", "FFF-FF"])
def test_trim_works_at_and_near_the_toggle(thesis, pattern):
    """Trim where Simscape's failed: at the toggle q = 0, just off it, and at the target pose.

    The rigid pattern's holding torque equals V'(q) from the kinematics alone
    (tests/reference_sixbar.py); flexible ones too away from the toggle, where the micrometre
    deflections cannot move the r1 line of action.
    """
    from fbl_cli.dynamics.modes import run_modes
    from reference_sixbar import RigidSixBar

    links = {k: getattr(thesis.links, k).model_copy(update={"lpm_units": 4}) for k in ("a", "b", "c", "r", "r1")}
    coarse = thesis.model_copy(update={"links": thesis.links.model_copy(update=links)})
    if pattern == "RRR-RR":  # a stiff r1, as the reference's r1 is rigid: near the toggle its
        # compliance shows (4e-4 of the torque at q = 0.02 with the default 1e7 N/m, 9e-8 with 1e9)
        coarse = coarse.model_copy(update={"r1_spring": coarse.r1_spring.model_copy(update={"stiffness": 1e9})})
    rigid = RigidSixBar(masses={k: getattr(thesis.links, k).link_mass() for k in ("a", "b", "c", "r", "r1")},
                        pins={"A": thesis.pins.A, "C": thesis.pins.C, "M": thesis.pins.M, "R": thesis.pins.R})
    for angle in (0.0, 0.02, -0.3, np.pi / 2):
        res = run_modes(coarse, pattern, angle, count=2)
        assert res.success, (angle, res.message)
        if pattern == "RRR-RR":
            assert res.holding_torque == pytest.approx(rigid.dV(angle), rel=1e-5, abs=1e-9)
        elif abs(angle) > 0.1:
            assert res.holding_torque == pytest.approx(rigid.dV(angle), rel=2e-3)


def test_coupler_drift_in_the_toggle_hold_is_beam_bending_under_the_r1_load(thesis):
    """FFR-RR back at the toggle (the thesis study's second move, from rest at pi/2; links 4 LPM
    units, the coupler 16): the mechanism swings about the toggle, the r1 load on the coupler's
    middle swings with it, and the coupler's quasi-static deflection follows beam theory for a
    pinned beam under a central load, P x (3 L^2 - 4 x^2) / (48 EI) at a node x <= L/2. What is
    left, the oscillatory part, is well below 1 % of that drift, as is the deflection minus its
    beam-theory prediction. 1 %: the 16-unit chain's joints deflect 0.18 % more than the beam's,
    and b's own inertia and gravity (constant here) load it besides r1.
    """
    links = {n: getattr(thesis.links, n).model_copy(update={"lpm_units": 16 if n == "b" else 4})
             for n in ("a", "b", "c", "r", "r1")}
    reference = ReferenceMotion(start=1.5707963, segments=(Segment(target=0.0, duration=0.5, hold=0.3),))
    study = thesis.model_copy(update={"links": thesis.links.model_copy(update=links), "reference": reference,
                                      "integrator": thesis.integrator.model_copy(update={"step": 1e-3})})
    res = run_inverse_dynamics(study, "FFR-RR")
    assert res.success, res.message
    m, frame = res.metrics, res.frame
    t, tension = column_values(frame, "time"), column_values(frame, "r1_spring_tension")
    hold = (t >= 0.5) & (t <= 0.8)
    b = study.links.b
    L, EI, n = b.length, b.flexural_rigidity(), b.lpm_units
    x = np.minimum((np.arange(1, n + 1) - 0.5) * L / n, L - (np.arange(1, n + 1) - 0.5) * L / n)
    per_newton = x * (3 * L ** 2 - 4 * x ** 2) / (48 * EI)  # deflection at each node per newton at the middle
    swing = np.ptp(tension[hold])
    assert swing > 50.0  # the r1 load swings from ~0 to ~80 N: the hold is not a settled mechanism
    drift = m["quasi_static_drift_b [m]"]
    assert drift == pytest.approx(swing * per_newton.max(), rel=0.01)
    assert m["residual_vibration_b [m]"] < 0.01 * drift
    deflection = np.column_stack([column_values(frame, f"b_deflection_{k}") for k in range(1, n + 1)])
    beam_rest = deflection + np.outer(tension, per_newton)  # the chord deflection is negative under tension
    assert np.max(np.ptp(beam_rest[hold], axis=0)) < 0.01 * drift
    assert m["hold_1_settled [-]"] == 0.0 and m["hold_settled [-]"] == 0.0
    assert m["coupler_creep_rate [rad/s]"] > 10 * COUPLER_RATE_TOL
    assert m["r1_tension_rate [N/s]"] > 10 * R1_TENSION_RATE_TOL


@pytest.mark.parametrize("step, coarse", [(1e-3, False), (2.5e-3, True)])
def test_inverse_dynamics_flags_a_coarse_step(step, coarse):
    """The small study's 0.1 s move in 100 steps is resolved; in 40 (< 50) the run says it is coarse."""
    from small_study import small_study_dict

    from fbl_cli.dynamics.inverse import run_inverse_dynamics
    from fbl_cli.schema import Study

    data = small_study_dict()
    data["integrator"]["step"] = step
    res = run_inverse_dynamics(Study.model_validate(data))
    assert res.success, res.message
    assert res.stats["coarse_step"] is coarse
    assert ("warning: coarse step: 0.0025 s covers the shortest move (0.1 s) in 40 steps" in res.message) is coarse
