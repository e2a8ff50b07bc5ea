"""Trim at a held motor angle: the six-bar robust near its toggle, a generic mechanism along its driven path."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build, build_sixbar, closure_error
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import ReferenceMotion, Segment, Study

QUINTIC_PEAK_RATE = 1.875
"""Largest slope of the quintic ramp: its coordinate moves at most 15/8 of the move per unit of t."""

GENERIC_TRIM_STEP = 0.2
"""Largest move of a generic mechanism's driven coordinate between two equilibria of its trim path [rad or m]."""

RIGID = "RRR-RR"
"""The six-bar with every link rigid: its trim gives each link's motion for ``rigid_start``."""


def ramp_reference(angle: float) -> Reference:
    """A quasi-static path from the home pose q = 0 (t = 0) to ``angle`` (t = 1), held after."""
    return Reference.from_schema(ReferenceMotion(start=0.0, segments=(Segment(target=angle, duration=1.0,
                                                                                 hold=0.0, profile="quintic"),)))


def trim(built: BuiltModel, angle: float, settle: tuple[float, ...] = (0.3, 0.7, 2.0),
         step: float = 1e-3, home: mb.Equilibrium | None = None, start: np.ndarray | None = None,
         compiled: bool = True) -> mb.Equilibrium:
    """Static equilibrium with the motor held at ``angle`` (the model's reference must be ``ramp_reference``).

    A generic mechanism follows the driven path in steps of at most GENERIC_TRIM_STEP (its
    equilibria on the way keep it on its assembly branch: one Newton solve from the build pose can
    end in another, e.g. a slider-crank with its elastic rod buckled). For the six-bar, Newton
    straight from the home pose is tried first; it converges close to home (just off the toggle)
    but can fail further away, where the stiff r1 spring makes the equilibrium path turn sharply,
    or end in an equilibrium off the driven path (r1 stretched beyond the closure tolerance of
    ``closure_error``), which is not taken. Then the motor is driven there slowly (1 s quintic),
    held while the model's own dampers settle it, and Newton polishes the result after each
    stretch of ``settle`` seconds. Just off the toggle the mechanism mode is slow and barely
    damped, so there the later, longer stretches are what it takes. ``home``: the equilibrium at the
    home pose (t = 0) when it is known already (``home_equilibrium`` of the same mechanism: the ramp's
    target does not change the model at t = 0), so that it is not solved again. ``start``: a six-bar pose
    near the equilibrium at ``angle`` (``rigid_start``), from which Newton is tried before the home pose.
    ``compiled``: Newton's residual through the compiled kernel and its solves through scipy (``mb.equilibrium``;
    the same equilibrium to round-off; False, numpy alone, where starting numba and importing scipy would cost more
    than the few hundred calls save).
    """
    model = built.model
    home = home_equilibrium(built, compiled) if home is None else home
    if not home.success or angle == 0.0:
        return home
    if not built.sixbar:  # generic: no closure test tells a far branch, so follow the driven path
        return mb.load_path_equilibrium(model, math.ceil(QUINTIC_PEAK_RATE * abs(angle) / GENERIC_TRIM_STEP), home.q)
    for guess in (home.q,) if start is None else (start, home.q):
        # close to home (just off the toggle) this is enough, and from ``start`` further away too
        direct = mb.equilibrium(model, guess, t=1.0, compiled=compiled)
        # ... unless Newton found a far equilibrium the motor never drives into: assembled straight at the
        # target, the r1 slide can close any pose, and a stretch of centimetres is balanced by kN in the
        # spring (FFF-FF at pi/2: 229 kN). The driven path keeps r1 within the closure tolerance.
        if direct.success and closure_error(built, direct.q) is None:
            return direct
    q, t, result = home.q, 0.0, home
    for k, hold in enumerate(settle):
        span = (1.0 if k == 0 else 0.0) + hold
        res = mb.simulate(model, t + span, step=step, q0=q, t0=t, rho_inf=0.0)
        if not res.success:
            return mb.Equilibrium(False, f"driving to q = {angle:.4g} rad: {res.message}", res.q[-1],
                                  res.lam[-1], res.t[-1], 0)
        q, t = res.q[-1], res.t[-1]
        result = mb.equilibrium(model, q, t=t, compiled=compiled)
        if result.success:
            return result
    return result


def rigid_start(study: Study, pattern: str | None, built: BuiltModel, angle: float,
                home: mb.Equilibrium, compiled: bool = True) -> np.ndarray | None:
    """A start for the trim of the six-bar ``built`` at ``angle``: its home equilibrium with each link moved
    as a rigid body, as that link moves in the rigid six-bar (``RIGID``) from its home equilibrium to its
    trim at ``angle``; None for an all-rigid pattern (its own trim is that one) or when the rigid trim fails.

    From the home pose itself Newton starts with the whole motion to ``angle`` put into the joints by the
    assembly's minimum-norm step, links bent and r1 stretched (thesis FFR-RR at pi/2: 4.3 kN of force
    residual with LPM links, 34 MN with finite elements; 22 and 34 iterations); from this pose only the
    change of the links' deflection between the two poses is left (1 and 2 iterations). ``compiled`` as ``trim``.
    """
    if "F" not in (pattern or study.pattern):
        return None
    motion = rigid_motion(study, angle, compiled)
    if motion is None:
        return None
    index = {b.name: k for k, b in enumerate(built.model.bodies)}
    q = home.q.copy()
    for name, chain in built.links.items():
        (x0, y0, th0), (x1, y1, th1) = motion[name]
        c, s = math.cos(th1 - th0), math.sin(th1 - th0)
        for body in chain.bodies:
            j = 3 * index[body]
            dx, dy = home.q[j] - x0, home.q[j + 1] - y0
            q[j:j + 3] = x1 + c * dx - s * dy, y1 + s * dx + c * dy, home.q[j + 2] + th1 - th0
    return q


