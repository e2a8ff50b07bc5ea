"""Trim at a held motor angle, linearize, and take the modes (frequencies, stability) and mode shapes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build
from fbl_cli.schema import Study
from fbl_cli.dynamics.trim import home_equilibrium, ramp_reference, rigid_start, trim


@dataclass
class ModalResult:
    """The modes with the motor held at ``angle``; ``modes.stable`` and ``modes.unstable_poles`` say if it stays."""

    success: bool
    message: str
    pattern: str
    angle: float
    holding_torque: float
    modes: mb.Modes | None
    built: BuiltModel | None
    q: np.ndarray | None
    home: mb.Equilibrium | None = None  # the trim's start (motor at q = 0), for another angle of the same study

    def to_frame(self) -> "pd.DataFrame":  # noqa: F821
        """One row per mode: kind, natural and damped frequency, damping ratio, growth rate (``Modes.to_frame``)."""
        import pandas as pd

        return pd.DataFrame() if self.modes is None else self.modes.to_frame()


def run_modes(study: Study, pattern: str | None = None, angle: float = 0.0, count: int | None = 6,
              home: mb.Equilibrium | None = None, compiled: bool = True) -> ModalResult:
    """Static equilibrium with the motor held at ``angle``, then the ``count`` lowest modes (None: all).

    The stability (``modes.stable``, ``modes.unstable_poles``) is over every pole, whatever ``count``.
    ``home``: the home equilibrium of the same study and pattern (``ModalResult.home`` of an earlier
    call), which the trim then starts from instead of solving it again. A six-bar's trim away from home
    starts from the rigid six-bar's motion there (``rigid_start``). ``compiled``: the residual through the compiled
    kernel and scipy's solvers (``trim``; False: numpy alone, for a command that never integrates, which then
    imports neither numba nor scipy).
    """
    built = build(study, pattern, reference=ramp_reference(angle))
    model = built.model
    try:
        home = home_equilibrium(built, compiled) if home is None else home
        start = (rigid_start(study, pattern, built, angle, home, compiled)
                 if built.sixbar and angle != 0.0 and home.success else None)
        eqm = trim(built, angle, home=home, start=start, compiled=compiled)
    except mb.AssemblyError as exc:
        return ModalResult(False, str(exc), built.pattern, angle, float("nan"), None, built, None)
    if not eqm.success:
        return ModalResult(False, f"trim at q = {angle:.4g} rad: {eqm.message}", built.pattern, angle,
                           float("nan"), None, built, eqm.q, home)
    lin = mb.linearize(model, eqm, compiled=compiled)
    md = mb.modes(lin, count, compiled=compiled)
    hold = float(eqm.driver_loads(model)[0]) if model.drivers else 0.0
    return ModalResult(True, eqm.message, built.pattern, angle, hold, md, built, eqm.q, home)
