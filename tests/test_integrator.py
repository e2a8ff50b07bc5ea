"""The generalized-alpha integrator on problems with exact answers, in fixed-step and adaptive mode.

Each reference problem is defined once and run against both modes, refined three times (the
step halved; the tolerance cut tenfold): the error must fall as the scheme's order says, from
the first sample on, through singular poses, and with Newton's tolerance not in the way.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fbl_cli import multibody as mb

G = 9.81
REFINEMENTS = {  # three runs each, coarse to fine
    "fixed": [dict(step=h) for h in (1e-3, 5e-4, 2.5e-4)],
    "adaptive": [dict(step=1e-3, adaptive=True, rtol=r, atol=1e-3 * r) for r in (1e-5, 1e-6, 1e-7)],
}


# ----------------------------------------------------------------------------- reference problems


def pinned_pair():
    """Two bodies pinned together, no gravity, translating: q(t) = q0 + v0 t, lam = 0 exactly."""
    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("a", 1.0, 0.1, (0.1, 0.23), 0.3))
    m.add(mb.Body("b", 2.0, 0.3, (1.1, 0.33), -0.2))
    m.add(mb.Revolute("ab", "a", "b", (0.6, 0.3)))
    m.compile()
    return m, m.initial_coordinates(), np.array([0.3, 0.7, 0.0] * 2)


def nfourbar(n: int):
    """IFToMM benchmark A02: n four-bar windows of 2n + 1 uniform bars (1 m, 1 kg) under gravity.

    The cranks start vertical and B0 (the first crank's tip) moves at 1 m/s along +x; at the
    horizontal poses all bars align and the constraints are redundant (singular).
    """
    m = mb.Model(gravity=(0.0, -G))
    for i in range(n + 1):
        m.add(mb.Body(f"crank{i}", 1.0, 1.0 / 12, (float(i), 0.5), np.pi / 2))
        m.add(mb.Revolute(f"A{i}", mb.GROUND, f"crank{i}", (float(i), 0.0)))
    for i in range(n):
        m.add(mb.Body(f"coupler{i}", 1.0, 1.0 / 12, (i + 0.5, 1.0), 0.0))
        m.add(mb.Revolute(f"B{i}", f"crank{i}", f"coupler{i}", (float(i), 1.0)))
        m.add(mb.Revolute(f"B{i}'", f"coupler{i}", f"crank{i + 1}", (i + 1.0, 1.0)))
    m.compile()
    v = np.zeros(m.n_coordinates)
    v[:3 * (n + 1)] = np.tile([0.5, 0.0, -1.0], n + 1)  # cranks turn at -1 rad/s about their pivots
    v[3 * (n + 1)::3] = 1.0  # the couplers translate with the crank tips
    return m, m.initial_coordinates(), v


def nfourbar_b0x(n: int, t: np.ndarray) -> np.ndarray:
    """x of B0 from the exact 1-DOF motion: every crank at one angle theta, the couplers translating,

    ((n + 1)/3 + n) theta'' = -g ((n + 1)/2 + n) cos theta   (unit bars), theta(0) = pi/2, theta'(0) = -1.
    """
    inertia, weight = (n + 1) / 3 + n, (n + 1) / 2 + n
    sol = solve_ivp(lambda _, y: [y[1], -G * weight / inertia * np.cos(y[0])], (0.0, t[-1]), [np.pi / 2, -1.0],
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    return np.cos(sol.sol(t)[0])


def wave(t):
    """Prescribed angle 0.5 sin(5 t) with its rates: a jerk of -62.5 rad/s^3 at the start."""
    return 0.5 * np.sin(5 * t), 2.5 * np.cos(5 * t), -12.5 * np.sin(5 * t)


def driven_pendulum():
    """Rod of 1 m, 2 kg hanging from a pin, its angle driven along ``wave``."""
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("rod", 2.0, 2.0 / 12, position=(0.0, -0.5), angle=-np.pi / 2))
    m.add(mb.Revolute("pivot", mb.GROUND, "rod", at=(0.0, 0.0)))
    m.add(mb.Driver("motor", "pivot", motion=lambda t: tuple(float(x) for x in wave(t))))
    return m.compile()


def pendulum_torque(t):
    """Exact driver torque J_O f'' + m g l sin f of ``driven_pendulum``."""
    f, _, fdd = wave(t)
    return 2.0 / 3.0 * fdd + 2.0 * G * 0.5 * np.sin(f)


ANDREWS_START = (-0.0617138900142764496358948458001, 0.0, 0.455279819163070380255912382449,
                 0.222668390165885884674473185609, 0.487364979543842550225598953530,
                 -0.222668390165885884674473185609, 1.23054744454982119249735015568)
"""Andrews' squeezer's consistent start (Hairer & Wanner, Solving ODEs II, VII.7): beta, Theta, gamma,
Phi, delta, Omega, epsilon [rad], at rest."""
ANDREWS_END = (15.81077119629904, -15.75637105984298, 0.04082224013073101, -0.5347301163226948,
               0.5244099658805304, 0.5347301163226948, 1.048080741042263)
"""The same angles at t = 0.03 s, the reference of Mazzia & Magherini's test set (RADAU5, tight tolerances)."""


def andrews_squeezer(turns: int = 0) -> mb.Model:
    """Andrews' squeezer (7 bodies, 10 pins, a spring, a 0.033 N m drive; no gravity) in body coordinates.

    Data and angles as Hairer & Wanner's; body k's angle is the absolute angle of its link, plus
    ``turns`` full turns (the same motion, with the coordinates' round-off of large angles). A body
    pivoting on the ground needs only its inertia about the pivot (no gravity): its centre of mass is
    put on its link's line at the distance that gives it.
    """
    m1, m2, m3, m4, m5, m6, m7 = .04325, .00365, .02373, .00706, .07050, .00706, .05498
    i1, i2, i3, i4, i5, i6, i7 = 2.194e-6, 4.410e-7, 5.255e-6, 5.667e-7, 1.169e-5, 5.667e-7, 1.912e-5
    xa, ya, xb, yb, xc, yc = -.06934, -.00227, -.03635, .03273, .014, .072
    d, da, e, ea, rr, ra = 28e-3, 115e-4, 2e-2, 1421e-5, 7e-3, 92e-5
    l0, ss, sa, sb, sc, sd = 7785e-5, 35e-3, 1874e-5, 1043e-5, 18e-3, 2e-2
    ta, tb, u, ua, ub, zf, zt, fa = 2308e-5, 916e-5, 4e-2, 1228e-5, 449e-5, 2e-2, 4e-2, 1421e-5
    be, th, ga, ph, de, om, ep = ANDREWS_START
    assert ss  # (the pin B - E distance follows from the start pose)

    def unit(a):
        return np.array([np.cos(a), np.sin(a)])

    A, B, C = np.array([xa, ya]), np.array([xb, yb]), np.array([xc, yc])
    F = rr * unit(be)
    E = F - d * unit(be + th)
    G = A + zt * unit(de)
    H = A - u * unit(ep + np.pi / 2)
    D = B + sd * unit(ga) - sc * unit(ga + np.pi / 2)
    turn = 2 * np.pi * turns
    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("b1", m1, i1, tuple(ra * unit(be)), be + turn))
    m.add(mb.Body("b2", m2, i2, tuple(F - da * unit(be + th)), be + th + turn))
    m.add(mb.Body("b3", m3, i3, tuple(B + np.hypot(sa, sb) * unit(ga)), ga + turn))
    m.add(mb.Body("b4", m4, i4, tuple(G + (e - ea) * (E - G) / e), ph + de + turn))
    m.add(mb.Body("b5", m5, i5, tuple(A + np.hypot(ta, tb) * unit(de)), de + turn))
    m.add(mb.Body("b6", m6, i6, tuple(H + (zf - fa) * (E - H) / zf), om + ep + turn))
    m.add(mb.Body("b7", m7, i7, tuple(A + np.hypot(ua, ub) * unit(ep)), ep + turn))
    for name, i, j, at in (("O", mb.GROUND, "b1", np.zeros(2)), ("F", "b1", "b2", F), ("B", mb.GROUND, "b3", B),
                           ("E3", "b2", "b3", E), ("A5", mb.GROUND, "b5", A), ("G", "b5", "b4", G),
                           ("E4", "b2", "b4", E), ("A7", mb.GROUND, "b7", A), ("H", "b7", "b6", H),
                           ("E6", "b2", "b6", E)):
        m.add(mb.Revolute(name, i, j, tuple(at)))
    m.add(mb.TranslationalSpring("spring", "b3", tuple(D), mb.GROUND, tuple(C), 4530.0, 0.0, rest=l0))
    m.add(mb.Torque("drive", "b1", 0.033))
    return m.compile()


