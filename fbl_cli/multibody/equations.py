"""Equations of motion of a compiled ``Model``: pure functions of (q, v, t, u).

    M q'' + Phi_q(q)^T lam = Q(q, v, t, u)        Phi(q, t) = 0

M is constant: the bodies' masses (diagonal) and the beam elements' mass coupling (``Model.mass_coupling``).

Constraint rows, in order: revolute x rows, revolute y rows (the joint's two
points coincide), prismatic normal rows (no offset normal to the axis),
prismatic angle rows, driver rows.

Every body-fixed point any element uses sits in one table (``Model.pt_body``,
``Model.pt_local``), so the kinematics of all of them is one vectorised pass;
generalized forces are gathered as (coordinate index, value) pairs and summed
with one ``bincount``. This keeps the per-iteration cost to a few dozen numpy
calls whatever the number of bodies.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fbl_cli.multibody import springs
from fbl_cli.multibody.beam import ElementState, corotational_elements
from fbl_cli.multibody.model import Model

if TYPE_CHECKING:  # scipy.sparse (~0.1 s to import) for ``JacobianAssembler.matrix`` only
    import scipy.sparse as sp

class Kinematics:
    """Angles' cos/sin, the rotated arms R s and positions r + R s of every table point at q."""

    __slots__ = ("qe", "c", "s", "ax", "ay", "px", "py")

    def __init__(self, model: Model, q: np.ndarray):
        qe = np.zeros(3 * model.n_bodies + 3)
        qe[:-3] = q
        self.qe = qe = qe.reshape(-1, 3)
        self.c, self.s = np.cos(qe[:, 2]), np.sin(qe[:, 2])
        b, sx, sy = model.pt_body, model.pt_local[:, 0], model.pt_local[:, 1]
        cb, sb = self.c[b], self.s[b]
        self.ax = cb * sx - sb * sy
        self.ay = sb * sx + cb * sy
        self.px = qe[b, 0] + self.ax
        self.py = qe[b, 1] + self.ay


def driver_values(model: Model, t: float) -> np.ndarray:
    """(n_drivers, 3) array of prescribed value, rate and acceleration at time t."""
    return np.array([d.motion(t) for d in model.driver_rows], float).reshape(-1, 3)


def _prismatic_geometry(model: Model, k: Kinematics):
    """Global unit normal n of each prismatic axis and the offset d = p_j - r_i used by its row."""
    i = model.pr_i
    nx = k.c[i] * model.pr_normal[:, 0] - k.s[i] * model.pr_normal[:, 1]
    ny = k.s[i] * model.pr_normal[:, 0] + k.c[i] * model.pr_normal[:, 1]
    return nx, ny


def constraints(model: Model, q: np.ndarray, drive: np.ndarray, kin: Kinematics | None = None) -> np.ndarray:
    """Phi(q, t) with the drivers' values ``drive`` (see ``driver_values``)."""
    k = kin or Kinematics(model, q)
    a, b = model.rv_pa, model.rv_pb
    nx, ny = _prismatic_geometry(model, k)
    pa, pb = model.pr_pa, model.pr_pb
    th = k.qe[:, 2]
    return np.concatenate([
        k.px[a] - k.px[b], k.py[a] - k.py[b],
        nx * (k.px[pb] - k.px[pa]) + ny * (k.py[pb] - k.py[pa]),
        th[model.pr_j] - th[model.pr_i] - model.pr_angle,
        th[model.dr_j] - th[model.dr_i] - model.dr_offset - drive[:len(model.dr_i), 0],
        _slide(model, k) - model.ds_offset - drive[len(model.dr_i):, 0],
    ])


def _slide_axis(model: Model, k: Kinematics):
    """Global axis (ux, uy) of each slide driver's prismatic joint."""
    i = model.ds_i
    return (k.c[i] * model.ds_axis[:, 0] - k.s[i] * model.ds_axis[:, 1],
            k.s[i] * model.ds_axis[:, 0] + k.c[i] * model.ds_axis[:, 1])


