"""LPM against finite-element links on the thesis motion: peak torque, coupler deflection, cost (prints figures).

For each pattern (default FFR-RR and FFF-FF) and each discretisation, every flexible link gets the same
count (LPM units or beam elements; r1 takes half on each of its halves) over a doubling series. For each
run: the peak driving torque, the coupler's peak deflection from its chord (``peak_deflection_b``), the wall
time of the inverse dynamics (the thesis motion 0 -> 1.57 rad -> 0, 2 s; integration, trim and metrics in
this one process) and seconds per simulated second. Then, per discretisation, the smallest count whose
torque and deflection are within 1 % of the finest run of the same discretisation (its own converged value),
and the cost at that count: which one to sweep with at equal accuracy. Finally the two finest runs against
each other (the FE links stretch, the LPM's are axially rigid).

    python benchmarks/fe_vs_lpm.py
    python benchmarks/fe_vs_lpm.py --patterns FFR-RR --counts 4 8 16
    python benchmarks/fe_vs_lpm.py --counts 8 --axial-scale 10
    python benchmarks/fe_vs_lpm.py --ranking RUN_DIR/summary.csv --study STUDY

``--ranking`` compares the two rankings of a sweep run with the link model as an axis (every link's, zipped:
``fbl sweep STUDY --patterns .. --grid links.a.model=lpm,fe .. --grid links.r1.model=lpm,fe --combine zip``):
each discretisation's configurations are ranked alone with the study's weights, then Kendall's tau of the
two rankings over the patterns both ranked, and every pattern whose rank changes.

Measured (2-core machine shared with other jobs, nice 10; wall times are noisy to ~30 %), FE with the default
consistent element mass (``--mass-matrix consistent``), 2026-12-20:

    pattern  model  count  peak torque [N m]  coupler deflection [um]  s per simulated s
    FFR-RR   lpm     4/8/16/32  0.8327/0.8850/0.8899/0.8894  28.56/29.73/30.03/30.10  1.37/0.57/0.73/1.06
    FFR-RR   fe      4/8/16/32  0.9363/0.9363/0.9363/0.9363  30.37/30.37/30.37/30.37  7.5/8.3/12.0/19.5
    FFF-FF   lpm     4/8/16/32  0.8241/0.8675/0.8881/0.8915  28.53/29.70/30.00/30.07  0.49/0.76/1.28/2.42
    FFF-FF   fe      4/8/16/32  1.0952/1.0955/1.0955/1.0956  30.94/30.94/30.94/30.94  8.0/10.8/10.7/18.0

For 1 % of its own finest run: the LPM needs 16 per link (0.73 and 1.28 s per simulated s), FE 4 (7.5 and
8.0 s per simulated s; within 0.03 % of its finest already): the FE model costs 6-10x more at equal accuracy
(it runs through the numpy residual; the compiled kernel has no beam elements). The finest FE against the
finest LPM: peak torque +5.3 % (FFR-RR) and +22.9 % (FFF-FF), coupler deflection +0.9 % and +2.9 %.
With --axial-scale 10 at 8 elements FE gives 0.8950 (FFR-RR, +0.6 %) and 0.9025 N m (FFF-FF, +1.2 %; lumped
mass: +1.4 % and +2.6 %): the gap is the FE links' axial compliance, which the LPM does not model (EA / L of a
link, 3e7-5e7 N/m, is of the order of the r1 spring's 1e7 N/m at the toggle).

With the lumped element mass (``--mass-matrix lumped``, measured before the consistent mass, same machine):

    FFR-RR   fe      4/8/16/32  0.9538/0.9423/0.9379/0.9367  30.53/30.42/30.38/30.37  4.6/6.8/7.7/9.7
    FFF-FF   fe      4/8/16/32  1.1250/1.0903/1.0931/1.0950  31.45/31.01/30.96/30.94  8.5/8.1/6.5/21.4

it needs 8 elements for 1 % and converges to the same values (the finest runs agree to 0.05 % in torque,
0.01 % in deflection): the consistent mass needs at most half the elements (4 is the coarsest count tried).

The thesis sweep (32 patterns x lpm/fe zipped over the five links, fe at 10 elements; 401 s with -j 1 with the
lumped mass on an idle machine, 688 s with the consistent mass on the loaded one): Kendall tau 0.976 with
either mass, the same moves; ten patterns move by one or two places (FFF-FF 11 -> 13, FFR-RR 27 -> 28, RRR-RR 22 -> 20:
an all-rigid pattern has the same metrics in both, its rank moves with the others' scores).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)

from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.mechanism.fe import with_link_model
from fbl_cli.schema import LINK_NAMES, Study
from fbl_cli.schema.load import load_study

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"


def _bending(link) -> float:
    """The link's EI before its stiffness_scale (which applies on top of bending_stiffness)."""
    return link.flexural_rigidity() / link.stiffness_scale


def with_count(study: Study, count: int, axial_scale: float = 1.0, mass_matrix: str = "consistent") -> Study:
    """Every link with ``count`` LPM units and ``count`` elements (their ``mass_matrix``), its E (so EA) times
    ``axial_scale``, EI kept."""
    links = {n: getattr(study.links, n).model_copy(update={
        "lpm_units": count, "elements": count, "youngs_modulus": axial_scale * getattr(study.links, n).youngs_modulus,
        "bending_stiffness": _bending(getattr(study.links, n)), "mass_matrix": mass_matrix}) for n in LINK_NAMES}
    return study.model_copy(update={"links": study.links.model_copy(update=links)})