def andrews_angles(q: np.ndarray, turns: int = 0) -> np.ndarray:
    """Hairer & Wanner's seven angles from the body coordinates (last axis)."""
    t = q[..., 2::3] - 2 * np.pi * turns
    return np.stack([t[..., 0], t[..., 1] - t[..., 0], t[..., 2], t[..., 3] - t[..., 4], t[..., 4],
                     t[..., 5] - t[..., 6], t[..., 6]], -1)


def andrews_reference(model: mb.Model, t_end: float, rtol: float = 1e-13) -> np.ndarray:
    """q(t_end) of a model at rest at its initial pose, from the index-1 form (q'' and lam solved from
    M q'' + Phi_q^T lam = Q, Phi_q q'' = gamma) integrated by scipy's DOP853: a second formulation."""
    from fbl_cli.multibody import equations as eq

    n, jac, none = model.n_coordinates, eq.JacobianAssembler(model), np.zeros((0, 3))
    K = np.zeros((n + model.n_constraints,) * 2)
    K[:n, :n] = np.diag(model.mass_diagonal)

    def rates(t, y):
        q, v = y[:n], y[n:]
        G = jac.matrix(jac.values(model, q)).toarray()
        K[:n, n:], K[n:, :n] = G.T, G
        b = np.concatenate([eq.applied_forces(model, q, v, t, np.zeros(0)), eq.acceleration_rhs(model, q, v, none)])
        return np.concatenate([v, np.linalg.solve(K, b)[:n]])

    y0 = np.concatenate([mb.assemble(model, model.initial_coordinates(), 0.0), np.zeros(n)])
    return solve_ivp(rates, (0.0, t_end), y0, method="DOP853", rtol=rtol, atol=rtol).y[:n, -1]


