"""Metrics of sampled signals: pure functions of (t, y) arrays."""

from __future__ import annotations

import numpy as np


def peak(y: np.ndarray) -> float:
    """Largest magnitude."""
    return float(np.max(np.abs(y))) if len(y) else 0.0


def rms(t: np.ndarray, y: np.ndarray) -> float:
    """Root mean square over time (trapezoidal rule), so uneven steps are weighted correctly."""
    if len(t) < 2 or t[-1] <= t[0]:
        return peak(y)
    return float(np.sqrt(np.trapezoid(y * y, t) / (t[-1] - t[0])))


def residual_amplitude(t: np.ndarray, y: np.ndarray, start: float, end: float) -> float:
    """Largest |y - y(end)| in the window [start, end]: vibration left after a move, about its final value."""
    w = (t >= start) & (t <= end)
    if not np.any(w):
        return 0.0
    yw = y[w]
    return float(np.max(np.abs(yw - yw[-1])))


def settling_time(t: np.ndarray, y: np.ndarray, start: float, end: float, band: float) -> float:
    """Time after ``start`` until |y - y(end)| stays within ``band``; nan if it never does in the window."""
    w = (t >= start) & (t <= end)
    if not np.any(w):
        return float("nan")
    tw, dev = t[w], np.abs(y[w] - y[w][-1])
    outside = np.nonzero(dev > band)[0]
    if len(outside) == 0:
        return 0.0
    k = outside[-1]
    if k + 1 >= len(tw):
        return float("nan")
    return float(tw[k + 1] - start)
