"""Sampled closed loop: a controller reads measured outputs every sample time, its command is held
(zero-order hold) and passes the actuator block into the plant, integrated by generalized-alpha in
the one stepping loop (``mb.simulate``, this loop its sampled hook) with the study's ``SolverOptions``.

Controllers are objects with ``reset()``, ``update(t, y) -> command``, ``sample_time``, the sensor
names they measure (``measures``) and ``internals()`` (their named internal signals, recorded).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
import pandas as pd

from fbl_cli import multibody as mb
from fbl_cli.control.perturb import LoopImperfections
from fbl_cli.control.plant import Actuator, Plant


class SampledController(Protocol):
    sample_time: float
    measures: tuple[str, ...]

    def reset(self) -> None: ...

    def update(self, t: float, y: dict[str, float]) -> float: ...

    def internals(self) -> dict[str, float]: ...


@dataclass
class ClosedLoopResult:
    """A closed-loop run: the plant's trajectory at the controller's samples (``trajectory.u`` is the
    torque applied at each sample) and the loop's recorded signals; check ``success`` and ``message``."""

    trajectory: mb.SimulationResult
    signals: dict[str, np.ndarray] = field(default_factory=dict)  # name [unit] -> samples

    @property
    def success(self) -> bool:
        return self.trajectory.success

    @property
    def message(self) -> str:
        return self.trajectory.message

    def to_frame(self, plant: Plant) -> pd.DataFrame:
        """Time, the recorded loop signals, then every sensor of the plant; units in the headers."""
        frame = self.trajectory.to_frame(plant.built.model, plant.built.sensors)
        for k, (name, values) in enumerate(self.signals.items(), start=1):
            frame.insert(k, name, values)
        return frame


class _Loop:
    """The controller, the zero-order hold and the actuator as the stepping loop's sampled hook.

    At each sample: a divergence check (non-finite coordinates), the true sensor values, the bounds check,
    the measurements (delayed, with noise, quantised), the controller's command, its saturation, and the
    recorded signals; between samples the held command's torque through the actuator's filter, advanced
    step by step, times the torque-constant factor. A measurement delay d reads the true values at t - d,
    linearly interpolated between the samples so far (the rest pose before t = 0); a computation delay
    applies the command from the next sample on (the holding torque before the first).
    """

    def __init__(self, plant: Plant, controller: SampledController, actuator: Actuator,
                 reference: Callable[[float], float], noise: float, seed: int, bounds: dict[str, float],
                 imperfections: LoopImperfections | None = None):
        self.plant, self.controller, self.actuator, self.reference = plant, controller, actuator, reference
        self.noise, self.bounds, self.rng = noise, bounds, np.random.default_rng(seed)
        self.imp = imperfections or LoopImperfections()
        self.history_t: list[float] = []
        self.history: dict[str, list[float]] = {n: [] for n in controller.measures}
        self.pending = None  # the command computed at the last sample (computation delay)
        self.sample_time = controller.sample_time
        needed = tuple(dict.fromkeys(controller.measures + ("motor_rate",) + tuple(bounds)))
        self.sensors = mb.sensors_named(plant.built.sensors, needed, "closed loop")
        self.signals = {k: [] for k in SIGNALS}
        self.inner: dict[str, list] = {}
        self.demand, self.stop = 0.0, None

    def start(self, t, q, v):
        self.controller.reset()
        self.actuator.reset(self.plant.holding_torque)
        return np.array([self.plant.holding_torque])

    def sample(self, state):
        model, ctl, act = self.plant.built.model, self.controller, self.actuator
        if not np.all(np.isfinite(state.q)):
            self.stop = f"the closed loop diverged at t = {state.t:.4g} s"
            return self.stop
        true = {n: s.value(model, state.q, state.v, state.lam) for n, s in self.sensors.items()}
        out = [n for n, b in self.bounds.items() if abs(true[n]) > b]
        if out:
            self.stop = (f"{out[0]} left its bound ±{self.bounds[out[0]]:.4g} at t = {state.t:.4g} s: "
                         "the closed loop ran away")
            return self.stop
        y = self.measure(state.t, true)
        command = ctl.update(state.t, y)  # an output torque [N m]
        # a voltage drive: the armature voltage that gives that torque at this rate, saturated in volts
        sat = act.saturate(act.voltage_for(command, true["motor_rate"]) if act.command == "voltage" else command)
        for key, val in ctl.internals().items():
            self.inner.setdefault(key, []).append(val)
        applied = self.imp.torque_factor * act.torque
        for key, val in zip(SIGNALS, (self.reference(state.t), command, sat, applied)):
            self.signals[key].append(val)
        if self.imp.any or self.noise:
            for n in ctl.measures:
                self.inner.setdefault(f"measured_{n} [{self.sensors[n].unit}]", []).append(y[n])
        if self.imp.computation_delay:
            sat, self.pending = self.pending, sat
        self.demand = self.plant.holding_torque if sat is None else act.demanded_torque(sat, true["motor_rate"])
        return None

    def measure(self, t: float, true: dict[str, float]) -> dict[str, float]:
        """What the controller reads at t: the true values (at t - delay), plus noise, quantised."""
        names = self.controller.measures
        delay = self.imp.measurement_delay
        if delay > 0:
            self.history_t.append(t)
            for n in names:
                self.history[n].append(true[n])
            # the two samples around t - delay (np.interp on them is np.interp on the whole record; before t = 0:
            # the rest pose), found by bisection: a sample's cost does not grow with the record
            k = bisect.bisect_right(self.history_t, t - delay)
            lo, hi = max(k - 1, 0), k + 1
            ts = self.history_t[lo:hi]
            y = {n: float(np.interp(t - delay, ts, self.history[n][lo:hi])) for n in names}
        else:
            y = {n: true[n] for n in names}
        step = self.imp.quantum
        for n in names:
            if self.sensors[n].unit != "rad":
                continue
            if self.noise:
                y[n] += self.noise * self.rng.standard_normal()
            if step:
                y[n] = step * round(y[n] / step)
        return y

    def input(self, t, h):
        return np.array([self.imp.torque_factor * self.actuator.advance(self.demand, h)])


