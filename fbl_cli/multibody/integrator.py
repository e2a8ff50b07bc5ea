"""Index-3 generalized-alpha integrator (Arnold & Bruls 2007) for the constrained equations.

One object, one ``step``: the constraints are scaled (the Lagrange multiplier
unknown is lam / beta'), the sparse iteration matrix is factorised once and
reused over many steps (modified Newton), and refactorised only when the
iteration stops contracting or the step size changes. The first step starts
from Arnold & Bruls' perturbed acceleration-like variable, so accelerations
and multipliers (driver torques) are second-order accurate from the first step.

With numba (and no time-dependent loads) a step's predictor and whole Newton iteration are
one compiled call, ``kernel.newton_step``: residual, right-hand side, a substitution on
SuperLU's stored L and U factors, the update and the convergence test; Python is entered
again only to refactorise. ``compiled=False`` runs the same iteration in Python (``_newton``),
the reference the tests compare it with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from fbl_cli.multibody import equations as eq
from fbl_cli.multibody import kernel
from fbl_cli.multibody.model import Model


ROUNDING = 16 * np.finfo(float).eps
"""Round-off noise of a converged coordinate, relative to its size plus its scale: an iteration that
no longer contracts may stop there."""
RESOLUTION = np.finfo(float).eps
"""Spacing of doubles relative to a coordinate's size plus its scale: a correction below it cannot move
the coordinate, so a contracting iteration stops there. Stopping at ROUNDING instead leaves ~10 eps |q|
per step, which accumulates over many small steps (Andrews' squeezer, |angle| ~ 16 rad: an error floor
of 2e-7 rad from h = 5e-7 s on)."""
UNRESOLVED = 100.0
"""A jerk that changes the accelerations by more than this times their scale over one step is a
stiff component the step does not follow (a smooth move from rest, coarse step: ~2-8)."""


class SimulationError(RuntimeError):
    """The integration could not continue (Newton failed at the smallest step)."""


@dataclass
class State:
    t: float
    q: np.ndarray
    v: np.ndarray
    qdd: np.ndarray
    lam: np.ndarray


def _factor(A, what: str, t: float):
    """Sparse LU of A; a singular A raises SimulationError saying what it is and when, not SuperLU's RuntimeError."""
    try:
        return splu(A)
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise SimulationError(f"the {what} is singular at t = {t:.6g} s ({exc}): a body without mass or inertia "
                              "in some direction, or constraints that repeat others") from None


