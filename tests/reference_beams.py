"""Beam theory computed independently of fbl: Euler-Bernoulli cantilever frequencies and the elastica.

Used as references by the LPM (and finite-element) link tests. Nothing here imports fbl.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq


def clamped_free_roots(count: int) -> np.ndarray:
    """beta_n L of a clamped-free Euler-Bernoulli beam: roots of 1 + cos(x) cosh(x) = 0 (1.8751, 4.6941, ...)."""
    f = lambda x: 1.0 + math.cos(x) * math.cosh(x)  # noqa: E731
    return np.array([brentq(f, (n + 0.5) * math.pi - 1.0, (n + 0.5) * math.pi + 1.0) for n in range(count)])


def clamped_free_frequencies(EI: float, mass_per_length: float, length: float, count: int = 3) -> np.ndarray:
    """The first ``count`` natural frequencies [Hz] of a uniform clamped-free beam: (beta L)^2 sqrt(EI/(rho A L^4)) / 2 pi."""
    return clamped_free_roots(count) ** 2 * math.sqrt(EI / (mass_per_length * length ** 4)) / (2 * math.pi)


def _arc_integrals(sin_tip: float) -> tuple[float, float]:
    """(k L, k y_L) of the elastica whose tip angle has sine ``sin_tip``; with u = sin(theta) = sin_tip - w^2
    the integrands of ds = dtheta / (k sqrt(2 (sin a - sin theta))) lose their end singularity."""
    root = math.sqrt(sin_tip)
    cos_theta = lambda w: math.sqrt(1.0 - (sin_tip - w * w) ** 2)  # noqa: E731
    kL = math.sqrt(2.0) * quad(lambda w: 1.0 / cos_theta(w), 0.0, root, epsabs=0.0, epsrel=1e-12, limit=200)[0]
    ky = math.sqrt(2.0) * quad(lambda w: (sin_tip - w * w) / cos_theta(w), 0.0, root, epsabs=0.0, epsrel=1e-12,
                               limit=200)[0]
    return kL, ky


def elastica_tip(load_parameter: float) -> tuple[float, float, float]:
    """A cantilever's tip under a dead transverse tip load P, load_parameter = P L^2 / EI (inextensible elastica).

    Returns (transverse deflection / L, axial shortening / L, tip rotation [rad]). From EI theta'' = -P cos theta,
    theta(0) = 0, theta'(L) = 0: theta'^2 = 2 k^2 (sin a - sin theta), k^2 = P/EI, so
    k L = integral_0^a dtheta / sqrt(2 (sin a - sin theta)) fixes the tip angle a, and x_L = sqrt(2 sin a) / k.
    """
    target = math.sqrt(load_parameter)  # k L
    s = brentq(lambda x: _arc_integrals(x)[0] - target, 1e-12, 0.9999, xtol=1e-15)  # tip below 89.2 deg: P L^2/EI up to ~20
    kL, ky = _arc_integrals(s)
    return ky / kL, 1.0 - math.sqrt(2.0 * s) / kL, math.asin(s)
