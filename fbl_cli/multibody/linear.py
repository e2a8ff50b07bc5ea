"""Linearization about a static equilibrium, in independent coordinates, and modal analysis.

With q = q0 + N z (N an orthonormal basis of the null space of Phi_q at q0),
the reduced matrices are M_r = N^T M N, K_r = N^T (K + d(Phi_q^T lam)/dq) N and
C_r = N^T C N: the constraint forces' contribution (geometric stiffness) and gravity's
enter through K, the Hessian of the Lagrangian (taken by central differences, ~1e-9 relative).
Outputs that read the multipliers (a driver's load) follow them through the linearised
constraint forces, which depend on z, z' and, through the accelerations, on u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbl_cli.multibody import dense
from fbl_cli.multibody import equations as eq
from fbl_cli.multibody.model import Model
from fbl_cli.multibody.sensors import DriverLoad, Sensor
from fbl_cli.multibody.differences import coupled_bodies, grouped_differences
from fbl_cli.multibody.statics import Equilibrium, load_residual_function, static_tangent

NEUTRAL_RATE = 1e-3
"""[1/s] A pole with |lambda| below this is neutral (a free coordinate): a time constant over
1000 s, three orders slower than gravity makes any lab-sized linkage move (sqrt(g/l) >= 1 1/s
for l <= 10 m), and above the noise a zero stiffness gets from the central differences."""


@dataclass
class LinearModel:
    """Reduced second-order model M z'' + C z' + K z = B u, y = Cq z + Cv z' + D u, and its state space."""

    basis: np.ndarray  # N, (n_coordinates, n_dof)
    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    input_matrix: np.ndarray
    output_position: np.ndarray  # dy/dz
    output_rate: np.ndarray  # dy/dz'
    input_names: list[str]
    output_names: list[str]
    output_input: np.ndarray | None = None  # dy/du (a driver's load feels the input through the accelerations)

    def state_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A, B, C, D of the first-order form with x = [z, z']."""
        nd = self.mass.shape[0]
        Minv = np.linalg.inv(self.mass)
        A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ self.stiffness, -Minv @ self.damping]])
        B = np.vstack([np.zeros((nd, self.input_matrix.shape[1])), Minv @ self.input_matrix])
        C = np.hstack([self.output_position, self.output_rate])
        D = np.zeros((C.shape[0], B.shape[1])) if self.output_input is None else self.output_input
        return A, B, C, D

    def state_space(self) -> "control.StateSpace":  # noqa: F821
        """x = [z, z'] -> python-control StateSpace with the named inputs and outputs."""
        import control  # here, not at module level: importing python-control takes ~1.3 s

        nd = self.mass.shape[0]
        return control.ss(*self.state_matrices(), inputs=self.input_names or None,
                          outputs=self.output_names or None,
                          states=[f"z{k}" for k in range(nd)] + [f"dz{k}" for k in range(nd)])


