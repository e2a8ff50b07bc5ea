"""The co-rotational beam element (multibody/beam.py) against beam theory and its own derivatives.

References: the Euler-Bernoulli element's textbook stiffness and mass matrices, finite differences of its
internal force, clamped-free frequencies ((beta L)^2 roots of 1 + cos cosh = 0) and the elastica under a
dead tip load (reference_beams, checked against Bisshopp & Drucker). The cantilevers are solved here with
the element alone (a Newton iteration and a generalized eigenproblem), independently of the multibody core.
"""

import math

import numpy as np
import pytest
import scipy.linalg

from fbl_cli.multibody.beam import BeamSection, consistent_mass, corotational

from reference_beams import clamped_free_frequencies, elastica_tip

SECTION = BeamSection(0.3, 70e9 * 1e-4, 233.0)  # a 0.3 m element, EA of 1 cm^2 aluminium, the thesis strip's EI


def rest_nodes(angle=0.3, start=(0.1, -0.2)):
    e = np.array([math.cos(angle), math.sin(angle)])
    p1 = np.array(start)
    return np.array([*p1, angle]), np.array([*(p1 + SECTION.length * e), angle])


def test_rigid_motion_of_any_size_stresses_nothing():
    r1, r2 = rest_nodes()
    for turn in (0.5, 2.0, math.pi, -3.0):
        R = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
        shift = np.array([1.0, -2.0])
        n1 = np.array([*(R @ r1[:2] + shift), r1[2] + turn])
        n2 = np.array([*(R @ r2[:2] + shift), r2[2] + turn])
        d, f, _ = corotational(SECTION, n1, n2, r1, r2)
        assert np.allclose(d, 0.0, atol=1e-12) and np.allclose(f, 0.0, atol=1e-3 * 233.0)


def test_tangent_is_the_derivative_of_the_force():
    r1, r2 = rest_nodes()
    rng = np.random.default_rng(3)
    n1, n2 = r1 + [1e-3, -2e-3, 0.4], r2 + [2e-3, 0.05, -0.3]  # stretched, bent, turned
    n1 += 1e-3 * rng.standard_normal(3)
    x = np.concatenate([n1, n2])
    _, f, K = corotational(SECTION, x[:3], x[3:], r1, r2)
    h = 1e-7
    numeric = np.column_stack([(corotational(SECTION, *np.split(x + h * e, 2), r1, r2)[1]
                                - corotational(SECTION, *np.split(x - h * e, 2), r1, r2)[1]) / (2 * h)
                               for e in np.eye(6)])
    assert K == pytest.approx(numeric, rel=1e-6, abs=1e-6 * np.abs(K).max())
    assert K == pytest.approx(K.T, abs=1e-9 * np.abs(K).max())  # conservative: a symmetric tangent


def test_small_strain_stiffness_and_mass_are_the_textbook_element_rotated():
    L, EA, EI = SECTION.length, SECTION.axial_stiffness, SECTION.bending_stiffness
    local = np.zeros((6, 6))
    local[np.ix_([0, 3], [0, 3])] = EA / L * np.array([[1, -1], [-1, 1]])
    local[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] = EI / L ** 3 * np.array(
        [[12, 6 * L, -12, 6 * L], [6 * L, 4 * L * L, -6 * L, 2 * L * L],
         [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L * L, -6 * L, 4 * L * L]])
    angle = 0.3
    c, s = math.cos(angle), math.sin(angle)
    T = np.kron(np.eye(2), np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]))
    _, f, K = corotational(SECTION, *rest_nodes(angle), *rest_nodes(angle))
    assert np.allclose(f, 0.0) and K == pytest.approx(T.T @ local @ T, rel=1e-12, abs=1e-9 * EA / L)
    M = consistent_mass(SECTION, 2.7, angle)
    for move in ([1, 0, 0, 1, 0, 0], [0, 1, 0, 0, 1, 0]):  # a global translation carries the whole mass
        assert np.array(move) @ M @ np.array(move) == pytest.approx(2.7 * L, rel=1e-12)
    assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)


def cantilever(elements: int, length: float = 0.5, EI: float = 233.0, EA: float = 1e9):
    """Element sections and rest nodes of a cantilever along x, clamped at node 0."""
    section = BeamSection(length / elements, EA, EI)
    rest = [np.array([k * section.length, 0.0, 0.0]) for k in range(elements + 1)]
    return section, rest


def assemble(section, rest, x):
    n = len(rest)
    f, K = np.zeros(3 * n), np.zeros((3 * n, 3 * n))
    for e in range(n - 1):
        idx = np.r_[3 * e:3 * e + 6]
        _, fe, Ke = corotational(section, x[3 * e:3 * e + 3], x[3 * e + 3:3 * e + 6], rest[e], rest[e + 1])
        f[idx] += fe
        K[np.ix_(idx, idx)] += Ke
    return f, K


def tip_under_load(elements: int, load: float, steps: int = 10) -> np.ndarray:
    """(deflection / L, shortening / L, tip rotation) under a dead tip load P = load EI / L^2, by Newton."""
    L, EI = 0.5, 233.0
    section, rest = cantilever(elements, L, EI)
    x = np.concatenate(rest)
    free = np.arange(3, x.size)
    for k in range(1, steps + 1):  # load steps: Newton from the previous equilibrium
        external = np.zeros_like(x)
        external[-2] = -k / steps * load * EI / L ** 2
        for _ in range(30):
            f, K = assemble(section, rest, x)
            step = np.linalg.solve(K[np.ix_(free, free)], (external - f)[free])
            x[free] += step
            if np.abs(step).max() < 1e-13 * L:  # converged to round-off (quadratically)
                break
        else:
            raise AssertionError("no equilibrium")
    return np.array([-x[-2] / L, 1.0 - x[-3] / L, -x[-1]])


@pytest.mark.parametrize("load", [1.0, 2.0, 5.0, 10.0])
def test_cantilever_follows_the_elastica(load):
    """Within 0.1 % at 16 elements, the error falling with the mesh (EA 1e9 N: under 1e-5 of stretch, as inextensible)."""
    ref = np.array(elastica_tip(load))
    coarse, fine = tip_under_load(8, load), tip_under_load(16, load)
    assert np.all(np.abs(fine - ref) < 1e-3 * np.abs(ref))  # measured 0.01-0.07 %
    ratio = np.abs(coarse - ref) / np.abs(fine - ref)
    assert ratio[[0, 2]] == pytest.approx(4.0, rel=0.1)  # deflection and rotation: second order in the element length


def test_cantilever_frequencies_converge_at_fourth_order():
    """Consistent mass, Hermite bending: f1..f3 of a clamped-free beam at the element's h^4 rate."""
    EI, rho_A, L = 233.0, 0.27, 0.5
    ref = clamped_free_frequencies(EI, rho_A, L, 3)
    errors = []
    for n in (8, 16):
        section, rest = cantilever(n, L, EI)
        _, K = assemble(section, rest, np.concatenate(rest))
        M = np.zeros_like(K)
        for e in range(n):
            idx = np.r_[3 * e:3 * e + 6]
            M[np.ix_(idx, idx)] += consistent_mass(section, rho_A)
        free = np.arange(3, K.shape[0])
        w2 = scipy.linalg.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
        f = np.sqrt(np.sort(w2)) / (2 * math.pi)
        errors.append(np.abs(f[:3] / ref - 1))
    assert np.all(errors[0] < [1e-5, 1e-4, 1e-3])  # 8 elements: measured 2.1e-6, 8.0e-5, 6.1e-4
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.15)  # h^4: halving the element, 1/16 the error