def assert_second_order(run, mode: str) -> np.ndarray:
    """The error of ``run(**settings)`` at each refinement falls as second order says; returns them.

    Fixed steps: 4x per halving. Adaptive: at least 3x per tenfold tolerance (the local error
    h^3 ~ rtol makes it 10^(2/3) = 4.6x once the steps are set by the tolerance, not the start).
    """
    err = np.array([run(**settings) for settings in REFINEMENTS[mode]])
    ratios = err[:-1] / err[1:]
    if mode == "fixed":
        assert ratios == pytest.approx([4.0, 4.0], rel=0.15), err
    else:
        assert np.all(ratios > 3.0), err
    return err


# ---------------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("mode", REFINEMENTS)
def test_unloaded_pinned_pair_translates_exactly(mode):
    """No load and no multiplier: Newton's tests need their absolute floor to accept lam = 0."""
    m, q0, v0 = pinned_pair()
    res = mb.simulate(m, 1.0, q0=q0, v0=v0, **REFINEMENTS[mode][0])
    assert res.success, res.message
    assert np.max(np.abs(res.q - (q0 + np.outer(res.t, v0)))) < 1e-12
    assert np.max(np.abs(res.lam)) < 1e-7  # [N]; index-3 round-off, beta' M eps ~ 1e-8 N at h = 1 ms


@pytest.mark.parametrize("mode", REFINEMENTS)
def test_nfourbar_passes_singular_poses_at_second_order(mode):
    """A02 with 2 windows for 1 s (all bars in line at 0.71 s): B0 against the exact 1-DOF motion."""

    def run(**settings):
        m, q0, v0 = nfourbar(2)
        res = mb.simulate(m, 1.0, q0=q0, v0=v0, **settings)
        assert res.success, res.message
        b0x = res.q[:, 0] + 0.5 * np.cos(res.q[:, 2])
        return np.max(np.abs(b0x - nfourbar_b0x(2, res.t)))

    assert assert_second_order(run, mode)[0] < 2e-3


@pytest.mark.parametrize("mode", REFINEMENTS)
def test_driver_torque_is_second_order_from_the_first_sample(mode):
    """The first 20 ms of the driven pendulum's torque, with the jerk nonzero at the start."""

    def run(**settings):
        m = driven_pendulum()
        res = mb.simulate(m, 0.02, **settings)
        assert res.success, res.message
        tau = res.sensor(m, mb.DriverLoad("tau", driver="motor"))
        return np.max(np.abs(tau - pendulum_torque(res.t)))

    assert assert_second_order(run, mode)[0] < 2e-5 * 2.0 * G * 0.5  # of the gravity torque scale


