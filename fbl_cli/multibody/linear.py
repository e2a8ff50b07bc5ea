"""Linearization about a static equilibrium, in independent coordinates, and modal analysis.

With q = q0 + N z (N an orthonormal basis of the null space of Phi_q at q0),
the reduced matrices are M_r = N^T M N, K_r = N^T (K + d(Phi_q^T lam)/dq) N and
C_r = N^T C N: the constraint forces' contribution (geometric stiffness) and
gravity's enter through K exactly (Hessian of the Lagrangian).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as la

from . import equations as eq
from .model import Model
from .sensors import Sensor
from .statics import Equilibrium, static_tangent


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

    def state_space(self) -> control.StateSpace:
        """x = [z, z'] -> python-control StateSpace with the named inputs and outputs."""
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
    """Natural frequencies (Hz), damping ratios, and mode shapes in the full coordinates."""

    frequency: np.ndarray
    damping_ratio: np.ndarray
    undamped_frequency: np.ndarray
    shapes: np.ndarray  # (n_coordinates, n_modes), undamped mode shapes, unit max-norm


def _null_space(model: Model, q: np.ndarray, keep_drivers: bool) -> np.ndarray:
    jac = eq.JacobianAssembler(model)
    G = jac.matrix(jac.values(model, q)).toarray()
    if not keep_drivers and model.drivers:
        G = G[: model.n_constraints - len(model.drivers)]
    return la.null_space(G, rcond=1e-10) if G.size else np.eye(model.n_coordinates)


def linearize(model: Model, eqm: Equilibrium, outputs: list[Sensor] | None = None,
              hold_drivers: bool = True, step: float = 1e-7) -> LinearModel:
    """Linear model about ``eqm``. Inputs are the model's input torques.

    With ``hold_drivers=False`` the drivers are released and their holding loads
    stay applied as constant forces, so the equilibrium is preserved.
    """
    outputs = outputs or []
    q0, lam = eqm.q, eqm.lam.copy()
    n, nd = model.n_coordinates, len(model.drivers)
    N = _null_space(model, q0, hold_drivers)
    K = static_tangent(model, q0, lam, eqm.t, step=step)
    v0 = np.zeros(n)
    nu = len(model.inputs)
    u0 = np.zeros(nu)
    C = np.empty((n, n))
    for k in range(n):
        dv = np.zeros(n)
        dv[k] = step
        C[:, k] = -(eq.applied_forces(model, q0, dv, eqm.t, u0) - eq.applied_forces(model, q0, -dv, eqm.t, u0)) / (2 * step)
    base = eq.applied_forces(model, q0, v0, eqm.t, u0)
    B = np.column_stack([eq.applied_forces(model, q0, v0, eqm.t, np.eye(nu)[k]) - base for k in range(nu)]) \
        if nu else np.zeros((n, 0))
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
    order = np.argsort(w2)
    w2, Z = w2[order], Z[:, order]
    count = len(w2) if count is None else min(count, len(w2))
    w2, Z = w2[:count], Z[:, :count]
    # damped frequency and ratio of each undamped mode from its modal damping (proportional approx.)
    c = np.einsum("ik,ij,jk->k", Z, lin.damping, Z)
    m = np.einsum("ik,ij,jk->k", Z, lin.mass, Z)
    wn = np.sqrt(np.clip(w2, 0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(wn > 0, c / (2 * m * wn), np.inf)
    wd = wn * np.sqrt(np.clip(1 - zeta ** 2, 0, None))
    shapes = lin.basis @ Z
    shapes = shapes / np.max(np.abs(shapes), axis=0, keepdims=True)
    return Modes(wd / (2 * np.pi), zeta, wn / (2 * np.pi), shapes)