@dataclass
class Modes:
    """The modes of a linear model, every one from the eigenvalues of its state matrix.

    A mode is a complex pole pair (``kind`` 'oscillatory', reported by its member with
    Im > 0), a real pole ('real') or a pole at zero to within ``neutral_rate`` ('neutral',
    a free coordinate: all four numbers below are 0 for it). For every other pole, as
    ``control.damp``: natural frequency |lambda|/2pi (for a real pole its corner frequency),
    damping ratio -Re(lambda)/|lambda| (1 or -1 for a real pole), damped frequency
    Im(lambda)/2pi (0 for a real pole), so a damped frequency never exceeds its natural one,
    and ``growth_rate`` Re(lambda): the envelope grows as exp(growth_rate t), positive =
    unstable. Modes are ordered by natural frequency, the faster-growing first on a tie.

    ``stable`` is True when no pole has Re(lambda) > ``neutral_rate`` (no exponential growth;
    a neutral mode does not count against it). ``unstable_poles`` holds the others, every
    member of a pair, largest real part first. ``shapes`` are the eigenvectors' positions in
    the full coordinates, phase-rotated so their largest component is real, real part, unit
    max-norm. ``omega_squared`` is the separate undamped problem K phi = w^2 M phi: its
    signed w^2 ascending, negative along a direction the static stiffness does not hold; it
    is not paired with the modes (a strong damper makes them a different, locked system).
    """

    pole: np.ndarray  # (n_modes,) complex, Im >= 0 [1/s]
    kind: np.ndarray  # (n_modes,) 'oscillatory' | 'real' | 'neutral'
    natural_frequency: np.ndarray  # [Hz]
    damped_frequency: np.ndarray  # [Hz]
    damping_ratio: np.ndarray  # [-]
    growth_rate: np.ndarray  # [1/s]
    shapes: np.ndarray  # (n_coordinates, n_modes), unit max-norm
    poles: np.ndarray  # all eigenvalues of the state matrix [1/s]
    stable: bool
    unstable_poles: np.ndarray  # complex, Re > neutral_rate, largest real part first [1/s]
    omega_squared: np.ndarray  # undamped w^2, ascending [1/s^2]
    neutral_rate: float = NEUTRAL_RATE  # [1/s]

    @property
    def unstable(self) -> np.ndarray:
        """Per mode: does it grow?"""
        return self.growth_rate > self.neutral_rate

    @property
    def max_growth_rate(self) -> float:
        """Largest real part among the unstable poles [1/s]; 0.0 when stable."""
        return float(self.unstable_poles[0].real) if len(self.unstable_poles) else 0.0

    @property
    def stability_message(self) -> str:
        """'stable' or 'UNSTABLE: ...' with the unstable poles (one line)."""
        if self.stable:
            return f"stable (no pole with a real part above {self.neutral_rate:g} 1/s)"
        shown = [p for p in self.unstable_poles if p.imag >= 0]  # one member per pair
        text = ", ".join(f"{p.real:+.4g} 1/s" if p.imag == 0 else f"{p.real:+.4g} +/- {p.imag:.4g}j 1/s"
                         for p in shown)
        n = len(self.unstable_poles)
        return f"UNSTABLE: {n} pole{'s' if n > 1 else ''} with a positive real part: {text}"

    def oscillatory_frequencies(self) -> np.ndarray:
        """Natural frequencies [Hz] of the oscillatory modes, lowest first."""
        return self.natural_frequency[self.kind == "oscillatory"]

    def to_frame(self) -> "pd.DataFrame":  # noqa: F821
        """One row per mode; no nan: a real or neutral mode's frequencies are 0 or its corner, by kind."""
        import pandas as pd

        return pd.DataFrame({
            "mode [-]": np.arange(1, len(self.pole) + 1),
            "kind": self.kind,
            "natural_frequency [Hz]": self.natural_frequency,
            "damped_frequency [Hz]": self.damped_frequency,
            "damping_ratio [-]": self.damping_ratio,
            "growth_rate [1/s]": self.growth_rate,
            "unstable": self.unstable,
        })


def _null_space(model: Model, q: np.ndarray, keep_drivers: bool) -> np.ndarray:
    G = _constraint_jacobian(model, q, keep_drivers)
    return _basis(G, model.n_coordinates, True)


def _basis(G: np.ndarray, n: int, compiled: bool) -> np.ndarray:
    """N: an orthonormal basis of G's null space (the identity (n, n) without constraints); through scipy, or
    numpy (``dense``) where not ``compiled``."""
    if not G.size:
        return np.eye(n)
    if not compiled:
        return dense.null_space(G, rcond=1e-10)
    import scipy.linalg as la

    return la.null_space(G, rcond=1e-10)


def _constraint_jacobian(model: Model, q: np.ndarray, keep_drivers: bool) -> np.ndarray:
    """Phi_q at q, dense, without the driver rows when they are released."""
    jac = eq.JacobianAssembler(model)
    G = jac.dense(jac.values(model, q)) if model.n_constraints else np.zeros((0, model.n_coordinates))
    if not keep_drivers and model.driver_rows:
        G = G[: model.n_constraints - len(model.driver_rows)]
    return G


