"""Compiled residual of the equations of motion: the integrator's hot path.

The same equations as ``equations.dynamic_residual`` (the reference formulation, which the
tests compare this against to round-off), written as loops over the elements and compiled
with numba: one call per Newton iteration instead of some fifty numpy calls, which is what
a Python step costs. Without numba the numpy version is used.

The model's arrays the kernel reads are one named structure, ``KernelArrays``, built once by
``Model.compile``. They reach the kernel unpacked (``*arrays``): numba unboxes 33 arrays as
arguments in ~2.3 us a call against ~4.5 us as one NamedTuple, on every Newton iteration. So
that they cannot be matched by position alone, this module checks on import that the kernel's
parameters after the state carry exactly the structure's field names, in its order (and the
same of ``newton_step``, the compiled Newton iteration, which takes them last).
"""

from __future__ import annotations

import inspect
from typing import NamedTuple

import numpy as np

from fbl_cli.multibody import springs

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the core usable without it
    njit = None


class KernelArrays(NamedTuple):
    """The compiled model's arrays the residual kernel reads (names as in ``Model``; ground is body n/3)."""

    mass: np.ndarray  # Model.mass_diagonal
    cforce: np.ndarray  # Model.constant_force
    pt_body: np.ndarray
    pt_local: np.ndarray
    rv_pa: np.ndarray
    rv_pb: np.ndarray
    pr_i: np.ndarray
    pr_j: np.ndarray
    pr_pa: np.ndarray
    pr_pb: np.ndarray
    pr_normal: np.ndarray
    pr_angle: np.ndarray
    dr_i: np.ndarray
    dr_j: np.ndarray
    dr_offset: np.ndarray
    ds_i: np.ndarray
    ds_j: np.ndarray
    ds_pa: np.ndarray
    ds_pb: np.ndarray
    ds_axis: np.ndarray
    ds_offset: np.ndarray
    rs_i: np.ndarray
    rs_j: np.ndarray
    rs_k: np.ndarray
    rs_c: np.ndarray
    rs_rest: np.ndarray
    ts_pa: np.ndarray
    ts_pb: np.ndarray
    ts_k: np.ndarray
    ts_c: np.ndarray
    ts_rest: np.ndarray
    in_body: np.ndarray  # body index of each input torque, in Model.inputs order
    in_dir: np.ndarray  # Model.input_direction

    @classmethod
    def of(cls, model) -> "KernelArrays":
        """The arrays of a compiled ``Model`` (the same objects, not copies)."""
        inputs = np.array([model.body_index(t.body) for t in model.inputs], np.int64)
        return cls(model.mass_diagonal, model.constant_force, in_body=inputs, in_dir=model.input_direction,
                   **{f: getattr(model, f) for f in cls._fields[2:-2]})


STATE_ARGUMENTS = ("q", "v", "qdd", "lam", "drive", "u", "extra")
"""The kernel's leading arguments, before the ``KernelArrays`` fields."""

if njit is not None:
    _spring_torque = njit(cache=True)(springs.rotational_torque)
    _spring_tension = njit(cache=True)(springs.translational_tension)
else:  # pragma: no cover
    _spring_torque, _spring_tension = springs.rotational_torque, springs.translational_tension


