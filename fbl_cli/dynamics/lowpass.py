"""A zero-phase Butterworth low-pass without scipy.signal (0.5-0.8 s to import, most of it its docstrings).

``butter_sos(order, wn)`` is ``scipy.signal.butter(order, wn, output="sos")`` for an even ``order``
(a low-pass: conjugate pole pairs, every zero at z = -1) and ``filtfilt(sos, x)`` is
``scipy.signal.sosfiltfilt(sos, x, axis=0, padlen=0)``: the same operations in the same order, so the
same numbers bit for bit (``tests/test_lowpass.py`` checks both against scipy). The filter's loop is
compiled with numba (cached, as the multibody kernel); without numba it runs in numpy, a sample at a time.
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the filter usable without it
    njit = None


def butter_sos(order: int, wn: float) -> np.ndarray:
    """Second-order sections (n, 6) of the digital Butterworth low-pass of even ``order`` with corner ``wn``
    (a fraction of the Nyquist frequency, 0 < wn < 1): scipy's ``butter(order, wn, output="sos")``.

    As scipy builds it: the analog prototype's poles scaled to the pre-warped corner, the bilinear transform
    (fs = 2), then the poles closest to the unit circle in the last section, each pole pair with two zeros at
    z = -1, the gain in the first section.
    """
    if order < 2 or order % 2:
        raise ValueError(f"order must be even and at least 2; got {order}")
    if not 0.0 < wn < 1.0:
        raise ValueError(f"wn must be between 0 and 1 (a fraction of the Nyquist frequency); got {wn}")
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * order))  # buttap
    warped = float(2 * 2.0 * np.tan(np.pi * np.asarray(wn, dtype=np.float64) / 2.0))
    p, k = warped * p, 1.0 * warped ** order  # lp2lp_zpk
    fs2 = 2.0 * 2.0
    p_z = (fs2 + p) / (fs2 - p)  # bilinear_zpk
    k_z = float(k * np.real(np.prod(fs2 - np.zeros(0)) / np.prod(fs2 - p)))
    p_z = p_z[np.lexsort((abs(p_z.imag), p_z.real))]  # _cplxreal: one of each conjugate pair, averaged
    upper, lower = p_z[p_z.imag > 0], p_z[p_z.imag < 0]
    if len(upper) != len(lower) or len(upper) != order // 2:
        raise ArithmeticError("the Butterworth poles did not come in conjugate pairs")
    tol = 100 * np.finfo(float).eps
    same_real = np.diff(upper.real) <= tol * abs(upper[:-1])  # runs of (nearly) one real part: by imaginary part
    edges = np.diff(np.concatenate(([0], same_real, [0])))
    for start, stop in zip(np.nonzero(edges > 0)[0], np.nonzero(edges < 0)[0] + 1):
        for chunk in (upper[start:stop], lower[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    if np.any(abs(upper - lower.conj()) > tol * abs(lower)):
        raise ArithmeticError("the Butterworth poles are not conjugate pairs")
    poles = (upper + lower.conj()) / 2
    numerator = np.convolve(np.convolve(np.ones(1), np.stack((1.0, 1.0))), np.stack((1.0, 1.0)))  # poly([-1, -1])
    sos = np.zeros((order // 2, 6))
    for section in range(order // 2 - 1, -1, -1):  # the pole nearest the unit circle last
        worst = np.argmin(np.abs(1 - np.abs(poles)))
        p1 = poles[worst]
        poles = np.delete(poles, worst)
        a = np.ones((1,), dtype=complex)
        for root in (p1, p1.conj()):
            a = np.convolve(a, np.stack((np.ones_like(p1), -root)), mode="full")
        sos[section, :3] = np.multiply(np.asarray(1, dtype=np.float64), numerator)
        sos[section, 3:] = np.real(a)
    sos[0][:3] *= k_z
    return sos


def _lfilter_zi(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Steady-state state of one second-order section for a unit step (scipy's ``lfilter_zi``, a[0] = 1)."""
    companion = np.zeros((2, 2))
    companion[0] = -a[1:] / (1.0 * a[0])
    companion[1, 0] = 1.0
    return np.linalg.solve(np.eye(2) - companion.T, b[1:] - a[1:] * b[0])


def _sections_zi(sos: np.ndarray) -> np.ndarray:
    """(n, 2): each section's steady state for a unit step at the input (scipy's ``sosfilt_zi``)."""
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for k in range(sos.shape[0]):
        b, a = sos[k, :3], sos[k, 3:]
        zi[k] = scale * _lfilter_zi(b, a)
        scale *= np.sum(b) / np.sum(a)
    return zi


def _sosfilt_loop(sos, x, zi):  # pragma: no cover - compiled by numba below; the numpy loop when it is missing
    """scipy's ``_sosfilt``: x (signals, samples) filtered in place through the sections, zi (signals, n, 2) carried."""
    for i in range(x.shape[0]):
        for n in range(x.shape[1]):
            x_cur = 1.0 * x[i, n]
            for s in range(sos.shape[0]):
                x_new = sos[s, 0] * x_cur + zi[i, s, 0]
                zi[i, s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi[i, s, 1]
                zi[i, s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
                x_cur = x_new
            x[i, n] = x_cur


def _sosfilt_numpy(sos, x, zi):
    """``_sosfilt_loop`` with the signals as one vector: the same operations per element, a sample at a time."""
    for n in range(x.shape[1]):
        x_cur = 1.0 * x[:, n]
        for s in range(sos.shape[0]):
            x_new = sos[s, 0] * x_cur + zi[:, s, 0]
            zi[:, s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi[:, s, 1]
            zi[:, s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
            x_cur = x_new
        x[:, n] = x_cur


_sosfilt = njit(cache=True)(_sosfilt_loop) if njit is not None else _sosfilt_numpy


def filtfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x`` (samples, signals) filtered forward then backward through ``sos``, each pass starting in the steady
    state of its first sample: scipy's ``sosfiltfilt(sos, x, axis=0, padlen=0)`` (pad the record beforehand)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"x must be (samples, signals); got shape {x.shape}")
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    zi = _sections_zi(sos)
    y = np.array(x.T, order="C")  # (signals, samples), a copy filtered in place
    for reverse in (False, True):
        if reverse:
            y = np.ascontiguousarray(y[:, ::-1])
        state = np.ascontiguousarray(zi[None, :, :] * y[:, :1, None])  # (signals, n, 2): zi times the first sample
        _sosfilt(sos, y, state)
    return np.ascontiguousarray(y[:, ::-1].T)
