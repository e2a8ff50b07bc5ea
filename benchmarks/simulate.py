"""Speed and accuracy of `fbl simulate`'s inverse dynamics (prints figures; not a test).

For each pattern and LPM discretisation: bodies, coordinates, step, steps, wall time per
simulated second, peak driving torque and its error against a run with a 4x smaller step.
Motion: the thesis study's quintic quarter-turn in 0.5 s, then 0.5 s of hold.

    python benchmarks/simulate.py                      # RRR-RR, FFF-RR, FFF-FF at N = 10, 20, 40
    python benchmarks/simulate.py --units 20 --patterns FFF-RR --step 5e-4
    python benchmarks/simulate.py --compare 3 --units 20  # compiled vs numpy Newton, A/B alternated
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)
import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism import build
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import ReferenceMotion, Segment

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def configure(units: int):
    """The thesis study with every link at ``units`` LPM units and a quarter-turn + hold."""
    st = load_study(STUDY)
    links = {k: getattr(st.links, k).model_copy(update={"lpm_units": units}) for k in ("a", "b", "c", "r", "r1")}
    motion = ReferenceMotion(start=0.0, segments=(Segment(target=np.pi / 2, duration=0.5, hold=0.5),))
    return st.model_copy(update={"links": st.links.model_copy(update=links), "reference": motion})


def run(study, pattern: str, step: float, compiled: bool = True):
    """Wall time of the integration alone (the start equilibrium is computed before the clock)."""
    ref = Reference.from_schema(study.reference)
    built = build(study, pattern, reference=ref)
    start = mb.equilibrium(built.model)
    tau = mb.DriverLoad("tau", driver="motor")
    t0, cpu = time.perf_counter(), time.process_time()
    res = mb.simulate(built.model, ref.end_time, step=step, q0=start.q, rho_inf=study.integrator.rho_inf,
                      compiled=compiled)
    wall, run.cpu = time.perf_counter() - t0, time.process_time() - cpu  # CPU time: less moved by other load
    return built.model, res, wall, res.sensor(built.model, tau)


def one_residual_and_solve(model, res) -> float:
    """Wall time [s] of one compiled residual plus one substitution on stored factors, called from Python
    at the run's last state: the floor of a step's cost (one Newton iteration, nothing else)."""
    from fbl_cli.multibody import kernel
    from fbl_cli.multibody.integrator import GeneralizedAlpha, State

    s = State(res.t[-1], res.q[-1], res.v[-1], np.zeros(model.n_coordinates), res.lam[-1])
    solver = GeneralizedAlpha(model, s, 7e-4)
    solver._factorize(s.q, s.v, s.lam, 7e-4)
    factors, size = kernel.factor_arrays(solver._lu), model.n_coordinates + model.n_constraints
    rhs, x, work = np.ones(size), np.empty(size), np.empty(size)
    drive, u, extra, arrays = np.zeros(len(model.driver_rows)), np.zeros(len(model.inputs)), s.qdd, solver._arrays
    repeat = 2000
    t0 = time.process_time()
    for _ in range(repeat):
        kernel.residual(s.q, s.v, s.qdd, s.lam, drive, u, extra, *arrays)
        kernel.lu_solve(rhs, *factors, work, x)
    return (time.process_time() - t0) / repeat


def compare(study, pattern: str, step: float, rounds: int):
    """Compiled against numpy Newton, alternating A/B ``rounds`` times: per-step cost, iterations, torque."""
    walls, cpus, out = {True: [], False: []}, {True: [], False: []}, {}
    for _ in range(rounds):
        for compiled in (False, True):
            model, res, wall, tau = run(study, pattern, step, compiled)
            walls[compiled].append(wall)
            cpus[compiled].append(run.cpu)
            out[compiled] = (res, tau)
    floor = one_residual_and_solve(model, out[True][0])
    diff = float(np.max(np.abs(out[True][1] - out[False][1])))
    peak = [float(np.max(np.abs(out[c][1]))) for c in (False, True)]
    steps = out[True][0].stats.steps
    for compiled in (False, True):
        stats, wall, cpu = out[compiled][0].stats, min(walls[compiled]), min(cpus[compiled])
        print(f"{pattern:8} {'compiled' if compiled else 'numpy':8} {model.n_coordinates:6d} {steps:6d} "
              f"{wall / steps * 1e6:9.1f} {cpu / steps * 1e6:9.1f} {stats.iterations / steps:9.2f} "
              f"{stats.factorizations:4d}/{stats.pivoting_factorizations:<4d} {cpu / steps / floor:8.1f} "
              f"{peak[compiled]:12.9f}", flush=True)
    print(f"{'':8} residual + substitution {floor * 1e6:.1f} us CPU; max |tau compiled - tau numpy| {diff:.2e} N m")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--patterns", default="RRR-RR,FFF-RR,FFF-FF")
    p.add_argument("--units", default="10,20,40")
    p.add_argument("--step", type=float, default=7e-4, help="integration step [s]")
    p.add_argument("--no-reference", action="store_true", help="skip the small-step reference runs")
    p.add_argument("--compare", type=int, default=0, metavar="ROUNDS",
                   help="compiled against numpy Newton, alternated ROUNDS times (best of each), instead")
    a = p.parse_args()
    run(configure(2), "FFF-FF", a.step)  # untimed: load the compiled kernel before the first figure
    if a.compare:
        print(f"{'pattern':8} {'newton':8} {'coords':>6} {'steps':>6} {'us/step':>9} {'CPU us':>9} {'iter/step':>9} "
              f"{'fact/SuperLU':>12} {'x floor':>8} {'peak tau':>12}")
        for units in (int(u) for u in a.units.split(",")):
            for pattern in a.patterns.split(","):
                compare(configure(units), pattern, a.step, a.compare)
        return
    print(f"{'pattern':8} {'N':>3} {'bodies':>6} {'coords':>6} {'step':>8} {'steps':>6} "
          f"{'wall/sim s':>10} {'iter/step':>9} {'peak tau':>9} {'ref tau':>9} {'error':>8}")
    for units in (int(u) for u in a.units.split(",")):
        study = configure(units)
        for pattern in a.patterns.split(","):
            model, res, wall, tau = run(study, pattern, a.step)
            peak = float(np.max(np.abs(tau)))
            ref_peak = np.nan if a.no_reference else float(np.max(np.abs(run(study, pattern, a.step / 4)[3])))
            sim = res.t[-1] - res.t[0]
            print(f"{pattern:8} {units:3d} {model.n_bodies:6d} {model.n_coordinates:6d} {a.step:8.1e} "
                  f"{res.stats.steps:6d} {wall / sim:10.3f} {res.stats.iterations / res.stats.steps:9.2f} "
                  f"{peak:9.5f} {ref_peak:9.5f} {abs(peak / ref_peak - 1):8.2%}", flush=True)


if __name__ == "__main__":
    main()