# command: the controller's output torque [N m]; saturated_command: the torque after its limit, or with
# control.command 'voltage' the armature voltage [V] after the supply's
SIGNALS = ("reference [rad]", "command [-]", "saturated_command [-]", "applied_torque [N m]")


def simulate_closed_loop(plant: Plant, controller: SampledController, actuator: Actuator,
                         reference: Callable[[float], float], duration: float, options: mb.SolverOptions,
                         noise: float = 0.0, seed: int = 0, bounds: dict[str, float] | None = None,
                         progress: Callable[[float], None] | None = None,
                         imperfections: LoopImperfections | None = None) -> ClosedLoopResult:
    """Run the loop from the plant's static equilibrium at home for ``duration`` seconds.

    ``options``: the study's ``SolverOptions`` (``options.step`` is the largest integration step).
    Each sample is split into the fewest equal integration steps not longer than it; the run
    is ``mb.simulate``'s, with the loop as its sampled hook (``_Loop``). Angle measurements
    ([rad] sensors) get white noise of standard deviation ``noise``. ``bounds`` (sensor name ->
    largest |value|) ends the run as failed when a sensor leaves it. ``imperfections``: measurement and
    computation delay, encoder quantisation, torque-constant error (``perturb.LoopImperfections``).
    """
    loop = _Loop(plant, controller, actuator, reference, noise, seed, bounds or {}, imperfections)
    res = mb.simulate(plant.built.model, duration, q0=plant.q0, options=options, controller=loop,
                      progress=progress)
    if res.success:
        res.message = f"the loop reached t = {duration:g} s"
    elif res.message != loop.stop:
        res.message = f"{res.message} (closed loop)"
    signals = {k: np.array(v, float) for k, v in loop.signals.items()}
    signals.update({k: np.array(v, float) for k, v in loop.inner.items()})
    res.u = signals["applied_torque [N m]"][:, None]  # the filtered torque at each sample
    return ClosedLoopResult(res, signals)
