"""Trim at a held motor angle, linearize, and take the natural frequencies and mode shapes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .. import multibody as mb
from ..mechanism import BuiltModel, build
from ..schema import Study
from .trim import ramp_reference, trim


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
            "mode [-]": np.arange(1, len(self.modes.frequency) + 1),
            "frequency [Hz]": self.modes.frequency,
            "undamped_frequency [Hz]": self.modes.undamped_frequency,
            "damping_ratio [-]": self.modes.damping_ratio,
        })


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
