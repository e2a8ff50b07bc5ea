"""The rigid six-bar along the motor angle: its kinematics (r1 locked) and the one table of J, V', theta2, theta4.

Every rigid-mechanism quantity the control side uses comes from ``tabulate_rigid``: the generalised
inertia J(q), the static holding torque V'(q), the coupler angle theta2(q) and the r1 angle
theta4(q), on both sides of the toggle q = 0, each side computed (never mirrored: a != c, or any
unsymmetric mass, makes the two sides differ). Gravity compensation, the coupler reference, the
feedforward and the minimum-time bound all read this one table.

A generic study's rigid version (every link rigid) is tabulated along its driven joint instead
(``tabulate_joint``, a ``JointTable``: J, V' and the sensors its control block names).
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


class _Table:
    """What every rigid table reads the same way from its ``at``."""

    def inertia(self, q):
        """J(q) [kg m^2] of the mechanism about its driven joint (rotor excluded)."""
        return self.at("inertia", q)

    def gravity_torque(self, q):
        """V'(q) [N m], the static holding torque at the driven joint."""
        return self.at("gravity_torque", q)


@dataclass
class RigidTable(_Table):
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
        if not q.ndim:  # one angle (a controller's sample): only its own piece is evaluated
            return float((negative if q <= -g else positive if q >= g else bridge)(q))
        return np.where(q <= -g, negative(q), np.where(q >= g, positive(q), bridge(q)))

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
    base 0.36, coupler 0.12, r 0.08, r1 0.16: 1.847 rad). Past the reach Newton can close the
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


# --- any one-degree-of-freedom generic study (`mechanism:`), every link rigid, its driven joint the coordinate ---

GENERIC_QUANTITIES = ("inertia", "gravity_torque")
_CONTINUATION_STEP = 0.05  # rad: the largest step of the driven joint between two assembled poses


@dataclass
class JointTable(_Table):
    """J(q), V'(q) and the named sensors of a generic study's rigid version along its driven joint's coordinate q.

    One Chebyshev series per quantity on [lo, hi] (no toggle to bridge: the rigid velocity system is solved by
    least squares and its condition recorded). ``at``/``slope``/``inertia``/``gravity_torque``/``potential`` read
    as ``RigidTable``'s do; ``aliases`` map the names the controllers read (``coupler_angle``: the study's
    ``control.sensor``) to the study's sensor names.
    """

    success: bool
    message: str
    angles: np.ndarray
    values: dict[str, np.ndarray]
    condition: np.ndarray
    lo: float
    hi: float
    fits: dict[str, Chebyshev] = field(default_factory=dict)
    aliases: dict[str, str] = field(default_factory=dict)

    @property
    def q_max(self) -> float:
        """The largest |q| the table covers on both sides of the build pose q = 0 [rad]."""
        return min(-self.lo, self.hi)

    def _fit(self, name: str) -> Chebyshev:
        if not self.success:
            raise ValueError(f"no rigid table: {self.message}")
        name = self.aliases.get(name, name)
        if name not in self.fits:
            raise ValueError(f"no rigid table quantity {name!r}; there are {', '.join(self.fits)}")
        return self.fits[name]

    def at(self, name: str, q):
        """The quantity ``name`` at q (held at its end values outside [lo, hi])."""
        out = self._fit(name)(np.clip(np.asarray(q, float), self.lo, self.hi))
        return out if np.ndim(out) else float(out)

    def slope(self, name: str, q):
        """d(quantity)/dq at q (0 outside the table)."""
        q = np.asarray(q, float)
        out = np.where((q >= self.lo) & (q <= self.hi), self._fit(name).deriv()(np.clip(q, self.lo, self.hi)), 0.0)
        return out if out.ndim else float(out)

    def potential(self, q):
        """V(q) - V(0) [J], the antiderivative of ``gravity_torque``."""
        integral = self._fit("gravity_torque").integ(lbnd=0.0)
        out = integral(np.clip(np.asarray(q, float), self.lo, self.hi))
        return out if np.ndim(out) else float(out)

    def to_frame(self) -> pd.DataFrame:
        units = {"inertia": "kg m^2", "gravity_torque": "N m"}
        cols = {f"{n} [{units.get(n, '-')}]": v for n, v in self.values.items()}
        return pd.DataFrame({"joint_coordinate [rad]": self.angles, **cols, "condition [-]": self.condition})


