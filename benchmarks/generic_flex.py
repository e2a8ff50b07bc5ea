"""Cost of generic studies with flexible links beside the thesis six-bar, per step and body (prints figures; not a test).

The same integrator runs both; what differs is the model, so the figures to compare are the wall time of
one step and of one step per body (a small model pays mostly the per-step overhead). Each run: the study's reference, its own integrator step, timed after the start
equilibrium (as ``benchmarks/simulate.py`` times the six-bar).

    python benchmarks/generic_flex.py                  # slider-crank (RF, 8 and 16 units), arm, thesis FFF-FF
"""

from __future__ import annotations

import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)

from fbl_cli import multibody as mb
from fbl_cli.mechanism import build
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema.load import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def with_units(study, link: str, units: int):
    """The generic study with link ``link`` at ``units`` LPM units."""
    links = tuple(x.model_copy(update={"lpm_units": units}) if x.name == link else x for x in study.mechanism.links)
    return study.model_copy(update={"mechanism": study.mechanism.model_copy(update={"links": links})})


def timed(study, pattern: str | None = None, end: float | None = None):
    """(bodies, steps, wall time [s]) of the study's inverse-dynamics integration, to ``end`` [s] if given."""
    ref = Reference.from_schema(study.reference)
    built = build(study, pattern, reference=ref)
    start = mb.equilibrium(built.model)
    t0 = time.perf_counter()
    res = mb.simulate(built.model, end or ref.end_time, step=study.integrator.step, q0=start.q,
                      rho_inf=study.integrator.rho_inf)
    return built.model.n_bodies, res.stats.steps, time.perf_counter() - t0


def main():
    slider = load_study(STUDIES / "slider_crank_flexible.yaml")
    cases = [("slider_crank RF, rod 8 units", with_units(slider, "rod", 8), None, None),
             ("slider_crank RF, rod 16 units", with_units(slider, "rod", 16), None, None),
             ("flexible_arm F, 10 units", load_study(STUDIES / "flexible_arm.yaml"), None, None),
             ("thesis FFF-FF, 10 units", load_study(STUDIES / "thesis.yaml"), "FFF-FF", 0.5)]
    timed(*cases[0][1:])  # untimed: load the compiled kernel before the first figure
    print(f"{'model':32} {'bodies':>6} {'steps':>6} {'wall [s]':>9} {'us/step':>8} {'us/step/body':>13}")
    for name, study, pattern, end in cases:
        bodies, steps, wall = timed(study, pattern, end)
        print(f"{name:32} {bodies:6d} {steps:6d} {wall:9.2f} {1e6 * wall / steps:8.0f} "
              f"{1e6 * wall / steps / bodies:13.2f}", flush=True)


if __name__ == "__main__":
    main()