def _multiplier_maps(G, M, N, K, C, B):
    """d lam/dz, d lam/dz', d lam/du of the linearised dynamics (rows of G only).

    From M dq'' + C dq' + K dq + G^T dlam = B du with dq = N z: G^T dlam is what the
    reduced equation leaves, P (I - M N Mr^-1 N^T)(B du - C N z' - K N z), P = (G G^T)^-1 G.
    """
    rank = np.linalg.matrix_rank(G)
    if rank < G.shape[0]:
        raise ValueError(f"the constraints are redundant at this pose (rank {rank} of {G.shape[0]} rows): "
                         "their multipliers, and an output that reads them, are not determined")
    P = np.linalg.solve(G @ G.T, G)
    Mr = N.T @ M @ N
    R = np.eye(M.shape[0]) - M @ N @ np.linalg.solve(Mr, N.T)
    return -P @ R @ K @ N, -P @ R @ C @ N, P @ R @ B


def linearize(model: Model, eqm: Equilibrium, outputs: list[Sensor] | None = None,
              hold_drivers: bool = True, step: float = 1e-7, compiled: bool = True) -> LinearModel:
    """Linear model about ``eqm``. Inputs are the model's input torques.
    ``compiled``: the residual's compiled kernel where there is one (``equations.residual_function``) and scipy's
    null space; False: numpy alone (no numba or scipy to import; the same model to round-off).

    With ``hold_drivers=False`` the drivers are released and their holding loads
    stay applied as constant forces, so the equilibrium is preserved (a ``DriverLoad``
    output is then that constant and is refused).
    """
    outputs = outputs or []
    if not hold_drivers:
        released = [s.name for s in outputs if isinstance(s, DriverLoad)]
        if released:
            raise ValueError(f"output {released[0]!r} reads a driver's load, but hold_drivers=False releases "
                             "the drivers: their holding loads stay constant, so it cannot vary; "
                             "linearise with the drivers held")
    q0, lam = eqm.q, eqm.lam.copy()
    n = model.n_coordinates
    G = _constraint_jacobian(model, q0, hold_drivers)
    N = _basis(G, n, compiled)
    K = static_tangent(model, q0, lam, eqm.t, step=step, compiled=compiled)
    F = load_residual_function(model, eqm.t, compiled)
    v0 = np.zeros(n)
    nu = len(model.inputs)
    u0 = np.zeros(nu)
    # C = -dQ/dv = dF/dv, the columns of uncoupled bodies together (the same numbers as column by column)
    C = grouped_differences(lambda v: F(q0, v, lam, u0), v0, step, coupled_bodies(model, q0))
    base = F(q0, v0, lam, u0)
    # B = dQ/du = -dF/du (F is linear in u)
    B = np.column_stack([base - F(q0, v0, lam, np.eye(nu)[k]) for k in range(nu)]) if nu else np.zeros((n, 0))
    Y_q, Y_v, Y_l = _output_derivatives(model, outputs, q0, lam, step)
    M = model.mass_matrix().toarray() if compiled else model.dense_mass_matrix()  # masses and the beams' coupling
    Cq, Cv, D = Y_q @ N, Y_v @ N, np.zeros((len(outputs), nu))
    if np.any(Y_l):  # outputs that read the multipliers: through dlam(z, z', u)
        rows = G.shape[0]
        Lz, Lv, Lu = _multiplier_maps(G, M, N, K, C, B)
        Cq, Cv, D = Cq + Y_l[:, :rows] @ Lz, Cv + Y_l[:, :rows] @ Lv, Y_l[:, :rows] @ Lu
    return LinearModel(N, N.T @ M @ N, N.T @ C @ N, N.T @ K @ N, N.T @ B, Cq, Cv,
                       [t.name for t in model.inputs], [s.name for s in outputs], D)


