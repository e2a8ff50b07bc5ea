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
    """Time after ``start`` until |y - y(end)| stays within ``band``; nan if it does not in the window.

    The final value stands in for the settled one, so a signal still outside the band in the
    last tenth of the window counts as not settled (nan), not as settling just before the end.
    """
    w = (t >= start) & (t <= end)
    if not np.any(w):
        return float("nan")
    tw, dev = t[w], np.abs(y[w] - y[w][-1])
    outside = np.nonzero(dev > band)[0]
    if len(outside) == 0:
        return 0.0
    settled = tw[min(outside[-1] + 1, len(tw) - 1)]
    if settled > start + 0.9 * (tw[-1] - start):
        return float("nan")
    return float(settled - start)


def time_above(t: np.ndarray, y: np.ndarray, limit: float) -> float:
    """Time [s] during which |y| exceeds ``limit``, crossings located by linear interpolation of |y| - limit."""
    if len(t) < 2:
        return 0.0
    g = np.abs(np.asarray(y, float)) - limit
    g0, g1, dt = g[:-1], g[1:], np.diff(t)
    both = (g0 > 0) & (g1 > 0)
    cross = (g0 > 0) != (g1 > 0)
    pos = np.where(g0 > 0, g0, g1)
    with np.errstate(divide="ignore", invalid="ignore"):
        part = np.where(cross, dt * pos / np.abs(g1 - g0), 0.0)
    return float(np.sum(dt[both]) + np.sum(part))


def energy_drawn(t: np.ndarray, torque: np.ndarray, rate: np.ndarray) -> float:
    """Energy [J] the actuator handles: integral of |torque * rate| dt (trapezoidal rule)."""
    if len(t) < 2:
        return 0.0
    return float(np.trapezoid(np.abs(torque * rate), t))


def rms_columns(t: np.ndarray, y: np.ndarray) -> float:
    """Largest RMS over time among the columns of a (samples, signals) array (a 1-D array is one signal)."""
    y2 = np.asarray(y, float).reshape(len(t), -1)
    return max((rms(t, col) for col in y2.T), default=0.0)


def windowed_residual(t: np.ndarray, y: np.ndarray, windows: list[tuple[float, float]]) -> float:
    """Largest residual amplitude over the dwell windows and the columns of ``y`` (see residual_amplitude)."""
    y2 = np.asarray(y, float).reshape(len(t), -1)
    return max((residual_amplitude(t, col, a, b) for a, b in windows for col in y2.T), default=0.0)


def windowed_settling(t: np.ndarray, y: np.ndarray, windows: list[tuple[float, float]], band: float) -> float:
    """Longest settling time over the dwell windows and the columns of ``y``; nan if one never settles."""
    y2 = np.asarray(y, float).reshape(len(t), -1)
    times = [settling_time(t, col, a, b, band) for a, b in windows if b > a for col in y2.T]
    if not times:
        return 0.0
    return float("nan") if np.any(np.isnan(times)) else float(max(times))
