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


def ramp_reference(angle: float) -> Reference:
    """A quasi-static path from the home pose q = 0 (t = 0) to ``angle`` (t = 1), held after."""
    return Reference.from_schema(ReferenceMotion(start=0.0, segments=(Segment(target=angle, duration=1.0,
                                                                                 hold=0.0, profile="quintic"),)))


def trim(built: BuiltModel, angle: float, settle: tuple[float, ...] = (0.3, 0.7, 2.0),
         step: float = 1e-3, home: mb.Equilibrium | None = None) -> mb.Equilibrium:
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
    target does not change the model at t = 0), so that it is not solved again.
    """
    model = built.model
    home = home_equilibrium(built) if home is None else home
    if not home.success or angle == 0.0:
        return home
    if not built.sixbar:  # generic: no closure test tells a far branch, so follow the driven path
        return mb.load_path_equilibrium(model, math.ceil(QUINTIC_PEAK_RATE * abs(angle) / GENERIC_TRIM_STEP), home.q)
    direct = mb.equilibrium(model, home.q, t=1.0)  # close to home (just off the toggle) this is enough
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
        result = mb.equilibrium(model, q, t=t)
        if result.success:
            return result
    return result


def home_equilibrium(built: BuiltModel) -> mb.Equilibrium:
    """Static equilibrium at the home pose: the motor held at q = 0 (t = 0 of ``ramp_reference``), where ``trim`` starts."""
    return mb.equilibrium(built.model, t=0.0)


def trim_at(study: Study, pattern: str | None, angle: float) -> tuple[BuiltModel, mb.Equilibrium]:
    """Build the six-bar with a ramp to ``angle`` and trim it there."""
    built = build(study, pattern, reference=ramp_reference(angle))
    return built, trim(built, angle)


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
    try:
        q = mb.assemble(built.model)
        mb.check_redundancy(built.model, q)
    except mb.AssemblyError as exc:
        return str(exc)
    return closure_error(built, q) if study.links is not None else None