def _output_derivatives(model, outputs, q0, lam, step):
    """dy/dq, dy/dv, dy/dlam of the outputs at (q0, 0, lam), by central differences."""
    n, m = model.n_coordinates, len(lam)
    v0 = np.zeros(n)
    Y_q, Y_v, Y_l = np.zeros((len(outputs), n)), np.zeros((len(outputs), n)), np.zeros((len(outputs), m))
    probe = np.random.default_rng(0).standard_normal(m) if outputs else None  # (numpy.random: ~8 ms to import)
    for i, s in enumerate(outputs):
        for k in range(n):
            dq = np.zeros(n)
            dq[k] = step
            Y_q[i, k] = (s.value(model, q0 + dq, v0, lam) - s.value(model, q0 - dq, v0, lam)) / (2 * step)
            Y_v[i, k] = (s.value(model, q0, dq, lam) - s.value(model, q0, -dq, lam)) / (2 * step)
        if m == 0 or s.value(model, q0, v0, lam + probe) == s.value(model, q0, v0, lam):
            continue  # it does not read the multipliers
        for k in range(m):
            dl = np.zeros(m)
            dl[k] = step * max(1.0, abs(lam[k]))
            Y_l[i, k] = (s.value(model, q0, v0, lam + dl) - s.value(model, q0, v0, lam - dl)) / (2 * dl[k])
    return Y_q, Y_v, Y_l


def _real_shape(v: np.ndarray) -> np.ndarray:
    """A complex mode shape rotated so its largest component is real; its real part, unit max-norm."""
    v = v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))
    r = v.real
    return r / (np.max(np.abs(r)) or 1.0)


def modes(lin: LinearModel, count: int | None = None, neutral_rate: float = NEUTRAL_RATE,
          compiled: bool = True) -> Modes:
    """Modes of the linear model from its state matrix's eigenvalues, lowest natural frequency first.

    The eigenproblem is solved in the undamped problem's mass-normalised modal coordinates
    (an exact change of basis: there M = I), which keeps small poles next to stiff ones
    accurate: the released six-bar's +6.249 1/s pole, beside 3e7 1/s ones, agrees with a
    nonlinear run to 2e-6 this way and is off by 7e-6 from the raw state matrix. ``compiled``: scipy's
    eigensolvers; False: numpy's (``dense``: no scipy to import; the same modes to round-off).
    """
    nd = lin.mass.shape[0]
    if nd == 0:  # nothing can move: no modes, nothing grows
        e = np.zeros(0)
        return Modes(e.astype(complex), e.astype(object), e, e, e, e, np.zeros((lin.basis.shape[0], 0)),
                     e.astype(complex), True, e.astype(complex), e, neutral_rate)
    if compiled:
        import scipy.linalg as la

        eigh, eig = la.eigh, la.eig
    else:
        eigh, eig = dense.generalized_eigh, np.linalg.eig
    w2, Z = eigh(lin.stiffness, lin.mass)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Z.T @ lin.stiffness @ Z, -Z.T @ lin.damping @ Z]])
    poles, V = eig(A)
    small = np.abs(poles) <= neutral_rate
    # one mode per conjugate pair (its Im > 0 member), one per real or neutral pole
    keep = np.nonzero(small | (poles.imag > 0) | (poles.imag == 0))[0]
    lam = np.where(small[keep], 0.0, poles[keep])
    order = np.lexsort((-lam.real, np.abs(lam).astype(np.float32)))  # ties (to 1e-7): the growing one first
    keep, lam = keep[order], lam[order]
    count = len(keep) if count is None else min(count, len(keep))
    keep, lam = keep[:count], lam[:count]
    wn = np.abs(lam)
    kind = np.where(small[keep], "neutral", np.where(lam.imag > 0, "oscillatory", "real")).astype(object)
    zeta = np.divide(-lam.real, wn, out=np.zeros(count), where=wn > 0)
    shapes = lin.basis @ Z @ V[:nd, keep]
    shapes = np.column_stack([_real_shape(shapes[:, k]) for k in range(count)]) if count else shapes.real
    growing = poles[poles.real > neutral_rate]
    growing = growing[np.argsort(-growing.real, kind="stable")]
    return Modes(lam, kind, wn / (2 * np.pi), lam.imag / (2 * np.pi), zeta, lam.real, shapes, poles,
                 len(growing) == 0, growing, w2, neutral_rate)


def stability(model: Model, eqm: Equilibrium, hold_drivers: bool = True, count: int | None = None) -> Modes:
    """Is ``eqm`` stable? Its modes with the drivers held (or released): see ``Modes.stable``."""
    return modes(linearize(model, eqm, hold_drivers=hold_drivers), count)