def test_changing_steps_keep_the_driver_torque_second_order():
    """Steps alternating between h and 1.3 h (a sampled loop that retargets): the shifts of the
    start values to each new step keep the torque error O(h^2)."""
    err = []
    for h in (2e-3, 1e-3, 5e-4):
        m = driven_pendulum()
        solver = mb.GeneralizedAlpha(m, mb.consistent_state(m, 0.0, mb.assemble(m), np.zeros(3), np.zeros(0)), h)
        t, lam = [], []
        while solver.t < 0.3:
            solver.retarget(1.3 * h if len(t) % 2 else h)
            state = solver.step()
            t.append(state.t), lam.append(state.lam)
        tau = mb.DriverLoad("tau", driver="motor").evaluate(m, np.zeros((len(t), 3)), np.zeros((len(t), 3)),
                                                            np.array(lam))
        err.append(np.max(np.abs(tau - pendulum_torque(np.array(t)))))
    err = np.array(err)
    assert err[:-1] / err[1:] == pytest.approx([4.0, 4.0], rel=0.15)


def test_small_steps_are_not_limited_by_newton():
    """Newton's tests do not depend on the step: at h = 1e-4 and 5e-5 the A02 error still falls as
    h^2 (a test on the position correction alone let the accelerations drift like 1/h^2)."""
    err = []
    for h in (1e-4, 5e-5):
        m, q0, v0 = nfourbar(1)
        res = mb.simulate(m, 0.05, step=h, q0=q0, v0=v0)
        assert res.success, res.message
        err.append(np.max(np.abs(res.q[:, 0] + 0.5 * np.cos(res.q[:, 2]) - nfourbar_b0x(1, res.t))))
    assert err[0] / err[1] == pytest.approx(4.0, rel=0.15)


# ------------------------------------------------------------------ compiled Newton against numpy


def _step_both(model, state, step: float, steps: int):
    """The compiled Newton step and the numpy reference iteration side by side: largest differences
    of q [m, rad] and of the reactions Phi_q^T lam [N, N m] over the run (at a singular pose lam
    itself is not unique), and the two solvers."""
    from fbl_cli.multibody.equations import JacobianAssembler

    jac = JacobianAssembler(model)
    solvers = [mb.GeneralizedAlpha(model, state, step, compiled=c) for c in (False, True)]
    assert solvers[1].compiled and not solvers[0].compiled
    dq = dreaction = 0.0
    for _ in range(steps):
        ref, new = (s.step() for s in solvers)
        dq = max(dq, np.max(np.abs(new.q - ref.q)))
        reaction = [jac.transpose_times(jac.values(model, s.q), s.lam) for s in (ref, new)]
        dreaction = max(dreaction, np.max(np.abs(reaction[1] - reaction[0])))
    return dq, dreaction, solvers


def test_compiled_substitution_matches_superlu():
    """kernel.lu_solve on SuperLU's stored factors (row pivoting, column order) solves the iteration matrix."""
    from fbl_cli.multibody import kernel
    
    m, q0, v0 = nfourbar(2)
    state = mb.consistent_state(m, 0.0, mb.assemble(m, q0, 0.0), v0, np.zeros(0))
    solver = mb.GeneralizedAlpha(m, state, 1e-3)
    solver._factorize(state.q, state.v, state.lam, 1e-3)
    A = solver._lu  # the factorised saddle-point matrix (zero constraint block: pivoting needed)
    b = np.random.default_rng(3).standard_normal(A.shape[0])
    x, work = np.empty_like(b), np.empty_like(b)
    kernel.lu_solve(b, *kernel.factor_arrays(A), work, x)
    assert np.max(np.abs(x - A.solve(b))) <= 1e-12 * np.max(np.abs(x))


