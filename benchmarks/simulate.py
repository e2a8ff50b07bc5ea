"""Speed and accuracy of `fbl simulate`'s inverse dynamics (prints figures; not a test).

For each pattern and LPM discretisation: bodies, coordinates, step, steps, wall time per
simulated second, peak driving torque and its error against a run with a 4x smaller step.
Motion: the thesis study's quintic quarter-turn in 0.5 s, then 0.5 s of hold.

    python benchmarks/simulate.py                      # RRR-RR, FFF-RR, FFF-FF at N = 10, 20, 40
    python benchmarks/simulate.py --units 20 --patterns FFF-RR --step 5e-4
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


def run(study, pattern: str, step: float):
    """Wall time of the integration alone (the start equilibrium is computed before the clock)."""
    ref = Reference.from_schema(study.reference)
    built = build(study, pattern, reference=ref)
    start = mb.equilibrium(built.model)
    tau = mb.DriverLoad("tau", driver="motor")
    t0 = time.perf_counter()
    res = mb.simulate(built.model, ref.end_time, step=step, q0=start.q, rho_inf=study.integrator.rho_inf)
    wall = time.perf_counter() - t0
    return built.model, res, wall, float(np.max(np.abs(res.sensor(built.model, tau))))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--patterns", default="RRR-RR,FFF-RR,FFF-FF")
    p.add_argument("--units", default="10,20,40")
    p.add_argument("--step", type=float, default=7e-4, help="integration step [s]")
    p.add_argument("--no-reference", action="store_true", help="skip the small-step reference runs")
    a = p.parse_args()
    run(configure(2), "FFF-FF", a.step)  # untimed: load the compiled kernel before the first figure
    print(f"{'pattern':8} {'N':>3} {'bodies':>6} {'coords':>6} {'step':>8} {'steps':>6} "
          f"{'wall/sim s':>10} {'iter/step':>9} {'peak tau':>9} {'ref tau':>9} {'error':>8}")
    for units in (int(u) for u in a.units.split(",")):
        study = configure(units)
        for pattern in a.patterns.split(","):
            model, res, wall, peak = run(study, pattern, a.step)
            ref_peak = np.nan if a.no_reference else run(study, pattern, a.step / 4)[3]
            sim = res.t[-1] - res.t[0]
            print(f"{pattern:8} {units:3d} {model.n_bodies:6d} {model.n_coordinates:6d} {a.step:8.1e} "
                  f"{res.stats.steps:6d} {wall / sim:10.3f} {res.stats.iterations / res.stats.steps:9.2f} "
                  f"{peak:9.5f} {ref_peak:9.5f} {abs(peak / ref_peak - 1):8.2%}", flush=True)


if __name__ == "__main__":
    main()