def _residual(q, v, qdd, lam, drive, u, extra, mass, cforce, pt_body, pt_local,
              rv_pa, rv_pb, pr_i, pr_j, pr_pa, pr_pb, pr_normal, pr_angle, dr_i, dr_j, dr_offset,
              ds_i, ds_j, ds_pa, ds_pb, ds_axis, ds_offset, rs_i, rs_j, rs_k, rs_c, rs_rest, ts_pa, ts_pb, ts_k, ts_c, ts_rest, in_body, in_dir):
    """(M q'' + Phi_q^T lam - Q, Phi) for the compiled model's arrays; ground is body n/3."""
    n = q.shape[0]
    nb = n // 3
    x = np.zeros(nb + 1)
    y = np.zeros(nb + 1)
    th = np.zeros(nb + 1)
    vx = np.zeros(nb + 1)
    vy = np.zeros(nb + 1)
    w = np.zeros(nb + 1)
    for b in range(nb):
        x[b], y[b], th[b] = q[3 * b], q[3 * b + 1], q[3 * b + 2]
        vx[b], vy[b], w[b] = v[3 * b], v[3 * b + 1], v[3 * b + 2]
    c = np.cos(th)
    s = np.sin(th)
    npt = pt_body.shape[0]
    ax = np.empty(npt)
    ay = np.empty(npt)
    for p in range(npt):
        b = pt_body[p]
        ax[p] = c[b] * pt_local[p, 0] - s[b] * pt_local[p, 1]
        ay[p] = s[b] * pt_local[p, 0] + c[b] * pt_local[p, 1]
    res = np.zeros(n + 3)  # the last three rows collect (and drop) ground terms
    for k in range(n):
        res[k] = mass[k] * qdd[k] - cforce[k] - extra[k]
    nr, npr, nd, ns = rv_pa.shape[0], pr_i.shape[0], dr_i.shape[0], ds_i.shape[0]
    phi = np.empty(2 * nr + 2 * npr + nd + ns)
    for k in range(nr):
        a, b = rv_pa[k], rv_pb[k]
        i, j = pt_body[a], pt_body[b]
        phi[k] = x[i] + ax[a] - x[j] - ax[b]
        phi[nr + k] = y[i] + ay[a] - y[j] - ay[b]
        lx, ly = lam[k], lam[nr + k]
        res[3 * i] += lx
        res[3 * i + 1] += ly
        res[3 * i + 2] += -lx * ay[a] + ly * ax[a]
        res[3 * j] -= lx
        res[3 * j + 1] -= ly
        res[3 * j + 2] -= -lx * ay[b] + ly * ax[b]
    for k in range(npr):
        i, j, a, b = pr_i[k], pr_j[k], pr_pa[k], pr_pb[k]
        nx = c[i] * pr_normal[k, 0] - s[i] * pr_normal[k, 1]
        ny = s[i] * pr_normal[k, 0] + c[i] * pr_normal[k, 1]
        pbx, pby = x[j] + ax[b], y[j] + ay[b]
        phi[2 * nr + k] = nx * (pbx - x[i] - ax[a]) + ny * (pby - y[i] - ay[a])
        phi[2 * nr + npr + k] = th[j] - th[i] - pr_angle[k]
        l1, l2 = lam[2 * nr + k], lam[2 * nr + npr + k]
        res[3 * i] -= l1 * nx
        res[3 * i + 1] -= l1 * ny
        res[3 * i + 2] += l1 * (-ny * (pbx - x[i]) + nx * (pby - y[i])) - l2
        res[3 * j] += l1 * nx
        res[3 * j + 1] += l1 * ny
        res[3 * j + 2] += l1 * (ny * ax[b] - nx * ay[b]) + l2
    for k in range(nd):
        i, j = dr_i[k], dr_j[k]
        phi[2 * nr + 2 * npr + k] = th[j] - th[i] - dr_offset[k] - drive[k]
        ld = lam[2 * nr + 2 * npr + k]
        res[3 * j + 2] += ld
        res[3 * i + 2] -= ld
    for k in range(ns):  # slide drivers: u.(p_j - p_i) - offset = f(t), u carried by body i
        i, j, a, b = ds_i[k], ds_j[k], ds_pa[k], ds_pb[k]
        ux = c[i] * ds_axis[k, 0] - s[i] * ds_axis[k, 1]
        uy = s[i] * ds_axis[k, 0] + c[i] * ds_axis[k, 1]
        pbx, pby = x[j] + ax[b], y[j] + ay[b]
        row = 2 * nr + 2 * npr + nd + k
        phi[row] = ux * (pbx - x[i] - ax[a]) + uy * (pby - y[i] - ay[a]) - ds_offset[k] - drive[nd + k]
        ls = lam[row]
        res[3 * i] -= ls * ux
        res[3 * i + 1] -= ls * uy
        res[3 * i + 2] += ls * (-uy * (pbx - x[i]) + ux * (pby - y[i]))
        res[3 * j] += ls * ux
        res[3 * j + 1] += ls * uy
        res[3 * j + 2] += ls * (uy * ax[b] - ux * ay[b])
    for k in range(rs_i.shape[0]):
        i, j = rs_i[k], rs_j[k]
        torque = _spring_torque(rs_k[k], rs_c[k], th[j] - th[i] - rs_rest[k], w[j] - w[i])
        res[3 * j + 2] -= torque
        res[3 * i + 2] += torque
    for k in range(ts_pa.shape[0]):
        a, b = ts_pa[k], ts_pb[k]
        i, j = pt_body[a], pt_body[b]
        dx = x[j] + ax[b] - x[i] - ax[a]
        dy = y[j] + ay[b] - y[i] - ay[a]
        length = np.sqrt(dx * dx + dy * dy)
        ex, ey = dx / length, dy / length
        rate = ex * (vx[j] - ay[b] * w[j] - vx[i] + ay[a] * w[i]) + ey * (vy[j] + ax[b] * w[j] - vy[i] - ax[a] * w[i])
        f = _spring_tension(ts_k[k], ts_c[k], length - ts_rest[k], rate)
        fx, fy = ex * f, ey * f  # on body i's point, toward j
        res[3 * i] -= fx
        res[3 * i + 1] -= fy
        res[3 * i + 2] -= -ay[a] * fx + ax[a] * fy
        res[3 * j] += fx
        res[3 * j + 1] += fy
        res[3 * j + 2] += -ay[b] * fx + ax[b] * fy
    for k in range(in_body.shape[0]):
        res[3 * in_body[k] + 2] -= in_dir[k] * u[k]
    return res[:n], phi


