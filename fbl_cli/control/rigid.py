"""The rigid six-bar along the motor angle: its kinematics (r1 locked) and the one table of J, V', theta2, theta4.

Every rigid-mechanism quantity the control side uses comes from ``tabulate_rigid``: the generalised
inertia J(q), the static holding torque V'(q), the coupler angle theta2(q) and the r1 angle
theta4(q), on both sides of the toggle q = 0, each side computed (never mirrored: a != c, or any
unsymmetric mass, makes the two sides differ). Gravity compensation, the coupler reference, the
feedforward and the minimum-time bound all read this one table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.polynomial import Chebyshev
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from fbl_cli import multibody as mb
from fbl_cli.dynamics.trim import trim_at
from fbl_cli.mechanism import BuiltModel, build_sixbar, r1_extension
from fbl_cli.mechanism.motion import Reference
from fbl_cli.multibody import equations as eq
from fbl_cli.schema import Study

RIGID = "RRR-RR"
QUANTITIES = ("inertia", "gravity_torque", "coupler_angle", "r1_angle")
# Highest Chebyshev degree fitted to a side: the nodes carry ~1e-7 relative noise, which a higher
# degree amplifies when the fit is extended past its nodes toward the toggle (J(0) off by 2e-5 at
# degree 39, 1e-2 at 59, against tests/reference_sixbar.py; 5e-6 or better up to 24)
_MAX_DEGREE = 24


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


@dataclass
class RigidTable:
    """J(q), V'(q), theta2(q) and theta4(q) of the rigid six-bar on [-q_max, q_max] (SI, q the motor angle).

    Each side of the toggle is tabulated on its own Chebyshev points in [guard, q_max] (mirrored:
    [-q_max, -guard]) and fitted by a Chebyshev series there; across the toggle gap (-guard, guard),
    where the rigid velocity system is singular, a cubic Hermite joins the two fits (values and
    slopes at +-guard). ``at(name, q)`` and ``slope(name, q)`` read a quantity (``QUANTITIES``),
    held at its end values outside the table; ``inertia``, ``gravity_torque`` and ``potential``
    (V(q) - V(0), the antiderivative of V') are what the bang-bang bound takes.
    """

    success: bool
    message: str
    angles: np.ndarray  # every node, ascending
    values: dict[str, np.ndarray]  # QUANTITIES at the nodes
    condition: np.ndarray  # condition number of the rigid velocity system at each node
    q_max: float
    guard: float
    fits: dict[str, tuple[Chebyshev, Chebyshev]] = field(default_factory=dict)  # (q < 0 side, q > 0 side)

    def __post_init__(self):
        self._bridges = {}
        if self.fits:
            g = self.guard
            for name, (neg, pos) in self.fits.items():
                self._bridges[name] = CubicHermiteSpline(
                    [-g, g], [neg(-g), pos(g)], [neg.deriv()(-g), pos.deriv()(g)])
            neg, pos = self.fits["gravity_torque"]
            bridge = self._bridges["gravity_torque"].antiderivative()
            zero = float(bridge(0.0))
            self._potential = (neg.integ(lbnd=-g, k=float(bridge(-g)) - zero), bridge, zero,
                               pos.integ(lbnd=g, k=float(bridge(g)) - zero))

    @property
    def lo(self) -> float:
        return -self.q_max

    @property
    def hi(self) -> float:
        return self.q_max

    def _check(self, name: str | None = None):
        if not self.success:
            raise ValueError(f"no rigid table: {self.message}")
        if name is not None and name not in QUANTITIES:
            raise ValueError(f"no rigid table quantity {name!r}; there are {', '.join(QUANTITIES)}")

    def _piecewise(self, q, negative, bridge, positive):
        q = np.clip(np.asarray(q, float), -self.q_max, self.q_max)
        g = self.guard
        out = np.where(q <= -g, negative(q), np.where(q >= g, positive(q), bridge(q)))
        return out if out.ndim else float(out)

    def at(self, name: str, q: float | np.ndarray) -> float | np.ndarray:
        """The quantity ``name`` at motor angle q (held at its end values outside [-q_max, q_max])."""
        self._check(name)
        neg, pos = self.fits[name]
        return self._piecewise(q, neg, self._bridges[name], pos)

    def slope(self, name: str, q: float | np.ndarray) -> float | np.ndarray:
        """d(quantity)/dq at q (0 outside the table)."""
        self._check(name)
        neg, pos = self.fits[name]
        inside = np.abs(np.asarray(q, float)) <= self.q_max
        out = np.where(inside, self._piecewise(q, neg.deriv(), self._bridges[name].derivative(), pos.deriv()), 0.0)
        return out if out.ndim else float(out)

    def inertia(self, q):
        """J(q) [kg m^2] of the mechanism alone (rotor excluded)."""
        return self.at("inertia", q)

    def gravity_torque(self, q):
        """V'(q) [N m], the static holding torque."""
        return self.at("gravity_torque", q)

    def potential(self, q):
        """V(q) - V(0) [J], the antiderivative of ``gravity_torque``."""
        self._check()
        neg, bridge, zero, pos = self._potential
        return self._piecewise(q, neg, lambda x: bridge(x) - zero, pos)

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"motor_angle [rad]": self.angles, "inertia [kg m^2]": self.values["inertia"],
                             "holding_torque [N m]": self.values["gravity_torque"],
                             "coupler_angle [rad]": self.values["coupler_angle"],
                             "r1_angle [rad]": self.values["r1_angle"], "condition [-]": self.condition})


