"""Assembly (closing the loops) and static equilibrium (trim) of a compiled Model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from fbl_cli.multibody import equations as eq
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
    G = jac.matrix(jac.values(model, q)).toarray()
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
    U, sv, _ = la.svd(scaled_jacobian(model, np.asarray(q, float)), full_matrices=True)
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
             max_iterations: int = 50) -> np.ndarray:
    """Close the constraints from an approximate pose (Gauss-Newton, minimum-norm steps, line search).

    Redundant rows do not stop it (the minimum-norm step copes, and initial conditions hold more
    joints than the loops allow on purpose); ``check_redundancy`` at the assembled pose refuses them.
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
        G = jac.matrix(jac.values(model, q))
        # minimum-norm Newton step dq = -G^T (G G^T + eps I)^-1 phi (eps keeps toggles solvable)
        S = (G @ G.T + 1e-12 * sp.identity(G.shape[0])).tocsc()
        dq = -(G.T @ splu(S).solve(phi))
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


def load_residual_function(model: Model, t: float):
    """F(q, v, lam, u) = Phi_q^T lam - Q(q, v, t, u), through the compiled kernel when there is one.

    Zero at static equilibrium (v = 0); its derivatives give the linear model's K, C and B.
    """
    R, zeros = eq.residual_function(model), np.zeros(model.n_coordinates)
    drive = eq.driver_values(model, t)
    # with q'' = 0 the dynamic residual is Phi_q^T lam - Q
    return lambda q, v, lam, u: R(q, v, zeros, lam, t, np.asarray(u, float), drive)[0]


def force_residual_function(model: Model, t: float, u: np.ndarray):
    """F(q, lam) = Phi_q^T lam - Q(q, 0, t, u): the static force residual."""
    F, zeros = load_residual_function(model, t), np.zeros(model.n_coordinates)
    return lambda q, lam: F(q, zeros, lam, u)


def static_tangent(model: Model, q: np.ndarray, lam: np.ndarray, t: float = 0.0,
                   u: np.ndarray | None = None, step: float = 1e-7) -> np.ndarray:
    """Tangent stiffness dF/dq = K + d(Phi_q^T lam)/dq by central differences (dense; error ~1e-9 relative)."""
    u = np.zeros(len(model.inputs)) if u is None else u
    F = force_residual_function(model, t, u)
    n = len(q)
    K = np.empty((n, n))
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = step
        K[:, k] = (F(q + dq, lam) - F(q - dq, lam)) / (2 * step)
    return K


def _least_squares_multipliers(model: Model, q, t, u, jac) -> np.ndarray:
    """Multipliers that best balance the applied forces at q: Phi_q^T lam ~ Q (a good Newton start)."""
    if model.n_constraints == 0:
        return np.zeros(0)
    G = jac.matrix(jac.values(model, q)).toarray()
    Q = eq.applied_forces(model, q, np.zeros_like(q), t, u)
    return np.linalg.lstsq(G.T, Q, rcond=None)[0]


def _converged(r, n, force_tol):
    return np.max(np.abs(r[:n]), initial=0.0) < force_tol and np.max(np.abs(r[n:]), initial=0.0) < 1e-11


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


def equilibrium(model: Model, q: np.ndarray | None = None, t: float = 0.0, u: np.ndarray | None = None,
                tol: float = 1e-6, max_iterations: int = 100) -> Equilibrium:
    """Static equilibrium with the drivers held at their values at time t.

    Newton on [F(q, lam); Phi(q)] = 0 with the central-difference tangent, regularised by mu*M
    (pseudo-transient continuation) so that it also converges from far away and
    near singular poses such as a toggle, where the plain Newton matrix is singular.
    Converged when every force residual is below ``tol`` times the largest load in play
    (near a toggle the residual cannot go much below 1e-7 of it: the matrix is singular there).
    """
    u = np.zeros(len(model.inputs)) if u is None else np.asarray(u, float)
    q = assemble(model, q, t)
    jac = eq.JacobianAssembler(model)
    drive = eq.driver_values(model, t)
    n, m = model.n_coordinates, model.n_constraints
    lam = np.zeros(m)
    M = np.diag(model.mass_diagonal)

    F = force_residual_function(model, t, u)

    def residual(q, lam):
        return np.concatenate([F(q, lam), eq.constraints(model, q, drive)])

    # forces are judged against the largest load in play (gravity, springs, constraint forces)
    force_scale = lambda: np.max(np.abs(eq.applied_forces(model, q, np.zeros(n), t, u)), initial=0.0) + \
        np.max(np.abs(jac.transpose_times(jac.values(model, q), lam)), initial=0.0) + 1e-12
    mu = 0.0
    Z = np.zeros((m, m))

    def newton_step(K, G, shift):
        try:
            dx = np.linalg.solve(np.block([[K + shift * M, G.T], [G, Z]]), -r)
        except np.linalg.LinAlgError:
            return None
        # trust region: at most 0.2 rad of body rotation per iteration
        return dx * min(1.0, 0.2 / max(np.max(np.abs(dx[2:n:3]), initial=0.0), 1e-300))

    lam = _least_squares_multipliers(model, q, t, u, jac)
    r = residual(q, lam)
    if _converged(r, n, tol * force_scale()):
        return Equilibrium(True, "already in equilibrium", q, lam, t, 0)
    for it in range(1, max_iterations + 1):
        K = static_tangent(model, q, lam, t, u)
        G = jac.matrix(jac.values(model, q)).toarray()
        # plain Newton when it contracts well: converges to the nearest equilibrium, stable or not
        dx = newton_step(K, G, 0.0)
        if dx is not None:
            tr = residual(q + dx[:n], lam + dx[n:])
            if np.linalg.norm(tr) < 0.5 * np.linalg.norm(r):
                q, lam, r = q + dx[:n], lam + dx[n:], tr
                if _converged(r, n, tol * force_scale()):
                    return Equilibrium(True, f"converged in {it} iterations", q, lam, t, it)
                continue
        # otherwise pseudo-transient continuation: K + mu*M kept positive definite on the constraint
        # tangent space, so the step goes down the potential as damped motion would
        N = la.null_space(G, rcond=1e-10) if m else np.eye(n)
        if N.shape[1]:
            try:
                lowest = la.eigh(N.T @ (0.5 * (K + K.T)) @ N, N.T @ M @ N, eigvals_only=True)[0]
            except (np.linalg.LinAlgError, ValueError) as exc:  # mass matrix not positive definite in float64
                return Equilibrium(False, f"no static equilibrium: the reduced mass matrix cannot be factorised "
                                          f"({' '.join(str(exc).split()[:12])})", q, lam, t, it)
            mu = max(mu, -2.0 * lowest if lowest < 0 else 0.0)
        dx = newton_step(K, G, mu)
        if dx is None:
            mu = 10 * mu + 1e-9
            continue
        tq, tl = q + dx[:n], lam + dx[n:]
        tr = residual(tq, tl)
        if np.linalg.norm(tr) < np.linalg.norm(r):
            q, lam, r = tq, tl, tr
            mu = mu / 10
        else:
            mu = 10 * mu + 1e-3 * np.max(np.abs(np.diag(K)), initial=1.0) / np.max(model.mass_diagonal)
        if _converged(r, n, tol * force_scale()):
            return Equilibrium(True, f"converged in {it} iterations", q, lam, t, it)
    return Equilibrium(False, f"no static equilibrium found in {max_iterations} iterations "
                              f"(force residual {np.max(np.abs(r[:n])):.3g})", q, lam, t, max_iterations)