def consistent_acceleration(model: Model, t: float, q: np.ndarray, v: np.ndarray,
                            u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q'', lam) solving M q'' + Phi_q^T lam = Q and Phi_q q'' = gamma at (t, q, v, u)."""
    n = model.n_coordinates
    Q = eq.applied_forces(model, q, v, t, u)
    if not model.n_constraints:
        if model.mass_coupling is not None:
            return _factor(model.mass_matrix().tocsc(), "mass matrix", t).solve(Q), np.zeros(0)
        return Q / model.mass_diagonal, np.zeros(0)
    jac = eq.JacobianAssembler(model)
    G = jac.matrix(jac.values(model, q))
    A = sp.bmat([[model.mass_matrix(), G.T], [G, None]], format="csc")
    rhs = np.concatenate([Q, eq.acceleration_rhs(model, q, v, eq.driver_values(model, t))])
    sol = _factor(A, "mass and constraint matrix", t).solve(rhs)
    return sol[:n], sol[n:]


def constraint_velocity(model: Model, q: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """The mass-weighted smallest dv with Phi_q dv = rate: M^-1 Phi_q^T (Phi_q M^-1 Phi_q^T)^-1 rate."""
    jac = eq.JacobianAssembler(model)
    G = jac.matrix(jac.values(model, q)).tocsc()
    if model.mass_coupling is not None:
        return coupled_constraint_velocity(model, G, rate)
    Minv = sp.diags(1.0 / model.mass_diagonal)
    return Minv @ (G.T @ splu((G @ Minv @ G.T).tocsc()).solve(rate))


def coupled_constraint_velocity(model: Model, G: sp.spmatrix, rate: np.ndarray) -> np.ndarray:
    """``constraint_velocity`` for a mass matrix that is not diagonal (beams' mass coupling): dv from the
    saddle-point system [M, Phi_q^T; Phi_q, 0] (dv, -y) = (0, rate), which gives dv = M^-1 Phi_q^T y with
    Phi_q dv = rate. Raises RuntimeError where it is singular, as the Schur complement's LU does."""
    n = model.n_coordinates
    A = sp.bmat([[model.mass_matrix(), G.T], [G, None]], format="csc")
    return splu(A).solve(np.concatenate([np.zeros(n), rate]))[:n]


def consistent_state(model: Model, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> State:
    """Project v onto the velocity constraints and solve for consistent accelerations and multipliers."""
    if model.n_constraints:  # the mass-weighted closest admissible velocity
        jac = eq.JacobianAssembler(model)
        drift = jac.times(jac.values(model, q), v) - eq.velocity_rhs(model, eq.driver_values(model, t))
        v = v - constraint_velocity(model, q, drift)
    qdd, lam = consistent_acceleration(model, t, q, v, u)
    return State(t, q.copy(), v, qdd, lam)


def acceleration_rate(model: Model, state: State, u: np.ndarray, delta: float) -> np.ndarray:
    """d q''/dt at the state: the consistent acceleration differentiated along (q', q'', 1).

    A one-sided second-order difference over 0, delta and 2 delta (the reference motion need
    not exist before the start); that the points lie off the constraints does not matter,
    only the direction of the line through the state does.
    """
    s = state
    acc = [consistent_acceleration(model, s.t + d, s.q + d * s.v, s.v + d * s.qdd, u)[0]
           for d in (0.0, delta, 2.0 * delta)]
    return (-3.0 * acc[0] + 4.0 * acc[1] - acc[2]) / (2.0 * delta)


@dataclass
class StepStats:
    steps: int = 0
    rejected: int = 0
    iterations: int = 0
    factorizations: int = 0
    pivoting_factorizations: int = 0  # of those, by SuperLU (ordering and pivots chosen); the rest reuse them
    max_constraint_residual: float = 0.0
    largest_step: float = 0.0


class GeneralizedAlpha:
    """Fixed-step or error-controlled generalized-alpha integration of a compiled Model.

    ``rho_inf`` is the spectral radius at infinite frequency (1: no numerical damping,
    0: asymptotic annihilation). Positions and velocities are second-order accurate for
    every value, accelerations and multipliers (driver loads) only for rho_inf < 1: at 1 the
    index-3 scheme leaves their parasitic mode undamped (a double root at -1), so their error
    grows with time and does not shrink with the step. The start values (``_step_values``) make
    the first steps second order too; where a prescribed motion's jerk jumps (the end of a
    quintic move) the scheme still shows an O(h) transient in the driver loads, as at any
    start from a_0 = q''.

    ``newton_tol`` [-] is relative. Newton stops when, with F the force scale of the run (the
    largest applied load Q or inertial force M q'' [N or N m], at the start and at each
    factorisation; their difference bounds the reactions Phi_q^T lam):

    - the equations of motion M q'' + Phi_q^T lam - Q hold to newton_tol * F, and
    - what the iteration leaves -- the first correction, then, with theta the contraction
      rate of the last two, theta / (1 - theta) of the last (none estimated at theta >= 1) --
      moves no coordinate by more than newton_tol times its scale (the mechanism's size [m]
      for x, y; 1 rad for angles) and changes no inertial force by more than newton_tol * F,
      beyond the spacing of doubles at the coordinate (``RESOLUTION``),

    the equations' test beyond the force that the coordinates' round-off (``ROUNDING``) leaves,
    which the index-3 scheme turns into accelerations through beta' ~ 1/h^2. None of this
    depends on the step, so a smaller step gives a more accurate run down to that round-off
    (Andrews' squeezer: second order down to h = 2.5e-7 s). An iteration that no longer pays
    (theta > 0.9 with a fresh matrix) is accepted only when the equations hold and its last
    correction is within the round-off (``ROUNDING``): at a singular pose (redundant
    constraints) the multipliers are not unique while Phi_q^T lam is, and the solve's round-off
    keeps the correction from shrinking. A reused matrix that contracts slower than 0.25 is
    refactorised. The multipliers are not tested apart.
    """

    def __init__(self, model: Model, state: State, step: float, rho_inf: float = 0.6,
                 newton_tol: float = 1e-9, max_iterations: int = 12, adaptive: bool = False,
                 rtol: float = 1e-4, atol: float = 1e-7, min_step: float = 1e-8, max_step: float | None = None,
                 compiled: bool = True):
        model.require_compiled()
        self.model = model
        self.jac = eq.JacobianAssembler(model)
        self.state = state
        self.a = state.qdd.copy()  # acceleration-like variable
        self._h_values = 0.0  # the step (a, state.v) belong to; 0: exact start values
        self._jerk = None  # estimate of dq''/dt at the state (from the equations at the start)
        self._jerk_time = np.inf  # |jerk| over the accelerations' scale [1/s]
        self._lam_rate = None  # dlam/dt over the last steps, for Newton's first guess
        self._previous = None  # (q''_n, lam_n, h_n) of the last step taken
        self._previous_change = None  # a_{n} - a_{n-1} (adaptive error estimate)
        self._constrained_jerk = None  # (step, constrained part of the jerk), when the step changes
        self._schur = None  # LU of Phi_q M^-1 Phi_q^T at some recent pose
        self.h = step
        self.newton_tol, self.max_iterations = newton_tol, max_iterations
        self.adaptive, self.rtol, self.atol = adaptive, rtol, atol
        self.min_step, self.max_step = min_step, (max_step or 50 * step)
        r = rho_inf
        self.am = (2 * r - 1) / (r + 1)
        self.af = r / (r + 1)
        self.gamma = 0.5 + self.af - self.am
        self.beta = 0.25 * (self.gamma + 0.5) ** 2
        self.stats = StepStats()
        self._lu = None
        self._lu_h = None
        self._slot = None  # CSC slots of the iteration matrix entries, built at the first factorisation
        # (M q'' + Phi_q^T lam - Q, Phi) at (q, v, q'', lam, t, u, drive): compiled when numba is there
        self.residual = eq.residual_function(model)
        self._scale = coordinate_scales(model, state.q)
        self._zero_q, self._zero_lam = np.zeros(model.n_coordinates), np.zeros(model.n_constraints)
        self._mass_max = float(np.max(model.mass_diagonal))
        # the beams' mass coupling (consistent element masses) as (rows, cols, values) of the iteration matrix's
        # mass block, and the mass matrix's diagonal for Newton's tests (the bodies' alone without it)
        coupling = sp.coo_matrix(model.mass_coupling) if model.mass_coupling is not None else None
        self._mass_entries = ((coupling.row, coupling.col, coupling.data) if coupling is not None
                              else (np.zeros(0, int), np.zeros(0, int), np.zeros(0)))
        self._mass_scale = model.mass_diagonal + (coupling.diagonal() if coupling is not None else 0.0)
        self._zero_drive = np.zeros((len(model.driver_rows), 3))
        self._u = np.zeros(len(model.inputs))  # the inputs of the last step
        self._force = max(_largest(model.constant_force), self._forces_of(state, self._u))
        # the whole Newton iteration in one compiled call (numba there, no time-dependent loads, which
        # depend on q through their arms, no beam elements, which the kernel does not have); otherwise,
        # and as the reference, ``_newton`` in Python
        self.compiled = (compiled and kernel.newton_step is not None and eq.kernel.residual is not None
                         and not (model.timed_torques or model.timed_forces or len(model.be_i)))
        size = model.n_coordinates + model.n_constraints
        self._work = (np.empty(size), np.empty(size), np.empty(size))  # rhs, correction, substitution scratch
        self._arrays = tuple(model.kernel_arrays)  # a plain tuple: numba unpacks it into the residual's arguments
        self._factors = None  # SuperLU's (perm_r, perm_c, L, U) arrays for the compiled substitution

    def _forces_of(self, state: State, u: np.ndarray) -> float:
        """The largest applied load Q (weights, springs, inputs) or inertial force M q'' of a state [N or N m].

        Their difference is the constraint reaction Phi_q^T lam; the multipliers themselves are
        not used, a singular pose leaves them undetermined and large.
        """
        applied, _ = self.residual(state.q, state.v, self._zero_q, self._zero_lam, state.t, u, self._zero_drive)
        return max(_largest(applied), _largest(self.model.mass_times(state.qdd)))

    @property
    def t(self) -> float:
        return self.state.t

    def _coefficients(self, h):
        beta_p = (1 - self.am) / (h * h * self.beta * (1 - self.af))
        gamma_p = self.gamma / (h * self.beta)
        return beta_p, gamma_p

    def _step_values(self, h: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a_n, v_n) for a step of size h: Arnold & Bruls' start values, kept at every step size.

        With d = alpha_m - alpha_f the scheme's a_n approximates q''(t_n + d h), and its
        velocities carry h^2 (1/6 - d/2 - beta) times the jerk in the constrained directions.
        The index-3 position equation turns an O(h^2) mismatch of either into an O(h) error
        of the accelerations and multipliers that follow: at the start (exact values, step 0)
        and wherever the step changes. So both are moved to the new step: a_n by d dh jerk,
        v_n by the constrained part of (1/6 - d/2 - beta)(h^2 - h_n^2) jerk. The jerk is the
        derivative of the consistent acceleration at the start, from the accelerations of the
        last two steps after that.
        """
        s, dh = self.state, h - self._h_values
        if dh == 0.0:
            return self.a, s.v
        if self._jerk is None:
            self._set_jerk(acceleration_rate(self.model, s, u, 0.25 * h))
        jerk = self._resolved(h)
        d = self.am - self.af
        a = self.a + d * dh * jerk
        if not self.model.n_constraints:
            return a, s.v
        if self._constrained_jerk is None or self._constrained_jerk[0] != h:
            self._constrained_jerk = (h, self._constrained_part(s.q, jerk))
        offset = (1 / 6 - d / 2 - self.beta) * (h * h - self._h_values ** 2)
        return a, s.v + offset * self._constrained_jerk[1]

    def _set_jerk(self, jerk: np.ndarray, largest_jerk: float | None = None, largest_qdd: float | None = None):
        """Keep the jerk estimate at the state, and its size against the accelerations' scale (``largest_*``:
        max |jerk| and max |q''| of the state if known)."""
        largest_qdd = _largest(self.state.qdd) if largest_qdd is None else largest_qdd
        largest_jerk = _largest(jerk) if largest_jerk is None else largest_jerk
        scale = max(largest_qdd, self._force / self._mass_max)
        self._jerk, self._jerk_time = jerk, (largest_jerk / scale if scale > 0 else np.inf)

    def _resolved(self, h: float) -> np.ndarray:
        """The jerk if a step h follows it (h |jerk| < UNRESOLVED times the accelerations' scale), else zeros.

        A start away from equilibrium excites components far too stiff for the step, which
        the scheme damps out instead of following; their jerk means nothing for the start-up
        values, which are then left as they are.
        """
        return self._jerk if h * self._jerk_time <= UNRESOLVED else self._zero_q

    def _constrained_part(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        """M^-1 Phi_q^T (Phi_q M^-1 Phi_q^T)^-1 Phi_q x at q: the part of x the constraints see.

        The factorised Phi_q M^-1 Phi_q^T of an earlier pose serves with a few refinement
        solves; it is refreshed when they do not converge. Zero where it cannot be had (a
        singular pose), where the start-up correction is then skipped.
        """
        model = self.model
        G = self.jac.matrix(self.jac.values(model, q)).tocsc()
        rate = G @ x
        scale = _largest(rate)
        if model.mass_coupling is not None:  # a direct solve (this runs only where the step changes)
            try:
                return coupled_constraint_velocity(model, G, rate)
            except RuntimeError:
                return np.zeros_like(x)
        dv = np.zeros_like(x)
        for attempt in range(2):
            try:
                if self._schur is None or attempt:
                    self._schur = splu((G @ sp.diags(1.0 / model.mass_diagonal) @ G.T).tocsc())
                for _ in range(4):
                    dv += (G.T @ self._schur.solve(rate - G @ dv)) / model.mass_diagonal
                    if _largest(rate - G @ dv) <= 1e-10 * scale:
                        return dv
            except RuntimeError:  # exactly singular
                break
            dv[:] = 0.0
        return np.zeros_like(x)

    def _iteration_pattern(self, q, v, lam):
        """CSC structure of the iteration matrix, from the (fixed) patterns of its blocks."""
        model, jac, n = self.model, self.jac, self.model.n_coordinates
        kr, kc, _, _ = eq.force_tangent_entries(model, q, v)
        gi, _ = eq.constraint_stiffness_entries(model, q, lam)
        mr, mc, _ = self._mass_entries
        diag = np.arange(n)
        rows = np.concatenate([diag, mr, kr, gi, n + jac.rows, jac.cols])
        cols = np.concatenate([diag, mc, kc, gi, jac.cols, n + jac.rows])
        size = n + model.n_constraints
        keys, self._slot = np.unique(cols * size + rows, return_inverse=True)
        self._on_diagonal = (rows == cols) & (rows < n)  # entries of the force block's diagonal
        self._diagonal = rows[self._on_diagonal]
        counts = np.bincount(keys // size, minlength=size)
        self._indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._indices = (keys % size).astype(np.int32)
        self._size = size
        self._keep = kernel.tangent_keep(model) if self.compiled else None
        if self._keep is not None:  # the compiled entries must be the numpy ones (a new element: they are not)
            compiled, numpy = self._tangent_entries(q, v, lam), self._tangent_entries(q, v, lam, compiled=False)
            if not all(a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, _largest(b)))
                       for a, b in zip(compiled, numpy)):
                self._keep = None

    def _tangent_entries(self, q, v, lam, compiled: bool = True):
        """(K, C, constraint stiffness, Phi_q) entry values of the iteration matrix, ground entries dropped."""
        model = self.model
        if compiled and self._keep is not None:
            kv, cv, gv, g = kernel.tangent_values(q, v, lam, *self._arrays)
            force, stiffness = self._keep
            return kv[force], cv[force], gv[stiffness], g[self.jac.keep]
        _, _, kv, cv = eq.force_tangent_entries(model, q, v)
        _, gv = eq.constraint_stiffness_entries(model, q, lam)
        return kv, cv, gv, self.jac.values(model, q)

    def _factorize(self, q, v, lam, h):
        """LU of the scaled iteration matrix [M + (gamma' C + K)/beta', Phi_q^T; Phi_q, 0]."""
        beta_p, gamma_p = self._coefficients(h)
        if self._slot is None:
            self._iteration_pattern(q, v, lam)
        kv, cv, gv, g = self._tangent_entries(q, v, lam)
        data = np.concatenate([self.model.mass_diagonal, self._mass_entries[2], (gamma_p * cv + kv) / beta_p,
                               gv / beta_p, g, g])
        values = np.bincount(self._slot, data, minlength=len(self._indices))
        n = self.model.n_coordinates
        self._tangent = beta_p * np.bincount(self._diagonal, data[self._on_diagonal], minlength=n)[:n]
        # compiled: the last factors' order and fill serve again (kernel.refactor), unless they no longer fit
        if not (self._factors is not None and kernel.refactor(self._indptr, self._indices, values, self._factors,
                                                             *self._work)):
            A = sp.csc_matrix((values, self._indices, self._indptr), shape=(self._size, self._size))
            self._lu = _factor(A, f"iteration matrix (step {h:.3g} s)", self.state.t)
            self.stats.pivoting_factorizations += 1
            if self.compiled:
                self._factors = kernel.factor_arrays(self._lu)
        self._lu_h = h
        self.stats.factorizations += 1
        self._force = max(self._force, self._forces_of(self.state, self._u))  # refreshed with the matrix

    def _solve_step(self, h: float, u: np.ndarray) -> tuple[State, np.ndarray, np.ndarray] | None:
        """One step of size h: (new state, a_{n+1}, a_n); None when Newton does not converge."""
        s = self.state
        a0, v0 = self._step_values(h, u)
        if self.compiled:
            return self._solve_step_compiled(h, u, a0, v0)
        # Newton starts from q'' and lam extrapolated over the step (the jerk is known from the start on)
        qdd = s.qdd + h * self._resolved(h)
        lam = s.lam.copy() if self._lam_rate is None else s.lam + h * self._lam_rate
        a1 = (self.af * s.qdd - self.am * a0 + (1 - self.af) * qdd) / (1 - self.am)
        v = v0 + h * (1 - self.gamma) * a0 + h * self.gamma * a1
        q = s.q + h * v0 + h * h * (0.5 - self.beta) * a0 + h * h * self.beta * a1
        # a matrix factorised for a nearby step still makes Newton contract (modified Newton)
        fresh = self._lu is None or not 0.75 < h / self._lu_h < 1.33
        if fresh:
            self._factorize(q, v, lam, h)
        if not self._newton(h, u, q, v, qdd, lam, fresh):
            return None
        self._residual = self._phi_max
        a1 = (self.af * s.qdd - self.am * a0 + (1 - self.af) * qdd) / (1 - self.am)
        return State(s.t + h, q, v, qdd, lam), a1, a0

    def _solve_step_compiled(self, h: float, u: np.ndarray, a0: np.ndarray, v0: np.ndarray):
        """``_solve_step`` with the predictor and the whole Newton iteration compiled (``kernel.newton_step``):
        Python is entered again only to refactorise the iteration matrix."""
        s, model = self.state, self.model
        n, m = model.n_coordinates, model.n_constraints
        q, v, qdd, lam = np.empty(n), np.empty(n), np.empty(n), np.empty(m)
        lam_rate = self._zero_lam if self._lam_rate is None else self._lam_rate
        kernel.predict(s.q, v0, a0, s.qdd, self._resolved(h), s.lam, lam_rate, h, self.am, self.af, self.gamma,
                       self.beta, q, v, qdd, lam)
        fresh = self._lu is None or not 0.75 < h / self._lu_h < 1.33
        if fresh:
            self._factorize(q, v, lam, h)
        beta_p, gamma_p = self._coefficients(h)
        drive = eq.driver_values(model, s.t + h)[:, 0].copy()
        force_tol = self.newton_tol * self._force
        while True:
            outcome, iterations, self._phi_max = kernel.newton_step(
                q, v, qdd, lam, drive, u, self._zero_q, beta_p, gamma_p, force_tol, self.newton_tol, ROUNDING,
                RESOLUTION, self.max_iterations, fresh, self._tangent, self._scale, *self._factors, *self._work,
                *self._arrays)
            self.stats.iterations += iterations
            if outcome != kernel.REFACTOR:
                break
            self._factorize(q, v, lam, h)  # a reused matrix that contracts poorly is refreshed once
            fresh = True
        if outcome == kernel.FAILED:
            return None
        self._residual = self._phi_max
        a1 = np.empty(n)
        kernel.step_acceleration(s.qdd, a0, qdd, self.am, self.af, a1)
        return State(s.t + h, q, v, qdd, lam), a1, a0

    def _newton(self, h, u, q, v, qdd, lam, fresh: bool) -> bool:
        """Iterate (q, v, q'', lam) in place to the tests of the class docstring; False if that fails."""
        model = self.model
        beta_p, gamma_p = self._coefficients(h)
        t1 = self.state.t + h
        drive = eq.driver_values(model, t1)
        force_tol = self.newton_tol * self._force
        prev, since = np.inf, 0  # since: iterations with the current factorisation
        while True:
            res, phi = self.residual(q, v, qdd, lam, t1, u, drive)
            rhs, res_max, self._phi_max = kernel.newton_rhs(res, phi, beta_p)
            ratio, position, noise = kernel.newton_update(
                q, v, qdd, lam, self._lu.solve(rhs), gamma_p, beta_p, self._mass_scale, self._tangent,
                self._scale, force_tol, self.newton_tol, ROUNDING, RESOLUTION)
            balanced = res_max <= force_tol + noise  # the equations of motion hold (before this correction)
            err = max(ratio, 0.0 if balanced else res_max / (force_tol + noise))  # <= 1: within tolerance
            self.stats.iterations += 1
            since += 1
            if not np.isfinite(err):
                return False
            # linear contraction theta: what is left after this iteration is about theta / (1 - theta) of it
            theta = err / prev if since > 1 else 1.0  # the contraction rate (unknown at the first iteration)
            if err * (1.0 if since == 1 else (theta / (1.0 - theta) if theta < 1.0 else np.inf)) <= 1.0:
                return True
            if (since > 1 and theta > 0.25) or since >= self.max_iterations:
                if not fresh:  # a reused matrix that contracts poorly is refreshed once, here
                    self._factorize(q, v, lam, h)
                    fresh, prev, since = True, np.inf, 0
                    continue
                if theta > 0.9 and balanced and position <= 1.0:
                    # the correction no longer shrinks: round-off of the linear solve, which a
                    # near-singular pose (redundant constraints) amplifies; the state is as good as it gets
                    return True
                if theta > 1.0 or since >= self.max_iterations:  # a fresh one diverges or stalls
                    return False
            prev = err

    def step(self, u: np.ndarray | None = None) -> State:
        """Advance one (accepted) step with inputs u held over it; returns the new state.

        Fixed-step mode covers a step whose Newton iteration fails with 2, 4, ... substeps,
        so the output grid is kept; adaptive mode shrinks the step by its error estimate.
        """
        u = np.zeros(len(self.model.inputs)) if u is None else np.asarray(u, float)
        self._u = u
        if not self.adaptive:
            self._advance(self.h, u, depth=0)
            return self.state
        h = self.h
        while True:
            out = self._solve_step(h, u)
            if out is None:
                self.stats.rejected += 1
                if h <= self.min_step:
                    raise SimulationError(f"Newton iteration diverged at t = {self.state.t:.6g} s "
                                          f"with the smallest step {h:.3g} s")
                h = max(self.min_step, h / 4)
                continue
            new, a1, a0 = out
            # local error of the positions, Geradin & Cardona: h^2 (beta - 1/6)(a_{n+1} - a_n), with the
            # change averaged with the last step's (scaled to this step): the multipliers' parasitic mode
            # alternates in sign and is no position error; left in, it shrinks the step without end
            # at rho_inf near 1
            change = a1 - a0
            if self._previous_change is not None:
                change = 0.5 * (change + self._previous_change * (h / self._h_values))
            err = h * h * abs(self.beta - 1 / 6) * change
            ratio = np.max(np.abs(err) / (self.atol + self.rtol * np.abs(new.q)))
            if ratio > 1.0 and h > self.min_step:
                self.stats.rejected += 1
                h = max(self.min_step, h * max(0.2, 0.9 * ratio ** (-1 / 3)))
                continue
            self.h = min(self.max_step, h * min(2.0, 0.9 * max(ratio, 1e-6) ** (-1 / 3)))
            self._previous_change = (a1 - a0)
            self._accept(new, a1, a0, h)
            return new

    def _accept(self, new: State, a1: np.ndarray, a0: np.ndarray, h: float):
        # rates over the last two steps, so that the scheme's parasitic mode (alternating in sign,
        # undamped at rho_inf = 1) does not enter them
        s = self.state
        qdd_old, lam_old, h_old = self._previous if self._previous is not None else (s.qdd, s.lam, 0.0)
        sizes = (None, None)
        if self.compiled:  # the same arithmetic in one compiled call, with the maxima _set_jerk needs
            jerk, self._lam_rate = np.empty_like(new.qdd), np.empty_like(new.lam)
            sizes = kernel.step_rates(new.qdd, qdd_old, new.lam, lam_old, h + h_old, jerk, self._lam_rate)
        else:
            jerk = (new.qdd - qdd_old) / (h + h_old)
            self._lam_rate = (new.lam - lam_old) / (h + h_old)
        self._previous = (s.qdd, s.lam, h)
        self._constrained_jerk = None
        self.a, self._h_values = a1, h
        self.state = new
        self.stats.steps += 1
        self.stats.max_constraint_residual = max(self.stats.max_constraint_residual, self._residual)
        self.stats.largest_step = max(self.stats.largest_step, h)
        self._set_jerk(jerk, *sizes)

    def _advance(self, h: float, u: np.ndarray, depth: int):
        out = self._solve_step(h, u)
        if out is not None:
            self._accept(*out, h)
            return
        self.stats.rejected += 1
        if depth >= 6:
            raise SimulationError(f"Newton iteration diverged at t = {self.state.t:.6g} s even with "
                                  f"step {h:.3g} s (constraints cannot be met, or the motion is too violent)")
        self._advance(h / 2, u, depth + 1)
        self._advance(h / 2, u, depth + 1)

    def retarget(self, h: float):
        """Set the next step size (e.g. to land on an output time)."""
        self.h = h


def coordinate_scales(model: Model, q: np.ndarray) -> np.ndarray:
    """Scale of each coordinate for Newton's tests: the mechanism's size [m] for x, y; 1 rad for angles.

    The size is the largest body-fixed arm or body position of the pose q (1 m if both are 0).
    """
    size = max(_largest(model.pt_local), _largest(q.reshape(-1, 3)[:, :2])) or 1.0
    return np.tile([size, size, 1.0], model.n_bodies)


def _largest(x: np.ndarray) -> float:
    """max |x| (0 for an empty array), without numpy's function-call overhead on short vectors."""
    x = np.asarray(x)
    return float(abs(x).max()) if x.size else 0.0
