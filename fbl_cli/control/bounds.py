"""Minimum-time rest-to-rest move of a 1-DOF rigid mechanism under a torque limit (bang-bang).

The mechanism J(q) q'' + J'(q) q'^2 / 2 + V'(q) = T, |T| <= T_max, moves from rest at q0 to rest
at q1. Its kinetic energy obeys d(J q'^2 / 2)/dq = T - V'(q), so along any monotone move
J q'^2 / 2 <= E_f(q) (full torque forward from q0) and <= E_b(q) (full braking into q1):
q'(q) can be no faster than the bang-bang trajectory that follows E_f, then E_b, switching once
where they meet. That bound is reached, hence time-optimal, when T_max exceeds |V'| on the
way (E_f, E_b grow away from their ends); otherwise this module refuses and says why.
The time is the integral of dq / q'(q); q = q_end +- s^2 removes the 1/sqrt singularity at the
rest points, and Gauss-Legendre in s gives it to machine precision for smooth J and V.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd
from numpy.polynomial import Chebyshev
from scipy.interpolate import CubicSpline

from fbl_cli import multibody as mb
from fbl_cli.multibody import equations as eq
from fbl_cli.mechanism import BuiltModel, build_sixbar, r1_extension
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Study
from fbl_cli.dynamics.trim import trim_at

Function = Callable[[np.ndarray], np.ndarray]
_GAUSS = np.polynomial.legendre.leggauss(8)
# Highest Chebyshev degree fitted to the table: the nodes carry ~1e-7 relative noise, which a
# higher degree amplifies when the fit is extended past its nodes to the toggle (J(0) off by 2e-5
# at degree 39, 1e-2 at 59, against tests/reference_sixbar.py; 5e-6 or better up to 24)
_MAX_DEGREE = 24


@dataclass
class BangBangResult:
    """The time-optimal move: arrival, switch, 10-90 % rise and the trajectory.

    ``torque`` is the actuator's at the output shaft (it also accelerates the reflected rotor).
    """

    success: bool
    message: str
    start: float
    target: float
    torque_limit: float
    arrival_time: float = float("nan")
    switch_time: float = float("nan")
    switch_angle: float = float("nan")
    rise_time: float = float("nan")
    peak_rate: float = float("nan")
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict[str, float]:
        return {"start [rad]": self.start, "target [rad]": self.target, "torque_limit [N m]": self.torque_limit,
                "arrival_time [s]": self.arrival_time, "switch_time [s]": self.switch_time,
                "switch_angle [rad]": self.switch_angle, "rise_time [s]": self.rise_time,
                "peak_rate [rad/s]": self.peak_rate}

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"time [s]": self.t, "motor_angle [rad]": self.q, "motor_rate [rad/s]": self.rate,
                             "output_torque [N m]": self.torque})


def switch_angle(potential: Function, q0: float, q1: float, torque_limit: float) -> float:
    """Where E_f = E_b: sT(q - q0) - V(q) + V(q0) = sT(q1 - q) + V(q1) - V(q), V(q) cancels (s = sign(q1 - q0))."""
    s = np.sign(q1 - q0)
    return 0.5 * (q0 + q1) + s * (float(potential(q1)) - float(potential(q0))) / (2.0 * torque_limit)


def _phase_time(inertia: Function, energy: Function, end: float, direction: float, sigma: np.ndarray,
                ) -> np.ndarray:
    """Times to travel between rest at ``end`` and end + direction * sigma^2, for ascending sigma from 0.

    dt = dq / q' with q = end + direction s^2 and q' = sqrt(2 E / J) is sqrt(2 J / E) s ds, smooth
    in s (E ~ s^2 at the rest point): composite 8-point Gauss-Legendre between consecutive sigmas.
    """
    x, w = _GAUSS
    a, b = sigma[:-1, None], sigma[1:, None]
    s = 0.5 * (a + b) + 0.5 * (b - a) * x
    q = end + direction * s * s
    integrand = np.sqrt(2.0 * inertia(q) / energy(q)) * s
    panels = (0.5 * (b - a)[:, 0]) * (integrand @ w)
    return np.concatenate([[0.0], np.cumsum(panels)])


@dataclass(frozen=True)
class _Arcs:
    """The two arcs of a bang-bang move in the phase plane: full torque from q0, full braking into q1."""

    inertia: Function
    potential: Function
    q0: float
    q1: float
    torque_limit: float
    panels: int

    @property
    def direction(self) -> float:
        return float(np.sign(self.q1 - self.q0))

    @property
    def switch(self) -> float:
        return switch_angle(self.potential, self.q0, self.q1, self.torque_limit)

    def forward(self, q):
        """J q'^2 / 2 after accelerating from rest at q0 with torque direction * T_max."""
        return self.direction * self.torque_limit * (q - self.q0) - (self.potential(q) - self.potential(self.q0))

    def braking(self, q):
        """J q'^2 / 2 from which braking with -direction * T_max stops exactly at q1."""
        return self.direction * self.torque_limit * (self.q1 - q) + self.potential(self.q1) - self.potential(q)

    def sigmas(self, distance: float) -> np.ndarray:
        """Panel ends uniform in s = sqrt(|q - rest point|): dense in q near the rest point."""
        return np.sqrt(abs(distance)) * np.linspace(0.0, 1.0, self.panels + 1)

    def forward_times(self, sigma):
        return _phase_time(self.inertia, self.forward, self.q0, self.direction, sigma)

    def braking_times(self, sigma):
        return _phase_time(self.inertia, self.braking, self.q1, -self.direction, sigma)

    def time_at(self, q: float, arrival: float) -> float:
        """Time at which the move passes q."""
        if self.direction * (q - self.switch) <= 0:
            return float(self.forward_times(self.sigmas(q - self.q0))[-1])
        return float(arrival - self.braking_times(self.sigmas(self.q1 - q))[-1])


