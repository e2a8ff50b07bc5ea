"""The generic planar core against hand derivations, energy balance and linear theory."""

import math

import control
import numpy as np
import pytest

from fbl_cli import multibody as mb

G = 9.81
SOLVERS = {  # every reference problem runs against each integration mode
    "fixed": dict(step=1e-3, adaptive=False),
    # the error estimate no longer reacts to the multipliers' parasitic mode (undamped at rho_inf = 1),
    # so a tolerance now buys the steps it asks for: 5e-6 takes 361 on the 3 s pendulum
    "adaptive": dict(step=1e-3, adaptive=True, rtol=5e-6, atol=5e-9),
}


def pendulum(damping=0.0, with_input=False, gravity=(0.0, -G)):
    """Uniform rod of length 1 m, mass 2 kg, pinned at one end, hanging along -y."""
    m = mb.Model(gravity=gravity)
    m.add(mb.Body("rod", 2.0, 2.0 / 12, position=(0.0, -0.5), angle=-np.pi / 2))
    m.add(mb.Revolute("pivot", mb.GROUND, "rod", at=(0.0, 0.0)))
    if damping:
        m.add(mb.RotationalSpring("friction", mb.GROUND, "rod", 0.0, damping))
    if with_input:
        m.add(mb.Torque("motor", "rod", None))
    return m.compile()


FOURBAR = dict(ground=(0.0, 0.0), base=0.4, a=0.15, b=0.35, c=0.3, crank_angle=1.0)


def fourbar_pose(crank_angle, base=0.4, a=0.15, b=0.35, c=0.3):
    """Closed-form pose of a crank-rocker: pin positions O_a, A, C, O_c (open branch)."""
    Oa, Oc = np.array([0.0, 0.0]), np.array([base, 0.0])
    A = Oa + a * np.array([np.cos(crank_angle), np.sin(crank_angle)])
    d = Oc - A
    L = np.linalg.norm(d)
    ang = np.arccos((b ** 2 + L ** 2 - c ** 2) / (2 * b * L))
    e = d / L
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    C = A + b * rot @ e
    return Oa, A, C, Oc


def fourbar(crank_angle=1.0, spring=0.0, gravity=(0.0, 0.0), masses=(0.3, 0.6, 0.5)):
    """Rigid four-bar of uniform bars, assembled at the crank angle, optional torsion spring at O_a."""
    Oa, A, C, Oc = fourbar_pose(crank_angle)
    m = mb.Model(gravity=gravity)
    for name, (p, q), mass in zip("abc", [(Oa, A), (A, C), (Oc, C)], masses):
        d = q - p
        L = np.linalg.norm(d)
        m.add(mb.Body(name, mass, mass * L ** 2 / 12, tuple((p + q) / 2), float(np.arctan2(d[1], d[0]))))
    m.add(mb.Revolute("O_a", mb.GROUND, "a", tuple(Oa)))
    m.add(mb.Revolute("A", "a", "b", tuple(A)))
    m.add(mb.Revolute("C", "b", "c", tuple(C)))
    m.add(mb.Revolute("O_c", "c", mb.GROUND, tuple(Oc)))
    if spring:
        m.add(mb.RotationalSpring("k", mb.GROUND, "a", spring, 0.0))
    return m.compile()


def fourbar_generalized_inertia(crank_angle, masses=(0.3, 0.6, 0.5)):
    """Hand derivation: velocity loop closure a w_a perp(e_a) + b w_b perp(e_b) = c w_c perp(e_c)."""
    Oa, A, C, Oc = fourbar_pose(crank_angle)
    perp = lambda v: np.array([-v[1], v[0]])
    ra, rb, rc = A - Oa, C - A, C - Oc
    # unknowns w_b, w_c for w_a = 1
    M = np.column_stack([perp(rb), -perp(rc)])
    wb, wc = np.linalg.solve(M, -perp(ra))
    va, vb_A = perp(ra) / 2, perp(ra)
    vb = vb_A + wb * perp(rb) / 2
    vc = wc * perp(rc) / 2
    J = 0.0
    for mass, L, v, w in zip(masses, [0.15, 0.35, 0.3], [va, vb, vc], [1.0, wb, wc]):
        J += mass * v @ v + mass * L ** 2 / 12 * w ** 2
    return J


def energy(model, res):
    mdiag = model.mass_diagonal
    kinetic = 0.5 * np.sum(mdiag * res.v ** 2, axis=1)
    potential = -res.q @ model.constant_force
    springs = 0.0
    if model.rotational_springs:
        th = np.hstack([res.q[:, 2::3], np.zeros((len(res.t), 1))])
        phi = th[:, model.rs_j] - th[:, model.rs_i] - model.rs_rest
        springs = 0.5 * np.sum(model.rs_k * phi ** 2, axis=1)
    return kinetic + potential + springs


