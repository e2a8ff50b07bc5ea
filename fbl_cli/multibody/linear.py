"""Linearization about a static equilibrium, in independent coordinates, and modal analysis.

With q = q0 + N z (N an orthonormal basis of the null space of Phi_q at q0),
the reduced matrices are M_r = N^T M N, K_r = N^T (K + d(Phi_q^T lam)/dq) N and
C_r = N^T C N: the constraint forces' contribution (geometric stiffness) and gravity's
enter through K, the Hessian of the Lagrangian (taken by central differences, ~1e-9 relative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from . import equations as eq
from .model import Model
from .sensors import Sensor
from .statics import Equilibrium, load_residual_function, static_tangent


@dataclass
class LinearModel:
    """Reduced second-order model M z'' + C z' + K z = B u and its first-order state space."""

    basis: np.ndarray  # N, (n_coordinates, n_dof)
    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    input_matrix: np.ndarray
    output_position: np.ndarray  # dy/dz
    output_rate: np.ndarray  # dy/dz'
    input_names: list[str]
    output_names: list[str]

    def state_space(self) -> "control.StateSpace":  # noqa: F821
        """x = [z, z'] -> python-control StateSpace with the named inputs and outputs."""
        import control  # here, not at module level: importing python-control takes ~1.3 s

        nd = self.mass.shape[0]
        Minv = np.linalg.inv(self.mass)
        A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ self.stiffness, -Minv @ self.damping]])
        B = np.vstack([np.zeros((nd, self.input_matrix.shape[1])), Minv @ self.input_matrix])
        C = np.hstack([self.output_position, self.output_rate])
        D = np.zeros((C.shape[0], B.shape[1]))
        return control.ss(A, B, C, D, inputs=self.input_names or None, outputs=self.output_names or None,
                          states=[f"z{k}" for k in range(nd)] + [f"dz{k}" for k in range(nd)])


@dataclass
class Modes:
    """Undamped modes (frequencies in Hz, shapes in the full coordinates) and the damped poles.

    ``frequency`` and ``damping_ratio`` come from the complex eigenvalues of the state
    matrix, matched to the undamped modes by their modal participation, so they hold for
    non-proportional damping too; a mode whose pole pair went real (overdamped) has
    damped frequency 0 and damping ratio >= 1. A very strong damper (the six-bar's r1) can
    lock its joint, so a damped frequency may exceed the undamped one: the damped mode
    belongs to the stiffer, locked system.
    """

    undamped_frequency: np.ndarray
    frequency: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray  # (n_coordinates, n_modes), unit max-norm
    poles: np.ndarray  # all eigenvalues of the state matrix (1/s)


def _null_space(model: Model, q: np.ndarray, keep_drivers: bool) -> np.ndarray:
    jac = eq.JacobianAssembler(model)
    G = jac.matrix(jac.values(model, q)).toarray()
    if not keep_drivers and model.driver_rows:
        G = G[: model.n_constraints - len(model.driver_rows)]
    return la.null_space(G, rcond=1e-10) if G.size else np.eye(model.n_coordinates)


def linearize(model: Model, eqm: Equilibrium, outputs: list[Sensor] | None = None,
              hold_drivers: bool = True, step: float = 1e-7) -> LinearModel:
    """Linear model about ``eqm``. Inputs are the model's input torques.

    With ``hold_drivers=False`` the drivers are released and their holding loads
    stay applied as constant forces, so the equilibrium is preserved.
    """
    outputs = outputs or []
    q0, lam = eqm.q, eqm.lam.copy()
    n, nd = model.n_coordinates, len(model.driver_rows)
    N = _null_space(model, q0, hold_drivers)
    K = static_tangent(model, q0, lam, eqm.t, step=step)
    F = load_residual_function(model, eqm.t)
    v0 = np.zeros(n)
    nu = len(model.inputs)
    u0 = np.zeros(nu)
    C = np.empty((n, n))
    for k in range(n):  # C = -dQ/dv = dF/dv
        dv = np.zeros(n)
        dv[k] = step
        C[:, k] = (F(q0, dv, lam, u0) - F(q0, -dv, lam, u0)) / (2 * step)
    base = F(q0, v0, lam, u0)
    # B = dQ/du = -dF/du (F is linear in u)
    B = np.column_stack([base - F(q0, v0, lam, np.eye(nu)[k]) for k in range(nu)]) if nu else np.zeros((n, 0))
    Y_q = np.zeros((len(outputs), n))
    Y_v = np.zeros((len(outputs), n))
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = step
        for i, s in enumerate(outputs):
            Y_q[i, k] = (s.value(model, q0 + dq, v0, lam) - s.value(model, q0 - dq, v0, lam)) / (2 * step)
            Y_v[i, k] = (s.value(model, q0, dq, lam) - s.value(model, q0, -dq, lam)) / (2 * step)
    Mr = N.T @ np.diag(model.mass_diagonal) @ N
    return LinearModel(N, Mr, N.T @ C @ N, N.T @ K @ N, N.T @ B, Y_q @ N, Y_v @ N,
                       [t.name for t in model.inputs], [s.name for s in outputs])


def modes(lin: LinearModel, count: int | None = None) -> Modes:
    """Modes of the linear model, lowest undamped frequency first."""
    w2, Z = la.eigh(lin.stiffness, lin.mass)
    count = len(w2) if count is None else min(count, len(w2))
    wn = np.sqrt(np.clip(w2, 0, None))
    nd = len(w2)
    Minv = np.linalg.inv(lin.mass)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ lin.stiffness, -Minv @ lin.damping]])
    poles, V = la.eig(A)
    # modal coordinates of each pole's eigenvector: which undamped mode it mostly is
    weight = np.abs(Z.T @ lin.mass @ V[:nd])
    owner = np.argmax(weight, axis=0)
    freq, zeta = np.zeros(count), np.full(count, np.nan)
    for k in range(count):
        mine = poles[owner == k]
        if len(mine) == 0:
            continue
        if np.any(np.abs(mine.imag) > 1e-9 * max(1.0, np.max(np.abs(mine)))):
            p = mine[np.argmax(mine.imag)]
            freq[k] = p.imag / (2 * np.pi)
            zeta[k] = -p.real / abs(p) if abs(p) > 0 else np.nan
        else:  # overdamped pair: zeta from the two real roots, s1*s2 = wn^2 and s1+s2 = -2 zeta wn
            s1, s2 = (np.sort(mine.real)[[0, -1]] if len(mine) > 1 else (mine.real[0], mine.real[0]))
            # a (near-)zero root is a rigid-body or neutral mode: it has no damping ratio
            if s1 * s2 > (1e-6 * np.max(np.abs(poles))) ** 2:
                zeta[k] = -(s1 + s2) / (2 * np.sqrt(s1 * s2))
    shapes = lin.basis @ Z[:, :count]
    shapes = shapes / np.max(np.abs(shapes), axis=0, keepdims=True)
    return Modes(wn[:count] / (2 * np.pi), freq, zeta, shapes, poles)