def bang_bang(inertia: Function, gravity_torque: Function, potential: Function, q0: float, q1: float,
              torque_limit: float, panels: int = 200) -> BangBangResult:
    """Time-optimal rest-to-rest move q0 -> q1 of J(q) q'' + J' q'^2 / 2 + V'(q) = T, |T| <= torque_limit.

    ``inertia``, ``gravity_torque`` and ``potential`` are J, V' and V (V' = dV/dq), vectorised over
    angles. Refused (success False) unless torque_limit > |V'| on [q0, q1] (then the move is
    bang-bang with one switch) and q0 != q1. The trajectory has ``panels`` + 1 points per arc.
    """
    fail = lambda msg: BangBangResult(False, msg, q0, q1, torque_limit)
    if q1 == q0:
        return fail("start and target are the same angle: no move")
    if torque_limit <= 0:
        return fail(f"torque_limit must be positive, got {torque_limit}")
    probe = np.linspace(q0, q1, 2001)
    worst = int(np.argmax(np.abs(gravity_torque(probe))))
    gmax = float(abs(gravity_torque(probe[worst])))
    if gmax >= torque_limit:
        return fail(f"torque_limit {torque_limit:.4g} N m does not exceed the gravity torque "
                    f"{gmax:.4g} N m at q = {probe[worst]:.4g} rad: the mechanism cannot be held there, "
                    "so the time-optimal move is not a single-switch bang-bang")
    arcs = _Arcs(inertia, potential, q0, q1, torque_limit, panels)
    d, qs = arcs.direction, arcs.switch
    sig1, sig2 = arcs.sigmas(qs - q0), arcs.sigmas(q1 - qs)
    t1, t2 = arcs.forward_times(sig1), arcs.braking_times(sig2)
    ts, tf = t1[-1], t1[-1] + t2[-1]
    qa, qb = q0 + d * sig1 ** 2, (q1 - d * sig2 ** 2)[::-1]
    energy = np.maximum(np.concatenate([arcs.forward(qa), arcs.braking(qb)]), 0.0)
    q = np.concatenate([qa, qb])
    rate = d * np.sqrt(2.0 * energy / inertia(q))
    t = np.concatenate([t1, tf - t2[::-1]])
    torque = np.concatenate([np.full(len(qa), d * torque_limit), np.full(len(qb), -d * torque_limit)])
    rise = arcs.time_at(q0 + 0.9 * (q1 - q0), tf) - arcs.time_at(q0 + 0.1 * (q1 - q0), tf)
    return BangBangResult(True, "bang-bang, one switch", q0, q1, torque_limit, float(tf), float(ts), float(qs),
                          float(rise), float(np.max(np.abs(rate))), t, q, rate, torque)


