"""The six-bar as a plant for closed-loop control: the motor in the loop, rigid-body tables along q.

The plant is the study's pattern with the motor torque as its input (no driver) and the rotor's
reflected inertia J N^2 on link r. The actuator block turns a controller command into the torque
applied over each integration step: saturation, then the motor's first-order low-pass, or an
armature voltage with the current algebraic (La/R = 12 us is far below any step here).
The tables (static gravity torque, coupler angle theta2, r1 angle theta4 and the generalised
inertia J, all along q) come from trims of the rigid pattern: what gravity compensation,
the coupler reference theta2(q) and the feedforward use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build_sixbar
from fbl_cli.multibody import equations as eq
from fbl_cli.schema import Motor, Study
from fbl_cli.control.bounds import identity_reference, rigid_pose, rigid_velocity
from fbl_cli.dynamics.trim import trim_at

RIGID = "RRR-RR"


@dataclass
class PoseTables:
    """Rigid-mechanism quantities tabulated along the motor angle q (SI, increasing q)."""

    q: np.ndarray
    gravity_torque: np.ndarray  # static motor torque holding the pose [N m]
    coupler_angle: np.ndarray  # theta2 from +x [rad]
    r1_angle: np.ndarray  # theta4, r1 from the vertical [rad]
    inertia: np.ndarray  # generalised inertia of the mechanism about q, rotor excluded [kg m^2]

    def _spline(self, name: str) -> CubicSpline:
        splines = self.__dict__.setdefault("_splines", {})
        if name not in splines:
            splines[name] = CubicSpline(self.q, getattr(self, name))
        return splines[name]

    def at(self, name: str, q: float | np.ndarray) -> float | np.ndarray:
        """Cubic-spline interpolation of a table at q (held at its end values outside the table)."""
        return self._spline(name)(np.clip(q, self.q[0], self.q[-1]))

    def slope(self, name: str, q: float | np.ndarray) -> float | np.ndarray:
        """d(table)/dq at q (0 outside the table)."""
        inside = (np.asarray(q) >= self.q[0]) & (np.asarray(q) <= self.q[-1])
        return np.where(inside, self._spline(name)(np.clip(q, self.q[0], self.q[-1]), 1), 0.0)


def pose_tables(study: Study, q_max: float = 1.9, points: int = 64, toggle_guard: float = 0.02) -> PoseTables:
    """The rigid six-bar (r1 at its rest length) along q in [-q_max, q_max], by continuation from a trim.

    At each pose v = ``rigid_velocity`` (coordinate rates per unit motor rate) gives J = v^T M v and,
    by virtual work, the static motor torque -v^T Q. The six-bar is mirror-symmetric about the
    vertical through O_r (O_a, O_c and the links a = c are placed symmetrically, gravity is vertical),
    so q < 0 is the mirror image: G(-q) = -G(q), theta2(-q) = -theta2(q), theta4(-q) = -theta4(q),
    J(-q) = J(q). Angles nearer the toggle than ``toggle_guard`` are left out (the rigid velocity
    system is singular there); interpolation bridges them (G, theta2, theta4 are odd through 0).
    """
    built = build_sixbar(study, RIGID, reference=identity_reference())
    model = built.model
    grid = np.linspace(toggle_guard, q_max, points)
    poses = np.empty((points, model.n_coordinates))
    inertia, torque = np.empty(points), np.empty(points)
    rest, no_input = np.zeros(model.n_coordinates), np.zeros(len(model.inputs))
    _, eqm = trim_at(study, RIGID, float(grid[0]))
    if not eqm.success:
        raise RuntimeError(f"rigid six-bar trim at q = {grid[0]:.4g} rad: {eqm.message}")
    x = eqm.q
    for k, angle in enumerate(grid):
        x = rigid_pose(built, x, float(angle))
        v, _ = rigid_velocity(built, x)
        poses[k], inertia[k] = x, float(v @ (model.mass_diagonal * v))
        torque[k] = -float(v @ eq.applied_forces(model, x, rest, float(angle), no_input))
    zeros = np.zeros_like(poses)
    lam = np.zeros((points, model.n_constraints))
    theta2 = {s.name: s for s in built.sensors}["coupler_angle"].evaluate(model, poses, zeros, lam)
    r1 = built.links["r1a"].point(0.0), built.links["r1b"].point(built.links["r1b"].length)
    theta4 = mb.ChordAngle("r1", "rad", *r1).evaluate(model, poses, zeros, lam) - math.pi / 2
    mirror = lambda y, sign: np.concatenate([sign * y[::-1], y])  # noqa: E731
    return PoseTables(mirror(grid, -1), mirror(torque, -1), mirror(theta2, -1), mirror(theta4, -1),
                      mirror(inertia, 1))


def thesis_gravity_torque(study: Study, q: float, theta4: float) -> float:
    """The thesis's approximate gravity compensation, eq. 4.12-4.14 (weights W = m g; M1 link r, M2 link r1).

    T = r [(M1/2 + y8) sin q + A tan(theta4) cos q], y8 = Pa+Pb+Pc+Pd+Ma+Mb+Mc+M2,
    A = Pa+Pb+Pc+Ma+Mb+Mc+3 M2/2, with the appendix's joint weights (Pb the coupler-middle joint).
    """
    g = abs(study.gravity[1])
    L, pins = study.links, study.pins
    Ma, Mb, Mc = (getattr(L, n).link_mass() * g for n in ("a", "b", "c"))
    M1, M2 = L.r.link_mass() * g, L.r1.link_mass() * g
    Pa, Pb, Pc, Pd = pins.A * g, pins.M * g, pins.C * g, pins.R * g
    y8 = Pa + Pb + Pc + Pd + Ma + Mb + Mc + M2
    A = Pa + Pb + Pc + Ma + Mb + Mc + 1.5 * M2
    return L.r.length * ((M1 / 2 + y8) * math.sin(q) + A * math.tan(theta4) * math.cos(q))


class Actuator:
    """Geared DC motor between a controller command and the output torque on the mechanism.

    ``command='torque'``: the command is the output torque, saturated at ``limit`` and low-passed
    with time constant ``filter_time`` (exactly, with the step's mean torque applied so the impulse
    is exact). ``command='voltage'``: the command is the armature voltage, saturated at the supply;
    torque = eta N Kt (V - Ke N w)/R with the rate at the start of the step, then the same filter and
    the torque limit.
    """

    def __init__(self, motor: Motor, command: str, use_filter: bool):
        self.limit = motor.output_torque_limit()
        self.filter_time = motor.torque_filter_time_constant if use_filter else 0.0
        self.command = command
        self.motor = motor
        self.torque = 0.0  # filter output [N m]

    def reset(self, torque: float):
        self.torque = float(torque)

    def saturate(self, command: float) -> float:
        """The command after its saturation (output torque [N m] or voltage [V])."""
        if self.command == "voltage":
            v = self.motor.supply_voltage
            return float(np.clip(command, -v, v))
        return float(np.clip(command, -self.limit, self.limit))

    def demanded_torque(self, saturated: float, rate: float) -> float:
        """Output torque the saturated command asks for at output rate ``rate`` [rad/s]."""
        if self.command != "voltage":
            return saturated
        m, N = self.motor, self.motor.gear_ratio
        current = (saturated - m.back_emf_constant() * N * rate) / m.resistance
        return float(np.clip(m.gear_efficiency * N * m.torque_constant * current, -self.limit, self.limit))

    def advance(self, demanded: float, h: float) -> float:
        """Advance the filter over a step h with the demand held; returns the step's mean torque."""
        if self.filter_time <= 0:
            self.torque = demanded
            return demanded
        x = h / self.filter_time
        decay = math.exp(-x)
        mean = demanded + (self.torque - demanded) * (1 - decay) / x
        self.torque = demanded + (self.torque - demanded) * decay
        return mean


@dataclass
class Plant:
    """The released six-bar with the motor in it, and where it starts."""

    built: BuiltModel
    q0: np.ndarray
    holding_torque: float
    reflected_inertia: float

    def motor_link_inertia(self) -> float:
        """Inertia about O_r of the body of r at the motor, rotor excluded [kg m^2]."""
        m = self.built.model
        body = m.bodies[m.body_index(self.built.links["r"].bodies[0])]
        return body.inertia - self.reflected_inertia + body.mass * float(np.hypot(*body.position)) ** 2


def build_plant(study: Study, pattern: str | None = None) -> Plant:
    """Torque-input six-bar with the rotor's J N^2, in static equilibrium at the home pose."""
    jr = study.motor.reflected_inertia()
    held = build_sixbar(study, pattern, reference=identity_reference(), reflected_inertia=jr)
    home = mb.equilibrium(held.model, t=0.0)
    if not home.success:
        raise RuntimeError(f"static equilibrium at the home pose: {home.message}")
    hold = float(home.driver_loads(held.model)[0])
    free = build_sixbar(study, pattern, with_driver=False, motor_input=True, reflected_inertia=jr)
    return Plant(free, home.q, hold, jr)
