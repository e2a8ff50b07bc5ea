"""Can any controller of the designed structure hold the whole uncertainty family linearly? (issue 14 item 6)

The plants: the thesis six-bar linearised (``dynamics.trim.operating_point``, rotor included) at the held-motor
trims by the toggle (q = +-0.002 rad, where the loop rests after the return), mid-move and at the target, for
every corner of the set's actuator part: rotor inertia x0.5 / x1.5, torque constant x0.8 / x1.2, command filter
time constant x0.5 / x1.5, measurement delay 0 / 3 ms (16 corners; at the toggle, where the rotor is most of
the inertia the motor sees, the loop gain torque constant x nominal/true inertia spans 0.55-2.2). The
controllers: the designed structure (PD on q with the inertia schedule, the scheduled coupler PD, lead on the
command filter's nominal time constant, filtered derivatives) on a grid of toggle bandwidth, bandwidth away
from it, damping, lead ratio and derivative filter, each as its own ``linear_form`` (``Designed.retuned``: the
nominal move and feedforward, the other feedback). Per design and plant, by eigenvalues of the sampled loop
(``control.loop_analysis``): stable, the delay margin beyond the corner's delay, the 2 % settling of the linear
loop's response to a held reference step (the feedback that step adds, as ``Designed.update`` makes it in a
hold), and the dominant-pole estimate 4 / |Re s| of the slowest closed-loop pole that is not the plant's own (a
pole within ``OWN`` of an open-loop plant pole: a structural mode the loop does not move). The settling is
judged against a budget per pose: the larger of the 0.2 s target less the shaped move (what is left after the
move arrives) and the default's own on the nominal plant (at the toggle the linear step excites the coupler's
slow mode, which the shaped move does not: 0.27 s linearly, 0.17 s in the nonlinear run). Printed: how many
designs hold every plant stable with >= 5 ms more delay and within the budget; the default; the Pareto front
of the designs stable on every plant (worst delay margin against worst settling ratio); the unstable designs
with the fewest unstable plants. Not in the family: the payload, E and the r1 spring (they move the toggle's
loop little; the uncertainty runs have them).

    python benchmarks/designed_feasibility.py                       # the default grid
    python benchmarks/designed_feasibility.py --bandwidth 4 6 8 10 --damping 0.5 0.8 --lead 1 3 5 --filter 300 600
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from pathlib import Path

import numpy as np

import fbl_cli.cli  # noqa: F401  (the fbl command's environment: single-threaded BLAS, set before numpy loads)

STUDY = Path(__file__).resolve().parents[1] / "studies" / "thesis.yaml"
OWN = 0.02  # [-] a closed-loop pole within this relative distance of an open-loop plant pole is the plant's own
CAP = 0.012  # [s] the delay margin is searched up to this (printed as at least it)
CORNERS = {"rotor": (0.5, 1.5), "torque_constant": (0.8, 1.2), "filter": (0.5, 1.5), "delay": (0.0, 0.003)}


def family(study, poses: dict[str, float], names: tuple[str, ...]):
    """{(pose, rotor factor): (A, B, C, angle)} of the plant trimmed at each pose with the rotor scaled."""
    from fbl_cli.dynamics.trim import operating_point

    jr = study.motor.reflected_inertia()
    out = {}
    for label, q in poses.items():
        for f in CORNERS["rotor"] + (1.0,):
            op = operating_point(study, study.pattern, q, list(names), f * jr)
            if not op.success:
                raise SystemExit(f"{label} (q = {q}): trim failed: {op.message}")
            out[label, f] = op.linear.state_matrices()[:3] + (q,)
    return out


def step_settling(Phi: np.ndarray, drive: np.ndarray, output: np.ndarray, sample_time: float,
                  horizon: float = 1.0) -> float:
    """2 % settling time [s] of ``output . x`` for the sampled loop x+ = Phi x + drive[k] from rest (``drive``:
    (samples, states)), about its final value (the last sample of ``horizon``); inf if it has not settled."""
    x, y = np.zeros(Phi.shape[0]), []
    for k in range(round(horizon / sample_time)):
        y.append(output @ x)
        x = Phi @ x + drive[min(k, len(drive) - 1)]
    y = np.array(y)
    final = y[-1]
    outside = np.flatnonzero(np.abs(y - final) > 0.02 * abs(final))
    if outside.size and outside[-1] >= len(y) - 2:
        return math.inf
    return (outside[-1] + 1) * sample_time if outside.size else 0.0


def reference_drive(ctl, q: float, weights: np.ndarray, n_plant: int, n_ctl: int, B: np.ndarray,
                    samples: int) -> np.ndarray:
    """The sampled loop's input over ``samples`` for a held step of the reference by 1 rad at pose q: the feedback
    the step adds to the command (the lead on Kp + w coupler_gain theta2'(q), the rates' references staying zero,
    as ``Designed.update`` does in a hold), entering where the command does (the delay line included)."""
    kp, _ = ctl.motor_gains(q)
    w = ctl.coupler_weight(q)
    slope = float(ctl.tables.slope("coupler_angle", q))
    lead = ctl.lead.state_space()
    x, u = np.zeros(lead.n_states), []
    c = kp + w * ctl.spec.coupler_gain * slope
    for _ in range(samples):
        u.append(float((lead.C @ x)[0] + lead.D[0, 0] * c))
        x = lead.A @ x + lead.B[:, 0] * c
    L = len(weights) - 1
    drive = np.zeros((samples, n_plant + n_ctl + L))
    drive[:, :n_plant] = weights[0] * np.outer(u, B[:, 0])
    if L:
        drive[:, n_plant + n_ctl] = u
    return drive


def scaled(K, gain: float, gravity_slope: float):
    """A linear form whose feedback is divided by ``gain`` (a frozen loop-gain estimate), its gravity compensation's
    slope on q not (as ``Designed.linear_form`` with ``gain_window``)."""
    from fbl_cli.control.lti import Discrete

    G = np.array([[gravity_slope, 0.0]])
    return Discrete(K.A, K.B, K.C / gain, (K.D - G) / gain + G)


def mechanism_gain(ctl, q: float):
    """(torque constant factor, rotor factor) -> the loop gain the estimate measures: the plant's acceleration per the
    rigid model's at q, Kt J(q)/(J(q) + (rotor factor - 1) J_rotor), J(q) the rigid mechanism's with the rotor."""
    J = float(ctl.tables.at("inertia", q)) + ctl.rotor
    return lambda f_k, f_r: f_k * J / (J + (f_r - 1) * ctl.rotor)


def worst_case(ctl, plants: dict, tau: float, sample_time: float, corners, nominal: dict | None = None,
               cap: float = CAP, estimate=None) -> dict:
    """Over every pose and corner: the unstable ones, the smallest delay margin [s] (over the stable ones, searched
    up to ``cap``), the largest reference-step settling time of the linear loop as a ratio to ``nominal`` (pose
    label -> settling [s]; default 1 s) and the largest dominant-pole estimate 4/|Re s| [s], each with where it is;
    ``settling_time``: pose label -> the largest settling [s] there. ``estimate``: (torque constant factor, rotor
    factor) -> a frozen loop-gain estimate the feedback is divided by (``mechanism_gain``), or None."""
    from fbl_cli.control.controllers import gravity_slope
    from fbl_cli.control.loop_analysis import (
        closed_loop_matrix,
        delay_margin,
        loop_delays,
        sampled_plant,
    )

    out = {"unstable": [], "delay_margin": (math.inf, ""), "settling": (0.0, ""), "dominant": (0.0, ""),
           "settling_time": {}}
    forms = {}
    for (label, f_r), (A, B, C, q) in plants.items():
        if q not in forms:
            forms[q] = ctl.linear_form(q)
        for f_k, f_tau, delay in corners:
            g = 1.0 if estimate is None else estimate(f_k, f_r)
            K = forms[q] if g == 1.0 else scaled(forms[q], g, gravity_slope(ctl.spec.gravity_compensation, ctl.study,
                                                                               ctl.tables, q))
            P = sampled_plant(A, B, C, sample_time, f_tau * tau, f_k).plant
            w = loop_delays(delay, False, sample_time)
            Phi = closed_loop_matrix(P, K, w)
            z = np.linalg.eigvals(Phi)
            where = f"{label} rotor x{f_r:g} Kt x{f_k:g} tau x{f_tau:g} {1e3 * delay:g} ms"
            if np.max(np.abs(z)) >= 1.0:
                out["unstable"].append(where)
                continue
            own = np.linalg.eigvals(P.A)
            s = np.log(z[np.abs(z) > 1e-12].astype(complex)) / sample_time
            s_own = np.log(own[np.abs(own) > 1e-12].astype(complex)) / sample_time
            moved = [p for p in s if np.min(np.abs(s_own - p)) > OWN * max(abs(p), 1.0)]
            slowest = max((p.real for p in moved), default=-math.inf)
            if 4 / -slowest > out["dominant"][0]:
                out["dominant"] = (4 / -slowest, where)
            samples = round(1.0 / sample_time)
            drive = reference_drive(ctl, q, w, P.n_states, K.n_states, P.B, samples) / g
            output = np.zeros(Phi.shape[0])
            output[:P.n_states] = P.C[0]
            ts = step_settling(Phi, drive, output, sample_time)
            out["settling_time"][label] = max(out["settling_time"].get(label, 0.0), ts)
            ratio = ts / (nominal or {}).get(label, 1.0)
            if ratio > out["settling"][0]:
                out["settling"] = (ratio, where)
            m = delay_margin(P, K, w, sample_time, cap)
            if m < out["delay_margin"][0]:
                out["delay_margin"] = (m, where)
    return out


def pareto(rows):
    """The designs no other beats on both the worst delay margin (larger) and the worst settling ratio (smaller)."""
    front = []
    for key, r in sorted(rows, key=lambda kr: (-kr[1]["delay_margin"][0], kr[1]["settling"][0])):
        if not front or r["settling"][0] < front[-1][1]["settling"][0]:
            front.append((key, r))
    return front


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandwidth", type=float, nargs="+", default=[4.0, 5.0, 6.0, 8.0, 10.0],
                        help="the motor loop's natural frequency at the toggle [Hz] (toggle_bandwidth)")
    parser.add_argument("--away", type=float, nargs="+", default=[10.0],
                        help="its natural frequency away from the toggle [Hz] (bandwidth)")
    parser.add_argument("--damping", type=float, nargs="+", default=[0.5, 0.7, 0.9], help="damping ratios [-]")
    parser.add_argument("--lead", type=float, nargs="+", default=[1.0, 3.0, 5.0], help="lead ratios [-]")
    parser.add_argument("--filter", type=float, nargs="+", default=[300.0, 600.0, 1200.0],
                        help="derivative filter coefficients [1/s]")
    parser.add_argument("--estimate", action="store_true",
                        help="each corner's feedback divided by the loop gain an exact estimate from the first move "
                             "would give (the mechanism's at mid-move: mechanism_gain), as gain_window does")
    parser.add_argument("--show", type=int, default=8, help="designs printed (besides the Pareto front)")
    args = parser.parse_args()

    from fbl_cli.control.run import NominalSetup, with_sample_time
    from fbl_cli.schema.load import load_study

    study = load_study(STUDY)
    base_spec = with_sample_time(next(c for c in study.control.controllers if c.type == "designed"), study)
    base = NominalSetup.of(study, study.pattern).controller(base_spec)
    target = study.control.steps[0].target
    poses = {"toggle +": 0.002, "toggle -": -0.002, "mid-move": 0.5 * target, "target": target}
    t0 = time.perf_counter()
    plants = family(study, poses, base.measures)
    corner_plants = {k: v for k, v in plants.items() if k[1] != 1.0}
    nominal_plants = {k: v for k, v in plants.items() if k[1] == 1.0}
    corners = list(itertools.product(CORNERS["torque_constant"], CORNERS["filter"], CORNERS["delay"]))
    tau, Ts = base.lead_time, base.sample_time
    estimate = mechanism_gain(base, poses["mid-move"]) if args.estimate else None
    own = worst_case(base, nominal_plants, tau, Ts, [(1.0, 1.0, 0.0)])["settling_time"]
    budget = 0.2 - base.move_time  # [s] the thesis's settling less the shaped move
    reference = {k: max(v, budget) for k, v in own.items()}
    rows = []
    for bw, away, zeta, lead, n in itertools.product(args.bandwidth, args.away, args.damping, args.lead, args.filter):
        spec = base_spec.model_copy(update={"toggle_bandwidth": bw, "bandwidth": away, "damping_ratio": zeta,
                                            "lead_ratio": lead, "derivative_filter": n})
        rows.append(((bw, away, zeta, lead, n), worst_case(base.retuned(spec), corner_plants, tau, Ts, corners,
                                                            reference, estimate=estimate)))
    default = worst_case(base, corner_plants, tau, Ts, corners, reference, estimate=estimate)
    wall = time.perf_counter() - t0
    n_cases = len(corner_plants) * len(corners)
    ok = [r for r in rows if not r[1]["unstable"] and r[1]["delay_margin"][0] >= 0.005 and r[1]["settling"][0] <= 1]
    print(f"{len(rows)} designs x {n_cases} plants ({len(poses)} poses x {n_cases // len(poses)} corners) in "
          f"{wall:.0f} s. The default's reference-step settling of the linear loop on the nominal plant: "
          + ", ".join(f"{k} {v:.3f} s" for k, v in own.items()) + f"; the settling ratio is to the larger of that "
          f"and the 0.2 s target less the move ({budget:.3f} s)")
    print(f"{len(ok)} designs hold every plant stable with >= 5 ms more delay and a settling ratio <= 1")
    head = f"{'toggle bw':>9s} {'bw':>4s} {'zeta':>4s} {'lead':>4s} {'N':>5s}"
    print(f"{head} {'unstable':>8s} {'min DM [ms]':>11s} {'max Ts ratio':>12s} {'max 4/|s| [s]':>13s}  "
          f"where (min DM; max Ts ratio)")

    def line(key, r):
        (dm, dw), (ts, tw), (td, _) = r["delay_margin"], r["settling"], r["dominant"]
        label = "default" if key is None else f"{key[0]:9g} {key[1]:4g} {key[2]:4g} {key[3]:4g} {key[4]:5g}"
        dm_text = f"{'>=' if dm >= CAP else ''}{1e3 * dm:.2f}" if r["delay_margin"][1] else "-"
        print(f"{label:>{len(head)}s} {len(r['unstable']):8d} {dm_text:>11s} {ts:12.2f} {td:13.3f}  {dw}; {tw}")
        if r["unstable"]:
            print(f"{'':{len(head)}s} unstable: {r['unstable'][0]}" + (f" and {len(r['unstable']) - 1} more"
                                                                     if len(r["unstable"]) > 1 else ""))

    line(None, default)
    stable = [(k, r) for k, r in rows if not r["unstable"]]
    print(f"{len(stable)} of {len(rows)} designs stable at every pose and corner; their Pareto front "
          f"(worst delay margin against worst settling ratio):")
    for key, r in pareto(stable):
        line(key, r)
    unstable = sorted((kr for kr in rows if kr[1]["unstable"]), key=lambda kr: len(kr[1]["unstable"]))
    if unstable[:args.show]:
        print("the unstable designs with the fewest unstable plants:")
        for key, r in unstable[:args.show]:
            line(key, r)


if __name__ == "__main__":
    main()