@dataclass
class RigidTable:
    """Generalised inertia J(q) and holding torque V'(q) of the rigid six-bar about the motor angle.

    Tabulated on Chebyshev points and fitted by Chebyshev series valid on [lo, hi] (``inertia``,
    ``gravity_torque``); ``potential`` is the fit's antiderivative (V(lo) = 0).
    """

    success: bool
    message: str
    angles: np.ndarray
    inertia_values: np.ndarray
    holding_torque: np.ndarray
    condition: np.ndarray  # condition number of the rigid velocity system at each angle
    lo: float
    hi: float
    fits: tuple[Chebyshev, Chebyshev, Chebyshev] | None = None  # J, V', V

    def _fit(self, k: int, q):
        if self.fits is None:
            raise ValueError(f"no rigid table: {self.message}")
        return self.fits[k](np.asarray(q, float))

    def inertia(self, q):
        """J(q) [kg m^2] of the mechanism alone."""
        return self._fit(0, q)

    def gravity_torque(self, q):
        """V'(q) [N m], the static holding torque."""
        return self._fit(1, q)

    def potential(self, q):
        """V(q) - V(lo) [J]."""
        return self._fit(2, q)

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"motor_angle [rad]": self.angles, "inertia [kg m^2]": self.inertia_values,
                             "holding_torque [N m]": self.holding_torque, "condition [-]": self.condition})


def identity_reference() -> Reference:
    """A driver reference whose angle equals the time, q_ref(t) = t: one model poses at any angle."""
    line = np.array([-10.0, 0.0, 10.0])
    return Reference(-10.0, 10.0, (10.0,), spline=CubicSpline(line, line, bc_type="natural"))


def _spring_row(built: BuiltModel, q: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """Gradient of the r1 spring's length with respect to all coordinates (central differences)."""
    g = np.empty(len(q))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        g[i] = (r1_extension(built, q + dq) - r1_extension(built, q - dq)) / (2 * h)
    return g


def rigid_pose(built: BuiltModel, q: np.ndarray, angle: float, iterations: int = 30) -> np.ndarray:
    """Close the constraints at motor angle ``angle`` with r1 at its rest length (Newton from q)."""
    model = built.model
    jac = eq.JacobianAssembler(model)
    drive = eq.driver_values(model, angle)
    for _ in range(iterations):
        res = np.append(eq.constraints(model, q, drive), r1_extension(built, q))
        if np.max(np.abs(res)) < 1e-13:
            return q
        A = np.vstack([jac.matrix(jac.values(model, q)).toarray(), _spring_row(built, q)])
        q = q - np.linalg.solve(A, res)
    raise mb.AssemblyError(f"rigid six-bar does not close at q = {angle:.4g} rad (residual {np.max(np.abs(res)):.3g})")


def rigid_velocity(built: BuiltModel, q: np.ndarray) -> tuple[np.ndarray, float]:
    """Rates of all coordinates per unit motor rate with r1 rigid, and the system's condition number.

    Solves [non-driver rows; r1 length row; driver row] v = [0; 0; 1]: the null direction of the
    joints with r1 locked, scaled so the motor coordinate's rate is 1 (singular at the toggle).
    """
    model = built.model
    jac = eq.JacobianAssembler(model)
    G = jac.matrix(jac.values(model, q)).toarray()
    nd = len(model.driver_rows)
    A = np.vstack([G[:-nd], _spring_row(built, q), G[-nd:]])
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"rigid velocity needs one degree of freedom; {A.shape[0]} rows for {A.shape[1]} coordinates")
    rhs = np.zeros(A.shape[0])
    rhs[-1] = 1.0
    return np.linalg.solve(A, rhs), float(np.linalg.cond(A))


def chebyshev_points(lo: float, hi: float, count: int) -> np.ndarray:
    """Chebyshev points of the first kind on [lo, hi], ascending (the end points are not among them)."""
    k = np.arange(count)
    return 0.5 * (lo + hi) - 0.5 * (hi - lo) * np.cos((2 * k + 1) * np.pi / (2 * count))


