"""Cost of closed-loop control against the open-loop inverse dynamics of the same motion (prints figures).

For the thesis study's pattern: model size; wall time of (a) the open-loop inverse dynamics of the
thesis motion (`fbl simulate`'s run: 0 -> 1.57 rad -> 0, 2 s), (b) one closed-loop run of the
designed controller on the two-step reference (2 s), both integration only, measured in this one
process, and their ratio; then the wall time of `run_control` with every default controller
(tables, designs, runs, metrics; no plotting); then the linear analysis of every controller's sampled loop
(``control.loop_analysis``) at the four poses along the move (home, mid-move and target trims, each loop's
rest at the return), with the model size (target: <= 10 s).

    python benchmarks/control.py
    python benchmarks/control.py --repeat 3
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)

from fbl_cli.control.closed_loop import simulate_closed_loop
from fbl_cli.multibody import SolverOptions
from fbl_cli.control.run import run_control
from fbl_cli.control.controllers import Designed, step_reference
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.control.plant import Actuator, build_plant, pose_tables
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism.motion import Reference

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def best_of(repeat: int, fn) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs per figure; the best is printed")
    args = parser.parse_args()
    study = load_study(STUDY)
    cfg = study.control
    plant, tables = build_plant(study), pose_tables(study)
    model = plant.built.model
    actuator = Actuator(study.motor, cfg.command, cfg.command_filter)
    spec = next(c for c in cfg.controllers if c.type == "designed")
    spec = spec.model_copy(update={"sample_time": spec.sample_time or study.integrator.step})
    ref = step_reference(cfg.steps)
    run_inverse_dynamics(study)  # compile the kernel before the first timed figure

    def closed():
        ctl = Designed(spec, study, tables, cfg.steps, actuator.limit, plant.motor_link_inertia())
        res = simulate_closed_loop(plant, ctl, actuator, lambda t: float(ref.evaluate(float(t))[0]), cfg.duration,
                                   SolverOptions.of(study.integrator))
        assert res.success, res.message

    open_loop = best_of(args.repeat, lambda: run_inverse_dynamics(study))
    closed_loop = best_of(args.repeat, closed)
    print(f"model: {study.pattern}, {model.n_bodies} bodies, {model.n_coordinates} coordinates, "
          f"step {study.integrator.step:g} s, controller sample {spec.sample_time:g} s")
    print(f"open-loop inverse dynamics, thesis motion {Reference.from_schema(study.reference).end_time:g} s: "
          f"{open_loop:.2f} s")
    print(f"closed loop, designed controller, {cfg.duration:g} s:             {closed_loop:.2f} s")
    print(f"ratio closed / open: {closed_loop / open_loop:.2f}")
    t0 = time.perf_counter()
    result = run_control(study)
    print(f"run_control, {len(result.runs)} controllers (tables, designs, runs, metrics, loop analysis): "
          f"{time.perf_counter() - t0:.1f} s")
    for r in result.runs:
        print(f"  {r.name:16s} {r.wall_time:5.1f} s  {'ok' if r.success else 'failed: ' + r.message}")
    a = result.loop_analysis
    poses = len({m.pose for m in a.margins})
    print(f"linear loop analysis, {len(result.runs)} controllers at {poses} poses ({len(a.margins)} loops), "
          f"sampled plant {a.model_states} states: {a.wall_time:.1f} s")
    for m in a.margins:
        dm = f"{1e3 * m.delay_margin:.2f} ms" if m.stable else "unstable"
        print(f"  {m.controller:16s} {m.pose:28s} delay margin {dm}")


if __name__ == "__main__":
    main()