if tuple(inspect.signature(_residual).parameters) != STATE_ARGUMENTS + KernelArrays._fields:
    raise ImportError("kernel._residual's parameters do not match STATE_ARGUMENTS + KernelArrays fields")

residual = njit(cache=True)(_residual) if njit is not None else None


def _fill_newton_rhs(res, phi, beta_p, out):
    """Write -[res / beta'; phi], the scaled right-hand side, into ``out``; return max |res| [N, N m] and
    max |phi| [m, rad]."""
    n, m = res.shape[0], phi.shape[0]
    worst_res, worst_phi = 0.0, 0.0
    for k in range(n):
        out[k] = -res[k] / beta_p
        worst_res = max(worst_res, abs(res[k]))
    for k in range(m):
        out[n + k] = -phi[k]
        worst_phi = max(worst_phi, abs(phi[k]))
    return worst_res, worst_phi


def _newton_rhs(res, phi, beta_p):
    """-[res / beta'; phi] in a new array, max |res| [N, N m] and max |phi| [m, rad] (``_fill_newton_rhs``)."""
    out = np.empty(res.shape[0] + phi.shape[0])
    worst_res, worst_phi = fill_newton_rhs(res, phi, beta_p, out)
    return out, worst_res, worst_phi


def _newton_update(q, v, qdd, lam, dx, gamma_p, beta_p, mass, tangent, scale, force_tol, tol, rounding, resolution):
    """Apply a Newton correction (q += dq, v += gamma' dq, q'' += beta' dq, lam += beta' dlam).

    Returns how far the correction is from Newton's tolerances, as ratios (<= 1: within):

    - ``ratio``: the largest |dq_k| over resolution * (|q_k| + scale_k) + min(tol * scale_k,
      force_tol / (mass_k beta')) -- the correction moves no coordinate by more than tol of its
      scale (m or rad) and changes no inertial force by more than force_tol, beyond the spacing
      of doubles at the coordinate (``resolution`` ~ eps: a smaller correction cannot move it);
    - ``position``: the largest |dq_k| over rounding * (|q_k| + scale_k) + tol * scale_k, with
      ``rounding`` (> resolution) the round-off noise of a converged iterate: where an iteration
      that no longer contracts may stop.

    Also returns max_k tangent_k * rounding * (|q_k| + scale_k), with tangent the diagonal of
    beta' M + gamma' C + K: the force that round-off of the positions leaves in the residual.
    """
    n = q.shape[0]
    ratio, position, noise = 0.0, 0.0, 0.0
    for k in range(n):
        d = dx[k]
        q[k] += d
        v[k] += gamma_p * d
        qdd[k] += beta_p * d
        size = abs(q[k]) + scale[k]
        ratio = max(ratio, abs(d) / (resolution * size + min(tol * scale[k], force_tol / (mass[k] * beta_p))))
        position = max(position, abs(d) / (rounding * size + tol * scale[k]))
        noise = max(noise, abs(tangent[k]) * rounding * size)
    for k in range(lam.shape[0]):
        lam[k] += beta_p * dx[n + k]
    return ratio, position, noise