def joint_rate_ratios(built: BuiltModel, q: np.ndarray, driver: str) -> tuple[np.ndarray, float]:
    """Rates of all coordinates per unit rate of ``driver``'s joint (the others held), and the system's condition.

    Solves Phi_q v = e (1 on the driver's row, 0 on every other row) in the least-squares sense, so that
    redundant loop rows do not stop it; ValueError when the rows leave the mechanism more than one freedom.
    """
    model = built.model
    jac = eq.JacobianAssembler(model)
    G = jac.matrix(jac.values(model, q)).toarray()
    rhs = np.zeros(G.shape[0])
    rows = [d.name for d in model.driver_rows]
    rhs[model.n_constraints - len(rows) + rows.index(driver)] = 1.0
    v, _, rank, sv = np.linalg.lstsq(G, rhs, rcond=None)
    if rank < G.shape[1]:
        raise ValueError(f"the rigid mechanism with its driven joint held keeps {G.shape[1] - rank} degree(s) of "
                         "freedom; the control table needs one")
    return v, float(sv[0] / sv[rank - 1])


def tabulate_joint(study: Study, joint: str, lo: float, hi: float, sensors: tuple[str, ...] = (),
                   count: int = 24) -> JointTable:
    """The generic study's rigid version (every link rigid) tabulated along ``joint``'s coordinate on [lo, hi].

    The joint is driven by its driver (or one added, 'held <joint>') along q(t) = t; the build pose is
    assembled at q = 0 and each Chebyshev node reached by continuation outward from it. At each pose
    v = ``joint_rate_ratios`` gives J = v^T M v and, by virtual work, V' = -v^T Q (gravity, springs and
    constant torques at rest); ``sensors`` (the study's sensor names, e.g. a joint angle) are read there.
    A pose that cannot be closed gives a table with ``success`` False.
    """
    from fbl_cli.mechanism.generic import build_generic

    if not lo < 0.0 < hi:
        raise ValueError(f"need lo < 0 < hi, got [{lo:g}, {hi:g}]")
    ref = identity_reference()
    drivers = {d.joint: d.name for d in study.mechanism.drivers}
    held = () if joint in drivers else ((joint, lambda t: ref.evaluate(t)),)
    rigid = "R" * len(study.mechanism.links)
    built = build_generic(study, reference=ref, held=held, pattern=rigid or None)
    driver = drivers.get(joint, f"held {joint}")
    model = built.model
    named = mb.sensors_named(built.sensors, sensors, "control table")
    nodes = chebyshev_points(lo, hi, count)
    poses, cond = np.empty((count, model.n_coordinates)), np.empty(count)
    J, hold = np.empty(count), np.empty(count)
    rest, no_input = np.zeros(model.n_coordinates), np.zeros(len(model.inputs))
    try:
        start = mb.assemble(model, None, 0.0)
        for side in (nodes >= 0.0, nodes < 0.0):
            q, last = start, 0.0
            for i in sorted(np.flatnonzero(side), key=lambda k: abs(nodes[k])):
                substeps = max(1, math.ceil(abs(nodes[i] - last) / _CONTINUATION_STEP))
                for angle in np.linspace(last, nodes[i], substeps + 1)[1:]:
                    q = mb.assemble(model, q, float(angle))
                last = nodes[i]
                v, cond[i] = joint_rate_ratios(built, q, driver)
                poses[i], J[i] = q, float(v @ (model.mass_diagonal * v))
                hold[i] = -float(v @ eq.applied_forces(model, q, rest, float(nodes[i]), no_input))
    except (mb.AssemblyError, ValueError, np.linalg.LinAlgError) as exc:
        nan = np.full(count, np.nan)
        return JointTable(False, str(exc), nodes, {n: nan for n in GENERIC_QUANTITIES + tuple(sensors)}, nan, lo, hi)
    zeros, lam = np.zeros_like(poses), np.zeros((count, model.n_constraints))
    values = {"inertia": J, "gravity_torque": hold}
    values.update({n: np.asarray(s.evaluate(model, poses, zeros, lam), float) for n, s in named.items()})
    degree = min(count - 1, _MAX_DEGREE)
    fits = {n: Chebyshev.fit(nodes, v, degree, domain=[lo, hi]) for n, v in values.items()}
    return JointTable(True, f"{count} angles of joint {joint} on [{lo:.4g}, {hi:.4g}] rad", nodes, values, cond,
                      lo, hi, fits)