@pytest.mark.parametrize("solver", SOLVERS)
def test_pendulum_period_matches_small_angle_theory(solver):
    m = pendulum()
    q0 = mb.assemble(m)
    amp = 0.05
    # start displaced by a small angle about the pivot
    q0 = np.array([0.5 * np.sin(amp), -0.5 * np.cos(amp), -np.pi / 2 + amp])
    res = mb.simulate(m, 3.0, q0=q0, rho_inf=1.0, **SOLVERS[solver])
    assert res.success
    assert res.stats.max_constraint_residual < 1e-8
    theta = res.q[:, 2] + np.pi / 2
    up = np.where((theta[:-1] < 0) & (theta[1:] >= 0))[0]
    crossings = [res.t[k] - theta[k] * (res.t[k + 1] - res.t[k]) / (theta[k + 1] - theta[k]) for k in up]
    period = np.mean(np.diff(crossings))
    omega = np.sqrt(2.0 * G * 0.5 / (2.0 / 12 + 2.0 * 0.25))
    # finite amplitude lengthens the period by (1 + amp^2/16)
    assert period == pytest.approx(2 * np.pi / omega * (1 + amp ** 2 / 16), rel=2e-4)


@pytest.mark.parametrize("solver", SOLVERS)
def test_fourbar_free_motion_conserves_energy(solver):
    m = fourbar()
    q = mb.assemble(m)
    v = np.zeros_like(q)
    w = 8.0  # crank spin; the other bodies' velocities follow from the projection at the start
    v[0:3] = [-w * q[1], w * q[0], w]
    res = mb.simulate(m, 1.0, q0=q, v0=v, rho_inf=1.0, **SOLVERS[solver])
    assert res.success and res.stats.max_constraint_residual < 1e-8
    E = energy(m, res)
    assert E[0] > 1e-3
    assert np.ptp(E) / E[0] < 1e-3


def test_damped_flexible_chain_energy_never_increases():
    m = mb.Model(gravity=(0.0, 0.0))
    for k in range(5):
        m.add(mb.Body(f"p{k}", 0.1, 1e-4, (0.05 + 0.1 * k, 0.0), 0.0))
    m.add(mb.Revolute("root", mb.GROUND, "p0", (0.0, 0.0)))
    for k in range(1, 5):
        m.add(mb.Revolute(f"j{k}", f"p{k-1}", f"p{k}", (0.1 * k, 0.0)))
        m.add(mb.RotationalSpring(f"k{k}", f"p{k-1}", f"p{k}", 50.0, 0.05))
    m.compile()
    q = mb.assemble(m)
    v = np.zeros_like(q)
    v[3 * 4 + 2] = 20.0  # whip the tip piece
    res = mb.simulate(m, 1.0, q0=q, v0=v, step=5e-4, rho_inf=0.8)
    assert res.success and res.stats.max_constraint_residual < 1e-8
    E = energy(m, res)
    assert E[-1] < 0.5 * E[0]
    assert np.all(np.diff(E) <= 1e-9 * E[0])


ROD_RATE = np.sqrt(2.0 * G * 0.5 / (2.0 / 12 + 2.0 * 0.25))  # sqrt(m g d / J_pivot) of ``pendulum``'s rod


def test_pendulum_linearization_eigenvalue():
    """Hanging: one oscillatory mode at sqrt(m g d / J) / 2pi, undamped, stable."""
    m = pendulum()
    eqm = mb.equilibrium(m, np.array([0.3, -0.3, -0.8]))
    assert eqm.success
    assert eqm.q == pytest.approx([0.0, -0.5, -np.pi / 2], abs=1e-9)
    md = mb.stability(m, eqm)
    assert list(md.kind) == ["oscillatory"]
    assert md.natural_frequency[0] == pytest.approx(ROD_RATE / (2 * np.pi), rel=1e-6)
    assert md.damped_frequency[0] == pytest.approx(md.natural_frequency[0], rel=1e-9)
    assert md.damping_ratio[0] == pytest.approx(0.0, abs=1e-9) and md.growth_rate[0] == pytest.approx(0.0, abs=1e-9)
    assert md.stable and len(md.unstable_poles) == 0 and md.max_growth_rate == 0.0
    assert md.omega_squared == pytest.approx([ROD_RATE ** 2], rel=1e-6)


@pytest.mark.parametrize("damping", [0.0, 0.4])
def test_inverted_pendulum_has_one_unstable_real_pole(damping):
    """Gravity flipped: J s^2 + c s - m g d = 0, one root growing at sqrt(m g d / J) when c = 0."""
    m = pendulum(damping=damping, gravity=(0.0, G))  # the rod now stands above its pivot
    eqm = mb.equilibrium(m)
    assert eqm.success and eqm.q == pytest.approx([0.0, -0.5, -np.pi / 2], abs=1e-12)
    md = mb.stability(m, eqm)
    J = 2.0 / 12 + 2.0 * 0.25
    roots = np.roots([J, damping, -J * ROD_RATE ** 2])  # closed form of the two real poles
    assert not md.stable
    assert list(md.kind) == ["real", "real"]
    assert md.unstable_poles.real == pytest.approx([roots.max()], rel=1e-6)
    assert md.unstable_poles.imag == pytest.approx([0.0], abs=0)
    assert md.max_growth_rate == pytest.approx(roots.max(), rel=1e-6)
    assert sorted(md.growth_rate) == pytest.approx(sorted(roots), rel=1e-6)
    if damping == 0.0:
        assert md.max_growth_rate == pytest.approx(ROD_RATE, rel=1e-6)
    assert list(md.unstable) == [True, False] and list(md.damping_ratio) == pytest.approx([-1.0, 1.0])
    assert md.damped_frequency == pytest.approx([0.0, 0.0], abs=0)
    assert md.omega_squared == pytest.approx([-ROD_RATE ** 2], rel=1e-6)  # signed: the upright rod
    assert "UNSTABLE" in md.stability_message and f"{roots.max():+.4g} 1/s" in md.stability_message
    assert not md.to_frame().isna().any().any()


