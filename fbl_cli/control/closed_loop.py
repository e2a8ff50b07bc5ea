"""Sampled closed loop: a controller reads measured outputs every sample time, its command is held
(zero-order hold) and passes the actuator block into the plant, integrated by generalized-alpha.

Controllers are objects with ``reset()``, ``update(t, y) -> command``, ``sample_time``, the sensor
names they measure (``measures``) and ``internals()`` (their named internal signals, recorded).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
import pandas as pd

from fbl_cli import multibody as mb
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


def simulate_closed_loop(plant: Plant, controller: SampledController, actuator: Actuator,
                         reference: Callable[[float], float], duration: float, max_step: float,
                         rho_inf: float = 0.8, noise: float = 0.0, seed: int = 0,
                         bounds: dict[str, float] | None = None,
                         progress: Callable[[float], None] | None = None) -> ClosedLoopResult:
    """Run the loop from the plant's static equilibrium at home for ``duration`` seconds.

    Each sample is split into the fewest equal integration steps not longer than ``max_step``.
    Angle measurements ([rad] sensors) get white noise of standard deviation ``noise``.
    ``bounds`` (sensor name -> largest |value|) ends the run as failed when a sensor leaves it.
    """
    model = plant.built.model
    sensors = {s.name: s for s in plant.built.sensors}
    missing = [n for n in controller.measures if n not in sensors]
    if missing:
        raise ValueError(f"no sensor named {', '.join(missing)}; available: {', '.join(sensors)}")
    Ts = controller.sample_time
    substeps = max(1, math.ceil(Ts / max_step - 1e-9))
    h = Ts / substeps
    rng = np.random.default_rng(seed)
    controller.reset()
    actuator.reset(plant.holding_torque)
    q = mb.assemble(model, plant.q0, 0.0)
    state = mb.consistent_state(model, 0.0, q, np.zeros_like(q), np.array([plant.holding_torque]))
    solver = mb.GeneralizedAlpha(model, state, h, rho_inf=rho_inf)
    samples = int(round(duration / Ts))
    names = ("reference [rad]", "command [-]", "saturated_command [-]", "applied_torque [N m]")
    rec = {k: [] for k in names}
    inner: dict[str, list] = {}
    T, Q, V, L = [], [], [], []
    success, message = True, f"the loop reached t = {duration:g} s"
    needed = tuple(dict.fromkeys(controller.measures + ("motor_rate",) + tuple(bounds or {})))
    for k in range(samples + 1):
        t = state.t
        true = {n: sensors[n].value(model, state.q, state.v, state.lam) for n in needed}
        out = [n for n, b in (bounds or {}).items() if abs(true[n]) > b]
        if out:
            success, message = False, (f"{out[0]} left its bound ±{bounds[out[0]]:.4g} at t = {t:.4g} s: "
                                       "the closed loop ran away")
            break
        y = {n: true[n] + (noise * rng.standard_normal() if noise and sensors[n].unit == "rad" else 0.0)
             for n in controller.measures}
        command = controller.update(t, y)
        sat = actuator.saturate(command)
        for key, val in controller.internals().items():
            inner.setdefault(key, []).append(val)
        T.append(t), Q.append(state.q), V.append(state.v), L.append(state.lam)
        rec["reference [rad]"].append(reference(t))
        rec["command [-]"].append(command)
        rec["saturated_command [-]"].append(sat)
        rec["applied_torque [N m]"].append(actuator.torque)
        if k == samples:
            break
        demand = actuator.demanded_torque(sat, true["motor_rate"])
        try:
            for _ in range(substeps):
                state = solver.step(np.array([actuator.advance(demand, h)]))
        except mb.SimulationError as exc:
            success, message = False, f"{exc} (closed loop)"
            break
        if not np.all(np.isfinite(state.q)):
            success, message = False, f"the closed loop diverged at t = {state.t:.4g} s"
            break
        if progress is not None:
            progress(state.t)
    signals = {k: np.array(v, float) for k, v in rec.items()}
    signals.update({k: np.array(v, float) for k, v in inner.items()})
    trajectory = mb.SimulationResult(success, message, np.array(T), np.array(Q), np.array(V), np.array(L),
                                     signals["applied_torque [N m]"][:, None], solver.stats)
    return ClosedLoopResult(trajectory, signals)
