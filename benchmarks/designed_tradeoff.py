"""The designed controller's robustness against its speed (issue 14 item 6): delay margin against rise,
settling, overshoot and peak torque, over the motor loop's bandwidth and the lead ratio (prints a table).

Every variant runs as ``fbl control`` runs it (``run_control``: the nonlinear loop 0 -> 1.57 rad -> 0 and
the linear analysis at home, mid-move, target and the loop's own rest at the return). The delay margin
column is the smallest over the analysed poses where the loop is stable (the exact toggle trim, q = 0, is
unstable for every loop: see ``control.loop_analysis``); "min DM pose" names where it is smallest.

    python benchmarks/designed_tradeoff.py
    python benchmarks/designed_tradeoff.py --bandwidth 6 8 10 --lead 1 2
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)

from fbl_cli.control.run import run_control
from fbl_cli.schema.load import load_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandwidth", type=float, nargs="+", default=[6.0, 8.0, 10.0, 14.0, 20.0],
                        help="motor-loop bandwidths [Hz]")
    parser.add_argument("--lead", type=float, nargs="+", default=[1.0, 2.0, 5.0], help="lead ratios [-]")
    parser.add_argument("--set", nargs=2, action="append", default=[], metavar=("FIELD", "VALUE"),
                        help="another designed-controller field for every variant (e.g. derivative_filter 300)")
    args = parser.parse_args()
    study = load_study(STUDY)
    base = next(c for c in study.control.controllers if c.type == "designed")
    extra = {k: (None if v == "none" else float(v)) for k, v in args.set}
    variants = [base.model_copy(update={"name": f"bw{bw:g}_lead{lead:g}", "bandwidth": bw, "lead_ratio": lead,
                                        **extra})
                for bw in args.bandwidth for lead in args.lead]
    study = study.model_copy(update={"control": study.control.model_copy(update={"controllers": tuple(variants)})})
    t0 = time.perf_counter()
    result = run_control(study)
    wall = time.perf_counter() - t0
    rows = {m.controller: [] for m in result.loop_analysis.margins}
    for m in result.loop_analysis.margins:
        rows[m.controller].append(m)
    print(f"{'variant':16s} {'min DM [ms]':>11s} {'min DM pose':>26s} {'DM rest':>8s} {'rise1/2 [s]':>13s} "
          f"{'settle1/2 [s]':>13s} {'oversh1/2 [%]':>13s} {'peak T':>7s} {'vib [s]':>7s} status")
    for r in result.runs:
        ms = [m for m in rows.get(r.name, []) if m.stable]
        worst = min(ms, key=lambda m: m.delay_margin) if ms else None
        rest = next((m for m in rows.get(r.name, []) if m.pose.startswith("return")), None)
        g = r.metrics.get
        print(f"{r.name:16s} {1e3 * worst.delay_margin if worst else 0:11.2f} {worst.pose if worst else '-':>26s} "
              f"{(f'{1e3 * rest.delay_margin:.2f}' if rest and rest.stable else 'unst.'):>8s} "
              f"{g('step1_rise_time [s]', float('nan')):6.3f}/{g('step2_rise_time [s]', float('nan')):6.3f} "
              f"{g('step1_settling_time [s]', float('nan')):6.3f}/{g('step2_settling_time [s]', float('nan')):6.3f} "
              f"{g('step1_overshoot [%]', float('nan')):6.2f}/{g('step2_overshoot [%]', float('nan')):6.2f} "
              f"{g('peak_applied_torque [N m]', float('nan')):7.2f} {g('vibration_suppression_time [s]', float('nan')):7.3f} "
              f"{r.status}{': ' + r.reason if r.reason else ''}")
    print(f"{len(result.runs)} variants run and analysed in {wall:.0f} s")


if __name__ == "__main__":
    main()