def test_point_mass_inverted_pendulum_grows_at_sqrt_g_over_l():
    l, mass = 0.7, 0.3
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("bob", mass, 1e-12 * mass, position=(0.0, l), angle=np.pi / 2))
    m.add(mb.Revolute("pivot", mb.GROUND, "bob", at=(0.0, 0.0)))
    m.compile()
    md = mb.stability(m, mb.equilibrium(m))
    assert md.max_growth_rate == pytest.approx(np.sqrt(G / l), rel=1e-6)
    assert len(md.unstable_poles) == 1


@pytest.mark.parametrize("damping", [0.4, 8.0])
def test_damped_pendulum_modes_from_the_characteristic_equation(damping):
    """J s^2 + c s + m g d = 0: wn = sqrt(m g d / J), zeta = c / (2 J wn), damped frequency wn sqrt(1 - zeta^2)."""
    m = pendulum(damping=damping)
    md = mb.stability(m, mb.equilibrium(m))
    J = 2.0 / 12 + 2.0 * 0.25
    zeta = damping / (2 * J * ROD_RATE)
    assert md.stable and md.max_growth_rate == 0.0
    if zeta < 1:  # underdamped
        assert list(md.kind) == ["oscillatory"]
        assert md.natural_frequency[0] == pytest.approx(ROD_RATE / (2 * np.pi), rel=1e-6)
        assert md.damping_ratio[0] == pytest.approx(zeta, rel=1e-6)
        assert md.damped_frequency[0] == pytest.approx(ROD_RATE * np.sqrt(1 - zeta ** 2) / (2 * np.pi), rel=1e-6)
        assert md.damped_frequency[0] < md.natural_frequency[0]
        assert md.growth_rate[0] == pytest.approx(-zeta * ROD_RATE, rel=1e-6)
    else:  # overdamped: two decaying real poles, the roots
        roots = np.sort(np.roots([J, damping, J * ROD_RATE ** 2]).real)[::-1]
        assert list(md.kind) == ["real", "real"]
        assert md.growth_rate == pytest.approx(roots, rel=1e-6)
        assert md.natural_frequency == pytest.approx(-roots / (2 * np.pi), rel=1e-6)
        assert md.damping_ratio == pytest.approx([1.0, 1.0]) and md.damped_frequency == pytest.approx([0, 0], abs=0)


def test_free_body_modes_are_neutral_and_not_unstable():
    """No stiffness, no damping: poles at 0, reported as neutral (0, not nan), not as growing."""
    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("puck", 1.0, 0.1, (0.0, 0.0)))
    m.compile()
    md = mb.stability(m, mb.equilibrium(m))
    assert set(md.kind) == {"neutral"} and len(md.kind) == 6
    assert md.stable and not md.to_frame().isna().any().any()
    assert np.all(md.natural_frequency == 0.0) and np.all(md.damping_ratio == 0.0)


@pytest.mark.parametrize("crank_angle", [0.6, 1.0, 2.0])
def test_fourbar_linearization_matches_hand_derivation(crank_angle):
    k = 3.0
    m = fourbar(crank_angle, spring=k)
    eqm = mb.equilibrium(m)
    assert eqm.success
    md = mb.modes(mb.linearize(m, eqm))
    assert list(md.kind) == ["oscillatory"]
    expected = np.sqrt(k / fourbar_generalized_inertia(crank_angle)) / (2 * np.pi)
    assert md.natural_frequency[0] == pytest.approx(expected, rel=1e-5)


def test_linear_step_response_matches_nonlinear():
    m = pendulum(damping=0.4, with_input=True)
    # hold the pendulum tilted by 0.6 rad with the input torque
    tilt = 0.6
    hold = 2.0 * G * 0.5 * np.sin(tilt)
    u0 = np.array([hold])
    q0 = np.array([0.5 * np.sin(tilt), -0.5 * np.cos(tilt), -np.pi / 2 + tilt])
    eqm = mb.equilibrium(m, q0, u=u0)
    assert eqm.success and eqm.q[2] == pytest.approx(-np.pi / 2 + tilt, abs=1e-9)
    angle = mb.JointAngle("angle", joint="pivot", offset=0.0)
    lin = mb.linearize(m, eqm, outputs=[angle])
    sys = lin.state_space()
    t = np.linspace(0, 4, 4001)
    du = 0.01 * hold
    lin_resp = control.forced_response(sys, t, np.full_like(t, du)).outputs
    res = mb.simulate(m, 4.0, step=1e-3, q0=eqm.q, controller=lambda t, q, v: u0 + du)
    assert res.success
    nonlin = res.sensor(m, angle) - angle.value(m, eqm.q, np.zeros(3), eqm.lam)
    err = np.max(np.abs(np.interp(t, res.t, nonlin) - lin_resp))
    assert err < 0.02 * np.max(np.abs(lin_resp))