def tabulate_rigid(study: Study, lo: float, hi: float, count: int = 32, toggle_guard: float = 0.02) -> RigidTable:
    """J(q) and V'(q) of the study's six-bar with all links rigid (pattern RRR-RR) on [lo, hi].

    The first pose is trimmed by driving there (``trim_at``, which picks the branch the motor
    drives into); each next one continues from it with r1 held at its rest length. At each
    pose v = ``rigid_velocity`` gives J = v^T M v and, by virtual work, the static holding
    torque V' = -v^T Q (Q: gravity and the other applied forces at rest), which is what trim
    returns as the r1 spring's stiffness goes to infinity. Angles nearer the toggle q = 0 than
    ``toggle_guard`` are not sampled (the rigid velocity system is singular there): the
    Chebyshev fit on [guard, hi] is extended to the end. A table straddling q = 0 is refused.
    """
    if study.links is None:
        raise ValueError("minimum-time moves need a six-bar study (links)")
    if lo < 0.0 < hi:
        raise ValueError(f"the table [{lo:.4g}, {hi:.4g}] rad straddles the toggle q = 0; tabulate each side")
    a = max(lo, toggle_guard) if lo >= 0.0 else lo
    b = min(hi, -toggle_guard) if hi <= 0.0 else hi
    angles = chebyshev_points(a, b, count)
    order = np.argsort(np.abs(angles))  # continue outward from the toggle side
    nan = np.full(count, np.nan)
    _, eqm = trim_at(study, "RRR-RR", float(angles[order[0]]))
    if not eqm.success:
        return RigidTable(False, f"trim at q = {angles[order[0]]:.4g} rad: {eqm.message}", angles, nan, nan, nan,
                          lo, hi)
    built = build_sixbar(study, "RRR-RR", reference=identity_reference())
    model, q = built.model, eqm.q
    J, hold, cond = (np.empty(count) for _ in range(3))
    rest, no_input = np.zeros(model.n_coordinates), np.zeros(len(model.inputs))
    for i in order:
        try:
            q = rigid_pose(built, q, float(angles[i]))
        except (mb.AssemblyError, np.linalg.LinAlgError) as exc:
            return RigidTable(False, str(exc), angles, nan, nan, nan, lo, hi)
        v, cond[i] = rigid_velocity(built, q)
        J[i] = float(v @ (model.mass_diagonal * v))
        hold[i] = -float(v @ eq.applied_forces(model, q, rest, float(angles[i]), no_input))
    degree = min(count - 1, _MAX_DEGREE)  # interpolation, or least squares past the cap
    fj = Chebyshev.fit(angles, J, degree, domain=[a, b])
    fv = Chebyshev.fit(angles, hold, degree, domain=[a, b])
    return RigidTable(True, f"{count} angles on [{a:.4g}, {b:.4g}] rad", angles, J, hold, cond, lo, hi,
                      (fj, fv, fv.integ(lbnd=lo)))


def minimum_time_move(study: Study, q0: float, q1: float, torque_limit: float,
                      table: RigidTable | None = None, count: int = 32) -> BangBangResult:
    """Fastest rest-to-rest motor move q0 -> q1 of the rigid six-bar with |T| <= torque_limit at the output.

    The rotor's reflected inertia rotor_inertia * gear_ratio^2 (study.motor) is added to the
    mechanism's J(q); ``table`` (from ``tabulate_rigid``, covering [q0, q1]) saves re-tabulating.
    """
    lo, hi = min(q0, q1), max(q0, q1)
    table = table or tabulate_rigid(study, lo, hi, count)
    if not table.success:
        return BangBangResult(False, table.message, q0, q1, torque_limit)
    if lo < table.lo - 1e-12 or hi > table.hi + 1e-12:
        raise ValueError(f"table covers [{table.lo:.4g}, {table.hi:.4g}] rad, the move [{lo:.4g}, {hi:.4g}] rad")
    rotor = study.motor.reflected_inertia()
    return bang_bang(lambda q: table.inertia(q) + rotor, table.gravity_torque, table.potential, q0, q1,
                     torque_limit)
