"""Time simulation of a compiled Model, the one stepping loop, and its result object.

``simulate`` is the only loop that steps a ``GeneralizedAlpha``: open-loop runs (inverse and
forward dynamics), runs with a controller called after every step, and sampled closed loops
(``fbl_cli.control.closed_loop``) all go through it, with the study's ``SolverOptions``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from fbl_cli.multibody.integrator import GeneralizedAlpha, SimulationError, State, StepStats, consistent_state
from fbl_cli.multibody.model import Model
from fbl_cli.multibody.options import SolverOptions
from fbl_cli.multibody.sensors import Sensor, evaluate_sensors
from fbl_cli.multibody.statics import AssemblyError, assemble, check_redundancy

Controller = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
"""u = controller(t, q, v): the inputs to hold over the next step (called after every step)."""


class ControllerHook(Protocol):
    """A controller the loop samples: what a sampled closed loop gives ``simulate``.

    ``sample_time`` [s] (None: every step). The loop calls ``start`` once for the inputs of the
    consistent initial state, ``sample`` at t0 and at every sample instant (it lands on them:
    a sample is split into the fewest equal steps not above the options' step), and ``input``
    before each step for the inputs held over it, so an actuator's dynamics can be advanced
    step by step between samples. ``sample`` returning a message ends the run as failed (e.g.
    a state out of its bounds); that sample is not recorded.
    """

    sample_time: float | None

    def start(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray: ...

    def sample(self, state: State) -> str | None: ...

    def input(self, t: float, h: float) -> np.ndarray: ...


class EveryStep:
    """A plain ``Controller`` as a hook: called at the start and after every step, its u held over the next."""

    sample_time = None

    def __init__(self, controller: Controller | None, inputs: int):
        self.controller, self.u, self._started = controller, np.zeros(inputs), False

    def start(self, t, q, v):
        if self.controller is not None:
            self.u = np.asarray(self.controller(t, q, v), float)
        return self.u

    def sample(self, state):
        if not self._started:  # the start's inputs were computed by ``start``
            self._started = True
        elif self.controller is not None:
            self.u = np.asarray(self.controller(state.t, state.q, state.v), float)
        return None

    def input(self, t, h):
        return self.u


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

    def to_frame(self, model: Model, sensors: list[Sensor]) -> "pd.DataFrame":  # noqa: F821
        """Time series of the sensors; column names carry the units, e.g. ``time [s]``."""
        import pandas as pd

        cols = {"time [s]": self.t}
        for s, values in zip(sensors, evaluate_sensors(model, sensors, self.q, self.v, self.lam)):
            cols[f"{s.name} [{s.unit}]" if s.unit else s.name] = values
        return pd.DataFrame(cols)


def _retarget(solver: GeneralizedAlpha, left: float, step: float, adaptive: bool, eps: float):
    """Size the next step to land on a point ``left`` seconds ahead (the end, or a sample when adaptive)."""
    if left <= solver.h + eps:
        solver.retarget(left)
    elif left < 2 * solver.h:  # two equal steps rather than a sliver last one (index 3: lam ~ 1/h^2)
        solver.retarget(left / 2)
    elif not adaptive and solver.h != step:
        solver.retarget(step)


def simulate(model: Model, t_end: float, step: float | None = None, q0: np.ndarray | None = None,
             v0: np.ndarray | None = None, t0: float = 0.0, *, options: SolverOptions | None = None,
             controller: Controller | ControllerHook | None = None,
             progress: Callable[[float], None] | None = None, **settings) -> SimulationResult:
    """Assemble, start from consistent accelerations, and integrate to ``t_end``.

    The integrator takes ``options`` (a study's ``SolverOptions.of(study.integrator)``); ``step``
    and keyword ``settings`` (``SolverOptions`` fields: rho_inf, newton_tol, max_iterations, adaptive,
    rtol, atol, output_step) override its fields, or make the options when none are given.

    ``controller``: a ``Controller`` (called after every step), or a ``ControllerHook`` sampled
    every ``sample_time``. With a sampled hook the run ends at the last whole sample before
    ``t_end`` (to round-off), every step of a fixed-step run is sample_time / ceil(sample_time /
    step), and the trajectory is recorded at the samples; ``output_step`` is not used then.

    Failures (loops that cannot close, redundant constraints, a diverging step, a hook's stop)
    come back as ``success=False`` with the trajectory up
    to the failure.
    """
    if options is None:
        if step is None:
            raise TypeError("simulate needs a step or options")
        options = SolverOptions(step)
    opts = options.with_(step=step, **settings)
    nu = len(model.inputs)
    hook = controller if hasattr(controller, "sample") else EveryStep(controller, nu)
    q = model.initial_coordinates() if q0 is None else np.asarray(q0, float)
    v = np.zeros_like(q) if v0 is None else np.asarray(v0, float)
    try:
        q = assemble(model, q, t0)
        if q.tobytes() not in model.independent_poses:  # a repeated row makes the iteration matrix singular
            check_redundancy(model, q)  # (a dense SVD: once per pose, e.g. for every controller run from home)
            model.independent_poses.add(q.tobytes())
        u = np.asarray(hook.start(t0, q, v), float)
        state = consistent_state(model, t0, q, v, u)
    except (AssemblyError, SimulationError) as exc:
        empty = np.zeros((0, len(q)))
        return SimulationResult(False, str(exc), np.zeros(0), empty, empty,
                                np.zeros((0, model.n_constraints)), np.zeros((0, nu)))
    period = hook.sample_time
    step = opts.step if period is None else period / max(1, math.ceil(period / opts.step - 1e-9))
    t_stop = t_end if period is None else t0 + round((t_end - t0) / period) * period
    output_step = opts.output_step if period is None else None
    solver = GeneralizedAlpha(model, state, step, **opts.solver_settings())
    rec_t, rec_q, rec_v, rec_l, rec_u = [], [], [], [], []
    next_out, next_sample = t0 + (output_step or 0.0), t0
    success, message = True, "the integration reached the end time"
    eps = 1e-3 * step  # a remainder below this is clock round-off, not a step to take
    first = True
    while True:
        s = solver.state
        sampled = period is None or s.t >= next_sample - eps
        if sampled:
            stop = hook.sample(s)
            if stop:
                success, message = False, stop
                break
            next_sample += period or 0.0
        if first or (sampled if period else (not output_step or s.t >= next_out - eps or s.t >= t_stop - eps)):
            rec_t.append(s.t), rec_q.append(s.q), rec_v.append(s.v), rec_l.append(s.lam), rec_u.append(u)
            while output_step and next_out <= s.t + eps:  # the first step at or after each output time
                next_out += output_step
        first = False
        if s.t >= t_stop - eps:
            break
        if period is None:
            _retarget(solver, t_stop - s.t, step, opts.adaptive, eps)
        elif opts.adaptive:  # a fixed-step sampled run keeps its step: it lands on every sample
            _retarget(solver, min(t_stop, next_sample) - s.t, step, True, eps)
        u = np.asarray(hook.input(s.t, solver.h), float)
        try:
            solver.step(u)
        except SimulationError as exc:
            success, message = False, str(exc)
            break
        if progress is not None:
            progress(solver.t)
    return SimulationResult(success, message, np.array(rec_t), np.array(rec_q), np.array(rec_v),
                            np.array(rec_l), np.array(rec_u), solver.stats)