def test_assembly_that_cannot_close_names_the_joint():
    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("a", 1.0, 0.1, (0.05, 0.0)))
    m.add(mb.Body("b", 1.0, 0.1, (0.35, 0.0)))
    m.add(mb.Revolute("O", mb.GROUND, "a", (0.0, 0.0)))
    m.add(mb.Revolute("AB", "a", "b", (0.1, 0.0)))
    m.add(mb.Revolute("far", "b", mb.GROUND, (0.6, 0.0), at_j=(2.0, 0.0)))  # 0.5 m of links, 2 m gap
    m.compile()
    with pytest.raises(mb.AssemblyError, match="revolute"):
        mb.assemble(m)
    res = mb.simulate(m, 0.1, step=1e-3)
    assert not res.success and "cannot be assembled" in res.message


def test_driver_torque_of_a_rotating_arm():
    """Driver holding a horizontal arm against gravity, then spinning it at constant acceleration."""
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("arm", 1.0, 0.02, (0.2, 0.0), 0.0))
    m.add(mb.Revolute("pivot", mb.GROUND, "arm", (0.0, 0.0)))
    alpha = 2.0
    m.add(mb.Driver("motor", "pivot", motion=lambda t: (0.5 * alpha * t * t, alpha * t, alpha)))
    m.compile()
    res = mb.simulate(m, 0.5, step=1e-3)
    torque = res.sensor(m, mb.DriverLoad("tau", driver="motor"))
    theta = 0.5 * alpha * res.t ** 2
    expected = (0.02 + 1.0 * 0.2 ** 2) * alpha + 1.0 * G * 0.2 * np.cos(theta)
    assert torque == pytest.approx(expected, rel=1e-4)  # from the first sample on (perturbed start)


def every_element_model() -> mb.Model:
    """Three bodies with a revolute to ground, a revolute with two points, a prismatic, a spring-damper of each
    kind, an input torque and two drivers (a rotation and a slide), compiled."""
    m = mb.Model(gravity=(0.3, -G))
    m.add(mb.Body("a", 1.0, 0.1, (0.0, 0.5), 0.2))
    m.add(mb.Body("b", 0.5, 0.05, (0.4, 0.6), -0.1))
    m.add(mb.Body("c", 0.7, 0.02, (0.8, 0.5), 0.4))
    m.add(mb.Revolute("O", mb.GROUND, "a", (0.0, 0.0)))
    m.add(mb.Revolute("ab", "a", "b", (0.1, 0.9), at_j=(0.12, 0.88)))
    m.add(mb.Prismatic("bc", "b", "c", (0.6, 0.6), (1.0, 0.2)))
    m.add(mb.RotationalSpring("k", "a", "b", 30.0, 0.2))
    m.add(mb.TranslationalSpring("s", "b", (0.5, 0.7), "c", (0.9, 0.4), 500.0, 3.0))
    m.add(mb.Torque("u", "c", None, direction=-1.0))
    m.add(mb.Driver("d", "O", motion=lambda t: (0.3 * t, 0.3, 0.0)))
    m.add(mb.Driver("slide", "bc", motion=lambda t: (0.1 * t, 0.1, 0.0)))
    m.compile()
    return m


def test_compiled_residual_equals_numpy_formulation():
    """The integrator's compiled kernel against the vectorised numpy equations, on a random state."""
    from fbl_cli.multibody import equations as eq, kernel

    if kernel.residual is None:
        pytest.skip("numba not installed: the numpy formulation is the one in use")
    m = every_element_model()
    rng = np.random.default_rng(1)
    n, k = m.n_coordinates, m.n_constraints
    q = m.initial_coordinates() + 0.01 * rng.standard_normal(n)
    v, qdd, lam = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(k)
    u = np.array([0.7])
    drive = eq.driver_values(m, 0.4)
    ref_res, ref_phi = eq.dynamic_residual(m, eq.JacobianAssembler(m), q, v, qdd, lam, 0.4, u, drive)
    res, phi = kernel.residual(q, v, qdd, lam, drive[:, 0].copy(), u, np.zeros(n), *m.kernel_arrays)
    assert res == pytest.approx(ref_res, abs=1e-12)
    assert phi == pytest.approx(ref_phi, abs=1e-14)


def test_spring_load_sensor_matches_element_forces():
    """The vectorised sensor against the equations' own spring forces, state by state."""
    from fbl_cli.multibody import equations as eq

    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("a", 1.0, 0.1, (0.0, 0.5), 0.2))
    m.add(mb.Body("b", 0.5, 0.05, (0.4, 0.6), -0.1))
    m.add(mb.RotationalSpring("k", "a", "b", 30.0, 0.2))
    m.add(mb.TranslationalSpring("s", "a", (0.1, 0.5), "b", (0.5, 0.7), 500.0, 3.0))
    m.compile()
    rng = np.random.default_rng(2)
    Q = m.initial_coordinates() + 0.05 * rng.standard_normal((5, 6))
    V = rng.standard_normal((5, 6))
    L = np.zeros((5, 0))
    torque = mb.SpringLoad("k", spring="k").evaluate(m, Q, V, L)
    tension = mb.SpringLoad("s", spring="s").evaluate(m, Q, V, L)
    for k in range(5):
        t_ref, f_ref, _ = eq.spring_forces(m, Q[k], V[k])
        assert torque[k] == pytest.approx(t_ref[0], rel=1e-12)
        assert tension[k] == pytest.approx(f_ref[0], rel=1e-12)