@pytest.mark.parametrize("case", ["A02 through singular poses", "driven pendulum"])
def test_compiled_newton_step_matches_the_numpy_iteration(case):
    """The same states to round-off, step after step: positions to 1e-11 m, the reactions to what the
    index-3 scheme makes of that (beta' M times it); the same iterations, but for one more or less at
    a few steps through the singular pose, where round-off decides when the tests are met."""
    if case == "driven pendulum":
        m = driven_pendulum()
        state = mb.consistent_state(m, 0.0, mb.assemble(m), np.zeros(3), np.zeros(0))
        steps = 300
    else:
        m, q0, v0 = nfourbar(2)
        state = mb.consistent_state(m, 0.0, mb.assemble(m, q0, 0.0), v0, np.zeros(0))
        steps = 1000  # 1 s: all bars in line at 0.71 s
    dq, dreaction, (ref, new) = _step_both(m, state, 1e-3, steps)
    beta_p = new._coefficients(1e-3)[0]
    assert dq < 1e-11 and dreaction < beta_p * np.max(m.mass_diagonal) * 1e-11, (dq, dreaction)
    assert abs(new.stats.iterations - ref.stats.iterations) <= 0.005 * ref.stats.iterations
    assert new.stats.factorizations == ref.stats.factorizations


def test_andrews_squeezer_is_in_the_test_sets_reference():
    """The model is Hairer & Wanner's: its start accelerations (their w values) and the index-1 reference run
    to t = 0.03 s agree with the test set's published angles to 2e-9 rad, 1.3e-10 of the largest (16 rad)."""
    m = andrews_squeezer()
    q = mb.assemble(m, m.initial_coordinates(), 0.0)
    qdd = andrews_angles(mb.consistent_state(m, 0.0, q, np.zeros_like(q), np.zeros(0)).qdd)
    assert qdd[:2] == pytest.approx([14222.4439199541138705911625887, -10666.8329399655854029433719415], rel=1e-12)
    assert np.max(np.abs(qdd[2:])) < 1e-9
    assert np.max(np.abs(andrews_angles(andrews_reference(m, 0.03, rtol=1e-12)) - ANDREWS_END)) < 2e-9


def test_newton_is_not_the_floor_of_small_steps():
    """Andrews' squeezer with its angles two turns up (|q| ~ 13 rad), 5 ms at rho_inf = 1 and newton_tol
    1e-14: the error against the index-1 reference keeps falling from h = 5e-7 to 2.5e-7 s. With Newton
    stopping at 16 eps |q| per step it rose there (1.1e-8, 2.6e-9, 1.0e-8 rad); what is left is the
    coordinates' round-off eps |q|, which the index-3 velocity update turns into ~eps |q| / h per step."""
    m = andrews_squeezer(turns=2)
    ref = andrews_angles(andrews_reference(m, 0.005), turns=2)
    err = []
    for h in (1e-6, 5e-7, 2.5e-7):
        res = mb.simulate(m, 0.005, step=h, rho_inf=1.0, newton_tol=1e-14)
        assert res.success, res.message
        err.append(np.max(np.abs(andrews_angles(res.q[-1], turns=2) - ref)))
    assert err[0] / err[1] == pytest.approx(4.0, rel=0.15), err
    assert err[1] / err[2] > 2.5, err


def test_compiled_iteration_matrix_entries_match_the_equations():
    """kernel.tangent_values (K, C, the revolutes' constraint stiffness, Phi_q) against the numpy functions
    of ``equations`` on a random state of a model with every element the kernel knows."""
    m = mb.Model(gravity=(0.3, -G))
    m.add(mb.Body("a", 1.0, 0.1, (0.0, 0.5), 0.2))
    m.add(mb.Body("b", 0.5, 0.05, (0.4, 0.6), -0.1))
    m.add(mb.Body("c", 0.7, 0.02, (0.8, 0.5), 0.4))
    m.add(mb.Body("d", 0.3, 0.01, (1.2, 0.2), 0.1))
    m.add(mb.Revolute("O", mb.GROUND, "a", (0.0, 0.0)))
    m.add(mb.Revolute("ab", "a", "b", (0.1, 0.9), at_j=(0.12, 0.88)))
    m.add(mb.Prismatic("bc", "b", "c", (0.6, 0.6), (1.0, 0.2)))
    m.add(mb.Prismatic("cd", "c", "d", (1.0, 0.3), (0.3, 1.0)))
    m.add(mb.RotationalSpring("k", "a", "b", 30.0, 0.2))
    m.add(mb.RotationalSpring("kg", mb.GROUND, "d", 10.0, 0.1))
    m.add(mb.TranslationalSpring("s", "b", (0.5, 0.7), "c", (0.9, 0.4), 500.0, 3.0))
    m.add(mb.TranslationalSpring("sg", mb.GROUND, (1.5, 0.0), "d", (1.2, 0.3), 200.0, 1.0))
    m.add(mb.Driver("drive", "O", motion=lambda t: (0.3 * t, 0.3, 0.0)))
    m.add(mb.Driver("slide", "bc", motion=lambda t: (0.1 * t, 0.1, 0.0)))
    m.compile()
    rng = np.random.default_rng(4)
    q = m.initial_coordinates() + 0.01 * rng.standard_normal(m.n_coordinates)
    v, lam = rng.standard_normal(m.n_coordinates), rng.standard_normal(m.n_constraints)
    solver = mb.GeneralizedAlpha(m, mb.State(0.0, q, v, np.zeros_like(q), lam), 1e-3)
    solver._iteration_pattern(q, v, lam)
    assert solver._keep is not None  # the compiled entries are in use
    for compiled, reference in zip(solver._tangent_entries(q, v, lam), solver._tangent_entries(q, v, lam, False)):
        assert compiled == pytest.approx(reference, rel=1e-13, abs=1e-13 * max(1.0, np.max(np.abs(reference))))


