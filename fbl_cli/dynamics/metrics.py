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


def quasi_static(t: np.ndarray, y: np.ndarray, cutoff: float) -> np.ndarray:
    """Quasi-static part of ``y`` (1-D, or columns of a (samples, signals) array): its content below ``cutoff`` [Hz].

    A 4th-order Butterworth low-pass run forward and backward (zero phase, so the slow part is
    not delayed; scipy.signal's ``butter`` and ``sosfiltfilt`` bit for bit, from ``dynamics.lowpass``)
    over the whole record, on a uniform grid at the median step anchored at t[0]
    (a uniform record with a short final step is used sample for sample; other samples are
    linearly interpolated). Each end is padded with the cubic least-squares trend of its
    last 2/cutoff seconds, continued for 10/cutoff seconds, so the filter starts and ends on the
    slow trend: the samples near an end get no reflected copy, and the filter's start-up transient
    has decayed (by e^-24, its slowest pole) before it reaches them.
    ``cutoff`` must be below the Nyquist frequency 1/(2 step).
    """
    t = np.asarray(t, float)
    y2 = np.asarray(y, float).reshape(len(t), -1)
    if len(t) < 2:
        return np.asarray(y, float).copy()
    h = float(np.median(np.diff(t)))
    if not 0.0 < cutoff < 0.5 / h:
        raise ValueError(f"cutoff {cutoff:g} Hz must be > 0 and below the Nyquist frequency {0.5 / h:g} Hz")
    n = int(np.floor((t[-1] - t[0]) / h * (1.0 + 1e-9))) + 1
    tu = t[0] + h * np.arange(n)
    yu = np.column_stack([np.interp(tu, t, col) for col in y2.T])
    fit, pad = min(n, max(3, int(round(2.0 / (cutoff * h))) + 1)), int(round(10.0 / (cutoff * h))) + 1
    deg = min(3, fit - 1)
    s = h * np.arange(1, pad + 1)
    left = np.polynomial.polynomial.polyfit(tu[:fit] - tu[0], yu[:fit], deg)
    right = np.polynomial.polynomial.polyfit(tu[-fit:] - tu[-1], yu[-fit:], deg)
    padded = np.vstack([np.polynomial.polynomial.polyval(-s[::-1], left).T.reshape(pad, -1), yu,
                        np.polynomial.polynomial.polyval(s, right).T.reshape(pad, -1)])
    from fbl_cli.dynamics.lowpass import butter_sos, filtfilt  # scipy.signal's, without its 0.5-0.8 s import

    smooth = filtfilt(butter_sos(4, cutoff * 2.0 * h), padded)
    grid = np.concatenate([tu[0] - s[::-1], tu, tu[-1] + s])
    out = np.column_stack([np.interp(t, grid, col) for col in smooth.T])
    return out.reshape(np.shape(y))


def _in_window(t: np.ndarray, start: float, end: float) -> np.ndarray:
    return (t >= start) & (t <= end)


def windowed_peak(t: np.ndarray, y: np.ndarray, windows: list[tuple[float, float]]) -> float:
    """Largest |y| over the samples inside the windows, over every column of ``y``; 0 if none is inside."""
    y2 = np.asarray(y, float).reshape(len(t), -1)
    return max((peak(y2[_in_window(t, a, b)]) for a, b in windows), default=0.0)


def windowed_range(t: np.ndarray, y: np.ndarray, windows: list[tuple[float, float]]) -> float:
    """Largest max - min of one column of ``y`` within one window: how much it changes over that window."""
    y2 = np.asarray(y, float).reshape(len(t), -1)
    spans = [float(np.max(np.ptp(y2[w], axis=0))) for a, b in windows if np.any(w := _in_window(t, a, b))]
    return max(spans, default=0.0)


def tail_rate(t: np.ndarray, y: np.ndarray, start: float, end: float, fraction: float) -> float:
    """Mean |dy/dt| over the last ``fraction`` of [start, end] (total variation over duration); nan under 2 samples."""
    w = _in_window(t, end - fraction * (end - start), end)
    tw, yw = t[w], np.asarray(y, float)[w]
    if len(tw) < 2 or tw[-1] <= tw[0]:
        return float("nan")
    return float(np.sum(np.abs(np.diff(yw))) / (tw[-1] - tw[0]))