def _slide(model: Model, k: Kinematics) -> np.ndarray:
    """Slide u.(p_j - p_i) of each slide driver's joint."""
    ux, uy = _slide_axis(model, k)
    a, b = model.ds_pa, model.ds_pb
    return ux * (k.px[b] - k.px[a]) + uy * (k.py[b] - k.py[a])


def jacobian_pattern(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of every entry ``jacobian_values`` returns (ground columns included)."""
    nr, npr, nd = len(model.rv_i), len(model.pr_i), len(model.dr_i)  # nd: angle drivers
    r = np.arange(nr)
    i3, j3 = 3 * model.rv_i, 3 * model.rv_j
    rows = [r, r, r, r, nr + r, nr + r, nr + r, nr + r]
    cols = [i3, i3 + 2, j3, j3 + 2, i3 + 1, i3 + 2, j3 + 1, j3 + 2]
    p = 2 * nr + np.arange(npr)
    a = p + npr
    i3, j3 = 3 * model.pr_i, 3 * model.pr_j
    rows += [p, p, p, p, p, p, a, a]
    cols += [i3, i3 + 1, i3 + 2, j3, j3 + 1, j3 + 2, j3 + 2, i3 + 2]
    d = 2 * nr + 2 * npr + np.arange(nd)
    rows += [d, d]
    cols += [3 * model.dr_j + 2, 3 * model.dr_i + 2]
    g = 2 * nr + 2 * npr + nd + np.arange(len(model.ds_i))
    i3, j3 = 3 * model.ds_i, 3 * model.ds_j
    rows += [g, g, g, g, g, g]
    cols += [i3, i3 + 1, i3 + 2, j3, j3 + 1, j3 + 2]
    return np.concatenate(rows).astype(int), np.concatenate(cols).astype(int)


def jacobian_values(model: Model, q: np.ndarray, kin: Kinematics | None = None) -> np.ndarray:
    """Entries of Phi_q in the order of ``jacobian_pattern``."""
    k = kin or Kinematics(model, q)
    a, b = model.rv_pa, model.rv_pb
    one = np.ones(len(a))
    vals = [one, -k.ay[a], -one, k.ay[b], one, k.ax[a], -one, -k.ax[b]]
    nx, ny = _prismatic_geometry(model, k)
    pa, pb = model.pr_pa, model.pr_pb
    # d(n.(p_j - p_i))/dtheta_i = perp(n).(p_j - r_i);  d/dtheta_j = -perp(n).(R_j s_j)
    ri = k.qe[model.pr_i, :2]
    dti = -ny * (k.px[pb] - ri[:, 0]) + nx * (k.py[pb] - ri[:, 1])
    dtj = ny * k.ax[pb] - nx * k.ay[pb]
    ones = np.ones(len(pa))
    vals += [-nx, -ny, dti, nx, ny, dtj, ones, -ones]
    ones = np.ones(len(model.dr_i))
    vals += [ones, -ones]
    # slide rows: the prismatic normal row's derivatives with the axis u in place of n
    ux, uy = _slide_axis(model, k)
    b, ri = model.ds_pb, k.qe[model.ds_i, :2]
    vals += [-ux, -uy, -uy * (k.px[b] - ri[:, 0]) + ux * (k.py[b] - ri[:, 1]), ux, uy, uy * k.ax[b] - ux * k.ay[b]]
    return np.concatenate(vals)


class JacobianAssembler:
    """Keeps the constant sparsity pattern of Phi_q; turns entry values into products and matrices."""

    def __init__(self, model: Model):
        rows, cols = jacobian_pattern(model)
        self.keep = cols < model.n_coordinates  # drop ground columns
        self.rows, self.cols = rows[self.keep], cols[self.keep]
        self.shape = (model.n_constraints, model.n_coordinates)
        self._unique = None  # does each (row, column) of the pattern occur once? (``dense``)

    def values(self, model: Model, q: np.ndarray, kin: Kinematics | None = None) -> np.ndarray:
        return jacobian_values(model, q, kin)[self.keep]

    def transpose_times(self, data: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Phi_q^T lam from the entry values."""
        return np.bincount(self.cols, data * lam[self.rows], minlength=self.shape[1])

    def times(self, data: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Phi_q v from the entry values."""
        return np.bincount(self.rows, data * v[self.cols], minlength=self.shape[0])

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        import scipy.sparse as sp

        return sp.csr_matrix((data, (self.rows, self.cols)), shape=self.shape)

    def dense(self, data: np.ndarray) -> np.ndarray:
        """Phi_q as a dense array: ``matrix(data).toarray()`` bit for bit, without scipy where each (row, column)
        occurs once in the pattern (a joint between two distinct bodies); through scipy, which sums repeats, if not."""
        if self._unique is None:  # (sorted keys, not np.unique: that imports numpy.ma, ~9 ms)
            keys = np.sort(self.rows * max(1, self.shape[1]) + self.cols)
            self._unique = not np.any(keys[1:] == keys[:-1])
        if not self._unique:
            return self.matrix(data).toarray()
        G = np.zeros(self.shape)
        G[self.rows, self.cols] += data  # added to zeros, as scipy's toarray does: a -0.0 entry reads 0.0
        return G


def velocity_rhs(model: Model, drive: np.ndarray) -> np.ndarray:
    """-Phi_t: right-hand side of the velocity constraints Phi_q v = -Phi_t."""
    out = np.zeros(model.n_constraints)
    if len(drive):
        out[-len(drive):] = drive[:, 1]
    return out


def acceleration_rhs(model: Model, q: np.ndarray, v: np.ndarray, drive: np.ndarray) -> np.ndarray:
    """gamma with Phi_q q'' = gamma (the quadratic velocity terms, and the drivers' f'')."""
    k = Kinematics(model, q)
    ve = np.append(v, np.zeros(3)).reshape(-1, 3)
    w = ve[model.pt_body, 2]
    a, b = model.rv_pa, model.rv_pb
    # revolute: d2/dt2 (R s) = perp(R s) theta'' - R s theta'^2; the normal-type rows: -qd^T H qd
    gx = k.ax[a] * w[a] ** 2 - k.ax[b] * w[b] ** 2
    gy = k.ay[a] * w[a] ** 2 - k.ay[b] * w[b] ** 2
    nx, ny = _prismatic_geometry(model, k)
    quad = _axis_row_quadratic(k, ve, nx, ny, model.pr_i, model.pr_j, model.pr_pb)
    ux, uy = _slide_axis(model, k)
    slide = _axis_row_quadratic(k, ve, ux, uy, model.ds_i, model.ds_j, model.ds_pb)
    nd = len(model.dr_i)
    return np.concatenate([gx, gy, -quad, np.zeros(len(model.pr_i)), drive[:nd, 2], drive[nd:, 2] - slide])


def _axis_row_quadratic(k: Kinematics, ve, ex, ey, i, j, b) -> np.ndarray:
    """qd^T H qd for rows e.(p_j - p_i), e a unit vector carried by body i (prismatic normal, slide)."""
    ri = k.qe[i, :2]
    wi, wj = ve[i, 2], ve[j, 2]
    dv = ve[j, :2] - ve[i, :2]
    return (-wi ** 2 * (ex * (k.px[b] - ri[:, 0]) + ey * (k.py[b] - ri[:, 1]))
            + (2 * wi * wj - wj ** 2) * (ex * k.ax[b] + ey * k.ay[b])
            + 2 * wi * (-ey * dv[:, 0] + ex * dv[:, 1]))


def constraint_stiffness_entries(model: Model, q: np.ndarray, lam: np.ndarray):
    """(index, value) of d(Phi_q^T lam)/dq for the revolute joints (diagonal theta terms); prismatic
    terms omitted.

    Used only in the Newton iteration matrix, where an approximation costs iterations, not accuracy.
    """
    n, nr = model.n_coordinates, len(model.rv_i)
    k = Kinematics(model, q)
    lx, ly = lam[:nr], lam[nr:2 * nr]
    a, b = model.rv_pa, model.rv_pb
    idx = np.concatenate([3 * model.rv_i + 2, 3 * model.rv_j + 2])
    val = np.concatenate([-(lx * k.ax[a] + ly * k.ay[a]), lx * k.ax[b] + ly * k.ay[b]])
    keep = idx < n
    return idx[keep], val[keep]


def _spring_kinematics(model: Model, k: Kinematics, v: np.ndarray):
    """Unit vector (ex, ey), length and length rate of every point-to-point spring."""
    ve = np.append(v, np.zeros(3)).reshape(-1, 3)
    a, b = model.ts_pa, model.ts_pb
    dx, dy = k.px[b] - k.px[a], k.py[b] - k.py[a]
    length = np.hypot(dx, dy)
    ex, ey = dx / length, dy / length
    w = ve[model.pt_body, 2]
    # point velocity r' + perp(R s) theta'
    vx = ve[model.pt_body, 0] - k.ay * w
    vy = ve[model.pt_body, 1] + k.ax * w
    rate = ex * (vx[b] - vx[a]) + ey * (vy[b] - vy[a])
    return ex, ey, length, rate


def spring_forces(model: Model, q: np.ndarray, v: np.ndarray, kin: Kinematics | None = None):
    """Rotational spring torques (on body j) and translational spring tensions (positive pulling together)."""
    k = kin or Kinematics(model, q)
    th = k.qe[:, 2]
    ve = np.append(v, np.zeros(3)).reshape(-1, 3)
    phi = th[model.rs_j] - th[model.rs_i] - model.rs_rest
    torque = springs.rotational_torque(model.rs_k, model.rs_c, phi, ve[model.rs_j, 2] - ve[model.rs_i, 2])
    ex, ey, length, rate = _spring_kinematics(model, k, v)
    tension = springs.translational_tension(model.ts_k, model.ts_c, length - model.ts_rest, rate)
    return torque, tension, (ex, ey)


def _force_terms(model: Model, k: Kinematics, v: np.ndarray, t: float, u: np.ndarray) -> np.ndarray:
    """Values of the state-dependent generalized forces, in the order of ``Model.force_index``."""
    torque, tension, (ex, ey) = spring_forces(model, None, v, k)
    fx, fy = ex * tension, ey * tension  # force on point a, toward b
    a, b = model.ts_pa, model.ts_pb
    ma = -k.ay[a] * fx + k.ax[a] * fy
    mb = k.ay[b] * fx - k.ax[b] * fy
    return np.concatenate([torque, -torque, fx, fy, ma, -fx, -fy, mb, model.input_direction * u,
                           _timed_terms(model, k, t)])


def _timed_terms(model: Model, k: Kinematics, t: float) -> np.ndarray:
    """Time-dependent torques, then (fx, fy, moment) of each point force: the tail of ``force_index``."""
    parts = [np.array([tq.direction * tq.value(t) for tq in model.timed_torques], float)]
    for fc, p in zip(model.timed_forces, model.force_points):
        f = np.asarray(fc.value(t) if callable(fc.value) else fc.value, float)
        parts.append(np.array([f[0], f[1], -k.ay[p] * f[0] + k.ax[p] * f[1]]))
    return np.concatenate(parts)


def beam_elements(model: Model, k: Kinematics) -> ElementState:
    """Deformations, forces and tangents of every beam element at the kinematics' pose."""
    qe = k.qe
    return corotational_elements(model.be_length, model.be_EA, model.be_EI, qe[model.be_i], qe[model.be_j],
                                 model.be_rest_i, model.be_rest_j)


def beam_internal_force(model: Model, k: Kinematics, v: np.ndarray) -> np.ndarray:
    """The beam elements' internal force (elastic and stiffness-proportional damping), with the sign of K q
    (it is -Q): B^T (D e + alpha D B q') summed into the coordinates; zeros without beams."""
    n = model.n_coordinates
    if not len(model.be_i):
        return np.zeros(n)
    e = beam_elements(model, k)
    ve = np.append(v, np.zeros(3))[model.be_dofs]
    rate = np.einsum("nij,nj->ni", e.strain_map, ve)
    damping = np.einsum("nji,nj->ni", e.strain_map,
                        model.be_alpha[:, None] * np.einsum("nij,nj->ni", e.local_stiffness, rate))
    return np.bincount(model.be_dofs.ravel(), (e.force + damping).ravel(), minlength=n + 3)[:n]


def beam_strain_energy(model: Model, Q: np.ndarray) -> np.ndarray:
    """Elastic energy [J] stored in the beam elements, e^T D e / 2 summed, at each pose (row) of Q."""
    Q = np.atleast_2d(Q)
    if not len(model.be_i):
        return np.zeros(len(Q))
    out = np.empty(len(Q))
    for r, q in enumerate(Q):
        e = beam_elements(model, Kinematics(model, q))
        out[r] = 0.5 * np.einsum("ni,ni->", e.deformation, e.local_force)
    return out


def applied_forces(model: Model, q: np.ndarray, v: np.ndarray, t: float, u: np.ndarray,
                   kin: Kinematics | None = None) -> np.ndarray:
    """Generalized force Q: gravity, springs, beam elements, applied loads and the inputs u."""
    k = kin or Kinematics(model, q)
    vals = _force_terms(model, k, v, t, u)
    Q = model.constant_force + np.bincount(model.force_index, vals, minlength=model.n_coordinates + 3)[:-3]
    return Q - beam_internal_force(model, k, v) if len(model.be_i) else Q


def timed_loads(model: Model, q: np.ndarray, t: float) -> np.ndarray:
    """Generalized force of the time-dependent torques and of the point forces alone."""
    vals = _timed_terms(model, Kinematics(model, q), t)
    index = model.force_index[len(model.force_index) - len(vals):]
    return np.bincount(index, vals, minlength=model.n_coordinates + 3)[:-3]


def dynamic_residual(model: Model, jac: JacobianAssembler, q, v, qdd, lam, t, u, drive):
    """(M q'' + Phi_q^T lam - Q, Phi): the integrator's hot path, one kinematics pass."""
    k = Kinematics(model, q)
    data = jac.values(model, q, k)
    n = model.n_coordinates
    idx = np.concatenate([jac.cols, model.force_index])
    vals = np.concatenate([data * lam[jac.rows], -_force_terms(model, k, v, t, u)])
    res = model.mass_diagonal * qdd - model.constant_force + np.bincount(idx, vals, minlength=n + 3)[:n]
    if len(model.be_i):
        res += beam_internal_force(model, k, v)
        if model.has_mass_coupling:  # the consistent part of the beams' mass
            res += model.coupling_times(qdd)
    return res, constraints(model, q, drive, k)


def residual_function(model: Model, compiled: bool = True):
    """R(q, v, q'', lam, t, u, drive) -> (M q'' + Phi_q^T lam - Q, Phi): the one place that chooses the
    compiled kernel (numba installed, ``compiled``) or the numpy formulation ``dynamic_residual`` (the reference).
    ``compiled=False`` for a few hundred calls (a trim and its linearisation): the kernel's first call in a
    process costs numba's start (0.2-0.5 s), some 5,000 calls' worth of the difference (9 against 92 us).

    The kernel takes the time-dependent loads as a precomputed generalized force (``timed_loads``),
    zero when the model has none, and the drivers' values only (``drive[:, 0]``).
    """
    model.require_compiled()
    if compiled and not len(model.be_i):  # the compiled kernel has no beam elements
        from fbl_cli.multibody import kernel  # numba: imported for the compiled kernel only

        compiled = kernel.residual is not None
    if not compiled or len(model.be_i):
        jac = JacobianAssembler(model)
        return lambda q, v, qdd, lam, t, u, drive: dynamic_residual(model, jac, q, v, qdd, lam, t, u, drive)
    arrays, compiled = model.kernel_arrays, kernel.residual
    no_load = np.zeros(model.n_coordinates)
    if model.timed_torques or model.timed_forces:
        return lambda q, v, qdd, lam, t, u, drive: compiled(q, v, qdd, lam, drive[:, 0].copy(), u,
                                                            timed_loads(model, q, t), *arrays)
    return lambda q, v, qdd, lam, t, u, drive: compiled(q, v, qdd, lam, drive[:, 0].copy(), u, no_load, *arrays)


def __getattr__(name: str):
    """``equations.kernel``: the compiled kernel's module, imported (with numba) when first asked for (PEP 562)."""
    if name == "kernel":
        from fbl_cli.multibody import kernel

        return kernel
    raise AttributeError(f"module 'fbl_cli.multibody.equations' has no attribute {name!r}")


def force_tangent_entries(model: Model, q: np.ndarray, v: np.ndarray):
    """(rows, cols, K values, C values) of K = -dQ/dq and C = -dQ/dv for the Newton matrix, in a
    pattern fixed for a given model: torsion springs and beam elements exact; point springs' axial and (T/L)
    transverse stiffness, without the rotation of their attachment arms or the damper's
    dependence on q (those cost Newton iterations, not accuracy)."""
    n = model.n_coordinates
    k = Kinematics(model, q)
    rows, cols, kv, cv = [], [], [], []
    a, b = 3 * model.rs_i + 2, 3 * model.rs_j + 2
    for r, c, s in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
        rows.append(r), cols.append(c), kv.append(s * model.rs_k), cv.append(s * model.rs_c)
    if len(model.ts_i):
        ex, ey, length, rate = _spring_kinematics(model, k, v)
        pa, pb = model.ts_pa, model.ts_pb
        # G = d(p_b - p_a)/d(q_i, q_j): 2 x 6 per spring
        G = np.zeros((len(ex), 2, 6))
        G[:, :, 0:2] = -np.eye(2)
        G[:, 0, 2], G[:, 1, 2] = k.ay[pa], -k.ax[pa]
        G[:, :, 3:5] = np.eye(2)
        G[:, 0, 5], G[:, 1, 5] = -k.ay[pb], k.ax[pb]
        e = np.stack([ex, ey], 1)
        eG = np.einsum("ni,nij->nj", e, G)
        tension = springs.translational_tension(model.ts_k, model.ts_c, length - model.ts_rest, rate)
        P = np.eye(2)[None] - e[:, :, None] * e[:, None, :]
        Kt = model.ts_k[:, None, None] * eG[:, :, None] * eG[:, None, :] + \
            (tension / length)[:, None, None] * np.einsum("nki,nkl,nlj->nij", G, P, G)
        Ct = model.ts_c[:, None, None] * eG[:, :, None] * eG[:, None, :]
        dofs = np.concatenate([3 * model.ts_i[:, None] + np.arange(3), 3 * model.ts_j[:, None] + np.arange(3)], 1)
        rows.append(np.repeat(dofs, 6, axis=1).ravel())
        cols.append(np.tile(dofs, (1, 6)).ravel())
        kv.append(Kt.ravel())
        cv.append(Ct.ravel())
    if len(model.be_i):  # beam elements: exact tangent, damping alpha B^T D B (its q-dependence omitted)
        e = beam_elements(model, k)
        rows.append(np.repeat(model.be_dofs, 6, axis=1).ravel())
        cols.append(np.tile(model.be_dofs, (1, 6)).ravel())
        kv.append(e.stiffness.ravel())
        cv.append((model.be_alpha[:, None, None] * np.einsum("nki,nkl,nlj->nij", e.strain_map, e.local_stiffness,
                                                             e.strain_map)).ravel())
    rows, cols = np.concatenate(rows).astype(int), np.concatenate(cols).astype(int)
    keep = (rows < n) & (cols < n)
    return rows[keep], cols[keep], np.concatenate(kv)[keep], np.concatenate(cv)[keep]
