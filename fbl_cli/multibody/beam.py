"""A planar co-rotational Euler-Bernoulli beam element: internal force and tangent stiffness of two nodes.

Each node has the coordinates (x, y, theta) of the multibody core's bodies. The element's rigid motion
is taken out by a frame along its chord (angle beta); what is left are three local deformations, the
stretch u = l - L0 and the two end rotations from the chord, theta_i - theta_i0 - (beta - beta0). These
carry the small-strain element's local stiffness (EA/L0, and 4EI/L0, 2EI/L0 for bending), so the element
is exact for rigid motion of any size and converges to the geometrically exact beam (the elastica) as the
mesh is refined (Crisfield, Non-linear Finite Element Analysis of Solids and Structures, vol. 1, sec. 7.3;
Battini & Pacoste 2002).

Pure functions of plain arrays; the core adds the element's force to its residual (a force element
between two bodies, like a spring) and its tangent to the iteration matrix.

The element's mass (``linear_consistent_mass``) is the constant consistent mass of linear interpolation of
the nodes' displacements and rotation (Simo & Vu-Quoc 1986; Crisfield, Galvanetto & Jelenic 1997; Le,
Battini & Hjiaj 2011, Comput. Mech. 48, 153-161, who show that this constant "Timoshenko-type" mass gives
results close to the full cubic co-rotational inertia): constant in global coordinates, so it has no
gyroscopic terms and the core's mass matrix stays constant. ``lumped_mass`` is the diagonal alternative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BeamSection:
    """The element's undeformed length [m], axial stiffness EA [N] and bending stiffness EI [N m^2]."""

    length: float
    axial_stiffness: float
    bending_stiffness: float

    def local_stiffness(self) -> np.ndarray:
        """The 3x3 stiffness of (stretch, end rotation 1, end rotation 2) -> (N, M1, M2)."""
        return local_stiffness(self.length, self.axial_stiffness, self.bending_stiffness)


def _wrap(angle):
    """Angles in (-pi, pi]: end rotations relative to the chord stay small however far the beam turns."""
    return np.arctan2(np.sin(angle), np.cos(angle))


@dataclass(frozen=True)
class ElementState:
    """Local deformations, internal forces and tangents of n elements at their nodes' current coordinates.

    ``deformation`` (n, 3): stretch u [m] and end rotations from the chord [rad]; ``local_force`` (n, 3): the
    axial force N [N] and end moments M1, M2 [N m] they carry; ``force`` (n, 6) the internal force on
    (x1, y1, theta1, x2, y2, theta2) (it enters the residual with the sign of K q); ``stiffness`` (n, 6, 6)
    its derivative; ``strain_map`` (n, 3, 6) B = d(deformation)/d(coordinates); ``local_stiffness`` (n, 3, 3) D.
    """

    deformation: np.ndarray
    local_force: np.ndarray
    force: np.ndarray
    stiffness: np.ndarray
    strain_map: np.ndarray
    local_stiffness: np.ndarray


def local_stiffness(length, axial_stiffness, bending_stiffness) -> np.ndarray:
    """D (n, 3, 3) of (stretch, end rotation 1, end rotation 2) -> (N, M1, M2) for arrays of sections."""
    L, EA, EI = (np.asarray(x, float) for x in (length, axial_stiffness, bending_stiffness))
    D = np.zeros(L.shape + (3, 3))
    D[..., 0, 0] = EA / L
    D[..., 1, 1] = D[..., 2, 2] = 4 * EI / L
    D[..., 1, 2] = D[..., 2, 1] = 2 * EI / L
    return D


def corotational_elements(length, axial_stiffness, bending_stiffness, node1: np.ndarray, node2: np.ndarray,
                          rest1: np.ndarray, rest2: np.ndarray) -> ElementState:
    """Internal force and tangent of n co-rotational elements at once (see ``corotational`` for one).

    Parameters
    ----------
    length, axial_stiffness, bending_stiffness : array (n,)
        Undeformed lengths [m], EA [N] and EI [N m^2].
    node1, node2 : array (n, 3)
        Current (x, y, theta) of each element's two nodes [m, m, rad].
    rest1, rest2 : array (n, 3)
        The nodes' coordinates in the undeformed (stress-free) state.

    Returns
    -------
    ElementState
        Deformations, forces and tangents: material part B^T D B and geometric part
        z z^T N / l + (r z^T + z r^T) (M1 + M2) / l^2 (Crisfield eq. 7.61).
    """
    n1, n2, r1, r2 = (np.atleast_2d(np.asarray(a, float)) for a in (node1, node2, rest1, rest2))
    L0 = np.atleast_1d(np.asarray(length, float))
    D = local_stiffness(L0, np.atleast_1d(axial_stiffness), np.atleast_1d(bending_stiffness))
    d0, d = r2[:, :2] - r1[:, :2], n2[:, :2] - n1[:, :2]
    l = np.hypot(d[:, 0], d[:, 1])
    turn = _wrap(np.arctan2(d[:, 1], d[:, 0]) - np.arctan2(d0[:, 1], d0[:, 0]))
    deformation = np.stack([l - L0, _wrap(n1[:, 2] - r1[:, 2] - turn), _wrap(n2[:, 2] - r2[:, 2] - turn)], 1)
    q = np.einsum("nij,nj->ni", D, deformation)  # N, M1, M2
    c, s = d[:, 0] / l, d[:, 1] / l
    zero = np.zeros_like(c)
    r = np.stack([-c, -s, zero, c, s, zero], 1)  # d(stretch) / d(coordinates)
    z = np.stack([s, -c, zero, -s, c, zero], 1)  # l * d(beta) / d(coordinates)
    B = np.repeat((-z / l[:, None])[:, None, :], 3, axis=1)
    B[:, 0] = r
    B[:, 1, 2] += 1.0
    B[:, 2, 5] += 1.0
    force = np.einsum("nji,nj->ni", B, q)
    stiffness = (np.einsum("nki,nkl,nlj->nij", B, D, B) + (q[:, 0] / l)[:, None, None] * z[:, :, None] * z[:, None, :]
                 + ((q[:, 1] + q[:, 2]) / l ** 2)[:, None, None] * (r[:, :, None] * z[:, None, :]
                                                                  + z[:, :, None] * r[:, None, :]))
    return ElementState(deformation, q, force, stiffness, B, D)


