"""Closed-loop step-response metrics: pure functions of sampled (t, y) arrays.

Crossing times are found by linear interpolation between samples. A quantity the record
cannot show (a 90 % level never reached, a band never re-entered for good) is reported with
its flag False and the time nan, never as a number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbl_cli.dynamics.metrics import time_above


@dataclass(frozen=True)
class Step:
    """One step of a reference: at ``time`` [s] it changes from ``start`` to ``target``."""

    time: float
    start: float
    target: float


def step_segments(t: np.ndarray, r: np.ndarray, tol: float = 0.0) -> list[Step]:
    """The steps of a piecewise-constant reference r(t), in time order.

    A step is a run of consecutive samples whose value changes by more than ``tol``: it starts
    at the first sample with a new value and goes from the value before the run to the value
    after it (so a reference sampled through a short ramp counts as one step).
    """
    t, r = np.asarray(t, float), np.asarray(r, float)
    changed = np.abs(np.diff(r)) > tol
    steps, k = [], 0
    while k < len(changed):
        if not changed[k]:
            k += 1
            continue
        end = k
        while end + 1 < len(changed) and changed[end + 1]:
            end += 1
        steps.append(Step(float(t[k + 1]), float(r[k]), float(r[end + 1])))
        k = end + 1
    return steps


@dataclass(frozen=True)
class StepMetrics:
    """Response to one step from y0 to y1 in the window [step_time, end_time]."""

    step_time: float
    end_time: float
    start: float
    target: float
    band: float  # settling band, fraction of |target - start|
    risen: bool  # the response reached 90 % of the step
    rise_time: float  # 10 % to 90 % of the step [s]; nan when not risen
    settled: bool  # inside the band at the end of the window
    settling_time: float  # from the step to the last entry into the band [s]; nan when not settled
    overshoot: float  # largest excursion past the target in the step's direction, % of the step; nan when not risen
    peak_time: float  # from the step to the largest excursion in the step's direction [s]
    peak: float  # the response's value there
    steady_state_error: float  # target - mean response over the last 10 % of the window

    def to_dict(self, unit: str = "rad") -> dict[str, float | bool]:
        """Flat dict with units in the keys; ``unit`` is the response's own (rad, m, ...)."""
        return {"step_time [s]": self.step_time, f"start [{unit}]": self.start, f"target [{unit}]": self.target,
                "risen [-]": self.risen, "rise_time [s]": self.rise_time, "settled [-]": self.settled,
                "settling_time [s]": self.settling_time, "settling_band [-]": self.band,
                "overshoot [%]": self.overshoot, "peak_time [s]": self.peak_time, f"peak [{unit}]": self.peak,
                f"steady_state_error [{unit}]": self.steady_state_error}


def _first_crossing(t: np.ndarray, e: np.ndarray, level: float) -> float:
    """First time e reaches ``level`` (rising), interpolated; nan if it never does."""
    above = np.nonzero(e >= level)[0]
    if len(above) == 0:
        return float("nan")
    k = above[0]
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - e[k - 1]) / (e[k] - e[k - 1]) * (t[k] - t[k - 1]))


def _last_entry(t: np.ndarray, dev: np.ndarray, band: float) -> tuple[bool, float]:
    """(inside at the end, time of the last entry into dev <= band, interpolated); (False, nan) if outside at the end."""
    outside = np.nonzero(dev > band)[0]
    if len(outside) == 0:
        return True, float(t[0])
    k = outside[-1]
    if k == len(t) - 1:
        return False, float("nan")
    return True, float(t[k] + (dev[k] - band) / (dev[k] - dev[k + 1]) * (t[k + 1] - t[k]))


def window_mean(t: np.ndarray, y: np.ndarray, fraction: float = 0.1) -> float:
    """Time-weighted mean of y over the last ``fraction`` of its time span (trapezoidal rule)."""
    w = t >= t[-1] - fraction * (t[-1] - t[0])
    tw, yw = t[w], y[w]
    if len(tw) < 2 or tw[-1] <= tw[0]:
        return float(yw[-1])
    return float(np.trapezoid(yw, tw) / (tw[-1] - tw[0]))


