"""Assembly (closing the loops) and static equilibrium (trim) of a compiled Model."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from fbl_cli.multibody import dense
from fbl_cli.multibody import equations as eq
from fbl_cli.multibody.differences import model_differences
from fbl_cli.multibody.model import Model


RANK_RTOL = 1e-8
"""A singular value of the scaled constraint Jacobian below RANK_RTOL times the largest counts as zero.

The Jacobian is made dimensionless first (rotation columns divided by the largest lever arm,
angle rows multiplied by it), so the tolerance does not depend on the model's size or units.
Assembly closes the constraints to 1e-12, so a truly redundant row leaves a singular value at
round-off (~1e-16 relative); a four-bar delta rad from its toggle has one of about 0.1 delta
(1.1e-4 at 1e-3 rad, 1.1e-7 at 1e-6 rad), so poses down to ~1e-7 rad from a toggle still count as valid.
"""


class AssemblyError(ValueError):
    """The constraints cannot be closed from the given pose."""


class RedundantConstraintError(AssemblyError):
    """Some constraint rows repeat others: the joint forces are not determined and the motion cannot be integrated."""


def constraint_labels(model: Model) -> list[str]:
    """A readable name for every constraint row."""
    out = [f"revolute {j.name} (x)" for j in model.revolutes]
    out += [f"revolute {j.name} (y)" for j in model.revolutes]
    out += [f"prismatic {p.name} (normal offset)" for p in model.prismatics]
    out += [f"prismatic {p.name} (angle)" for p in model.prismatics]
    out += [f"driver {d.name}" for d in model.driver_rows]
    return out


def constraint_joints(model: Model) -> list[str]:
    """The joint (or driver) each constraint row belongs to, in row order."""
    out = [j.name for j in model.revolutes] * 2
    out += [p.name for p in model.prismatics] * 2
    out += [f"driver {d.name}" for d in model.driver_rows]
    return out


@dataclass
class ConstraintRank:
    """Rank of the constraint Jacobian at a pose: the real degrees of freedom and the joints that repeat others."""

    coordinates: int
    rows: int
    rank: int
    smallest: float  # smallest singular value / largest (scaled Jacobian), 1 when there are no rows
    joints: tuple[str, ...]  # joints whose rows take part in a dependency; empty when rank == rows
    rtol: float

    @property
    def redundant(self) -> int:
        """Number of constraint rows that repeat others."""
        return self.rows - self.rank

    @property
    def degrees_of_freedom(self) -> int:
        """Coordinates less the independent constraints (not less the rows)."""
        return self.coordinates - self.rank

    @property
    def message(self) -> str:
        """One line: the joints involved and the real degrees of freedom, or that the rows are independent."""
        if not self.redundant:
            return f"{self.rows} independent constraint rows, {self.degrees_of_freedom} degrees of freedom"
        dof = self.degrees_of_freedom
        return (f"redundant constraints: {self.redundant} of the {self.rows} constraint rows repeat others "
                f"(joints {', '.join(self.joints)}; rank {self.rank}, singular values below {self.rtol:g} of "
                f"the largest count as zero), so the mechanism has {dof} degree{'' if dof == 1 else 's'} of "
                f"freedom, not {self.coordinates - self.rows}, and the forces in those joints are not determined: "
                "remove one of them or free one of its directions")


def scaled_jacobian(model: Model, q: np.ndarray) -> np.ndarray:
    """Dense constraint Jacobian made dimensionless: rotation columns / the largest lever arm, angle rows * it."""
    jac = eq.JacobianAssembler(model)
    G = jac.dense(jac.values(model, q))
    lever = float(np.max(np.linalg.norm(model.pt_local, axis=1), initial=0.0)) or 1.0
    G[:, 2::3] /= lever
    nr, npr = len(model.revolutes), len(model.prismatics)
    n_angle_drivers = len(model.dr_i)
    angle_rows = np.r_[2 * nr + npr:2 * nr + 2 * npr, 2 * nr + 2 * npr:2 * nr + 2 * npr + n_angle_drivers]
    G[angle_rows] *= lever
    return G


def constraint_rank(model: Model, q: np.ndarray, rtol: float = RANK_RTOL) -> ConstraintRank:
    """Rank of the constraint Jacobian at q (SVD), and the joints in its left null space (the dependent rows)."""
    model.require_compiled()
    n, m = model.n_coordinates, model.n_constraints
    if m == 0:
        return ConstraintRank(n, 0, 0, 1.0, (), rtol)
    U, sv, _ = np.linalg.svd(scaled_jacobian(model, np.asarray(q, float)), full_matrices=True)
    top = sv[0] if len(sv) and sv[0] > 0 else 1.0
    rank = int(np.sum(sv > rtol * top))
    smallest = float(sv[min(m, n) - 1] / top) if min(m, n) else 1.0
    joints: tuple[str, ...] = ()
    if rank < m:
        weight = np.max(np.abs(U[:, rank:]), axis=1)  # a row in some dependency has weight in the left null space
        names = constraint_joints(model)
        joints = tuple(dict.fromkeys(names[k] for k in np.flatnonzero(weight > 1e-6)))
    return ConstraintRank(n, m, rank, smallest, joints, rtol)


def check_redundancy(model: Model, q: np.ndarray, rtol: float = RANK_RTOL) -> ConstraintRank:
    """The constraint rank at an assembled pose q; raise RedundantConstraintError if some rows repeat others.

    fbl refuses a redundant mechanism rather than dropping rows (as Adams and Simscape do): the
    forces in the repeated joints are then not determined, and reporting one arbitrary split of
    them as the joint load would be a number that does not mean what its name says.
    """
    rank = constraint_rank(model, q, rtol)
    if rank.redundant:
        raise RedundantConstraintError(rank.message)
    return rank


def assemble(model: Model, q: np.ndarray | None = None, t: float = 0.0, tol: float = 1e-12,
             max_iterations: int = 50, compiled: bool = True) -> np.ndarray:
    """Close the constraints from an approximate pose (Gauss-Newton, minimum-norm steps, line search).

    Redundant rows do not stop it (the minimum-norm step copes, and initial conditions hold more
    joints than the loops allow on purpose); ``check_redundancy`` at the assembled pose refuses them.
    ``compiled``: the steps through scipy's sparse LU; False: dense in numpy (``dense``: no scipy to import, the
    same pose to round-off).
    """
    model.require_compiled()
    q = model.initial_coordinates() if q is None else np.array(q, float)
    if model.n_constraints == 0:
        return q
    jac = eq.JacobianAssembler(model)
    drive = eq.driver_values(model, t)
    phi = eq.constraints(model, q, drive)
    norm = np.linalg.norm(phi)
    for _ in range(max_iterations):
        if np.max(np.abs(phi)) < tol:
            return q
        dq = _minimum_norm_step(jac, jac.values(model, q), phi, compiled)
        step = 1.0
        while step > 1e-6:
            trial = q + step * dq
            tphi = eq.constraints(model, trial, drive)
            tnorm = np.linalg.norm(tphi)
            if tnorm < (1 - 1e-4 * step) * norm:
                break
            step /= 2
        else:
            break
        q, phi, norm = trial, tphi, tnorm
    if np.max(np.abs(phi)) < max(tol, 1e-10):
        return q
    worst = int(np.argmax(np.abs(phi)))
    raise AssemblyError(f"the mechanism cannot be assembled: {constraint_labels(model)[worst]} "
                        f"is off by {abs(phi[worst]):.3g} (m or rad) after {max_iterations} iterations")


def _minimum_norm_step(jac, data: np.ndarray, phi: np.ndarray, compiled: bool) -> np.ndarray:
    """dq = -G^T (G G^T + eps I)^-1 phi with G = Phi_q from ``data`` (eps keeps toggles solvable): sparse through
    scipy, or dense in numpy (not ``compiled``)."""
    if not compiled:
        G = jac.dense(data)
        return -(G.T @ np.linalg.solve(G @ G.T + 1e-12 * np.eye(G.shape[0]), phi))
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    G = jac.matrix(data)
    S = (G @ G.T + 1e-12 * sp.identity(G.shape[0])).tocsc()
    return -(G.T @ splu(S).solve(phi))


def load_residual_function(model: Model, t: float, compiled: bool = True):
    """F(q, v, lam, u) = Phi_q^T lam - Q(q, v, t, u), through the compiled kernel when there is one and ``compiled``.

    Zero at static equilibrium (v = 0); its derivatives give the linear model's K, C and B.
    """
    R, zeros = eq.residual_function(model, compiled), np.zeros(model.n_coordinates)
    drive = eq.driver_values(model, t)
    # with q'' = 0 the dynamic residual is Phi_q^T lam - Q
    return lambda q, v, lam, u: R(q, v, zeros, lam, t, np.asarray(u, float), drive)[0]


def force_residual_function(model: Model, t: float, u: np.ndarray, compiled: bool = True):
    """F(q, lam) = Phi_q^T lam - Q(q, 0, t, u): the static force residual."""
    F, zeros = load_residual_function(model, t, compiled), np.zeros(model.n_coordinates)
    return lambda q, lam: F(q, zeros, lam, u)


def static_tangent(model: Model, q: np.ndarray, lam: np.ndarray, t: float = 0.0,
                   u: np.ndarray | None = None, step: float = 1e-7, compiled: bool = True) -> np.ndarray:
    """Tangent stiffness dF/dq = K + d(Phi_q^T lam)/dq by central differences (dense; error ~1e-9 relative),
    the columns of uncoupled bodies together (``differences.grouped_differences``); ``compiled`` as ``load_residual_function``."""
    u = np.zeros(len(model.inputs)) if u is None else u
    F = force_residual_function(model, t, u, compiled)
    return model_differences(lambda x: F(x, lam), q, step, model, q)


def _least_squares_multipliers(model: Model, q, t, u, jac) -> np.ndarray:
    """Multipliers that best balance the applied forces at q: Phi_q^T lam ~ Q (a good Newton start)."""
    if model.n_constraints == 0:
        return np.zeros(0)
    G = jac.dense(jac.values(model, q))
    Q = eq.applied_forces(model, q, np.zeros_like(q), t, u)
    return np.linalg.lstsq(G.T, Q, rcond=None)[0]


FORCE_ROUNDOFF = 100.0
"""Multiple of eps * k * L below which a force residual is round-off and counts as zero.