if njit is not None:
    fill_newton_rhs = njit(cache=True)(_fill_newton_rhs)
    newton_rhs = njit(cache=True)(_newton_rhs)
    newton_update = njit(cache=True)(_newton_update)
else:
    fill_newton_rhs, newton_rhs, newton_update = _fill_newton_rhs, _newton_rhs, _newton_update


# ------------------------------------------------------------------ the compiled Newton step

CONVERGED, REFACTOR, FAILED = 0, 1, 2
"""``newton_step``'s outcomes: the iteration met its tests; it needs the iteration matrix
refactorised at the current iterate (then called again with ``predict=False, fresh=True``);
it diverged or stalled with a fresh matrix."""


def _lu_solve(b, perm_r, perm_c, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, work, x):
    """x = A^-1 b from SuperLU's factors Pr A Pc = L U (``splu(A).L``, ``.U``, ``.perm_r``, ``.perm_c``).

    L and U are CSC with sorted row indices: L's diagonal first in each column, U's last. The
    substitution visits each stored entry once; ``work`` is a scratch vector of b's size.
    """
    n = b.shape[0]
    for i in range(n):
        work[perm_r[i]] = b[i]
    for j in range(n):  # L y = Pr b
        start = l_ptr[j]
        yj = work[j] / l_val[start]
        work[j] = yj
        for p in range(start + 1, l_ptr[j + 1]):
            work[l_idx[p]] -= l_val[p] * yj
    for j in range(n - 1, -1, -1):  # U z = y
        last = u_ptr[j + 1] - 1
        zj = work[j] / u_val[last]
        work[j] = zj
        for p in range(u_ptr[j], last):
            work[u_idx[p]] -= u_val[p] * zj
    for i in range(n):
        x[i] = work[perm_c[i]]


def _predict(q_old, v0, a0, qdd_old, jerk, lam_old, lam_rate, h, am, af, gamma, beta, q, v, qdd, lam):
    """The predictor of ``GeneralizedAlpha._solve_step`` into (q, v, q'', lam): q'' and lam extrapolated
    over the step, a_{n+1} from them, then v and q from the scheme's update formulas."""
    for k in range(q.shape[0]):
        qdd[k] = qdd_old[k] + h * jerk[k]
        a1 = (af * qdd_old[k] - am * a0[k] + (1 - af) * qdd[k]) / (1 - am)
        v[k] = v0[k] + h * (1 - gamma) * a0[k] + h * gamma * a1
        q[k] = q_old[k] + h * v0[k] + h * h * (0.5 - beta) * a0[k] + h * h * beta * a1
    for k in range(lam.shape[0]):
        lam[k] = lam_old[k] + h * lam_rate[k]


