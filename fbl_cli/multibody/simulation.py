"""Time simulation of a compiled Model and its result object."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from fbl_cli.multibody.integrator import GeneralizedAlpha, SimulationError, StepStats, consistent_state
from fbl_cli.multibody.model import Model
from fbl_cli.multibody.sensors import Sensor
from fbl_cli.multibody.statics import AssemblyError, assemble, check_redundancy

Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
"""u = controller(t, q, v): the inputs to hold over the next step."""


@dataclass
class SimulationResult:
    """Trajectory of a simulation, like scipy's OdeResult: check ``success`` and ``message``."""

    success: bool
    message: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    lam: np.ndarray
    u: np.ndarray
    stats: StepStats = field(default_factory=StepStats)

    def sensor(self, model: Model, sensor: Sensor) -> np.ndarray:
        return sensor.evaluate(model, self.q, self.v, self.lam)

    def to_frame(self, model: Model, sensors: list[Sensor]) -> pd.DataFrame:
        """Time series of the sensors; column names carry the units, e.g. ``time [s]``."""
        cols = {"time [s]": self.t}
        for s in sensors:
            cols[f"{s.name} [{s.unit}]" if s.unit else s.name] = self.sensor(model, s)
        return pd.DataFrame(cols)


def simulate(model: Model, t_end: float, step: float, q0: np.ndarray | None = None,
             v0: np.ndarray | None = None, t0: float = 0.0, rho_inf: float = 0.6,
             newton_tol: float = 1e-9, max_iterations: int = 12, adaptive: bool = False,
             rtol: float = 1e-4, atol: float = 1e-7, output_step: float | None = None,
             controller: Controller | None = None,
             progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Assemble, start from consistent accelerations, and integrate to ``t_end``.

    Failures (loops that cannot close, redundant constraints, a diverging step) come back as
    ``success=False`` with the trajectory up to the failure.
    """
    nu = len(model.inputs)
    q = model.initial_coordinates() if q0 is None else np.asarray(q0, float)
    v = np.zeros_like(q) if v0 is None else np.asarray(v0, float)
    try:
        q = assemble(model, q, t0)
        check_redundancy(model, q)  # a repeated row makes the iteration matrix singular
        u = np.zeros(nu) if controller is None else np.asarray(controller(t0, q, v), float)
        state = consistent_state(model, t0, q, v, u)
    except (AssemblyError, SimulationError) as exc:
        empty = np.zeros((0, len(q)))
        return SimulationResult(False, str(exc), np.zeros(0), empty, empty,
                                np.zeros((0, model.n_constraints)), np.zeros((0, nu)))
    solver = GeneralizedAlpha(model, state, step, rho_inf=rho_inf, newton_tol=newton_tol,
                              max_iterations=max_iterations, adaptive=adaptive, rtol=rtol, atol=atol)
    rec_t, rec_q, rec_v, rec_l, rec_u = [t0], [state.q], [state.v], [state.lam], [u]
    next_out = t0 + (output_step or 0.0)
    success, message = True, "the integration reached the end time"
    eps = 1e-3 * step  # a remainder below this is clock round-off, not a step to take
    while solver.t < t_end - eps:
        left = t_end - solver.t
        if left <= solver.h + eps:
            solver.retarget(left)
        elif left < 2 * solver.h:  # two equal steps rather than a sliver last one (index 3: lam ~ 1/h^2)
            solver.retarget(left / 2)
        elif not adaptive and solver.h != step:
            solver.retarget(step)
        try:
            s = solver.step(u)
        except SimulationError as exc:
            success, message = False, str(exc)
            break
        if not output_step or s.t >= next_out - eps or s.t >= t_end - eps:
            rec_t.append(s.t), rec_q.append(s.q), rec_v.append(s.v), rec_l.append(s.lam), rec_u.append(u)
            while output_step and next_out <= s.t + eps:  # the first step at or after each output time
                next_out += output_step
        if controller is not None:
            u = np.asarray(controller(s.t, s.q, s.v), float)
        if progress is not None:
            progress(s.t)
    return SimulationResult(success, message, np.array(rec_t), np.array(rec_q), np.array(rec_v),
                            np.array(rec_l), np.array(rec_u), solver.stats)
