"""IFToMM benchmark A02, the N-four-bar: accuracy against the exact motion and cost, per step (not a test).

N four-bar windows of 2N + 1 unit bars (1 m, 1 kg) under gravity, cranks vertical at the start
and B0 moving at 1 m/s; every time the cranks are horizontal all bars align and the N + 1 loops'
constraints are redundant (singular). All cranks share one angle, so the exact motion is the 1-DOF
ODE in tests/test_integrator.py, integrated here by scipy at rtol 1e-12. Prints, per step: the
model size, steps, Newton iterations per step, factorisations, wall time, and the largest and
final error of the x coordinate of B0.

    python benchmarks/nfourbar.py                          # N = 40 for 20 s (the library's case)
    python benchmarks/nfourbar.py --windows 2 --end 10 --steps 2e-3,1e-3,5e-4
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
from test_integrator import nfourbar, nfourbar_b0x  # noqa: E402  (the reference problem, defined once)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--windows", type=int, default=40, help="number of four-bar windows N")
    p.add_argument("--end", type=float, default=20.0, help="end time [s]")
    p.add_argument("--steps", default="2e-3,1e-3,5e-4", help="integration steps [s], comma separated")
    p.add_argument("--rho", type=float, default=0.6, help="rho_inf")
    a = p.parse_args()
    m, q0, v0 = nfourbar(a.windows)
    mb.simulate(m, 0.01, step=1e-3, q0=q0, v0=v0)  # untimed: load the compiled kernel first
    print(f"A02, N = {a.windows}: {m.n_bodies} bodies, {m.n_coordinates} coordinates, {m.n_constraints} "
          f"constraints, {a.end:g} s, rho_inf {a.rho}")
    print(f"{'step':>8} {'steps':>6} {'iter/step':>9} {'factor.':>7} {'wall [s]':>8} {'max err [m]':>11} "
          f"{'end err [m]':>11}  status")
    for step in (float(s) for s in a.steps.split(",")):
        t0 = time.perf_counter()
        res = mb.simulate(m, a.end, step=step, q0=q0, v0=v0, rho_inf=a.rho)
        wall = time.perf_counter() - t0
        err = np.abs(res.q[:, 0] + 0.5 * np.cos(res.q[:, 2]) - nfourbar_b0x(a.windows, res.t))
        status = "ok" if res.success else f"FAILED at t = {res.t[-1]:.3f} s: {res.message}"
        print(f"{step:8.1e} {res.stats.steps:6d} {res.stats.iterations / max(res.stats.steps, 1):9.2f} "
              f"{res.stats.factorizations:7d} {wall:8.2f} {np.max(err):11.3e} {err[-1]:11.3e}  {status}", flush=True)


if __name__ == "__main__":
    main()