def _tabulate_side(study: Study, built: BuiltModel, angles: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """QUANTITIES at ``angles`` (one side of the toggle, ascending in |q|) by continuation from a trim there.

    The first pose is trimmed by driving there (``trim_at``: the branch the motor drives into);
    each next one continues from the last with r1 held at its rest length. At each pose
    v = ``rigid_velocity`` gives J = v^T M v and, by virtual work, V' = -v^T Q (Q: gravity and the
    other applied forces at rest), which is what trim returns as r1's stiffness goes to infinity.
    """
    model = built.model
    _, eqm = trim_at(study, RIGID, float(angles[0]))
    if not eqm.success:
        raise RuntimeError(f"rigid six-bar trim at q = {angles[0]:.4g} rad: {eqm.message}")
    q = eqm.q
    count = len(angles)
    poses = np.empty((count, model.n_coordinates))
    J, hold, cond = np.empty(count), np.empty(count), np.empty(count)
    rest, no_input = np.zeros(model.n_coordinates), np.zeros(len(model.inputs))
    for i, angle in enumerate(angles):
        q = rigid_pose(built, q, float(angle))
        v, cond[i] = rigid_velocity(built, q)
        poses[i], J[i] = q, float(v @ (model.mass_diagonal * v))
        hold[i] = -float(v @ eq.applied_forces(model, q, rest, float(angle), no_input))
    zeros, lam = np.zeros_like(poses), np.zeros((count, model.n_constraints))
    theta2 = {s.name: s for s in built.sensors}["coupler_angle"].evaluate(model, poses, zeros, lam)
    ends = built.links["r1a"].point(0.0), built.links["r1b"].point(built.links["r1b"].length)
    theta4 = mb.ChordAngle("r1", "rad", *ends).evaluate(model, poses, zeros, lam) - math.pi / 2
    return {"inertia": J, "gravity_torque": hold, "coupler_angle": theta2, "r1_angle": theta4}, cond


def tabulate_rigid(study: Study, q_max: float = 1.9, count: int = 32, guard: float = 0.02) -> RigidTable:
    """The rigid six-bar (all links rigid, r1 at its rest length) tabulated on [-q_max, q_max].

    ``count`` Chebyshev points on each side, [guard, q_max] and [-q_max, -guard], each side
    computed by continuation outward from a trim next to the toggle (``_tabulate_side``); angles
    nearer the toggle than ``guard`` are not sampled (the rigid velocity system is singular at
    q = 0). A failure (a trim, a pose that does not close) gives a table with ``success`` False.
    """
    if study.links is None:
        raise ValueError("the rigid table needs a six-bar study (links)")
    if not 0.0 < guard < q_max:
        raise ValueError(f"need 0 < guard < q_max, got guard {guard:g}, q_max {q_max:g}")
    built = build_sixbar(study, RIGID, reference=identity_reference())
    side = chebyshev_points(guard, q_max, count)  # ascending from the toggle side
    values, conds, fits = {}, [], {name: [] for name in QUANTITIES}
    degree = min(count - 1, _MAX_DEGREE)  # interpolation, or least squares past the cap
    try:
        for sign in (-1.0, 1.0):
            v, c = _tabulate_side(study, built, sign * side)
            for name in QUANTITIES:
                values.setdefault(name, []).append(v[name] if sign > 0 else v[name][::-1])
                fits[name].append(Chebyshev.fit(sign * side, v[name], degree,
                                                domain=sorted([sign * guard, sign * q_max])))
            conds.append(c if sign > 0 else c[::-1])
    except (RuntimeError, mb.AssemblyError, np.linalg.LinAlgError) as exc:
        nan = np.full(2 * count, np.nan)
        return RigidTable(False, str(exc), np.concatenate([-side[::-1], side]), {n: nan for n in QUANTITIES}, nan,
                          q_max, guard)
    return RigidTable(True, f"{count} angles on each side of the toggle, [{guard:.4g}, {q_max:.4g}] rad",
                      np.concatenate([-side[::-1], side]), {n: np.concatenate(values[n]) for n in QUANTITIES},
                      np.concatenate(conds), q_max, guard, {n: tuple(fits[n]) for n in QUANTITIES})


REACH_MARGIN = 0.05
"""How far inside the rigid six-bar's reach a table shortened to it ends [rad]: at the reach the
four-bar stops (dq/dphi = 0) and J(q) rises without bound, which no series on the table follows."""


def rigid_reach(study: Study, q_max: float, step: float = 0.01, guard: float = 0.02) -> float:
    """The largest |q| up to ``q_max`` at which the rigid six-bar closes on both sides of the toggle [rad].

    Marches ``rigid_pose`` outward from a trim next to the toggle in steps of ``step`` and stops at
    the first angle that does not close on the same assembly branch (the four-bar cannot place M at
    r1 from R): a geometry other than the thesis's may not reach the table's default +-1.9 rad (e.g.
    base 0.36, coupler 0.12, r 0.08, r1 0.16: 1.716 rad). Past the reach Newton can close the
    loops on another branch (the coupler flipped); a closed pose that is not where the rigid
    velocity predicts (off by more than half the predicted move) is taken as that jump. Near the
    reach (a fold, q_max - q ~ x^2 in the crank's distance x from it) the test stops within about
    ``step`` / 2 of it.
    """
    built = build_sixbar(study, RIGID, reference=identity_reference())
    reach = q_max
    for sign in (-1.0, 1.0):
        _, eqm = trim_at(study, RIGID, sign * guard)
        if not eqm.success:
            raise RuntimeError(f"rigid six-bar trim at q = {sign * guard:.4g} rad: {eqm.message}")
        q, last = eqm.q, guard
        for angle in np.arange(guard + step, q_max + step / 2, step):
            move = sign * step * rigid_velocity(built, q)[0]
            try:
                closed = rigid_pose(built, q + move, float(sign * angle))
            except (mb.AssemblyError, np.linalg.LinAlgError):
                break
            if np.max(np.abs(closed - q - move)) > 0.5 * np.max(np.abs(move)):
                break
            q, last = closed, float(angle)
        reach = min(reach, last)
    return reach
