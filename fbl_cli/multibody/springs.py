"""The spring-damper law, written once: rotational torque and translational tension from stretch and rate.

Every evaluator uses these (the numpy equations, the compiled kernel, the force tangent, the
spring-load sensor and the energy), so the sign convention and the law cannot drift apart:

- a rotational spring-damper between bodies i and j acts on j with the torque
  ``-k (theta_j - theta_i - rest) - c (omega_j - omega_i)`` (and the opposite on i);
- a translational one has the tension ``k (length - rest) + c length'``, positive when it pulls
  its two points together.

The functions are elementwise, so they take floats or numpy arrays alike; ``kernel`` compiles
them with numba for its loops (same operations in the same order, so the compiled and the numpy
paths agree to the last bit on each spring).
"""

from __future__ import annotations


def rotational_torque(stiffness, damping, angle, rate):
    """Torque on body j [N m] of a rotational spring-damper twisted by ``angle`` [rad] at ``rate`` [rad/s]."""
    return -stiffness * angle - damping * rate


def translational_tension(stiffness, damping, stretch, rate):
    """Tension [N] of a translational spring-damper stretched by ``stretch`` [m] at ``rate`` [m/s]."""
    return stiffness * stretch + damping * rate


def elastic_energy(stiffness, stretch):
    """Energy [J] stored in the spring of either kind at ``stretch`` [m or rad]: k stretch^2 / 2."""
    return 0.5 * (stiffness * stretch ** 2)