def _largest_abs(x):
    """max |x| of a vector: 0 for an empty one, nan if it holds one (as numpy's ``abs(x).max()``)."""
    m = 0.0
    for k in range(x.shape[0]):
        a = abs(x[k])
        if a != a:
            return a
        if a > m:
            m = a
    return m


def _step_acceleration(qdd_old, a0, qdd, am, af, a1):
    """a_{n+1} of a converged step into ``a1``: (af q''_n - am a_n + (1 - af) q''_{n+1}) / (1 - am)."""
    for k in range(a1.shape[0]):
        a1[k] = (af * qdd_old[k] - am * a0[k] + (1 - af) * qdd[k]) / (1 - am)


def _step_rates(qdd, qdd_old, lam, lam_old, span, jerk, lam_rate):
    """The rates over the last two steps (``span`` [s]) into ``jerk`` (of q'') and ``lam_rate``; returns
    (max |jerk|, max |q''|), what ``GeneralizedAlpha._set_jerk`` needs of them."""
    for k in range(jerk.shape[0]):
        jerk[k] = (qdd[k] - qdd_old[k]) / span
    for k in range(lam_rate.shape[0]):
        lam_rate[k] = (lam[k] - lam_old[k]) / span
    return _largest_abs(jerk), _largest_abs(qdd)


def _newton_step(q, v, qdd, lam, drive, u, extra, beta_p, gamma_p, force_tol, tol, rounding, resolution,
                 max_iterations, fresh, tangent, scale, perm_r, perm_c, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val,
                 rhs, dx, scratch, mass, cforce, pt_body, pt_local, rv_pa, rv_pb, pr_i, pr_j, pr_pa, pr_pb, pr_normal,
                 pr_angle, dr_i, dr_j, dr_offset, ds_i, ds_j, ds_pa, ds_pb, ds_axis, ds_offset, rs_i, rs_j, rs_k,
                 rs_c, rs_rest, ts_pa, ts_pb, ts_k, ts_c, ts_rest, in_body, in_dir):
    """Iterate (q, v, q'', lam) in place to ``GeneralizedAlpha``'s tests: the loop of its ``_newton`` compiled.

    (perm_r, ..., u_val) are the iteration matrix's factors (``factor_arrays``), (rhs, dx, scratch)
    scratch vectors of its size, then the model's ``KernelArrays`` fields. Every argument is an
    array or a number, none a tuple: numba's call costs ~12 us with these 44 arrays in tuples.
    Returns (outcome, iterations, max |Phi| of the last residual).
    """
    prev, since, iterations, phi_max = np.inf, 0, 0, 0.0
    while True:
        res, phi = residual(q, v, qdd, lam, drive, u, extra, mass, cforce, pt_body, pt_local, rv_pa, rv_pb, pr_i,
                            pr_j, pr_pa, pr_pb, pr_normal, pr_angle, dr_i, dr_j, dr_offset, ds_i, ds_j, ds_pa, ds_pb,
                            ds_axis, ds_offset, rs_i, rs_j, rs_k, rs_c, rs_rest, ts_pa, ts_pb, ts_k, ts_c, ts_rest,
                            in_body, in_dir)
        res_max, phi_max = fill_newton_rhs(res, phi, beta_p, rhs)
        lu_solve(rhs, perm_r, perm_c, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, scratch, dx)
        ratio, position, noise = newton_update(q, v, qdd, lam, dx, gamma_p, beta_p, mass, tangent, scale,
                                               force_tol, tol, rounding, resolution)
        balanced = res_max <= force_tol + noise
        err = max(ratio, 0.0 if balanced else res_max / (force_tol + noise))
        iterations += 1
        since += 1
        if not np.isfinite(err):
            return FAILED, iterations, phi_max
        theta = err / prev if since > 1 else 1.0  # the contraction rate (unknown at the first iteration)
        if err * (1.0 if since == 1 else (theta / (1.0 - theta) if theta < 1.0 else np.inf)) <= 1.0:
            return CONVERGED, iterations, phi_max
        if (since > 1 and theta > 0.25) or since >= max_iterations:
            if not fresh:
                return REFACTOR, iterations, phi_max
            if theta > 0.9 and balanced and position <= 1.0:
                return CONVERGED, iterations, phi_max
            if theta > 1.0 or since >= max_iterations:
                return FAILED, iterations, phi_max
        prev = err