def run(study: Study, pattern: str, model: str, count: int, axial_scale: float = 1.0,
        mass_matrix: str = "consistent") -> dict:
    """Peak torque [N m], coupler peak deflection [m], wall time [s] and s per simulated s of one run."""
    st = with_link_model(with_count(study, count, axial_scale, mass_matrix), model)
    start = time.perf_counter()
    res = run_inverse_dynamics(st, pattern)
    wall = time.perf_counter() - start
    if not res.success:
        return {"count": count, "failed": res.message}
    simulated = float(res.frame["time [s]"].iloc[-1] - res.frame["time [s]"].iloc[0])
    return {"count": count, "torque": res.metrics["peak_torque [N m]"],
            "deflection": res.metrics.get("peak_deflection_b [m]", float("nan")), "wall": wall,
            "per_second": wall / simulated}


def needed(rows: list[dict], tolerance: float = 0.01) -> dict | None:
    """The coarsest run within ``tolerance`` of the finest in torque and deflection (None: not reached)."""
    good = [r for r in rows if "failed" not in r]
    if len(good) < 2:
        return None
    best = good[-1]
    for r in good[:-1]:
        if all(abs(r[k] / best[k] - 1) <= tolerance for k in ("torque", "deflection")):
            return r
    return None


def compare_rankings(summary: Path, study: Study) -> None:
    """Print Kendall's tau between the LPM and the FE ranking of a sweep summary, and the rank changes."""
    import pandas as pd
    from scipy.stats import kendalltau

    from fbl_cli.schema import Sweep
    from fbl_cli.sweep.ranking import rank

    table = pd.read_csv(summary)
    columns = [f"links.{n}.model [-]" for n in LINK_NAMES]
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise SystemExit(f"{summary}: no column {missing[0]!r}: sweep every link's model (see --help)")
    weights = (study.sweep or Sweep()).ranking
    ranks = {}
    for model in ("lpm", "fe"):
        rows = table[(table[columns] == model).all(axis=1) & (table["status"] == "ok")].set_index("pattern")
        ranking = rank(rows, weights)
        ranks[model] = pd.Series(ranking.rank, index=ranking.index) if ranking.success else pd.Series(dtype=int)
        print(f"{model}: {ranking.message}")
    both = ranks["lpm"].index.intersection(ranks["fe"].index)
    if len(both) < 2:
        print("fewer than two patterns ranked in both: no rank correlation")
        return
    tau = kendalltau(ranks["lpm"][both], ranks["fe"][both]).statistic
    print(f"Kendall tau (lpm vs fe, {len(both)} patterns): {tau:.3f}")
    for pattern in both:
        a, b = int(ranks["lpm"][pattern]), int(ranks["fe"][pattern])
        if a != b:
            print(f"  {pattern}: rank {a} (lpm) -> {b} (fe)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--patterns", nargs="+", default=["FFR-RR", "FFF-FF"])
    parser.add_argument("--counts", nargs="+", type=int, default=[4, 8, 16, 32])
    parser.add_argument("--axial-scale", type=float, default=1.0,
                        help="multiply every link's E (so the FE links' EA) by this, EI kept: how much of the "
                             "FE-LPM difference is the FE links' axial compliance (the LPM's links are rigid axially)")
    parser.add_argument("--mass-matrix", choices=["consistent", "lumped"], default="consistent",
                        help="the FE links' element mass (the LPM's is lumped by construction)")
    parser.add_argument("--models", nargs="+", choices=["lpm", "fe"], default=["lpm", "fe"])
    parser.add_argument("--ranking", type=Path, default=None, metavar="SUMMARY",
                        help="compare the LPM and FE rankings of this sweep summary.csv instead (see above)")
    parser.add_argument("--study", type=Path, default=STUDY, help="the study (its ranking weights)")
    args = parser.parse_args()
    study = load_study(args.study)
    if args.ranking is not None:
        return compare_rankings(args.ranking, study)
    for pattern in args.patterns:
        finest = {}
        for model in args.models:
            rows = []
            for count in args.counts:
                r = run(study, pattern, model, count, args.axial_scale, args.mass_matrix)
                rows.append(r)
                if "failed" in r:
                    print(f"{pattern} {model:3} {count:3}: failed: {r['failed']}", flush=True)
                    continue
                print(f"{pattern} {model:3} {count:3}: peak torque {r['torque']:.5f} N m, coupler deflection "
                      f"{r['deflection'] * 1e6:.3f} um, {r['wall']:.1f} s wall, {r['per_second']:.2f} s per "
                      "simulated s", flush=True)
            n = needed(rows)
            finest[model] = next((r for r in reversed(rows) if "failed" not in r), None)
            if n is None:
                print(f"{pattern} {model:3}: 1 % of its finest run not reached below {args.counts[-1]}")
            else:
                print(f"{pattern} {model:3}: {n['count']} per link for 1 % of its finest run "
                      f"({n['per_second']:.2f} s per simulated s)")
        lpm, fe = finest.get("lpm"), finest.get("fe")
        if lpm and fe:
            print(f"{pattern} finest fe / lpm - 1: peak torque {fe['torque'] / lpm['torque'] - 1:+.2%}, "
                  f"coupler deflection {fe['deflection'] / lpm['deflection'] - 1:+.2%}")


if __name__ == "__main__":
    main()