def test_refactorisation_on_the_stored_order_solves_the_new_matrix():
    """kernel.refactor: the iteration matrix 0.3 s later (another pose of A02, nearer the singular one)
    factorised with the first factors' order and fill solves as SuperLU's own factorisation of it does."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from fbl_cli.multibody import kernel

    m, q0, v0 = nfourbar(2)
    state = mb.consistent_state(m, 0.0, mb.assemble(m, q0, 0.0), v0, np.zeros(0))
    solver = mb.GeneralizedAlpha(m, state, 1e-3)
    for _ in range(300):
        solver.step()
    s = solver.state
    first = solver.stats.pivoting_factorizations
    solver._factorize(s.q, s.v, s.lam, 1e-3)
    assert solver.stats.pivoting_factorizations == first  # reused the stored order
    # the same matrix, rebuilt and factorised by SuperLU
    kv, cv, gv, g = solver._tangent_entries(s.q, s.v, s.lam)
    beta_p, gamma_p = solver._coefficients(1e-3)
    data = np.concatenate([m.mass_diagonal, (gamma_p * cv + kv) / beta_p, gv / beta_p, g, g])
    A = sp.csc_matrix((np.bincount(solver._slot, data, minlength=len(solver._indices)), solver._indices,
                       solver._indptr), shape=(solver._size,) * 2)
    b = np.random.default_rng(5).standard_normal(solver._size)
    x = np.empty_like(b)
    kernel.lu_solve(b, *solver._factors, np.empty_like(b), x)
    reference = splu(A).solve(b)
    assert np.max(np.abs(x - reference)) <= 1e-10 * np.max(np.abs(reference))


def test_compiled_step_bookkeeping_is_the_numpy_arithmetic_bit_for_bit():
    """kernel.step_acceleration and kernel.step_rates (a_{n+1}, the jerk and multiplier rates, their maxima)
    give exactly the numpy expressions the integrator evaluated before, nan and empty vectors included."""
    pytest.importorskip("numba")
    from fbl_cli.multibody import kernel

    rng = np.random.default_rng(15)
    n, m = 126, 120
    qdd_old, a0, qdd = (rng.standard_normal(n) * 10.0 ** rng.integers(-8, 4, n) for _ in range(3))
    lam_old, lam = rng.standard_normal(m), rng.standard_normal(m) * 1e3
    r = 0.6
    am, af = (2 * r - 1) / (r + 1), r / (r + 1)
    a1 = np.empty(n)
    kernel.step_acceleration(qdd_old, a0, qdd, am, af, a1)
    assert np.array_equal(a1, (af * qdd_old - am * a0 + (1 - af) * qdd) / (1 - am))
    span = 7e-4 + 6.9e-4
    jerk, rate = np.empty(n), np.empty(m)
    largest_jerk, largest_qdd = kernel.step_rates(qdd, qdd_old, lam, lam_old, span, jerk, rate)
    assert np.array_equal(jerk, (qdd - qdd_old) / span) and np.array_equal(rate, (lam - lam_old) / span)
    assert largest_jerk == float(abs(jerk).max()) and largest_qdd == float(abs(qdd).max())
    qdd[5] = np.nan
    assert np.isnan(kernel.step_rates(qdd, qdd_old, lam, lam_old, span, jerk, rate)[1])
    assert kernel.step_rates(np.zeros(0), np.zeros(0), lam, lam_old, span, np.zeros(0), rate)[0] == 0.0