def _tangent_values(q, v, lam, mass, cforce, pt_body, pt_local,
                    rv_pa, rv_pb, pr_i, pr_j, pr_pa, pr_pb, pr_normal, pr_angle, dr_i, dr_j, dr_offset,
                    ds_i, ds_j, ds_pa, ds_pb, ds_axis, ds_offset, rs_i, rs_j, rs_k, rs_c, rs_rest, ts_pa, ts_pb,
                    ts_k, ts_c, ts_rest, in_body, in_dir):
    """The iteration matrix's entry values at (q, v, lam), ground entries included, in the order of
    ``equations``: (K, C) of ``force_tangent_entries``, those of ``constraint_stiffness_entries`` and
    ``jacobian_values`` -- the numpy functions, which the tests compare this against, compiled."""
    n = q.shape[0]
    nb = n // 3
    x, y, th = np.zeros(nb + 1), np.zeros(nb + 1), np.zeros(nb + 1)
    vx, vy, w = np.zeros(nb + 1), np.zeros(nb + 1), np.zeros(nb + 1)
    for b in range(nb):
        x[b], y[b], th[b] = q[3 * b], q[3 * b + 1], q[3 * b + 2]
        vx[b], vy[b], w[b] = v[3 * b], v[3 * b + 1], v[3 * b + 2]
    c, s = np.cos(th), np.sin(th)
    npt = pt_body.shape[0]
    ax, ay = np.empty(npt), np.empty(npt)
    for p in range(npt):
        b = pt_body[p]
        ax[p] = c[b] * pt_local[p, 0] - s[b] * pt_local[p, 1]
        ay[p] = s[b] * pt_local[p, 0] + c[b] * pt_local[p, 1]
    nrs, nts = rs_i.shape[0], ts_pa.shape[0]
    kv, cv = np.empty(4 * nrs + 36 * nts), np.empty(4 * nrs + 36 * nts)
    for k in range(nrs):  # blocks (i, i), (j, j), (i, j), (j, i)
        kv[k], kv[nrs + k], kv[2 * nrs + k], kv[3 * nrs + k] = rs_k[k], rs_k[k], -rs_k[k], -rs_k[k]
        cv[k], cv[nrs + k], cv[2 * nrs + k], cv[3 * nrs + k] = rs_c[k], rs_c[k], -rs_c[k], -rs_c[k]
    G, eG = np.zeros((2, 6)), np.zeros(6)
    for k in range(nts):
        a, b = ts_pa[k], ts_pb[k]
        i, j = pt_body[a], pt_body[b]
        dx, dy = x[j] + ax[b] - x[i] - ax[a], y[j] + ay[b] - y[i] - ay[a]
        length = np.sqrt(dx * dx + dy * dy)
        ex, ey = dx / length, dy / length
        rate = ex * (vx[j] - ay[b] * w[j] - vx[i] + ay[a] * w[i]) + ey * (vy[j] + ax[b] * w[j] - vy[i] - ax[a] * w[i])
        ratio = _spring_tension(ts_k[k], ts_c[k], length - ts_rest[k], rate) / length
        G[:] = 0.0
        G[0, 0], G[1, 1], G[0, 2], G[1, 2] = -1.0, -1.0, ay[a], -ax[a]
        G[0, 3], G[1, 4], G[0, 5], G[1, 5] = 1.0, 1.0, -ay[b], ax[b]
        for col in range(6):
            eG[col] = ex * G[0, col] + ey * G[1, col]
        start = 4 * nrs + 36 * k
        for r in range(6):
            for col in range(6):
                # G^T (I - e e^T) G = G^T G - (e.G)^T (e.G)
                gpg = G[0, r] * G[0, col] + G[1, r] * G[1, col] - eG[r] * eG[col]
                kv[start + 6 * r + col] = ts_k[k] * eG[r] * eG[col] + ratio * gpg
                cv[start + 6 * r + col] = ts_c[k] * eG[r] * eG[col]
    nr = rv_pa.shape[0]
    gv = np.empty(2 * nr)
    for k in range(nr):
        a, b = rv_pa[k], rv_pb[k]
        lx, ly = lam[k], lam[nr + k]
        gv[k] = -(lx * ax[a] + ly * ay[a])
        gv[nr + k] = lx * ax[b] + ly * ay[b]
    npr, nd, ns = pr_i.shape[0], dr_i.shape[0], ds_i.shape[0]
    jac = np.empty(8 * nr + 8 * npr + 2 * nd + 6 * ns)
    for k in range(nr):
        a, b = rv_pa[k], rv_pb[k]
        jac[k], jac[nr + k], jac[2 * nr + k], jac[3 * nr + k] = 1.0, -ay[a], -1.0, ay[b]
        jac[4 * nr + k], jac[5 * nr + k], jac[6 * nr + k], jac[7 * nr + k] = 1.0, ax[a], -1.0, -ax[b]
    o = 8 * nr
    for k in range(npr):
        i, j, a, b = pr_i[k], pr_j[k], pr_pa[k], pr_pb[k]
        nx = c[i] * pr_normal[k, 0] - s[i] * pr_normal[k, 1]
        ny = s[i] * pr_normal[k, 0] + c[i] * pr_normal[k, 1]
        pbx, pby = x[j] + ax[b], y[j] + ay[b]
        dti = -ny * (pbx - x[i]) + nx * (pby - y[i])
        dtj = ny * ax[b] - nx * ay[b]
        jac[o + k], jac[o + npr + k], jac[o + 2 * npr + k], jac[o + 3 * npr + k] = -nx, -ny, dti, nx
        jac[o + 4 * npr + k], jac[o + 5 * npr + k], jac[o + 6 * npr + k], jac[o + 7 * npr + k] = ny, dtj, 1.0, -1.0
    o += 8 * npr
    for k in range(nd):
        jac[o + k], jac[o + nd + k] = 1.0, -1.0
    o += 2 * nd
    for k in range(ns):
        i, j, b = ds_i[k], ds_j[k], ds_pb[k]
        ux = c[i] * ds_axis[k, 0] - s[i] * ds_axis[k, 1]
        uy = s[i] * ds_axis[k, 0] + c[i] * ds_axis[k, 1]
        pbx, pby = x[j] + ax[b], y[j] + ay[b]
        jac[o + k], jac[o + ns + k], jac[o + 2 * ns + k] = -ux, -uy, -uy * (pbx - x[i]) + ux * (pby - y[i])
        jac[o + 3 * ns + k], jac[o + 4 * ns + k], jac[o + 5 * ns + k] = ux, uy, uy * ax[b] - ux * ay[b]
    return kv, cv, gv, jac