def settling_time(t: np.ndarray, y: np.ndarray, start: float, end: float, band: float) -> float:
    """Time after ``start`` until an oscillation ``y`` about zero stays within ``band``; nan if it does not.

    A signal still outside the band in the last tenth of the window counts as not settled (nan),
    not as settling just before the end; an empty window is nan too.
    """
    w = _in_window(t, start, end)
    if not np.any(w):
        return float("nan")
    tw, dev = t[w], np.abs(y[w])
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


def windowed_settling(t: np.ndarray, y: np.ndarray, windows: list[tuple[float, float]], band: float) -> float:
    """Longest settling_time over the dwell windows and the columns of ``y``; nan if one never settles."""
    y2 = np.asarray(y, float).reshape(len(t), -1)
    times = [settling_time(t, col, a, b, band) for a, b in windows if b > a for col in y2.T]
    if not times:
        return 0.0
    return float("nan") if np.any(np.isnan(times)) else float(max(times))


# ---------------------------------------------------------------- metric families
# One function per family, used by every command that reports it (`fbl simulate`'s inverse dynamics,
# the sweep's summary, `fbl control`), so that one column name is one formula everywhere; a test runs
# all three on one time series and compares every column they share.

DEFLECTION_SIZE = ("peak_deflection", "rms_deflection")
DEFLECTION_DWELL = ("residual_vibration", "quasi_static_drift", "settling_time")


def load_metrics(t: np.ndarray, y: np.ndarray, quantity: str, unit: str) -> dict[str, float]:
    """``peak_<quantity>`` (largest |y|) and ``rms_<quantity>`` (RMS over time, trapezoidal) of one load."""
    return {f"peak_{quantity} [{unit}]": peak(y), f"rms_{quantity} [{unit}]": rms(t, y)}


def deflection_size(t: np.ndarray, d: np.ndarray, link: str) -> dict[str, float]:
    """How large one link's (samples, nodes) deflection is over the run.

    ``peak_deflection_<link>``: the largest |deflection| of any node at any sample;
    ``rms_deflection_<link>``: the largest over the nodes of each node's RMS over time (trapezoidal,
    so uneven steps are weighted by their length) -- the worst node's, not a pool of all nodes.
    """
    return {f"peak_deflection_{link} [m]": peak(d), f"rms_deflection_{link} [m]": rms_columns(t, d)}


def deflection_dwell(t: np.ndarray, d: np.ndarray, slow: np.ndarray, windows: list[tuple[float, float]],
                     band: float, link: str) -> dict[str, float]:
    """How one link's deflection behaves in the dwells, from its quasi-static part ``slow`` (``quasi_static``).

    ``residual_vibration_<link>``: the peak of the oscillatory part d - slow in the windows;
    ``quasi_static_drift_<link>``: the largest range of the quasi-static part within one window;
    ``settling_time_<link>``: the longest time after a window's start until every node's
    oscillatory part stays within ``band`` times the link's peak deflection (nan if one never does).
    """
    p = peak(d)
    return {f"residual_vibration_{link} [m]": windowed_peak(t, d - slow, windows),
            f"quasi_static_drift_{link} [m]": windowed_range(t, slow, windows),
            f"settling_time_{link} [s]": windowed_settling(t, d - slow, windows, band * p) if p > 0 else 0.0}


def overall_deflection(per_link: dict[str, dict[str, float]]) -> dict[str, float]:
    """The worst link of each deflection metric: ``peak_deflection`` .. ``settling_time`` without a link.

    Each is the largest over the links that have it, nan values left out (0 if none has it);
    ``settling_time`` is nan if any link's is (a link that never settles), 0 if no link has one.
    """
    out = {}
    for name in DEFLECTION_SIZE + DEFLECTION_DWELL[:2]:
        values = [m[f"{name}_{link} [m]"] for link, m in per_link.items() if f"{name}_{link} [m]" in m]
        out[f"{name} [m]"] = float(max((v for v in values if not np.isnan(v)), default=0.0))
    settle = [m[f"settling_time_{link} [s]"] for link, m in per_link.items() if f"settling_time_{link} [s]" in m]
    out["settling_time [s]"] = float("nan") if np.any(np.isnan(settle)) else float(max(settle, default=0.0))
    return out