_RIGID_MOTIONS: dict[tuple, dict[str, tuple[np.ndarray, np.ndarray]] | None] = {}


def rigid_motion(study: Study, angle: float, compiled: bool = True) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """Per chain of the rigid six-bar (``RIGID``), its body's pose (x, y, rotation) in the home equilibrium and
    in the trim at ``angle``; None if either fails. Kept per rigid mechanism (what a link's ``model`` and
    ``elements`` do not change), so that a study's LPM and finite-element forms share one rigid trim."""
    from fbl_cli.mechanism.sixbar import sixbar_as_generic

    shape = sixbar_as_generic(study, RIGID, validate=False).model_dump_json(
        exclude={"links": {"__all__": {"model", "elements"}}})
    key = (shape, tuple(study.gravity), study.statics is None, float(angle), compiled)
    if key not in _RIGID_MOTIONS:
        if len(_RIGID_MOTIONS) >= 64:  # bounded: a loop over many geometries keeps the latest
            del _RIGID_MOTIONS[next(iter(_RIGID_MOTIONS))]
        rigid = build_sixbar(study, RIGID, reference=ramp_reference(angle))
        home = home_equilibrium(rigid, compiled)
        moved = trim(rigid, angle, home=home, compiled=compiled)
        index = {b.name: 3 * k for k, b in enumerate(rigid.model.bodies)}
        _RIGID_MOTIONS[key] = ({name: (home.q[(k := index[chain.bodies[0]]):k + 3], moved.q[k:k + 3])
                                for name, chain in rigid.links.items()} if home.success and moved.success else None)
    return _RIGID_MOTIONS[key]


def home_equilibrium(built: BuiltModel, compiled: bool = True) -> mb.Equilibrium:
    """Static equilibrium at the home pose: the motor held at q = 0 (t = 0 of ``ramp_reference``), where ``trim``
    starts; ``compiled`` as ``trim``."""
    return mb.equilibrium(built.model, t=0.0, compiled=compiled)


def trim_at(study: Study, pattern: str | None, angle: float) -> tuple[BuiltModel, mb.Equilibrium]:
    """Build the six-bar with a ramp to ``angle`` and trim it there, from the rigid six-bar's motion
    (``rigid_start``) where it has flexible links: Newton from the home pose alone can end on another assembly
    branch that the closure test does not tell (thesis_curved FRF-RF at 1.78 rad: the coupler turned 4.4 rad)."""
    built = build(study, pattern, reference=ramp_reference(angle))
    if not built.sixbar or angle == 0.0:
        return built, trim(built, angle)
    home = home_equilibrium(built)
    start = rigid_start(study, pattern, built, angle, home) if home.success else None
    return built, trim(built, angle, home=home, start=start)


@dataclass
class OperatingPoint:
    """The six-bar with the motor torque as input, in static equilibrium at a motor angle, linearised."""

    success: bool
    message: str
    built: BuiltModel | None  # no driver; one input: the motor torque (positive along q)
    equilibrium: mb.Equilibrium | None
    holding_torque: float
    linear: mb.LinearModel | None


def operating_point(study: Study, pattern: str | None, angle: float,
                    outputs: list[str] | None = None, reflected_inertia: float = 0.0) -> OperatingPoint:
    """Trim at ``angle`` with the motor held, then release it: the holding torque becomes the input's
    operating value, and the linear model maps motor torque to the named sensors (default: all).
    ``reflected_inertia`` (the rotor's J N^2) is added to the released model's link r."""
    held, eqm = trim_at(study, pattern, angle)
    if not eqm.success:
        return OperatingPoint(False, eqm.message, None, None, float("nan"), None)
    hold = float(eqm.driver_loads(held.model)[0])
    free = build_sixbar(study, pattern, with_driver=False, motor_input=True, reflected_inertia=reflected_inertia)
    eq_free = mb.equilibrium(free.model, eqm.q, u=np.array([hold]))
    if not eq_free.success:
        return OperatingPoint(False, f"released motor: {eq_free.message}", free, eq_free, hold, None)
    names = outputs or [s.name for s in free.sensors]
    chosen = list(mb.sensors_named(free.sensors, names).values())
    lin = mb.linearize(free.model, eq_free, outputs=chosen)
    return OperatingPoint(True, eq_free.message, free, eq_free, hold, lin)


def geometry_problem(study: Study, pattern: str | None, reference: Reference | None = None) -> str | None:
    """Why the mechanism cannot close or has redundant constraints (naming the joints), or None.

    A six-bar is checked at its home pose (motor at q = 0), where its lengths must close with
    the r1 spring at rest; a generic mechanism at its reference's start (``reference``: the
    study's, loaded with its table if it has one).
    """
    built = build(study, pattern, reference=ramp_reference(0.0) if study.links is not None else reference)
    try:  # in numpy alone (a pose only checked, then dropped): no scipy to import for a command that never integrates
        q = mb.assemble(built.model, compiled=False)
        mb.check_redundancy(built.model, q)
    except mb.AssemblyError as exc:
        return str(exc)
    return closure_error(built, q) if study.links is not None else None