def _refactor(a_ptr, a_idx, a_val, factors, x, b, y):
    """LU of a matrix of the stored factors' pattern (CSC a_ptr, a_idx, a_val) with their row and column
    order and fill, into the factors' value arrays: a left-looking sparse LU without pivoting search.

    Returns False (factors unusable) when a pivot vanishes or the factors do not solve A 1 to
    1e-10 of |A| |1| (a new value where the stored pattern has no fill, or pivots grown too
    large for the order): then the matrix is factorised anew with pivoting. ``x``, ``b``, ``y``:
    scratch vectors of A's size.
    """
    perm_r, perm_c, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val = factors
    n = a_ptr.shape[0] - 1
    column = np.empty(n, np.int64)  # column j of Pr A Pc is A's column i with perm_c[i] = j
    for i in range(n):
        column[perm_c[i]] = i
    x[:] = 0.0
    for j in range(n):
        col = column[j]
        for p in range(a_ptr[col], a_ptr[col + 1]):
            x[perm_r[a_idx[p]]] = a_val[p]
        last = u_ptr[j + 1] - 1
        for p in range(u_ptr[j], last):  # rows k < j in increasing order: L[:k] is final
            k = u_idx[p]
            ukj = x[k]
            u_val[p] = ukj
            x[k] = 0.0
            for r in range(l_ptr[k] + 1, l_ptr[k + 1]):
                x[l_idx[r]] -= l_val[r] * ukj
        pivot = x[j]
        x[j] = 0.0
        if pivot == 0.0 or not np.isfinite(pivot):
            return False
        u_val[last] = pivot
        l_val[l_ptr[j]] = 1.0
        for r in range(l_ptr[j] + 1, l_ptr[j + 1]):
            i = l_idx[r]
            l_val[r] = x[i] / pivot
            x[i] = 0.0
        for i in range(n):  # entries outside the stored pattern: the factors would not be A's
            if x[i] != 0.0:
                return False
    size = 0.0
    b[:] = 0.0
    for col in range(n):
        for p in range(a_ptr[col], a_ptr[col + 1]):
            b[a_idx[p]] += a_val[p]
            size = max(size, abs(a_val[p]))
    lu_solve(b, perm_r, perm_c, l_ptr, l_idx, l_val, u_ptr, u_idx, u_val, x, y)
    for i in range(n):
        if not abs(y[i] - 1.0) <= 1e-10 * max(1.0, size):
            return False
    return True