def corotational(section: BeamSection, node1: np.ndarray, node2: np.ndarray, rest1: np.ndarray,
                 rest2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local deformations, internal force and tangent stiffness of one element at the nodes' current coordinates.

    Parameters
    ----------
    section : BeamSection
        Undeformed length, EA and EI.
    node1, node2 : array (3,)
        Current (x, y, theta) of the two nodes [m, m, rad].
    rest1, rest2 : array (3,)
        The nodes' coordinates in the undeformed (stress-free) state.

    Returns
    -------
    deformation : array (3,)
        (u, theta1_local, theta2_local): stretch [m] and end rotations from the chord [rad].
    force : array (6,)
        The internal force on (x1, y1, theta1, x2, y2, theta2) [N, N, N m, ...]: the element resists
        with ``-force`` (it enters the residual as an internal force, with the sign of K q).
    stiffness : array (6, 6)
        Its derivative with respect to the six coordinates (``corotational_elements``).

    Examples
    --------
    >>> s = BeamSection(1.0, 1e6, 10.0)
    >>> rest = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    >>> turned = np.array([0.0, 0.0, 1.0]), np.array([math.cos(1.0), math.sin(1.0), 1.0])  # rigid turn
    >>> d, f, K = corotational(s, *turned, *rest)
    >>> bool(np.allclose(d, 0.0, atol=1e-12) and np.allclose(f, 0.0, atol=1e-6))
    True
    """
    e = corotational_elements(section.length, section.axial_stiffness, section.bending_stiffness,
                              node1, node2, rest1, rest2)
    return e.deformation[0], e.force[0], e.stiffness[0]


def consistent_mass(section: BeamSection, mass_per_length: float, chord_angle: float = 0.0) -> np.ndarray:
    """The element's consistent mass matrix on (x1, y1, theta1, x2, y2, theta2), its chord at ``chord_angle``.

    Linear shape functions along the chord (rho A L / 6 [[2, 1], [1, 2]]) and cubic Hermite ones across it
    (rho A L / 420 [[156, 22L, 54, -13L], ...]), the same interpolation as the stiffness, rotated to the
    global axes: the mass of the small-strain element about its current chord.
    """
    L, m = section.length, mass_per_length * section.length
    axial = m / 6 * np.array([[2.0, 1.0], [1.0, 2.0]])
    bending = m / 420 * np.array([[156, 22 * L, 54, -13 * L], [22 * L, 4 * L * L, 13 * L, -3 * L * L],
                                  [54, 13 * L, 156, -22 * L], [-13 * L, -3 * L * L, -22 * L, 4 * L * L]])
    local = np.zeros((6, 6))
    ax, tr = [0, 3], [1, 2, 4, 5]  # local (u1, v1, phi1, u2, v2, phi2)
    local[np.ix_(ax, ax)] = axial
    local[np.ix_(tr, tr)] = bending
    c, s = math.cos(chord_angle), math.sin(chord_angle)
    R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # global -> local, per node
    T = np.kron(np.eye(2), R)
    return T.T @ local @ T


def linear_consistent_mass(mass, rotary_inertia) -> np.ndarray:
    """The constant consistent mass (6, 6) of an element on (x1, y1, theta1, x2, y2, theta2).

    Linear interpolation of x, y and theta between the nodes: m / 6 [[2, 1], [1, 2]] for x and for y,
    J / 6 [[2, 1], [1, 2]] for theta, with m = rho A L the element's mass [kg] and J = rho I L its section's
    rotary inertia [kg m^2] (Le, Battini & Hjiaj 2011, eq. 40; Crisfield, Galvanetto & Jelenic 1997). The same
    in every orientation of the chord, so constant. It holds the element's mass m and, about its centre,
    the rotational inertia m L^2 / 12 + J of the uniform bar exactly.

    Examples
    --------
    >>> M = linear_consistent_mass(6.0, 0.6)
    >>> float(M[0, 0]), float(M[0, 3]), float(M[2, 5])
    (2.0, 1.0, 0.1)
    """
    pair = np.array([[2.0, 1.0], [1.0, 2.0]]) / 6.0
    return np.kron(pair, np.diag([mass, mass, rotary_inertia]))


def lumped_mass(mass, length, rotary_inertia) -> np.ndarray:
    """The lumped mass (6, 6, diagonal) of an element on (x1, y1, theta1, x2, y2, theta2): each node holds the
    half element next to it, m / 2, with that half's rotational inertia about the node, m L^2 / 24 + J / 2
    (m [kg], L [m], J = rho I L [kg m^2] as ``linear_consistent_mass``). Exact for the mass, not for the
    rotational inertia of the element about its centre (m L^2 / 3 + J instead of m L^2 / 12 + J: each half
    counts its offset from the centre and its inertia about its node), an O(L^2) error of the assembly."""
    node = [0.5 * mass, 0.5 * mass, mass * length ** 2 / 24.0 + 0.5 * rotary_inertia]
    return np.diag(node + node)
