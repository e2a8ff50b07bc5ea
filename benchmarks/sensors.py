"""Speed of a run's time series: its sensors read together (`evaluate_sensors`, what `to_frame` does) against
one at a time (each with its own points), for thesis patterns (prints figures; not a test).

    python benchmarks/sensors.py                       # FFR-RR and FFF-FF, 20 repeats
    python benchmarks/sensors.py --patterns RRR-RR,FFR-RR --repeat 50

Each repeat reads fresh copies of the sensors (nothing kept on them: initial offsets and body-fixed
coordinates worked out anew, as in a sweep's every configuration); the median is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)
import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism import build
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema.load import load_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def median_ms(read, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        read()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def read_times(study, ref: Reference, pattern: str, repeat: int) -> tuple[int, int, float, float]:
    """Sensors, samples, and the median [ms] of reading them together and one at a time, for one pattern's run."""
    built = build(study, pattern, reference=ref)
    model = built.model
    res = mb.simulate(model, ref.end_time, q0=mb.equilibrium(model, t=0.0).q,
                      options=mb.SolverOptions.of(study.integrator))

    def fresh():
        return [dataclasses.replace(s) for s in built.sensors]

    together = median_ms(lambda: mb.evaluate_sensors(model, fresh(), res.q, res.v, res.lam), repeat)
    alone = median_ms(lambda: [s.evaluate(model, res.q, res.v, res.lam) for s in fresh()], repeat)
    return len(built.sensors), len(res.t), together, alone


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--patterns", default="FFR-RR,FFF-FF")
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    study = load_study(STUDY)
    ref = Reference.from_schema(study.reference)
    print(f"{'pattern':8s} {'sensors':>7s} {'samples':>7s} {'together [ms]':>14s} {'one at a time [ms]':>19s}")
    for pattern in args.patterns.split(","):
        sensors, samples, together, alone = read_times(study, ref, pattern, args.repeat)
        print(f"{pattern:8s} {sensors:7d} {samples:7d} {together:14.2f} {alone:19.2f}")


if __name__ == "__main__":
    main()
