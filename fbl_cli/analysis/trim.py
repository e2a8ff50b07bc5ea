"""Static equilibrium (trim) of the six-bar at a held motor angle, robust near the toggle."""

from __future__ import annotations

from .. import multibody as mb
from ..mechanism import BuiltModel, build
from ..motion import Reference
from ..schema import ReferenceMotion, Segment, Study


def ramp_reference(angle: float) -> Reference:
    """A quasi-static path from the home pose q = 0 (t = 0) to ``angle`` (t = 1), held after."""
    return Reference.from_schema(ReferenceMotion(start=0.0, segments=(Segment(target=angle, duration=1.0,
                                                                                 hold=0.0, profile="quintic"),)))


def trim(built: BuiltModel, angle: float, settle: float = 0.3, step: float = 1e-3) -> mb.Equilibrium:
    """Static equilibrium with the motor held at ``angle`` (the model's reference must be ``ramp_reference``).

    Newton straight from the home pose can fail near the toggle, where the stiff r1 spring
    makes the equilibrium path turn sharply; so the motor is driven there slowly (1 s quintic,
    then ``settle`` s of hold, damped by the model's own dampers) and Newton polishes the result.
    """
    model = built.model
    home = mb.equilibrium(model, t=0.0)
    if not home.success or angle == 0.0:
        return home
    res = mb.simulate(model, 1.0 + settle, step=step, q0=home.q, rho_inf=0.0)
    if not res.success:
        return mb.Equilibrium(False, f"driving to q = {angle:.4g} rad: {res.message}", res.q[-1], res.lam[-1],
                              res.t[-1], 0)
    return mb.equilibrium(model, res.q[-1], t=1.0 + settle)



def trim_at(study: Study, pattern: str | None, angle: float) -> tuple[BuiltModel, mb.Equilibrium]:
    """Build the six-bar with a ramp to ``angle`` and trim it there."""
    built = build(study, pattern, reference=ramp_reference(angle))
    return built, trim(built, angle)
