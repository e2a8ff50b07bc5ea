"""Cost of closed-loop control against the open-loop inverse dynamics of the same motion (prints figures).

For the thesis study's pattern: model size; wall time of (a) the open-loop inverse dynamics of the
thesis motion (`fbl simulate`'s run: 0 -> 1.57 rad -> 0, 2 s), (b) one closed-loop run of the
designed controller on the two-step reference (2 s), both integration only, measured in this one
process, and their ratio; then the wall time of `run_control` with every default controller
(tables, designs, runs, metrics; no plotting); then the linear analysis of every controller's sampled loop
(``control.loop_analysis``) at the four poses along the move (home, mid-move and target trims, each loop's
rest at the return), with the model size (target: <= 10 s); then ``run_control`` on ``--jobs`` workers, as
``fbl control`` runs it (the loop analysis alongside the runs), against the serial run.

    python benchmarks/control.py
    python benchmarks/control.py --repeat 3
    python benchmarks/closed_loop.py --uncertainty 200 --jobs 2   # the thesis's uncertainty study (issue 14
                                                                   # target: 200 cases <= 120 s on 2 cores)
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


class _Memory:
    """A case store that keeps nothing: every case is run."""

    def load(self, task):
        return None

    def save(self, task, result):
        pass


def uncertainty(cases: int, jobs: int) -> None:
    """Wall time of the thesis study's control.uncertainty with ``cases`` Monte Carlo cases on ``jobs`` workers
    (the designed controller, 2 s each; nothing written)."""
    from fbl_cli.control.tasks import failed_task, run_control_task
    from fbl_cli.control.uncertainty import run_uncertainty, serial_runner
    from fbl_cli.sweep.executors import open_runner

    study = load_study(STUDY)
    spec = study.control.uncertainty.model_copy(update={"samples": cases, "method": "monte_carlo"})
    study = study.model_copy(update={"control": study.control.model_copy(update={"uncertainty": spec})})
    t0 = time.perf_counter()

    def progress(done, total):
        if done % 10 == 0 or done == total:
            print(f"  {done} of {total} case runs, {time.perf_counter() - t0:.0f} s", flush=True)

    if jobs == 1:
        result = run_uncertainty(study, None, _Memory(), serial_runner, progress=progress)
    else:
        with open_runner("local", jobs, None, run_control_task, failed_task) as runner:
            result = run_uncertainty(study, None, _Memory(), runner, progress=progress)
    wall = time.perf_counter() - t0
    row = result.summary().iloc[0]
    runs = max(1, len(result.runs))
    print(f"uncertainty: {len(result.cases)} cases x {len(result.controllers)} controller(s), {jobs} jobs: "
          f"{wall:.1f} s wall ({wall / runs:.2f} s per case run); the workers' CPU {result.cpu_time:.1f} s "
          f"({result.cpu_time / runs:.2f} s per case run, i.e. {result.cpu_time / jobs:.1f} s on {jobs} idle cores); "
          f"{row['ok_and_meets_targets [-]']} of {row['cases [-]']} ok and within the targets")


def on_pool(study, jobs: int) -> tuple[float, float]:
    """Wall time of ``run_control`` with the controllers on ``jobs`` local workers (the pool's start included), and
    the loop analysis's own time."""
    from fbl_cli.control.tasks import failed_task, run_control_task
    from fbl_cli.sweep.executors import open_runner

    t0 = time.perf_counter()
    with open_runner("local", jobs, None, run_control_task, failed_task) as runner:
        result = run_control(study, runner=runner)
    return time.perf_counter() - t0, result.loop_analysis.wall_time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs per figure; the best is printed")
    parser.add_argument("--uncertainty", type=int, default=0, metavar="N",
                        help="instead: time the thesis's uncertainty study with N Monte Carlo cases")
    parser.add_argument("--jobs", type=int, default=2, help="workers of the pooled run_control and the uncertainty study")
    args = parser.parse_args()
    if args.uncertainty:
        uncertainty(args.uncertainty, args.jobs)
        return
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
    serial = time.perf_counter() - t0
    print(f"run_control, {len(result.runs)} controllers (tables, designs, runs, metrics, loop analysis): "
          f"{serial:.1f} s")
    pooled, analysed = on_pool(study, args.jobs)
    print(f"run_control on {args.jobs} workers (the designs made once here, the loop analysis in a thread here as "
          f"each run comes back, {analysed:.1f} s of it): {pooled:.1f} s, {serial / pooled:.2f}x the serial run")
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
