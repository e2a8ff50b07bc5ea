"""Trim at a held motor angle, linearize, and take the natural frequencies and mode shapes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .. import multibody as mb
from ..mechanism import BuiltModel, build
from ..motion import Reference
from ..schema import ReferenceMotion, Segment, Study


@dataclass
class ModalResult:
    success: bool
    message: str
    pattern: str
    angle: float
    holding_torque: float
    modes: mb.Modes | None
    built: BuiltModel | None
    q: np.ndarray | None

    def to_frame(self) -> pd.DataFrame:
        """One row per mode: frequency, undamped frequency, damping ratio."""
        if self.modes is None:
            return pd.DataFrame()
        return pd.DataFrame({
            "mode": np.arange(1, len(self.modes.frequency) + 1),
            "frequency [Hz]": self.modes.frequency,
            "undamped_frequency [Hz]": self.modes.undamped_frequency,
            "damping_ratio [-]": self.modes.damping_ratio,
        })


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


def run_modes(study: Study, pattern: str | None = None, angle: float = 0.0, count: int = 6) -> ModalResult:
    """Static equilibrium with the motor held at ``angle``, then the ``count`` lowest modes."""
    built = build(study, pattern, reference=ramp_reference(angle))
    model = built.model
    try:
        eqm = trim(built, angle)
    except mb.AssemblyError as exc:
        return ModalResult(False, str(exc), built.pattern, angle, float("nan"), None, built, None)
    if not eqm.success:
        return ModalResult(False, f"trim at q = {angle:.4g} rad: {eqm.message}", built.pattern, angle,
                           float("nan"), None, built, eqm.q)
    lin = mb.linearize(model, eqm)
    md = mb.modes(lin, count)
    hold = float(eqm.driver_loads(model)[0]) if model.drivers else 0.0
    return ModalResult(True, eqm.message, built.pattern, angle, hold, md, built, eqm.q)
