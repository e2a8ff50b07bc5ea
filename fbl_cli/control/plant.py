"""The six-bar as a plant for closed-loop control: the motor in the loop, rigid-body tables along q.

The plant is the study's pattern with the motor torque as its input (no driver) and the rotor's
reflected inertia J N^2 on link r. The actuator block turns a controller command into the torque
applied over each integration step: saturation, then the motor's first-order low-pass, or an
armature voltage with the current algebraic (La/R = 12 us is far below any step here).
The tables (static gravity torque, coupler angle theta2, r1 angle theta4 and the generalised
inertia J, all along q) are ``control.rigid``'s one rigid table: what gravity compensation,
the coupler reference theta2(q), the feedforward and the minimum-time bound use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build_sixbar
from fbl_cli.schema import Motor, Study
from fbl_cli.control.rigid import REACH_MARGIN, RigidTable, identity_reference, rigid_reach, tabulate_rigid

PoseTables = RigidTable  # the tables the controllers read: control.rigid's one rigid table


def pose_tables(study: Study, q_max: float = 1.9, points: int = 32, toggle_guard: float = 0.02) -> RigidTable:
    """The rigid six-bar's J, V', theta2 and theta4 along q in [-q_max, q_max] (``tabulate_rigid``,
    ``points`` Chebyshev angles on each side of the toggle, both computed); RuntimeError if it fails."""
    table = tabulate_rigid(study, q_max, points, toggle_guard)
    if not table.success and "does not close" in table.message:  # a geometry that does not reach q_max
        reach = rigid_reach(study, q_max, guard=toggle_guard)
        motion = max(abs(study.reference.start), *(abs(s.target) for s in study.reference.segments))
        if reach - REACH_MARGIN <= max(motion, toggle_guard):
            raise RuntimeError(f"rigid six-bar table: the reference goes to |q| = {motion:.4g} rad but the rigid "
                               f"six-bar closes only up to |q| = {reach:.4g} rad")
        table = tabulate_rigid(study, reach - REACH_MARGIN, points, toggle_guard)
    if not table.success:
        raise RuntimeError(f"rigid six-bar table: {table.message}")
    return table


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
    is exact). ``command='voltage'``: the controllers still compute an output torque [N m]; the drive
    turns it into the armature voltage that gives it at the sample's rate, V = R T/(eta N Kt) + Ke N w
    (``voltage_for``), which is saturated at the supply [V]; the motor then gives
    torque = eta N Kt (V - Ke N w)/R with the rate at the start of the step, the same filter and the
    torque limit.
    """

    def __init__(self, motor: Motor, command: str, use_filter: bool):
        self.limit = motor.output_torque_limit()
        self.filter_time = motor.torque_filter_time_constant if use_filter else 0.0
        self.command = command
        self.motor = motor
        self.torque = 0.0  # filter output [N m]

    def reset(self, torque: float):
        self.torque = float(torque)

    def voltage_for(self, torque: float, rate: float) -> float:
        """Armature voltage [V] that gives output torque ``torque`` [N m] at output rate ``rate`` [rad/s]."""
        m, N = self.motor, self.motor.gear_ratio
        return float(m.resistance * torque / (m.gear_efficiency * N * m.torque_constant)
                     + m.back_emf_constant() * N * rate)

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


def build_plant(study: Study, pattern: str | None = None, payloads=()) -> Plant:
    """Torque-input six-bar with the rotor's J N^2, in static equilibrium at the home pose; ``payloads``:
    (link, fraction of its length, mass [kg]) point masses on it (``build_sixbar``)."""
    jr = study.motor.reflected_inertia()
    held = build_sixbar(study, pattern, reference=identity_reference(), reflected_inertia=jr, payloads=payloads)
    home = mb.equilibrium(held.model, t=0.0)
    if not home.success:
        raise RuntimeError(f"static equilibrium at the home pose: {home.message}")
    hold = float(home.driver_loads(held.model)[0])
    free = build_sixbar(study, pattern, with_driver=False, motor_input=True, reflected_inertia=jr, payloads=payloads)
    return Plant(free, home.q, hold, jr)


@dataclass
class JointPlant(Plant):
    """A generic study's plant: its pattern with a torque input at the driven joint (``torque_driven``)."""

    joint: str = ""
    pivot: tuple[float, float] = (0.0, 0.0)  # the driven joint's point, build pose [m]
    multipliers: np.ndarray | None = None  # the released model's multipliers at q0: the held ones less the driver's

    def equilibrium(self) -> mb.Equilibrium:
        """The released plant's static equilibrium at q0 with the input at ``holding_torque``: the held one, its
        driver's row taken out (no second solve: without gravity there is no load to converge against)."""
        return mb.Equilibrium(True, f"held at joint {self.joint}, released", self.q0, self.multipliers, 0.0, 0)

    def motor_link_inertia(self) -> float:
        """Inertia about the driven joint of the body the motor turns, rotor excluded [kg m^2]."""
        m = self.built.model
        jt = next(j for j in m.revolutes if j.name == self.joint)
        body = m.bodies[m.body_index(jt.body_j if jt.body_i == mb.GROUND else jt.body_i)]
        arm = np.subtract(body.position, self.pivot)
        return body.inertia - self.reflected_inertia + body.mass * float(arm @ arm)


def build_joint_plant(study: Study, joint: str, angle: float = 0.0) -> JointPlant:
    """A generic study (its links' ``flexible`` as the pattern) with a torque input at ``joint`` and the rotor's
    J N^2 on the body it turns, in static equilibrium with the joint held at ``angle`` [rad] from the build pose
    (by its driver; default 0, the build pose), the holding torque its input's value there."""
    from fbl_cli.mechanism.generic import build_generic, torque_driven

    ref = identity_reference()
    drivers = {d.joint: d.name for d in study.mechanism.drivers}
    held = () if joint in drivers else ((joint, lambda t: ref.evaluate(t)),)
    built = build_generic(study, reference=ref, held=held)
    home = mb.equilibrium(built.model, t=float(angle))
    if not home.success:
        raise RuntimeError(f"static equilibrium with joint {joint} at {angle:g} rad: {home.message}")
    rows = [d.name for d in built.model.driver_rows]
    k = rows.index(drivers.get(joint, f"held {joint}"))
    hold = float(home.driver_loads(built.model)[k])
    lam = np.delete(home.lam, built.model.n_constraints - len(rows) + k)
    jr = study.motor.reflected_inertia()
    free = torque_driven(build_generic(study, reference=ref, held=held), joint, jr)
    pivot = next(j.at for j in study.mechanism.joints if j.name == joint)
    return JointPlant(free, home.q, hold, jr, joint, tuple(pivot), lam)