def factor_arrays(lu) -> tuple:
    """(perm_r, perm_c, L indptr, indices, data, U indptr, indices, data) of a SuperLU factorisation,
    row indices sorted: what ``kernel.lu_solve`` substitutes on."""
    L, U = lu.L.tocsc(), lu.U.tocsc()
    L.sort_indices()
    U.sort_indices()
    return (lu.perm_r.astype(np.int64), lu.perm_c.astype(np.int64), L.indptr.astype(np.int64),
            L.indices.astype(np.int64), L.data, U.indptr.astype(np.int64), U.indices.astype(np.int64), U.data)


def tangent_keep(model):
    """Which of ``kernel.tangent_values``'s force and constraint-stiffness entries are not on ground
    (the masks ``equations.force_tangent_entries`` and ``constraint_stiffness_entries`` apply)."""
    n = model.n_coordinates
    a, b = 3 * model.rs_i + 2, 3 * model.rs_j + 2
    rows, cols = [a, b, a, b], [a, b, b, a]
    if len(model.ts_i):
        dofs = np.concatenate([3 * model.ts_i[:, None] + np.arange(3), 3 * model.ts_j[:, None] + np.arange(3)], 1)
        rows.append(np.repeat(dofs, 6, axis=1).ravel())
        cols.append(np.tile(dofs, (1, 6)).ravel())
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    return (rows < n) & (cols < n), np.concatenate([3 * model.rv_i + 2, 3 * model.rv_j + 2]) < n


if tuple(inspect.signature(_newton_step).parameters)[-len(KernelArrays._fields):] != KernelArrays._fields:
    raise ImportError("kernel._newton_step's last parameters do not match the KernelArrays fields")

if njit is not None:
    lu_solve = njit(cache=True)(_lu_solve)
    predict = njit(cache=True)(_predict)
    newton_step = njit(cache=True)(_newton_step)
    tangent_values = njit(cache=True)(_tangent_values)
    refactor = njit(cache=True)(_refactor)
    _largest_abs = njit(cache=True)(_largest_abs)
    step_acceleration = njit(cache=True)(_step_acceleration)
    step_rates = njit(cache=True)(_step_rates)
else:  # pragma: no cover - without numba the integrator iterates in Python
    lu_solve, predict, newton_step, tangent_values, refactor = _lu_solve, _predict, None, None, None
    step_acceleration, step_rates = _step_acceleration, _step_rates