@pytest.mark.parametrize("solver", SOLVERS)
def test_slide_driver_force_on_an_incline(solver):
    """A block pushed up a 30 degree incline at constant acceleration: F = m (a + g sin 30)."""
    beta, mass, acc = np.radians(30.0), 2.0, 1.5
    axis = (np.cos(beta), np.sin(beta))
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("block", mass, 0.01, (0.0, 0.0), beta))
    m.add(mb.Prismatic("rail", mb.GROUND, "block", (0.0, 0.0), axis))
    m.add(mb.Driver("push", "rail", motion=lambda t: (0.5 * acc * t * t, acc * t, acc)))
    m.compile()
    res = mb.simulate(m, 0.5, **SOLVERS[solver])
    assert res.success and res.stats.max_constraint_residual < 1e-8
    force = res.sensor(m, mb.DriverLoad("F", driver="push"))
    assert force == pytest.approx(mass * (acc + G * np.sin(beta)), rel=1e-6)
    travelled = res.q[-1, :2] @ np.asarray(axis)
    assert travelled == pytest.approx(0.5 * acc * 0.5 ** 2, rel=1e-9)


def test_slider_crank_driver_torque_by_virtual_work():
    """Crank-driven slider with a spring on the slider: tau = F x'(theta) from the closed-form kinematics."""
    r, l, k_s = 0.05, 0.2, 400.0
    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("crank", 1e-6, 1e-9, (r / 2, 0.0), 0.0))
    m.add(mb.Body("rod", 1e-6, 1e-9, (r + l / 2, 0.0), 0.0))
    m.add(mb.Body("slider", 1e-6, 1e-9, (r + l, 0.0), 0.0))
    m.add(mb.Revolute("O", mb.GROUND, "crank", (0.0, 0.0)))
    m.add(mb.Revolute("A", "crank", "rod", (r, 0.0)))
    m.add(mb.Revolute("B", "rod", "slider", (r + l, 0.0)))
    m.add(mb.Prismatic("rail", mb.GROUND, "slider", (r + l, 0.0), (1.0, 0.0)))
    m.add(mb.TranslationalSpring("spring", mb.GROUND, (0.0, 0.0), "slider", (r + l, 0.0), k_s, 0.0))
    w = 0.5  # slow, and nearly massless links: the torque is the spring's, through the kinematics
    m.add(mb.Driver("motor", "O", motion=lambda t: (w * t, w, 0.0)))
    m.compile()
    res = mb.simulate(m, 2.0, step=1e-3)
    assert res.success
    th = w * res.t
    x = r * np.cos(th) + np.sqrt(l ** 2 - (r * np.sin(th)) ** 2)
    dx = -r * np.sin(th) - r ** 2 * np.sin(th) * np.cos(th) / np.sqrt(l ** 2 - (r * np.sin(th)) ** 2)
    expected = k_s * (x - (r + l)) * dx  # the driver supplies the spring's generalized force
    torque = res.sensor(m, mb.DriverLoad("tau", driver="motor"))
    assert np.max(np.abs(torque - expected)) < 1e-4 * np.max(np.abs(expected))


def held_arm_with_sprung_tip():
    """A motor holds a horizontal arm; a tip on a damped torsion spring at its end, tilted down 0.8 rad.

    One degree of freedom with the motor held (the tip's angle), one input torque on the tip.
    """
    tilt = -0.8
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("arm", 1.0, 0.02, (0.2, 0.0), 0.0))
    m.add(mb.Body("tip", 0.5, 0.005, (0.4 + 0.1 * np.cos(tilt), 0.1 * np.sin(tilt)), tilt))
    m.add(mb.Revolute("pivot", mb.GROUND, "arm", (0.0, 0.0)))
    m.add(mb.Revolute("elbow", "arm", "tip", (0.4, 0.0)))
    m.add(mb.RotationalSpring("flex", "arm", "tip", 20.0, 0.3))
    m.add(mb.Torque("u", "tip", None))
    m.add(mb.Driver("motor", "pivot", motion=lambda t: (0.0, 0.0, 0.0)))
    return m.compile()


