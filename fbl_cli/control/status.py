"""The honest status of one closed-loop run (issue 14 item 4, issue 16 item 2).

- ``ok``: the run reached its end bounded, every step settled (2 % band) by the end of its hold, the
  four-bar ends on the assembly branch it started on, the last hold shows neither a limit cycle nor
  growth, and the command was saturated for at most ``SATURATION_FRACTION`` of the run.
- ``degraded``: the run reached its end bounded but one of those fails; ``reason`` says which.
- ``failed``: the run ran away (a sensor left its bound) or diverged; the metrics up to there are kept.
- ``error``: the run could not be done (a design that raised); no time series.

A status is a judgement of the run, not of the thesis targets (``meets_thesis_targets [-]`` is that).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

SATURATION_FRACTION = 0.10  # [-]: saturated for more than this fraction of the run is degraded
TAIL_FRACTION = 0.25  # [-]: the last hold's final quarter is where a limit cycle or growth is looked for
LIMIT_CYCLE_TORQUE = 0.05  # [-]: torque peak-to-peak there above this fraction of the limit is a limit cycle
GROWTH_RATIO = 2.0  # [-]: the tail's largest |q - target| over the previous quarter's, above the band, is growth

STATUSES = ("ok", "degraded", "failed", "error")


def last_hold_findings(frame: pd.DataFrame, hold_start: float, target: float, step_size: float,
                       limit: float, band: float = 0.02) -> list[str]:
    """A limit cycle (torque peak-to-peak above LIMIT_CYCLE_TORQUE of the limit in the final quarter of the
    last hold) or growth (|q - target| there above the band and GROWTH_RATIO times the quarter before)."""
    t = frame["time [s]"].to_numpy(float)
    if len(t) < 8 or t[-1] <= hold_start:
        return []
    q = frame["motor_angle [rad]"].to_numpy(float)
    u = frame["applied_torque [N m]"].to_numpy(float)
    span = t[-1] - hold_start
    tail = t >= t[-1] - TAIL_FRACTION * span
    before = (t >= t[-1] - 2 * TAIL_FRACTION * span) & ~tail
    out = []
    if np.count_nonzero(tail) >= 2:
        p2p = float(np.ptp(u[tail]))
        if p2p > LIMIT_CYCLE_TORQUE * limit:
            out.append(f"limit cycle in the last hold: torque {p2p:.3g} N m peak-to-peak over its last "
                       f"{TAIL_FRACTION * span:.3g} s (> {LIMIT_CYCLE_TORQUE:.0%} of the {limit:.3g} N m limit)")
        dev_tail = float(np.max(np.abs(q[tail] - target)))
        dev_before = float(np.max(np.abs(q[before] - target))) if np.any(before) else 0.0
        if dev_tail > band * abs(step_size) and dev_tail > GROWTH_RATIO * dev_before:
            out.append(f"growth in the last hold: |q - target| {dev_tail:.3g} rad at the end against "
                       f"{dev_before:.3g} rad before")
    return out


def judge(ran: bool, message: str, frame: pd.DataFrame, metrics: dict, steps, duration: float,
          limit: float) -> tuple[str, str]:
    """(status, reason) of one run; ``ran``: it reached the end of the run bounded."""
    if frame is None or frame.empty:
        return "error", message
    if not ran:
        return "failed", message
    reasons = []
    for k, s in enumerate(steps, start=1):
        if not metrics.get(f"step{k}_settled [-]", False):
            reasons.append(f"step {k} not settled (2 % band) by the end of its hold")
    if not metrics.get("right_branch [-]", True):
        reasons.append(f"branch lost: the coupler ends {metrics['coupler_branch_error [rad]']:+.3g} rad "
                       "from its angle on the home branch")
    start = steps[-2].target if len(steps) > 1 else 0.0
    reasons += last_hold_findings(frame, steps[-1].at, steps[-1].target, steps[-1].target - start, limit)
    sat = float(metrics.get("time_saturated [s]", 0.0) or 0.0)
    if sat > SATURATION_FRACTION * duration:
        reasons.append(f"saturated {sat:.3g} s, more than {SATURATION_FRACTION:.0%} of the {duration:g} s run")
    if reasons:
        return "degraded", "; ".join(reasons)
    return "ok", message

