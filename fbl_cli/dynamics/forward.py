"""Forward dynamics of a generic mechanism without drivers, from given initial conditions or static equilibrium.

Given joint values are held by temporary drivers while the loops close (``mb.assemble``), in
the order given; one that the loops and the earlier ones do not allow is left free and
reported. Given joint rates are held the same way while the velocities are projected onto
the constraints (``mb.consistent_state``: the mass-weighted closest admissible velocity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build_generic
from fbl_cli.mechanism.motion import Reference
from fbl_cli.multibody import equations as eq
from fbl_cli.multibody.springs import elastic_energy
from fbl_cli.schema import InitialConditions, Study
from fbl_cli.dynamics.history import MotionHistory, motion_history

_RAMP = 0.25  # largest joint-angle increment per assembly when placing given joint values [rad]


@dataclass
class InitialState:
    """The consistent start of a run, and every given value that had to move to reach it."""

    success: bool
    message: str
    q: np.ndarray
    v: np.ndarray
    adjusted: tuple[str, ...] = ()  # one line per given value moved by more than the tolerance


@dataclass
class ForwardDynamicsResult:
    """Time series and headline figures of one forward-dynamics run."""

    success: bool
    message: str
    start: str  # 'equilibrium' or 'given'
    frame: pd.DataFrame
    metrics: dict[str, float] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)
    adjusted: tuple[str, ...] = ()
    history: MotionHistory | None = None  # coordinates every k-th sample, for animations

    def to_frame(self) -> pd.DataFrame:
        return self.frame


# ------------------------------------------------------------------------------ initial state

def _coordinate(built: BuiltModel, joint: str, rate: bool) -> mb.Sensor:
    """The sensor of a joint's coordinate (0 in the build pose) or of its rate."""
    sensor = next(s for s in built.sensors if s.name in (f"{joint}_angle", f"{joint}_slide"))
    if isinstance(sensor, mb.JointAngle):
        return mb.JointAngle(f"{joint}_rate", "rad/s", joint=joint, rate=True) if rate else sensor
    return mb.JointSlide(f"{joint}_slide_rate", "m/s", joint=joint, rate=True) if rate else sensor


def _read(built: BuiltModel, sensor: mb.Sensor, q: np.ndarray, v: np.ndarray) -> float:
    return sensor.value(built.model, q, v, np.zeros(built.model.n_constraints))


def _given_body_state(model: mb.Model, initial: InitialConditions) -> tuple[np.ndarray, np.ndarray]:
    """The build pose at rest with the given body poses and velocities put in."""
    q, v = model.initial_coordinates(), np.zeros(model.n_coordinates)
    for name, body in initial.bodies.items():
        k = 3 * model.body_index(name)
        if body.position is not None:
            q[k:k + 2] = body.position
        if body.angle is not None:
            q[k + 2] = body.angle
        if body.velocity is not None:
            v[k:k + 2] = body.velocity
        if body.rate is not None:
            v[k + 2] = body.rate
    return q, v


def _holding(study: Study, reference: Reference, joints: list[str], values: np.ndarray,
             rates: np.ndarray) -> BuiltModel:
    """The model with joint k held at values[k] moving at rates[k] (read when evaluated: the arrays may change)."""
    motions = [(name, lambda t, k=k: (values[k], rates[k], 0.0)) for k, name in enumerate(joints)]
    return build_generic(study, reference, held=motions)


def _assemble_holding(study: Study, reference: Reference, base: BuiltModel, q: np.ndarray,
                      joints: list[str], targets: list[float]) -> np.ndarray:
    """Close the loops from q with the joints at their targets, ramping the angles in steps of at most _RAMP."""
    sensors = [_coordinate(base, name, rate=False) for name in joints]
    start = np.array([_read(base, s, q, np.zeros_like(q)) for s in sensors])
    goal = np.asarray(targets, float)
    angles = [isinstance(s, mb.JointAngle) for s in sensors]
    steps = max(1, math.ceil(np.max(np.abs(goal - start)[angles], initial=0.0) / _RAMP))
    values = start.copy()
    held = _holding(study, reference, joints, values, np.zeros(len(joints)))
    for k in range(1, steps + 1):
        values[:] = start + (goal - start) * k / steps
        q = mb.assemble(held.model, q)
    return q


def _place(study: Study, reference: Reference, base: BuiltModel, q: np.ndarray) -> np.ndarray:
    """Assembled pose holding every given joint value that the loops and the earlier ones allow."""
    given = [(name, j.value) for name, j in study.initial.joints.items() if j.value is not None]
    placed, held = None, []
    for name, value in given:
        trial = held + [(name, value)]
        try:
            placed = _assemble_holding(study, reference, base, q, [n for n, _ in trial], [x for _, x in trial])
            held = trial
        except mb.AssemblyError:
            continue  # conflicts with the loops or an earlier value: left free, reported as adjusted
    return mb.assemble(base.model, q) if placed is None else placed