def step_metrics(t: np.ndarray, y: np.ndarray, t_step: float, y0: float, y1: float, t_end: float,
                 band: float = 0.02) -> StepMetrics:
    """Rise (10-90 %), settling (``band`` of the step, last entry), overshoot, peak and steady-state error.

    Measured on the samples with t_step <= t <= t_end, on the normalised response
    e = (y - y0) / (y1 - y0), which rises from 0 to 1 for upward and downward steps alike.
    """
    if y1 == y0:
        raise ValueError("step_metrics: the step has zero size (y0 == y1)")
    t, y = np.asarray(t, float), np.asarray(y, float)
    w = (t >= t_step) & (t <= t_end)
    if np.count_nonzero(w) < 2:
        raise ValueError(f"step_metrics: fewer than two samples in the window [{t_step}, {t_end}] s")
    tw, yw = t[w], y[w]
    e = (yw - y0) / (y1 - y0)
    t10, t90 = _first_crossing(tw, e, 0.1), _first_crossing(tw, e, 0.9)
    risen = not np.isnan(t90)
    settled, entry = _last_entry(tw, np.abs(e - 1.0), band)
    k = int(np.argmax(e))
    return StepMetrics(
        step_time=float(t_step), end_time=float(t_end), start=float(y0), target=float(y1), band=float(band),
        risen=risen, rise_time=float(t90 - t10) if risen else float("nan"),
        settled=settled, settling_time=entry - t_step if settled else float("nan"),
        # a response that never reached 90 % of the step has no overshoot to speak of: n/a, not 0
        overshoot=100.0 * max(0.0, float(e[k]) - 1.0) if risen else float("nan"),
        peak_time=float(tw[k] - t_step), peak=float(yw[k]),
        steady_state_error=float(y1) - window_mean(tw, yw))


def multi_step_metrics(t: np.ndarray, y: np.ndarray, r: np.ndarray, band: float = 0.02,
                       tol: float = 0.0) -> list[StepMetrics]:
    """StepMetrics of each step of the reference r (see ``step_segments``), each up to the next step or the end."""
    t = np.asarray(t, float)
    steps = step_segments(t, r, tol)
    ends = [s.time for s in steps[1:]] + [float(t[-1])]
    return [step_metrics(t, y, s.time, s.start, s.target, end, band) for s, end in zip(steps, ends)]


@dataclass(frozen=True)
class Suppression:
    """When a signal is back inside its band after a move."""

    settled: bool  # inside the band at the end of the record
    time: float  # from the end of the move to the last entry into the band [s]; nan when not settled
    band: float  # the absolute band used, in the signal's unit

    def to_dict(self, unit: str = "m") -> dict[str, float | bool]:
        return {"vibration_settled [-]": self.settled, "vibration_suppression_time [s]": self.time,
                f"vibration_band [{unit}]": self.band}


def vibration_suppression_time(t: np.ndarray, d: np.ndarray, t_move_end: float, band: float,
                               relative: bool = False, rest: float = 0.0) -> Suppression:
    """Time after ``t_move_end`` until |d - rest| stays within the band to the end of the record.

    ``band`` is absolute (the signal's unit) or, with ``relative``, a fraction of the peak of
    |d - rest| over the whole record. ``rest`` is the value the signal settles to (0 for a
    deflection measured from the static pose; its static value under gravity otherwise).
    """
    t, d = np.asarray(t, float), np.asarray(d, float)
    dev = np.abs(d - rest)
    limit = band * float(np.max(dev)) if relative else float(band)
    w = t >= t_move_end
    if np.count_nonzero(w) < 2:
        raise ValueError(f"vibration_suppression_time: fewer than two samples after t = {t_move_end} s")
    settled, entry = _last_entry(t[w], dev[w], limit)
    return Suppression(settled, entry - t_move_end if settled else float("nan"), limit)


def saturation_time(t: np.ndarray, u: np.ndarray, limit: float, tol: float = 1e-9) -> float:
    """Time [s] during which |u| is at the limit: |u| >= limit (1 - tol), crossings interpolated.

    A saturated signal sits exactly at the limit, so "above the limit" would be zero; ``tol``
    (relative) is the margin below the limit that still counts as saturated.
    """
    return time_above(np.asarray(t, float), np.asarray(u, float), limit * (1.0 - tol))


def torque_within_limit(u: np.ndarray, limit: float, tol: float = 1e-9) -> bool:
    """Whether |u| never exceeds ``limit`` by more than the relative tolerance ``tol``."""
    return bool(np.max(np.abs(np.asarray(u, float)), initial=0.0) <= limit * (1.0 + tol))