def test_driver_load_output_follows_the_static_holding_torque():
    """The linear model's holding-torque output along the static path q(u) against nonlinear equilibria.

    A small input u on the tip moves the equilibrium to q(u); there the linear output
    C_q z(u) + D u must equal the finite difference of the holding torque the nonlinear
    statics give, and z(u) = K^-1 B u the finite difference of q(u) (a zero C row fails this).
    """
    m = held_arm_with_sprung_tip()
    eqm = mb.equilibrium(m)
    tau = mb.DriverLoad("tau", driver="motor")
    lin = mb.linearize(m, eqm, outputs=[tau])
    assert np.any(lin.output_position)
    du = 1e-3
    plus, minus = (mb.equilibrium(m, eqm.q, u=np.array([s * du])) for s in (1.0, -1.0))
    assert plus.success and minus.success
    dq_du = (plus.q - minus.q) / (2 * du)
    dtau_du = (plus.driver_loads(m)[0] - minus.driver_loads(m)[0]) / (2 * du)
    dz_du = np.linalg.solve(lin.stiffness, lin.input_matrix)[:, 0]
    assert lin.basis @ dz_du == pytest.approx(dq_du, rel=1e-6, abs=1e-9)
    static_gain = lin.output_position @ dz_du + lin.output_input[:, 0]
    assert static_gain == pytest.approx([dtau_du], rel=1e-6)
    assert abs(dtau_du + 1.0) > 1e-2  # the tip's turn moves its weight's moment: not just the -u reaction
    # the holding torque against the nonlinear sensor at those equilibria
    assert tau.value(m, plus.q, np.zeros(6), plus.lam) == pytest.approx(plus.driver_loads(m)[0], rel=1e-12)


def test_driver_load_output_step_response_matches_nonlinear():
    """Dynamic part (accelerations, damper, the input's direct feedthrough) against a simulation."""
    m = held_arm_with_sprung_tip()
    eqm = mb.equilibrium(m)
    tau = mb.DriverLoad("tau", driver="motor")
    lin = mb.linearize(m, eqm, outputs=[tau])
    assert lin.output_input[0, 0] != 0.0  # an input torque on the tip loads the motor at once
    t = np.linspace(0, 1.0, 2001)
    du = 0.02
    lin_resp = control.forced_response(lin.state_space(), t, np.full_like(t, du)).outputs
    # rho_inf < 1: without numerical damping the multipliers (the driver load) pick up a growing
    # Nyquist-rate sawtooth (2.6e-3 N m after 1 s here, positions unaffected)
    res = mb.simulate(m, 1.0, step=5e-4, q0=eqm.q, rho_inf=0.6, controller=lambda t, q, v: np.array([du]))
    assert res.success
    nonlin = res.sensor(m, tau) - eqm.driver_loads(m)[0]
    err = np.max(np.abs(np.interp(t, res.t, nonlin) - lin_resp))
    assert np.ptp(lin_resp) > 2 * du  # overshoot: the input's direct load, then the tip's swing
    assert err < 2e-3 * np.max(np.abs(lin_resp))  # measured 4.4e-4


def test_driver_load_output_of_released_drivers_is_refused():
    m = held_arm_with_sprung_tip()
    with pytest.raises(ValueError, match="'tau' reads a driver's load.*hold_drivers=False"):
        mb.linearize(m, mb.equilibrium(m), outputs=[mb.DriverLoad("tau", driver="motor")], hold_drivers=False)


# --------------------------------------------------------------------------- redundant constraints


def pinned_rod(second_pivot=None, driven=False):
    """The 1 m rod hanging from a pivot at the origin, with a second revolute to ground at ``second_pivot``."""
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("rod", 2.0, 2.0 / 12, position=(0.0, -0.5), angle=-np.pi / 2))
    m.add(mb.Revolute("pivot", mb.GROUND, "rod", at=(0.0, 0.0)))
    if second_pivot is not None:
        m.add(mb.Revolute("pivot2", mb.GROUND, "rod", at=second_pivot))
    if driven:
        m.add(mb.Driver("motor", "pivot", motion=lambda t: (0.0, 0.0, 0.0)))
    return m.compile()


def test_coincident_pivots_are_redundant_and_named():
    """Two pins at the same point: their x rows and their y rows are equal, rank 2 of 4, one real dof."""
    m = pinned_rod(second_pivot=(0.0, 0.0))
    q = mb.assemble(m)
    rank = mb.constraint_rank(m, q)
    assert (rank.rows, rank.rank, rank.redundant, rank.degrees_of_freedom) == (4, 2, 2, 1)
    assert rank.joints == ("pivot", "pivot2")
    assert rank.smallest < 1e-14  # exact repetition: round-off only
    with pytest.raises(mb.RedundantConstraintError, match=r"joints pivot, pivot2.*1 degree of freedom, not -1"):
        mb.check_redundancy(m, q)
    res = mb.simulate(m, 0.01, step=1e-3)  # refused with the reason, not "Factor is exactly singular"
    assert not res.success and "redundant constraints" in res.message


def test_rod_pinned_at_two_points_is_a_structure_with_one_redundant_row():
    """Pins 1 m apart on one rigid rod: 4 rows on 3 coordinates, the distance row repeats; dof 0."""
    m = pinned_rod(second_pivot=(0.0, -1.0))
    rank = mb.constraint_rank(m, mb.assemble(m))
    assert (rank.rank, rank.redundant, rank.degrees_of_freedom) == (3, 1, 0)
    assert set(rank.joints) == {"pivot", "pivot2"}