def _rank(model: mb.Model, q: np.ndarray) -> int:
    jac = eq.JacobianAssembler(model)
    return int(np.linalg.matrix_rank(jac.matrix(jac.values(model, q)).toarray())) if model.n_constraints else 0


def _velocities(study: Study, reference: Reference, base: BuiltModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v projected onto the constraints, holding every given joint rate independent of the loops and earlier rates."""
    given = [(name, j.rate) for name, j in study.initial.joints.items() if j.rate is not None]
    held: list[tuple[str, float]] = []
    rank = _rank(base.model, q)
    model = base.model
    for name, rate in given:
        trial = held + [(name, rate)]
        names = [n for n, _ in trial]
        values = np.array([_read(base, _coordinate(base, n, rate=False), q, v) for n in names])
        candidate = _holding(study, reference, names, values, np.array([r for _, r in trial])).model
        if _rank(candidate, q) == rank + 1:
            held, rank, model = trial, rank + 1, candidate
    return mb.consistent_state(model, 0.0, q, v, np.zeros(len(model.inputs))).v


def _moved(what: str, given, got, unit: str, tolerance: float) -> str | None:
    """'what: given X unit, start Y unit (moved by D unit)' when given and got differ by more than tolerance."""
    given, got = np.atleast_1d(np.asarray(given, float)), np.atleast_1d(np.asarray(got, float))
    moved = float(np.linalg.norm(got - given))
    if moved <= tolerance:
        return None
    show = lambda x: f"{x[0]:.6g}" if len(x) == 1 else "(" + ", ".join(f"{c:.6g}" for c in x) + ")"
    return f"initial.{what}: given {show(given)} {unit}, the run starts at {show(got)} {unit} " \
           f"(moved by {moved:.3g} {unit})"


def adjustments(study: Study, base: BuiltModel, q: np.ndarray, v: np.ndarray) -> tuple[str, ...]:
    """One line per given initial value that the start (q, v) differs from by more than the tolerance."""
    initial, model = study.initial, base.model
    tol, out = initial.tolerance, []
    for name, joint in initial.joints.items():
        for attr, rate in (("value", False), ("rate", True)):
            given = getattr(joint, attr)
            if given is not None:
                sensor = _coordinate(base, name, rate)
                out.append(_moved(f"joints.{name}.{attr}", given, _read(base, sensor, q, v), sensor.unit, tol))
    for name, body in initial.bodies.items():
        k = 3 * model.body_index(name)
        for attr, x, unit in (("position", q[k:k + 2], "m"), ("angle", q[k + 2], "rad"),
                              ("velocity", v[k:k + 2], "m/s"), ("rate", v[k + 2], "rad/s")):
            if getattr(body, attr) is not None:
                out.append(_moved(f"bodies.{name}.{attr}", getattr(body, attr), x, unit, tol))
    return tuple(line for line in out if line is not None)


def initial_state(study: Study, base: BuiltModel, reference: Reference) -> InitialState:
    """The start of a forward-dynamics run: static equilibrium at rest, or the given values made consistent."""
    model = base.model
    empty = np.zeros(0)
    if study.initial is None or study.initial.start == "equilibrium":
        try:
            eqm = mb.equilibrium(model, t=0.0)
        except mb.AssemblyError as exc:
            return InitialState(False, str(exc), empty, empty)
        if not eqm.success:
            return InitialState(False, f"initial static equilibrium: {eqm.message}", empty, empty)
        return InitialState(True, "static equilibrium at rest", eqm.q, np.zeros_like(eqm.q))
    q, v = _given_body_state(model, study.initial)
    try:
        q = _place(study, reference, base, q)
    except mb.AssemblyError as exc:
        return InitialState(False, f"initial: from the given pose: {exc}", empty, empty)
    v = _velocities(study, reference, base, q, v)
    return InitialState(True, "the given initial conditions", q, v, adjustments(study, base, q, v))


# ------------------------------------------------------------------------------------- energy

def mechanical_energy(model: mb.Model, Q: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Kinetic energy plus the potential of gravity, the springs and the constant torques [J], per row of Q, V.

    Constraint forces do no work, so without dampers this is conserved; loads that vary in time
    or are inputs have no potential, so a model with any is refused.
    """
    if model.timed_torques or model.timed_forces or model.inputs:
        raise ValueError("the model has time-varying or input loads: its mechanical energy is not defined")
    Q, V = np.atleast_2d(Q), np.atleast_2d(V)
    m, g = model.mass_diagonal, model.gravity
    kinetic = 0.5 * (m * V ** 2).sum(axis=1)
    gravity = -(m[0::3] * (g[0] * Q[:, 0::3] + g[1] * Q[:, 1::3])).sum(axis=1)
    if model.mass_coupling is not None:  # the beams' consistent mass: v^T M_c v / 2, and its weight (M_c g) q
        kinetic = kinetic + 0.5 * np.einsum("ij,ij->i", V, (model.mass_coupling @ V.T).T)
        gravity = gravity - Q @ (model.mass_coupling @ np.tile([*g, 0.0], model.n_bodies))
    theta = np.column_stack([Q[:, 2::3], np.zeros(len(Q))])  # ground's angle last, as its index
    phi = theta[:, model.rs_j] - theta[:, model.rs_i] - model.rs_rest
    springs = elastic_energy(model.rs_k, phi).sum(axis=1)
    for k, s in enumerate(model.translational_springs):
        ends = [np.column_stack([mb.PointCoordinate("", body=b, at=p, axis=a).evaluate(model, Q, V, None)
                                 for a in (0, 1)]) for b, p in ((s.body_i, s.point_i), (s.body_j, s.point_j))]
        springs = springs + elastic_energy(s.stiffness, np.linalg.norm(ends[1] - ends[0], axis=1) - model.ts_rest[k])
    springs = springs + eq.beam_strain_energy(model, Q)
    torques = np.zeros(len(Q))
    for tq in model.torques:
        if tq.body != mb.GROUND:
            torques -= tq.direction * tq.value * Q[:, 3 * model.body_index(tq.body) + 2]
    return kinetic + gravity + springs + torques


# ---------------------------------------------------------------------------------------- run

def _metrics(frame: pd.DataFrame, built: BuiltModel) -> dict[str, float]:
    """Moving mass, the energy at the start and end and its largest change, each joint coordinate's range."""
    energy = frame["mechanical_energy [J]"].to_numpy()
    out = {"moving_mass [kg]": built.moving_mass, "initial_energy [J]": float(energy[0]),
           "final_energy [J]": float(energy[-1]), "max_energy_change [J]": float(np.max(np.abs(energy - energy[0])))}
    for column in frame.columns:
        name, unit = column.split(" [")
        if name.endswith(("_angle", "_slide")):
            out[f"min_{name} [{unit}"] = float(frame[column].min())
            out[f"max_{name} [{unit}"] = float(frame[column].max())
    return out


def _rotations(study: Study) -> list[mb.Sensor]:
    """Each body's rotation from the build pose (the angle of a body-fixed line), unwrapped [rad]."""
    out = []
    for body in study.mechanism.bodies:
        x, y = body.position
        out.append(mb.ChordAngle(f"{body.name}_rotation", "rad", (body.name, (x, y)), (body.name, (x + 1.0, y))))
    return out


def run_forward_dynamics(study: Study, reference: Reference | None = None,
                         progress: Callable[[float], None] | None = None) -> ForwardDynamicsResult:
    """Start a generic mechanism without drivers from its initial conditions and let it move to the reference's end.

    The study's ``initial`` block gives the start (none: static equilibrium at rest); the
    reference only sets the time span. Output: every sensor of the mechanism, each joint's rate,
    each body's rotation and the mechanical energy.
    """
    start = "equilibrium" if study.initial is None else study.initial.start
    empty = pd.DataFrame()
    if study.mechanism is None or study.mechanism.drivers:
        return ForwardDynamicsResult(False, "forward dynamics needs a generic `mechanism:` without drivers",
                                     start, empty)
    ref = reference or Reference.from_schema(study.reference)
    built = build_generic(study, ref)
    model = built.model
    init = initial_state(study, built, ref)
    if not init.success:
        return ForwardDynamicsResult(False, init.message, start, empty)
    res = mb.simulate(model, ref.end_time, q0=init.q, v0=init.v, options=mb.SolverOptions.of(study.integrator),
                      progress=progress)
    rates = [_coordinate(built, j.name, rate=True) for j in study.mechanism.joints]
    frame = res.to_frame(model, built.sensors + rates + _rotations(study))
    frame["mechanical_energy [J]"] = mechanical_energy(model, res.q, res.v)
    stats = {"bodies": model.n_bodies, "coordinates": model.n_coordinates, "constraints": model.n_constraints,
             "steps": res.stats.steps, "newton_iterations": res.stats.iterations,
             "factorizations": res.stats.factorizations,
             "max_constraint_residual [m]": res.stats.max_constraint_residual}
    metrics = _metrics(frame, built) if res.success and len(frame) else {}
    return ForwardDynamicsResult(res.success, res.message, start, frame, metrics, stats, init.adjusted,
                                 motion_history(built, res.t, res.q, frame))
