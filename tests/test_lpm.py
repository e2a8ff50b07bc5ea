"""The lumped-parameter link at large deflection: a cantilever under a dead tip load against the elastica.

The reference is the inextensible elastica (``reference_beams.elastica_tip``, a quadrature of
EI theta'' = -P cos theta), checked itself against Bisshopp & Drucker's published table (1945).
The LPM's error is the midpoint rule's: second order in the unit length, at any load.
"""

import numpy as np
import pytest

from fbl_cli import multibody as mb

from reference_beams import clamped_free_frequencies, clamped_free_roots, elastica_tip
from test_mechanism import EI, RHO_A, STRIP, cantilever

L = STRIP.length
LOADS = (1.0, 2.0, 5.0, 10.0)  # P L^2 / EI


def test_elastica_reference_against_bisshopp_drucker():
    """Tip deflection / L and shortening / L of the elastica as Bisshopp & Drucker (1945) tabulate them."""
    published = {1.0: (0.30172, 0.05643), 2.0: (0.49346, 0.16064), 10.0: (0.81061, 0.55500)}
    for load, (deflection, shortening) in published.items():
        got = elastica_tip(load)
        assert got[0] == pytest.approx(deflection, abs=1e-5) and got[1] == pytest.approx(shortening, abs=1e-5)
    assert elastica_tip(1e-6)[0] == pytest.approx(1e-6 / 3, rel=1e-5)  # small load: P L^3 / (3 EI)


def lpm_tip(units: int, load: float) -> np.ndarray:
    """(deflection / L, shortening / L, tip rotation) of the LPM cantilever at static equilibrium."""
    m, chain = cantilever(units, tip_load=load * EI / L ** 2)
    eqm = mb.equilibrium(m)
    assert eqm.success, eqm.message
    z = np.zeros_like(eqm.q)
    x, y = (mb.PointCoordinate("tip", body=chain.bodies[-1], at=(L, 0.0), axis=k).value(m, eqm.q, z, eqm.lam)
            for k in (0, 1))
    return np.array([-y / L, 1.0 - x / L, -eqm.q[3 * m.body_index(chain.bodies[-1]) + 2]])


@pytest.mark.parametrize("load", LOADS)
def test_lpm_cantilever_follows_the_elastica_at_second_order(load):
    ref = np.array(elastica_tip(load))
    coarse, fine = lpm_tip(10, load), lpm_tip(20, load)
    error_coarse, error_fine = np.abs(coarse - ref), np.abs(fine - ref)
    assert np.all(error_fine < 1.5e-3 * np.abs(ref))  # N = 20: within 0.15 % (measured 0.03-0.12 %)
    assert np.all(error_coarse / error_fine == pytest.approx(4.0, rel=0.05))  # halving the unit quarters the error


def test_lpm_frequencies_against_euler_bernoulli():
    """f1..f3 of the clamped-free strip at N = 40 against (beta L)^2 sqrt(EI / rho A L^4) / 2 pi: each within
    0.2 (beta_n L / N)^2, the discretisation's own scale (measured 0.08-0.12 of it: 0.017, 0.17, 0.43 %)."""
    units = 40
    m, _ = cantilever(units)
    md = mb.modes(mb.linearize(m, mb.equilibrium(m)), 3)
    ref = clamped_free_frequencies(EI, RHO_A, L, 3)
    scale = (clamped_free_roots(3) / units) ** 2
    assert np.all(np.abs(md.natural_frequency / ref - 1) < 0.2 * scale)