def test_second_prismatic_on_one_slider_is_redundant():
    """A cart on two parallel rails (with a pendulum): the rails' normal and angle rows repeat; the swing is free."""
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("cart", 1.0, 0.01, (0.0, 0.0)))
    m.add(mb.Body("rod", 0.2, 0.0017, (0.0, -0.15), -np.pi / 2))
    m.add(mb.Prismatic("rail", mb.GROUND, "cart", (0.0, 0.0), (1.0, 0.0)))
    m.add(mb.Prismatic("rail2", mb.GROUND, "cart", (0.5, 0.0), (1.0, 0.0)))
    m.add(mb.Revolute("hinge", "cart", "rod", (0.0, 0.0)))
    m.add(mb.Driver("push", "rail", motion=lambda t: (0.0, 0.0, 0.0)))
    m.compile()
    rank = mb.constraint_rank(m, mb.assemble(m))
    assert (rank.rows, rank.rank, rank.degrees_of_freedom) == (7, 5, 1)
    assert rank.joints == ("rail", "rail2")


def test_driver_on_a_locked_joint_is_named():
    """A driver on a pivot that a second pin already locks: the driver row repeats the loop's."""
    m = pinned_rod(second_pivot=(0.0, -1.0), driven=True)
    rank = mb.constraint_rank(m, mb.assemble(m))
    assert rank.redundant == 2 and rank.degrees_of_freedom == 0
    assert "driver motor" in rank.joints


def near_toggle_fourbar(delta, scale=1.0, gravity=(0.0, -G)):
    """Crank-rocker whose coupler and rocker are straight (a toggle) at crank angle pi, built at pi - delta.

    Base 0.4, crank 0.15, coupler 0.3, rocker 0.25 (times ``scale``): b + c = base + a, so at crank angle
    pi the dyad A-C-O_c is stretched straight and the constraint Jacobian with the crank driven loses rank.
    """
    base, a, b, c = 0.4 * scale, 0.15 * scale, 0.3 * scale, 0.25 * scale
    Oa, A, C, Oc = fourbar_pose(np.pi - delta, base, a, b, c)
    m = mb.Model(gravity=gravity)
    for name, (p, r), mass in zip("abc", [(Oa, A), (A, C), (Oc, C)], (0.3, 0.6, 0.5)):
        d = r - p
        L = np.linalg.norm(d)
        m.add(mb.Body(name, mass, mass * L ** 2 / 12, tuple((p + r) / 2), float(np.arctan2(d[1], d[0]))))
    m.add(mb.Revolute("O_a", mb.GROUND, "a", tuple(Oa)))
    m.add(mb.Revolute("A", "a", "b", tuple(A)))
    m.add(mb.Revolute("C", "b", "c", tuple(C)))
    m.add(mb.Revolute("O_c", "c", mb.GROUND, tuple(Oc)))
    away = -0.5  # the crank turns 0.5 rad away from the toggle in 0.5 s (quintic, rest to rest)
    s = lambda t: min(t / 0.5, 1.0)
    m.add(mb.Driver("crank", "O_a", motion=lambda t: (away * (10 * s(t) ** 3 - 15 * s(t) ** 4 + 6 * s(t) ** 5),
                                                    away / 0.5 * 30 * s(t) ** 2 * (1 - s(t)) ** 2 if t < 0.5 else 0.0,
                                                    away / 0.25 * 60 * s(t) * (1 - s(t)) * (1 - 2 * s(t))
                                                    if t < 0.5 else 0.0)))
    return m.compile()


def test_near_toggle_fourbar_is_valid_and_its_driver_work_balances_the_energy():
    """1e-3 rad from a toggle: the smallest singular value is small but far above RANK_RTOL, so the model is
    accepted; driven away from the toggle rest to rest, the driver's work equals the potential energy gained."""
    m = near_toggle_fourbar(1e-3)
    q = mb.assemble(m)
    rank = mb.check_redundancy(m, q)
    assert rank.redundant == 0 and rank.degrees_of_freedom == 0
    assert mb.RANK_RTOL * 1e3 < rank.smallest < 1e-2  # near-singular, yet clearly not redundant
    res = mb.simulate(m, 0.6, step=2e-4)
    assert res.success, res.message
    tau = res.sensor(m, mb.DriverLoad("tau", driver="crank"))
    rate = np.array([m.drivers[0].motion(t)[1] for t in res.t])
    work = np.trapezoid(tau * rate, res.t)
    potential = -(res.q @ m.constant_force)
    gained = potential[-1] - potential[0]
    assert abs(gained) > 0.05
    assert work == pytest.approx(gained, rel=2e-3)


def test_rank_tolerance_does_not_depend_on_the_model_size():
    """The same near-toggle four-bar in millimetre scale and in 10 m scale: the same scaled smallest singular value."""
    small = near_toggle_fourbar(1e-3, scale=1e-2)
    large = near_toggle_fourbar(1e-3, scale=25.0)
    s_small = mb.constraint_rank(small, mb.assemble(small)).smallest
    s_large = mb.constraint_rank(large, mb.assemble(large)).smallest
    assert s_small == pytest.approx(s_large, rel=1e-6)