A spring of stiffness k between points at distance ~L from the origin computes its force from
positions that carry an error of eps * L, so its force carries eps * k * L whatever the load: the
thesis six-bar's 1e7 N/m r1 spring with 0.135 m lever arms gives 3e-10 N, and without gravity
Newton stalls there (3e-11 to 9e-11 N), far above a tolerance relative to a load that is zero.
"""

_GAUSS3 = ((0.5 - 0.5 * np.sqrt(0.6), 5 / 18), (0.5, 8 / 18), (0.5 + 0.5 * np.sqrt(0.6), 5 / 18))


def _lever(model: Model) -> float:
    """The largest lever arm of the model's points from their body's reference [m] (1 when there are none)."""
    return float(np.max(np.linalg.norm(model.pt_local, axis=1), initial=0.0)) or 1.0


def force_floor(model: Model) -> float:
    """The round-off level of the static force residual [N]: FORCE_ROUNDOFF * eps * stiffness * length.

    The stiffness is the stiffest spring (a rotational one as k / L^2), the length the model's largest
    lever arm; it never depends on the loads, so it does not vanish without gravity.
    """
    lever = _lever(model)
    k = max(np.max(np.abs(model.ts_k), initial=0.0), np.max(np.abs(model.rs_k), initial=0.0) / lever ** 2)
    return FORCE_ROUNDOFF * np.finfo(float).eps * k * lever


def _coordinate_name(model: Model, k: int) -> str:
    return f"{model.bodies[k // 3].name} {('x', 'y', 'rotation')[k % 3]}"


@dataclass
class Equilibrium:
    """A static equilibrium: pose, multipliers, and the force each driver needs to hold it.

    Stable or not is a property of its linearisation, not stored here: ``mb.stability(model, eqm)``
    gives the modes, ``.stable`` and ``.unstable_poles`` (it costs a linearisation, which
    ``equilibrium`` itself never needs).
    """

    success: bool
    message: str
    q: np.ndarray
    lam: np.ndarray
    t: float
    iterations: int

    def driver_loads(self, model: Model) -> np.ndarray:
        """Holding torque or force of each driver (positive along its coordinate), in ``driver_rows`` order."""
        nd = len(model.driver_rows)
        return -self.lam[model.n_constraints - nd:] if nd else np.zeros(0)


def _lowest_reduced_stiffness(K: np.ndarray, G: np.ndarray, M: np.ndarray, compiled: bool = True) -> float:
    """Lowest eigenvalue of K (symmetric part) over M on the constraint tangent space (inf if it is empty);
    through scipy, or numpy (``dense``) where not ``compiled``.

    Raises np.linalg.LinAlgError or ValueError when the reduced mass matrix cannot be factorised.
    """
    if not compiled:
        N = dense.null_space(G, rcond=1e-10) if G.shape[0] else np.eye(K.shape[0])
        if not N.shape[1]:
            return np.inf
        return float(dense.generalized_eigh(N.T @ (0.5 * (K + K.T)) @ N, N.T @ M @ N)[0][0])
    import scipy.linalg as la

    N = la.null_space(G, rcond=1e-10) if G.shape[0] else np.eye(K.shape[0])
    if not N.shape[1]:
        return np.inf
    return float(la.eigh(N.T @ (0.5 * (K + K.T)) @ N, N.T @ M @ N, eigvals_only=True)[0])


def _lu_solver(A: np.ndarray, compiled: bool):
    """b -> A^-1 b by one LU of A (scipy's ``lu_factor``), or None where a pivot is exactly zero or the factors are
    not finite; not ``compiled``: numpy's (``dense.lu_solver``)."""
    if not compiled:
        return dense.lu_solver(A)
    import scipy.linalg as la

    with warnings.catch_warnings():
        warnings.simplefilter("error", la.LinAlgWarning)
        try:
            lu = la.lu_factor(A)
        except (la.LinAlgWarning, ValueError):
            return None
    return (lambda b: la.lu_solve(lu, b)) if np.all(np.isfinite(lu[0])) else None


def equilibrium(model: Model, q: np.ndarray | None = None, t: float = 0.0, u: np.ndarray | None = None,
                tol: float = 1e-6, max_iterations: int = 100, compiled: bool = True) -> Equilibrium:
    """Static equilibrium with the drivers held at their values at time t.

    Newton on [F(q, lam); Phi(q)] = 0 with the central-difference tangent, first on its own: it
    converges to the nearest equilibrium, stable or not. A step is kept by the natural monotonicity
    test (the next simplified Newton correction, in metres with rotations times the largest lever
    arm, is shorter than this one), not by a rise of the force residual: near a toggle a stiff spring
    turns the step's second-order stretch into a force far above the load, which the next step
    removes. A step that takes out 99 % of the force residual is kept too: with finite-element
    links beside a toggle the soft mode makes the simplified correction grow while Newton converges.
    When Newton cannot go on (no equilibrium near, e.g. a toggle that an unbalanced load pushes
    through a fold), the solver goes down the potential: pseudo-transient continuation, K + mu*M
    kept positive definite on the constraint tangent space, each step projected back onto the
    constraints and kept only if the potential does not rise (V + lam . Phi, by the work of the
    unbalanced force along the step, 3-point Gauss); Newton steps then count only where the
    reduced tangent is positive definite, so that the descent ends in a stable equilibrium.

    Converged when the constraints hold to 1e-11, every force residual is below ``tol`` times the
    largest load in play plus the round-off floor ``force_floor`` (stiffness times length: it does
    not vanish without gravity), and the Newton correction moves no point by more than ``tol``
    times the largest lever arm (where the tangent is singular, only a residual below the floor
    counts). The pose test matters near a toggle: in the thesis six-bar with a 1e-6 m longer and
    a.mass 0.062 kg the crank sits 1.8 mrad from the toggle, and there its unbalanced force is
    still below 1e-6 of the r1 spring's 5 N preload. ``compiled``: the residual through the compiled kernel
    where there is one (``equations.residual_function``) and the solves through scipy; False: numpy alone (the
    numpy residual, ``dense``'s solves; no numba or scipy to import): the same equilibrium to round-off.
    """
    u = np.zeros(len(model.inputs)) if u is None else np.asarray(u, float)
    q = assemble(model, q, t, compiled=compiled)
    jac = eq.JacobianAssembler(model)
    drive = eq.driver_values(model, t)
    n, m = model.n_coordinates, model.n_constraints
    M = np.diag(model.mass_diagonal)
    zeros = np.zeros(n)
    lever = _lever(model)
    weight = np.ones(n)
    weight[2::3] = lever  # a rotation as the displacement of the farthest point [m]
    floor = force_floor(model) + 1e-12

    F = force_residual_function(model, t, u, compiled)
    loads = lambda q: eq.applied_forces(model, q, zeros, t, u)  # noqa: E731

    def residual(q, lam):
        return np.concatenate([F(q, lam), eq.constraints(model, q, drive)])

    def converged(q, lam, r, newton):
        """newton: the Newton correction from (q, lam), or None where the tangent is singular."""
        if np.max(np.abs(r[n:]), initial=0.0) >= 1e-11:
            return False
        force = np.max(np.abs(r[:n]), initial=0.0)
        if newton is None:  # singular tangent: only a residual at round-off can be trusted
            return bool(force < floor)
        scale = np.max(np.abs(loads(q)), initial=0.0) + \
            np.max(np.abs(jac.transpose_times(jac.values(model, q), lam)), initial=0.0)
        return bool(force < tol * scale + floor and np.max(np.abs(weight * newton[:n]), initial=0.0) <= tol * lever)

    def potential_drop(q0, q1, lam):
        """L(q0) - L(q1) for the Lagrangian L = V + lam . Phi (lam held): the work of the unbalanced
        force -F along the straight step, and its round-off. The lam . Phi term takes out the
        constraints' residual (1e-12 m times the joint forces), which would swamp V's change near the end."""
        d = q1 - q0
        terms = [-w * (F(q0 + s * d, lam) @ d) for s, w in _GAUSS3]
        return sum(terms), 64 * np.finfo(float).eps * sum(abs(x) for x in terms)

    def project(q):
        try:
            return assemble(model, q, t, compiled=compiled)
        except AssemblyError:
            return None

    Z = np.zeros((m, m))

    def factor(K, G, shift):  # the solver of [K + shift M, G^T; G, 0] x = b, or None where it is singular
        return _lu_solver(np.block([[K + shift * M, G.T], [G, Z]]), compiled)

    def trust(dx):  # at most 0.2 rad of body rotation per iteration
        return min(1.0, 0.2 / max(np.max(np.abs(dx[2:n:3]), initial=0.0), 1e-300))

    def failed(reason, it):
        return Equilibrium(False, f"no static equilibrium: {reason}", q, lam, t, it)

    lam = _least_squares_multipliers(model, q, t, u, jac)
    r = residual(q, lam)
    loaded = bool(np.any(model.constant_force) or np.any(u) or model.timed_torques or model.timed_forces)
    roundoff = floor / FORCE_ROUNDOFF
    balance = tol * (np.max(np.abs(loads(q)), initial=0.0) +
                     np.max(np.abs(jac.transpose_times(jac.values(model, q), lam)), initial=0.0))
    if loaded and roundoff > balance:  # e.g. an r1 spring of 1e30 N/m: its force is round-off
        k = roundoff / (np.finfo(float).eps * lever)
        return Equilibrium(False, f"no static equilibrium found: the stiffest spring ({k:.3g} N/m) computes its force "
                                  f"to within {roundoff:.3g} N in double precision ({lever:.3g} m lever arms), more "
                                  f"than the {balance:.3g} N to which the forces must balance: too stiff to be "
                                  "resolved against these loads", q, lam, t, 0)
    mu, descending, lowest, fallen = 0.0, False, -np.inf, 0.0
    for it in range(max_iterations + 1):
        K = static_tangent(model, q, lam, t, u, compiled=compiled)
        G = jac.dense(jac.values(model, q))
        solve = factor(K, G, 0.0)
        newton = solve(-r) if solve is not None else None
        if newton is not None and not np.all(np.isfinite(newton)):
            solve = newton = None
        if converged(q, lam, r, newton):
            if newton is not None:  # the last correction is within tolerance: take it where it still converges
                tq, tl = q + newton[:n], lam + newton[n:]
                tr = residual(tq, tl)
                if np.max(np.abs(tr[:n])) < 0.1 * np.max(np.abs(r[:n])) and np.max(np.abs(tr[n:])) < 1e-11:
                    q, lam, r = tq, tl, tr
            return Equilibrium(True, f"converged in {it} iterations" if it else "already in equilibrium",
                               q, lam, t, it)
        if it == max_iterations:
            break
        if descending:
            try:
                lowest = _lowest_reduced_stiffness(K, G, M, compiled)
            except (np.linalg.LinAlgError, ValueError) as exc:  # mass matrix not positive definite in float64
                return failed(f"the reduced mass matrix cannot be factorised ({' '.join(str(exc).split()[:12])})", it)
        # Newton: always at first; while descending only where the reduced tangent is positive definite
        if newton is not None and (not descending or lowest > 0):
            step = trust(newton)
            tq, tl = q + step * newton[:n], lam + step * newton[n:]
            if descending:
                tq = project(tq)
            if tq is not None:
                tr = residual(tq, tl)
                size = np.linalg.norm(weight * newton[:n])
                if size > 1e-14 * lever:
                    simplified = np.linalg.norm(weight * solve(-tr)[:n])
                    ok = bool(np.isfinite(simplified) and simplified < (1 - step / 4) * size)
                    # ... or the step took out 99 % of the force with the constraints closed: along a soft
                    # mode (a beam's stiff EA beside a toggle's near-zero stiffness) the simplified
                    # correction does not shrink though Newton converges
                    ok = ok or bool(np.max(np.abs(tr[:n])) < 1e-2 * np.max(np.abs(r[:n]))
                                    and np.max(np.abs(tr[n:])) < 1e-11)
                else:  # the pose is right, only the multipliers move
                    ok = bool(np.linalg.norm(tr) < np.linalg.norm(r))
                if ok and descending:
                    drop, noise = potential_drop(q, tq, lam)
                    ok = drop >= -noise
                if ok:
                    q, lam, r = tq, tl, tr
                    continue
        if not descending:  # Newton cannot go on from here: go down the potential from now on
            descending = True
            back = project(q)
            q = q if back is None else back
            r = residual(q, lam)
            try:
                lowest = _lowest_reduced_stiffness(K, G, M, compiled)
            except (np.linalg.LinAlgError, ValueError) as exc:
                return failed(f"the reduced mass matrix cannot be factorised ({' '.join(str(exc).split()[:12])})", it)
        # pseudo-transient continuation: the step goes down the potential as damped motion would
        mu = max(mu, -2.0 * lowest if lowest < 0 else 0.0)
        solve = factor(K, G, mu)
        if solve is None:
            mu = 10 * mu + 1e-9
            continue
        dx = solve(-r)
        dx *= trust(dx)
        if np.max(np.abs(weight * dx[:n]), initial=0.0) < 1e-15 * lever:
            worst = int(np.argmax(np.abs(r[:n])))
            return failed(f"stalled after {it} iterations: no step down the potential moves the pose, "
                          f"with a force residual of {abs(r[worst]):.3g} on {_coordinate_name(model, worst)} "
                          "(singular tangent or loads without a potential)", it)
        tq, tl = project(q + dx[:n]), lam + dx[n:]
        ok = tq is not None
        if ok:
            drop, noise = potential_drop(q, tq, lam)
            ok = drop > -noise
        if ok:
            q, lam, r = tq, tl, residual(tq, tl)
            mu, fallen = mu / 10, fallen + drop
        else:
            mu = 10 * mu + 1e-3 * np.max(np.abs(np.diag(K)), initial=1.0) / np.max(model.mass_diagonal)
    worst = int(np.argmax(np.abs(r[:n])))
    why = (f"; going down the potential it fell by {fallen:.3g} J and the force is still there: "
           "if nothing (a spring, gravity, a stop) resists the loads along that motion, no equilibrium exists"
           if fallen > 0 else "")
    return Equilibrium(False, f"no static equilibrium found in {max_iterations} iterations: the force residual "
                              f"{abs(r[worst]):.3g} (on {_coordinate_name(model, worst)}) or the Newton correction "
                              f"stays above its tolerance{why}", q, lam, t, max_iterations)


def load_path_equilibrium(model: Model, steps: int, q: np.ndarray | None = None, tol: float = 1e-6) -> Equilibrium:
    """Static equilibrium at t = 1 reached in ``steps`` equal increments of t, following the path of equilibria.

    The model's time-dependent loads and drivers read t as the path parameter (a load factor, or
    the ramp a driver follows): the equilibrium at t = k / steps starts from the one at
    (k - 1) / steps (from the assembled build pose at t = 0), so that a large deflection, or a
    driven pose far from the build pose, is reached through the equilibria on its way (on the
    same assembly branch) rather than by one Newton solve from the start. Returns the equilibrium
    at t = 1, or the first that failed (its message naming the step).
    """
    q = assemble(model, t=0.0) if q is None else q
    result = Equilibrium(True, "no load", q, np.zeros(model.n_constraints), 0.0, 0)
    iterations = 0
    for k in range(1, steps + 1):
        result = equilibrium(model, result.q, t=k / steps, tol=tol)
        iterations += result.iterations
        if not result.success:
            return Equilibrium(False, f"step {k} of {steps}: {result.message}", result.q, result.lam,
                               result.t, iterations)
    return Equilibrium(True, f"{steps} steps, {iterations} Newton iterations", result.q, result.lam, 1.0,
                       iterations)
