"""The designed controller's robustness against its speed (issue 14 item 6): per design variant the nominal
rise, settling, overshoot, peak torque and vibration time, the smallest delay margin over the analysed poses
and, with --uncertainty, the fraction of the study's uncertainty cases (corners, Monte Carlo) that stay ok and
meet every thesis target (prints a table).

Every variant runs as ``fbl control`` runs it (``run_control``: the nonlinear loop 0 -> 1.57 rad -> 0 and
the linear analysis at home, mid-move, target and the loop's own rest at the return). The delay margin
column is the smallest over the analysed poses where the loop is stable (the exact toggle trim, q = 0, is
unstable for every loop: see ``control.loop_analysis``); "min DM pose" names where it is smallest. With
--uncertainty the variants run on the cases of ``studies/thesis.yaml``'s ``control.uncertainty`` as
``fbl control --uncertainty`` runs them (``--store DIR`` keeps each case, so a re-run computes only new ones).

    python benchmarks/designed_tradeoff.py
    python benchmarks/designed_tradeoff.py --bandwidth 6 8 10 --lead 1 2
    python benchmarks/designed_tradeoff.py --bandwidth 10 --lead 5 --vary inertia_schedule false true \\
        --uncertainty both --samples 200 --jobs 2 --store /tmp/tradeoff
    python benchmarks/designed_tradeoff.py --bandwidth 10 --lead 5 --vary integral_rate 8 \
        --vary toggle_move_time none 0.12 --uncertainty both --samples 40 --jobs 2   # docs/designed_robustness.md's trade-off rows
    python benchmarks/designed_tradeoff.py --bandwidth 10 --lead 5 --vary observer_bandwidth 10 20 \
        --uncertainty both --samples 40 --jobs 2         # the disturbance-observer rows (--set observer_fade true)
    python benchmarks/designed_tradeoff.py --bandwidth 10 --lead 5 --set integral_rate 4 --set toggle_move_time 0.1 \
        --vary integral_band 0.02 0.01 --uncertainty both --samples 40 --jobs 2   # the guarded-integral rows
    python benchmarks/designed_tradeoff.py --bandwidth 10 --lead 5 --set toggle_move_time 0.1 --set integral_fade true \
        --vary integral_rate 4 8 --uncertainty both --samples 40 --jobs 2
    python benchmarks/designed_tradeoff.py --bandwidth 10 --lead 5 --set toggle_move_time 0.1 --set integral_rate 4 \
        --vary integral_limit 0.02 --uncertainty both --samples 40 --jobs 2

With --uncertainty each variant's corners and Monte Carlo cases are counted (meeting every target / ok /
failed, i.e. running away / all) and, for the cases not meeting them, how many miss each target.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)
from fbl_cli.control.run import run_control
from fbl_cli.schema.load import load_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def _value(text: str):
    """A command-line field value: none, true/false, a number, or numbers joined by commas (a pair: 0.1,0.9)."""
    low = text.lower()
    if low in ("none", "true", "false"):
        return {"none": None, "true": True, "false": False}[low]
    if "," in text:
        return tuple(float(x) for x in text.split(","))
    return float(text)


class MemoryStore:
    """A case store that keeps nothing between runs (``control.uncertainty.CaseStore``)."""

    def load(self, task):
        return None

    def save(self, task, result):
        pass


def uncertainty_fractions(study, method: str, samples: int, jobs: int, store_dir: str | None) -> tuple[dict, float]:
    """Per controller {corners: (n meeting, n), monte_carlo: (n meeting, n), ok: ...} over the study's
    uncertainty cases, and the wall time [s]."""
    from fbl_cli.control.tasks import failed_task, run_control_task
    from fbl_cli.control.uncertainty import run_uncertainty, serial_runner
    from fbl_cli.output.uncertainty_report import CaseFolder
    from fbl_cli.sweep.executors import open_runner

    spec = study.control.uncertainty.model_copy(update={
        "method": method, "samples": samples, "controllers": tuple(c.name for c in study.control.controllers)})
    study = study.model_copy(update={"control": study.control.model_copy(update={"uncertainty": spec})})
    store = CaseFolder(Path(store_dir)) if store_dir else MemoryStore()
    t0 = time.perf_counter()
    if jobs == 1:
        result = run_uncertainty(study, None, store, serial_runner)
    else:
        with open_runner("local", jobs, None, run_control_task, failed_task) as runner:
            result = run_uncertainty(study, None, store, runner)
    wall = time.perf_counter() - t0
    table = result.to_frame()
    table["good"] = (table["status"] == "ok") & table["meets_thesis_targets [-]"].astype(bool)
    table["kind"] = table["case"].str.split("-").str[0]
    out = {}
    for name, t in table.groupby("controller"):
        out[name] = {kind: (int(g["good"].sum()), len(g), int((g["status"] == "ok").sum()),
                            int((g["status"] == "failed").sum()), missed(g[~g["good"]]))
                     for kind, g in t.groupby("kind")}
    return out, wall


def missed(cases) -> str:
    """How many of these cases miss each thesis target (a step not risen or not settled misses it): e.g.
    "overshoot1 7, settling2 12, vibration 1"."""
    from fbl_cli.control.run import THESIS_TARGETS

    counts = {}
    steps = sorted({int(c[4]) for c in cases.columns if c.startswith("step") and c[4].isdigit()})
    for k in steps:
        for col, label in (("rise_time [s]", "rise"), ("settling_time [s]", "settling"), ("overshoot [%]", "overshoot")):
            values = cases[f"step{k}_{col}"]
            counts[f"{label}{k}"] = int((values.isna() | (values > THESIS_TARGETS[col])).sum())
    v = cases["vibration_suppression_time [s]"]
    counts["vibration"] = int((v.isna() | (v > THESIS_TARGETS["vibration_suppression_time [s]"])).sum())
    return ", ".join(f"{k} {n}" for k, n in counts.items() if n) or "-"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandwidth", type=float, nargs="+", default=[6.0, 8.0, 10.0, 14.0, 20.0],
                        help="motor-loop bandwidths [Hz]")
    parser.add_argument("--lead", type=float, nargs="+", default=[1.0, 2.0, 5.0], help="lead ratios [-]")
    parser.add_argument("--set", nargs=2, action="append", default=[], metavar=("FIELD", "VALUE"),
                        help="another designed-controller field for every variant (e.g. derivative_filter 300)")
    parser.add_argument("--vary", nargs="+", action="append", default=[], metavar="FIELD VALUE",
                        help="a designed-controller field and its values, one variant each (e.g. target_rise_time "
                             "0.05 0.07); repeatable: every combination")
    parser.add_argument("--uncertainty", choices=["corners", "monte_carlo", "both"],
                        help="also run every variant on the study's control.uncertainty cases")
    parser.add_argument("--samples", type=int, default=200, help="Monte Carlo cases with --uncertainty")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes with --uncertainty")
    parser.add_argument("--store", help="folder keeping each uncertainty case run (resumable)")
    parser.add_argument("--study", default=str(STUDY), help="the study (default studies/thesis.yaml)")
    args = parser.parse_args()
    study = load_study(args.study)
    base = next(c for c in study.control.controllers if c.type == "designed")
    extra = {k: _value(v) for k, v in args.set}
    axes = [("bandwidth", args.bandwidth), ("lead_ratio", args.lead)] + \
        [(v[0], [_value(x) for x in v[1:]]) for v in args.vary]
    variants = []
    for values in itertools.product(*(vals for _, vals in axes)):
        update = dict(zip((k for k, _ in axes), values))
        tag = "_".join(f"{k[:4]}{v:g}" if isinstance(v, float) else
                       f"{k[:4]}{'-'.join(f'{x:g}' for x in v)}" if isinstance(v, tuple) else f"{k[:4]}{v}"
                       for k, v in update.items())
        variants.append(base.model_copy(update={"name": tag, **update, **extra}))
    study = study.model_copy(update={"control": study.control.model_copy(update={"controllers": tuple(variants)})})
    t0 = time.perf_counter()
    result = run_control(study)
    wall = time.perf_counter() - t0
    fractions, u_wall = (uncertainty_fractions(study, args.uncertainty, args.samples, args.jobs, args.store)
                         if args.uncertainty else ({}, 0.0))
    rows = {m.controller: [] for m in result.loop_analysis.margins}
    for m in result.loop_analysis.margins:
        rows[m.controller].append(m)
    width = max(16, *(len(v.name) for v in variants))
    print(f"{'variant':{width}s} {'min DM [ms]':>11s} {'min DM pose':>26s} {'DM rest':>8s} {'rise1/2 [s]':>13s} "
          f"{'settle1/2 [s]':>13s} {'oversh1/2 [%]':>13s} {'peak T':>7s} {'vib [s]':>7s} "
          f"{'corners meet/ok/failed/n':>24s} {'MC meet/ok/failed/n':>20s} status")
    for r in result.runs:
        ms = [m for m in rows.get(r.name, []) if m.stable]
        worst = min(ms, key=lambda m: m.delay_margin) if ms else None
        rest = next((m for m in rows.get(r.name, []) if m.pose.startswith("return")), None)
        g = r.metrics.get
        f = fractions.get(r.name, {})
        corner, mc = ((f"{f[k][0]}/{f[k][2]}/{f[k][3]}/{f[k][1]}" if k in f else "-")
                      for k in ("corner", "mc"))
        print(f"{r.name:{width}s} {1e3 * worst.delay_margin if worst else 0:11.2f} "
              f"{worst.pose if worst else '-':>26s} "
              f"{(f'{1e3 * rest.delay_margin:.2f}' if rest and rest.stable else 'unst.'):>8s} "
              f"{g('step1_rise_time [s]', float('nan')):6.3f}/{g('step2_rise_time [s]', float('nan')):6.3f} "
              f"{g('step1_settling_time [s]', float('nan')):6.3f}/{g('step2_settling_time [s]', float('nan')):6.3f} "
              f"{g('step1_overshoot [%]', float('nan')):6.2f}/{g('step2_overshoot [%]', float('nan')):6.2f} "
              f"{g('peak_applied_torque [N m]', float('nan')):7.2f} "
              f"{g('vibration_suppression_time [s]', float('nan')):7.3f} {corner:>24s} {mc:>20s} "
              f"{r.status}{': ' + r.reason if r.reason else ''}")
    for name, f in fractions.items():
        for kind, v in f.items():
            print(f"{name} {kind}: targets missed by the cases not meeting them: {v[4]}")
    print(f"{len(result.runs)} variants run and analysed in {wall:.0f} s"
          + (f"; uncertainty cases in {u_wall:.0f} s" if args.uncertainty else ""))


if __name__ == "__main__":
    main()