def test_scalar_sensor_values_equal_the_vectorised_ones():
    """JointAngle and ChordAngle read one state in floats (a controller's every sample): same numbers."""
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("a", 1.0, 0.1, (0.3, 0.0), 0.0))
    m.add(mb.Body("b", 1.0, 0.1, (0.6, 0.2), 0.7))
    m.add(mb.Revolute("pin", mb.GROUND, "a", (0.0, 0.0)))
    m.add(mb.Revolute("knee", "a", "b", (0.6, 0.0)))
    m.compile()
    rng = np.random.default_rng(3)
    q, v = m.initial_coordinates() + 0.1 * rng.standard_normal(6), rng.standard_normal(6)
    lam = np.zeros(m.n_constraints)
    for s in (mb.JointAngle("k", joint="knee", offset=0.2), mb.JointAngle("w", joint="pin", rate=True),
              mb.ChordAngle("c", start=("a", (0.0, 0.0)), end=("b", (0.9, 0.3)), offset=0.1)):
        assert s.value(m, q, v, lam) == pytest.approx(float(s.evaluate(m, q[None], v[None], lam[None])[0]), abs=1e-14)


def test_chord_deflection_read_at_every_sample_is_the_closed_form_after_the_initial_pose_moves():
    """ChordDeflection keeps its initial-pose offset and, on a compiled model, its points' body-fixed coordinates
    between readings (a closed loop reads it every sample): each reading, at several poses, compiled or not and
    after a body's initial pose is changed and the model compiled again, is the hand-computed displacement of the
    node from the chord less its value in the initial pose (which sits the points on their given global points)."""
    def rot(a, v):
        return np.array([math.cos(a) * v[0] - math.sin(a) * v[1], math.sin(a) * v[0] + math.cos(a) * v[1]])

    m = mb.Model()
    for name, pos, angle in (("A", (0.0, 0.0), 0.0), ("B", (1.0, 0.1), 0.2), ("C", (0.5, 0.3), -0.1)):
        m.add(mb.Body(name, 1.0, 0.1, pos, angle))
    sensor = mb.ChordDeflection("d", "m", ("A", (0.0, 0.0)), ("B", (1.0, 0.0)), ("C", (0.5, 0.05)))

    def expected(q):
        q0 = m.initial_coordinates()
        def offset(x):
            pts = [x[3 * k:3 * k + 2] + rot(x[3 * k + 2], rot(-q0[3 * k + 2], np.asarray(at) - q0[3 * k:3 * k + 2]))
                   for k, at in ((0, (0.0, 0.0)), (1, (1.0, 0.0)), (2, (0.5, 0.05)))]
            e = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
            return float(np.dot(pts[2] - pts[0], [-e[1], e[0]]))
        return offset(q) - offset(q0)

    move = np.array([0.01, -0.02, 0.03, 0.02, 0.01, -0.05, -0.01, 0.04, 0.02])
    for compiled in (False, True, True):  # not compiled, compiled, compiled again after the initial pose moved
        if compiled:
            m.compile()
        for scale in (1.0, -0.5, 2.0):  # later readings use what the first kept
            q = m.initial_coordinates() + scale * move
            assert sensor.value(m, q, np.zeros_like(q), np.zeros(0)) == pytest.approx(expected(q), abs=1e-14)
        q0 = m.initial_coordinates()
        assert sensor.value(m, q0, np.zeros_like(q0), np.zeros(0)) == pytest.approx(0.0, abs=1e-15)
        m.bodies[2].position = (0.55 + 0.1 * compiled, 0.25)  # another initial pose
        m.bodies[2].angle = 0.2 * compiled


def test_chord_angle_read_at_every_sample_is_the_closed_form_after_the_model_is_compiled_again():
    """ChordAngle keeps its points' body-fixed coordinates while the compiled model's initial pose stays: each
    reading is atan2 of the hand-computed points, before and after a body's initial pose moves and the model is
    compiled again (the kept coordinates are then worked out anew), and equals the vectorised evaluation."""
    def rot(a, v):
        return np.array([math.cos(a) * v[0] - math.sin(a) * v[1], math.sin(a) * v[0] + math.cos(a) * v[1]])

    m = mb.Model()
    for name, pos, angle in (("A", (0.0, 0.0), 0.1), ("B", (1.0, 0.2), -0.3)):
        m.add(mb.Body(name, 1.0, 0.1, pos, angle))
    sensor = mb.ChordAngle("c", "rad", ("A", (0.1, 0.0)), ("B", (0.9, 0.3)))

    def expected(q):
        q0 = m.initial_coordinates()
        pts = [q[3 * k:3 * k + 2] + rot(q[3 * k + 2], rot(-q0[3 * k + 2], np.asarray(at) - q0[3 * k:3 * k + 2]))
               for k, at in ((0, (0.1, 0.0)), (1, (0.9, 0.3)))]
        return math.atan2(*(pts[1] - pts[0])[::-1])

    move = np.array([0.01, -0.02, 0.3, 0.02, 0.01, -0.5])
    for _ in range(2):  # compiled, then compiled again after the initial pose moved
        m.compile()
        for scale in (1.0, -0.5, 2.0):
            q = m.initial_coordinates() + scale * move
            zero = np.zeros_like(q)
            assert sensor.value(m, q, zero, np.zeros(0)) == pytest.approx(expected(q), abs=1e-14)
            assert sensor.value(m, q, zero, np.zeros(0)) == pytest.approx(
                float(sensor.evaluate(m, q[None], zero[None], np.zeros((1, 0)))[0]), abs=1e-14)
        m.bodies[1].position = (1.1, 0.1)
        m.bodies[1].angle = 0.4
