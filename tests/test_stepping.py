"""The one stepping loop and the one SolverOptions: a sampled hook lands on its samples, and every run --
the closed loop included -- integrates with the study's `integrator:` settings."""

from __future__ import annotations

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.schema.sixbar import Integrator

G = 9.81


def _pendulum_with_input() -> mb.Model:
    m = mb.Model(gravity=(0.0, -G))
    m.add(mb.Body("arm", 1.0, 0.02, (0.2, 0.0)))
    m.add(mb.Revolute("pivot", mb.GROUND, "arm", (0.0, 0.0)))
    m.add(mb.Torque("u", "arm", None))
    return m.compile()


class Hook:
    """Holds u = -k theta, sampled every ``sample_time``; logs every call; stops at sample ``stop_at``."""

    def __init__(self, sample_time: float, stop_at: int | None = None):
        self.sample_time, self.stop_at = sample_time, stop_at
        self.samples, self.steps, self.u = [], [], 0.0

    def start(self, t, q, v):
        return np.array([0.0])

    def sample(self, state):
        if self.stop_at is not None and len(self.samples) == self.stop_at:
            return "stopped by the hook"
        self.samples.append(state.t)
        self.u = -2.0 * state.q[2]
        return None

    def input(self, t, h):
        self.steps.append(h)
        return np.array([self.u])


def test_solver_options_carry_every_integrator_setting():
    block = Integrator(step=2e-4, rho_inf=0.3, adaptive=True, rtol=1e-5, atol=1e-8, newton_tol=1e-8,
                       max_newton_iterations=5, output_step=1e-3)
    opts = mb.SolverOptions.of(block)
    assert (opts.step, opts.rho_inf, opts.adaptive, opts.rtol, opts.atol, opts.newton_tol, opts.max_iterations,
            opts.output_step) == (2e-4, 0.3, True, 1e-5, 1e-8, 1e-8, 5, 1e-3)
    assert mb.SolverOptions.of(Integrator()) == mb.SolverOptions(step=1e-3)  # the same defaults


def test_a_sampled_hook_lands_on_every_sample_in_equal_steps():
    """Sample 2.5 ms, largest step 1 ms: three equal steps of 2.5/3 ms per sample, recorded at the samples."""
    m, hook = _pendulum_with_input(), Hook(2.5e-3)
    res = mb.simulate(m, 0.1, q0=np.array([0.2, 0.0, 0.1]), options=mb.SolverOptions(step=1e-3), controller=hook)
    assert res.success, res.message
    assert len(hook.samples) == 41 and len(res.t) == 41  # t = 0, 2.5 ms, ..., 100 ms
    assert res.t == pytest.approx(2.5e-3 * np.arange(41), abs=1e-13)
    assert hook.samples == list(res.t)
    assert set(hook.steps) == {2.5e-3 / 3} and len(hook.steps) == 120


def test_a_hook_that_stops_ends_the_run_before_recording_that_sample():
    m, hook = _pendulum_with_input(), Hook(1e-3, stop_at=5)
    res = mb.simulate(m, 0.1, q0=np.array([0.2, 0.0, 0.1]), step=1e-3, controller=hook)
    assert not res.success and res.message == "stopped by the hook"
    assert len(res.t) == 5 and res.t[-1] == pytest.approx(4e-3, abs=1e-15)


def test_a_plain_controller_is_called_after_every_step():
    m, calls = _pendulum_with_input(), []
    res = mb.simulate(m, 0.01, q0=np.array([0.2, 0.0, 0.1]), step=1e-3,
                      controller=lambda t, q, v: calls.append(t) or np.array([0.0]))
    assert res.success and len(res.t) == 11
    assert calls == pytest.approx([0.0] + list(res.t[1:]), abs=1e-15)  # the start, then after each step


def test_the_closed_loop_integrates_with_the_study_solver_options(monkeypatch):
    """simulate_closed_loop builds its integrator from the options it is given, every setting of them."""
    from small_study import small_study_dict

    from fbl_cli.control.closed_loop import simulate_closed_loop
    from fbl_cli.control.plant import Actuator, build_plant
    from fbl_cli.multibody import simulation
    from fbl_cli.schema import Study

    seen = {}

    class Recording(mb.GeneralizedAlpha):
        def __init__(self, model, state, step, **settings):
            seen.update(settings, step=step)
            super().__init__(model, state, step, **settings)

    monkeypatch.setattr(simulation, "GeneralizedAlpha", Recording)
    data = small_study_dict()
    data["integrator"].update({"rho_inf": 0.45, "newton_tol": 1e-8, "max_newton_iterations": 7})
    study = Study.model_validate(data)
    plant = build_plant(study)

    class Hold:  # holds the equilibrium torque
        sample_time, measures = 2e-3, ("motor_angle",)

        def reset(self):
            pass

        def update(self, t, y):
            return plant.holding_torque

        def internals(self):
            return {}

    opts = mb.SolverOptions.of(study.integrator)
    actuator = Actuator(study.motor, "torque", True)
    res = simulate_closed_loop(plant, Hold(), actuator, lambda t: 0.0, 0.02, opts)
    assert res.success, res.message
    assert seen == {**opts.solver_settings(), "step": 1e-3}  # 2 ms samples in two 1 ms steps
    assert res.trajectory.t == pytest.approx(2e-3 * np.arange(11), abs=1e-13)
    assert res.message == "the loop reached t = 0.02 s"
