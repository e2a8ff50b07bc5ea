"""Andrews' squeezer (Hairer & Wanner's index-3 benchmark): the error of the angles at t = 0.03 s against
the step, at rho_inf = 1 and newton_tol 1e-14 (prints figures; not a test).

The reference is the same model's index-1 form integrated by scipy's DOP853 at rtol 1e-13
(tests/test_integrator.py, ``andrews_reference``), which agrees with the test set's published angles
to ~1.4e-9 rad. Prints, per step: the steps, Newton iterations per step, factorisations, wall time,
the largest angle error and its ratio to the previous step's.

    python benchmarks/andrews.py                       # h = 1e-6, 5e-7, 2.5e-7
    python benchmarks/andrews.py --steps 4e-6,2e-6,1e-6 --newton-tol 1e-9
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)
import numpy as np

from fbl_cli import multibody as mb

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_integrator import (
    ANDREWS_END,
    andrews_angles,
    andrews_reference,
    andrews_squeezer,
)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", default="1e-6,5e-7,2.5e-7")
    p.add_argument("--end", type=float, default=0.03, help="end time [s]")
    p.add_argument("--newton-tol", type=float, default=1e-14)
    p.add_argument("--rho-inf", type=float, default=1.0)
    p.add_argument("--turns", type=int, default=0, help="start every body angle this many turns up")
    a = p.parse_args()
    model = andrews_squeezer(a.turns)
    ref = andrews_angles(andrews_reference(model, a.end), a.turns)
    if a.end == 0.03 and a.turns == 0:
        print(f"reference against the test set's angles: {np.max(np.abs(ref - ANDREWS_END)):.2e} rad")
    print(f"{'step':>8} {'steps':>7} {'iter/step':>9} {'factor':>6} {'wall':>6} {'error [rad]':>11} {'ratio':>6}")
    previous = None
    for h in (float(s) for s in a.steps.split(",")):
        t0 = time.perf_counter()
        res = mb.simulate(model, a.end, step=h, rho_inf=a.rho_inf, newton_tol=a.newton_tol)
        wall = time.perf_counter() - t0
        err = float(np.max(np.abs(andrews_angles(res.q[-1], a.turns) - ref))) if res.success else np.nan
        ratio = f"{previous / err:6.2f}" if previous else ""
        print(f"{h:8.2e} {res.stats.steps:7d} {res.stats.iterations / res.stats.steps:9.2f} "
              f"{res.stats.factorizations:6d} {wall:6.1f} {err:11.3e} {ratio}"
              + ("" if res.success else f"  {res.message}"), flush=True)
        previous = err


if __name__ == "__main__":
    main()
