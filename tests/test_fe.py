"""Finite-element links (mechanism/fe.py, multibody beam elements in the core) against beam theory and the LPM.

Every figure goes through the multibody core (its residual, statics, linearisation and modes, the
integrator), not the element alone (``test_beam.py`` checks that). References, each independent:
clamped-free Euler-Bernoulli frequencies ((beta L)^2 roots of 1 + cos cosh = 0), the inextensible elastica
under a dead tip load (``reference_beams.elastica_tip``, itself checked against Bisshopp & Drucker), the
quasi-static tip deflection of a cantilever under the inertial load of an angular acceleration
(11 q0 L^4 / (120 EI), q0 = rho A alpha L) for the spin-up, and the LPM as a second discretisation.
"""

import math

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.mechanism.fe import NodeChain, add_modelled_link, node_stations
from fbl_cli.multibody import equations as eq
from fbl_cli.schema import Link

from reference_beams import clamped_free_frequencies, elastica_tip

# a slender strip (L / w = 250), so that the section's rotary inertia (w^2 / 12 per unit mass) and the axial
# stretch under the elastica's loads (P / EA = load w^2 / (12 L^2) < 1.4e-5) stay below what is measured
SLENDER = Link(length=0.5, width=0.002, thickness=0.05, hole_diameter=0.0, density=2700.0, youngs_modulus=70e9)
EI = 70e9 * 0.05 * 0.002 ** 3 / 12
RHO_A = 2700.0 * 0.002 * 0.05
L = SLENDER.length


def cantilever(model: str, count: int, link: Link = SLENDER, tip_load: float = 0.0, motion=None):
    """A link clamped at x = 0 (its root node or piece pinned and held by a driver), along +x, no gravity;
    ``tip_load`` [N] grows with time as t * tip_load (a load step per time), ``motion`` drives the root."""
    m = mb.Model(gravity=(0.0, 0.0))
    chain = add_modelled_link(m, "beam", link.model_copy(update={"model": model}), (0.0, 0.0), (1.0, 0.0), True,
                              0.0, count)
    m.add(mb.Revolute("root", mb.GROUND, chain.bodies[0], (0.0, 0.0)))
    m.add(mb.Driver("clamp", "root", motion=motion or (lambda t: (0.0, 0.0, 0.0))))
    if tip_load:
        body, at = chain.point(link.length)
        m.add(mb.Force("load", body, at, lambda t: (0.0, -t * tip_load)))
    return m.compile(), chain


def test_fe_link_is_nodes_joined_by_beam_elements_with_its_whole_mass():
    m, chain = cantilever("fe", 8)
    assert isinstance(chain, NodeChain) and len(chain.bodies) == 9 and len(m.beams) == 8
    assert sum(b.mass for b in m.bodies) == pytest.approx(RHO_A * L, rel=1e-12)
    assert np.allclose(m.initial_coordinates()[0::3], np.linspace(0.0, L, 9))  # the nodes are the bodies
    # a station (a pin, a point mass) becomes a node; the elements are shared in proportion to the parts
    assert node_stations(0.0, 1.0, 5, [0.5]) == pytest.approx([0.0, 1 / 6, 2 / 6, 0.5, 0.75, 1.0])
    assert node_stations(0.0, 1.0, 5, [0.2]) == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])


def test_core_force_tangent_of_beam_elements_is_the_derivative_of_their_force():
    """The iteration matrix's beam entries (force_tangent_entries) against central differences of Q."""
    m, _ = cantilever("fe", 4)
    rng = np.random.default_rng(1)
    q = m.initial_coordinates() + 1e-3 * rng.standard_normal(m.n_coordinates)
    v, n = np.zeros(m.n_coordinates), m.n_coordinates
    rows, cols, kv, _ = eq.force_tangent_entries(m, q, v)
    K = np.zeros((n, n))
    np.add.at(K, (rows, cols), kv)
    h = 1e-7
    numeric = np.column_stack([-(eq.applied_forces(m, q + h * e, v, 0.0, np.zeros(0))
                                 - eq.applied_forces(m, q - h * e, v, 0.0, np.zeros(0))) / (2 * h) for e in np.eye(n)])
    assert K == pytest.approx(numeric, rel=1e-5, abs=1e-7 * np.abs(K).max())


def fe_frequencies(elements: int, mass_matrix: str = "consistent") -> np.ndarray:
    m, _ = cantilever("fe", elements, link=SLENDER.model_copy(update={"mass_matrix": mass_matrix}))
    return mb.modes(mb.linearize(m, mb.equilibrium(m)), 3).natural_frequency


@pytest.mark.parametrize("mass_matrix, sign, bound", [
    ("consistent", [-1, 1, 1], [6e-5, 9e-4, 3e-3]), ("lumped", [-1, -1, -1], [6e-4, 2.5e-3, 5e-3])])
def test_fe_cantilever_frequencies_converge_to_euler_bernoulli_at_second_order(mass_matrix, sign, bound):
    """f1..f3 through the core's linearisation and modes, both element masses second order in the element
    length. Measured errors at 10, 20, 40 elements: consistent -0.073/+1.08/+3.7 %, -0.018/+0.27/+0.95 %,
    -0.0044/+0.067/+0.23 % (f1 from below, f2 and f3 from above: the linear-interpolation mass beside the cubic
    stiffness is not a bound), order 2.01-2.06; lumped -0.65/-2.8/-5.4 %, -0.16/-0.73/-1.4 %,
    -0.041/-0.19/-0.37 % (every one from below), order 1.96-2.00. At 40 elements the consistent mass is 9.3 times closer
    for f1, 2.8 times for f2, 1.6 times for f3."""
    ref = clamped_free_frequencies(EI, RHO_A, L, 3)
    errors = np.array([fe_frequencies(n, mass_matrix) / ref - 1 for n in (10, 20, 40)])
    order = np.log2(errors[:-1] / errors[1:])
    assert np.all(np.sign(errors) == sign)
    assert np.all(np.abs(errors[-1]) < bound)
    assert order[-1] == pytest.approx([2.0, 2.0, 2.0], abs=0.1)


def free_beam(elements: int, mass_matrix: str, gravity=(0.0, 0.0), link: Link = SLENDER) -> tuple[mb.Model, NodeChain]:
    """The link alone along +x from the origin, nothing holding it."""
    m = mb.Model(gravity=gravity)
    chain = add_modelled_link(m, "beam", link.model_copy(update={"model": "fe", "mass_matrix": mass_matrix}),
                              (0.0, 0.0), (1.0, 0.0), True, 0.0, elements)
    return m.compile(), chain


def rigid_motions(m: mb.Model, centre: float) -> np.ndarray:
    """The nodes' rates (columns) under a unit x translation, y translation and rotation about (centre, 0)."""
    q = m.initial_coordinates().reshape(-1, 3)
    rates = np.zeros((3, len(q), 3))
    rates[0, :, 0] = rates[1, :, 1] = 1.0
    rates[2, :, 0], rates[2, :, 1], rates[2, :, 2] = -q[:, 1], q[:, 0] - centre, 1.0
    return rates.reshape(3, -1).T


@pytest.mark.parametrize("elements", [1, 4, 9])
def test_assembled_mass_holds_the_links_mass_and_its_inertia_about_the_centre(elements):
    """The core's mass matrix (bodies and beams' coupling, ``Model.mass_matrix``) under rigid motions: the kinetic
    energy of a unit translation is rho A L, of a unit rotation about the centre the uniform bar's
    rho A L (L^2 + w^2) / 12, exactly with the consistent mass whatever the mesh; the lumped mass has the mass
    exactly and the inertia high by rho A L l^2 / 4 (each end node's half element sits l / 4 outside its centre
    of mass, counted twice; l = L / elements), the closed form of the lumped nodes."""
    w = SLENDER.width
    for mass_matrix, excess in (("consistent", 0.0), ("lumped", RHO_A * L * (L / elements) ** 2 / 4)):
        m, _ = free_beam(elements, mass_matrix)
        V = rigid_motions(m, 0.5 * L)
        T = V.T @ m.mass_matrix().toarray() @ V  # twice the kinetic energy of each motion and their couplings
        assert np.diag(T)[:2] == pytest.approx([RHO_A * L] * 2, rel=1e-12)
        assert T[2, 2] == pytest.approx(RHO_A * L * (L ** 2 + w ** 2) / 12 + excess, rel=1e-12)
        assert np.abs(T - np.diag(np.diag(T))).max() < 1e-12 * RHO_A * L  # the centre is the centre of mass
    m, _ = free_beam(elements, "consistent")  # the assembly is the elements' consistent masses, summed
    assembled = np.zeros((m.n_coordinates, m.n_coordinates))
    for k in range(elements):
        dofs = np.r_[3 * k:3 * k + 6]
        le = L / elements
        pair = np.array([[2.0, 1.0], [1.0, 2.0]]) * RHO_A * le / 6
        for c, factor in ((0, 1.0), (1, 1.0), (2, w ** 2 / 12)):
            assembled[np.ix_(dofs[c::3], dofs[c::3])] += factor * pair
    assert m.mass_matrix().toarray() == pytest.approx(assembled, rel=1e-12, abs=1e-15 * RHO_A * L)


@pytest.mark.parametrize("mass_matrix, sign", [("consistent", 1), ("lumped", -1)])
def test_free_free_beam_has_three_rigid_modes_and_its_first_bending_frequency(mass_matrix, sign):
    """Nothing holding the link: the undamped problem K phi = w^2 M phi through the core's linearisation has
    three zero eigenvalues (two translations and a rotation; the linearisation's central differences leave them
    within 1e-4 of w1^2, measured 4e-6 to 1.5e-5: 0.1 Hz beside f1 = 42 Hz), then the free-free beam's
    f1 = 4.7300^2 / (2 pi L^2) sqrt(EI / rho A) (Blevins, table 8-1) at second order: measured at 10, 20, 40
    elements consistent +1.00/+0.25/+0.061 % (from above, order 1.99, 2.05), lumped -4.8/-1.27/-0.32 % (from
    below, order 1.93, 1.97)."""
    ref = 4.730040745 ** 2 / (2 * math.pi * L ** 2) * math.sqrt(EI / RHO_A)
    errors = []
    for elements in (20, 40):
        m, _ = free_beam(elements, mass_matrix)
        w2 = mb.modes(mb.linearize(m, mb.equilibrium(m))).omega_squared
        assert np.all(np.abs(w2[:3]) < 1e-4 * w2[3])
        errors.append(math.sqrt(w2[3]) / (2 * math.pi) / ref - 1)
    assert np.all(np.sign(errors) == sign) and abs(errors[-1]) < [1e-3, 4e-3][sign < 0]
    assert math.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("mass_matrix", ["consistent", "lumped"])
def test_flexible_pendulum_swinging_free_keeps_its_energy_at_rho_inf_1(mass_matrix):
    """The link pinned at one end, released horizontal under gravity, swings down through half a turn: kinetic +
    gravity + strain energy (``dynamics.forward.mechanical_energy``, which reads the mass coupling) is kept to
    1e-4 of m g L / 2 at rho_inf = 1, where the integrator has no numerical dissipation (measured, h = 4e-3 and
    2e-3 s: consistent 2.6e-5 / 3.5e-5, lumped 7.0e-5 / 8.4e-5, not shrinking with the step: the exchange with the
    stiff axial and bending modes the step does not resolve). With rho_inf = 0 the integrator's dissipation
    moves it 5 times as far at least (measured 8.7e-4 consistent, 1.2e-3 lumped)."""
    from fbl_cli.dynamics.forward import mechanical_energy

    m, chain = free_beam(6, mass_matrix, gravity=(0.0, -9.81))
    m.add(mb.Revolute("pin", mb.GROUND, chain.bodies[0], (0.0, 0.0)))
    m.compile()
    scale = RHO_A * L * 9.81 * L / 2
    drift = {}
    for rho in (1.0, 0.0):
        res = mb.simulate(m, 0.6, 4e-3, rho_inf=rho)
        assert res.success, res.message
        energy = mechanical_energy(m, res.q, res.v)
        drift[rho] = np.max(np.abs(energy - energy[0])) / scale
        assert res.q[-1, 2] < -2.5  # the whole link has swung past the bottom (-pi/2) towards the far side
    assert eq.beam_strain_energy(m, res.q).max() > 0
    assert drift[1.0] < 1e-4 and drift[0.0] > 5 * drift[1.0]


def test_statics_do_not_depend_on_the_mass_matrix():
    """The consistent mass's rows sum to the lumped node masses, so the weights, and every equilibrium, are the
    same: a cantilever under its own weight sits where the lumped one does (to 1e-12 of the deflection), and
    its tip deflection is the uniform load's rho A g L^4 / (8 EI) (small deflection theory; measured +0.21 % at 12
    elements: the weights act at the nodes, without end moments, and the 8.9 mm sag is 1.8 % of L)."""
    poses = {}
    for mass_matrix in ("consistent", "lumped"):
        m = mb.Model(gravity=(0.0, -9.81))
        chain = add_modelled_link(m, "beam", SLENDER.model_copy(update={"model": "fe", "mass_matrix": mass_matrix}),
                                  (0.0, 0.0), (1.0, 0.0), True, 0.0, 12)
        m.add(mb.Revolute("root", mb.GROUND, chain.bodies[0], (0.0, 0.0)))
        m.add(mb.Driver("clamp", "root", motion=lambda t: (0.0, 0.0, 0.0)))
        eqm = mb.equilibrium(m.compile())
        assert eqm.success, eqm.message
        poses[mass_matrix] = eqm.q
    sag = RHO_A * 9.81 * L ** 4 / (8 * EI)
    assert np.abs(poses["consistent"] - poses["lumped"]).max() < 1e-12 * sag
    assert -poses["consistent"][-2] == pytest.approx(sag, rel=3e-3)


def test_core_refuses_an_added_mass_that_is_not_symmetric_or_leaves_the_mass_matrix_indefinite():
    """``Beam.added_mass`` is checked when the model compiles: a 6 x 6 symmetric matrix, and bodies plus
    coupling positive definite (a coupling that takes more than the bodies hold is named)."""
    def model(added):
        m = mb.Model(gravity=(0.0, 0.0))
        m.add(mb.Body("n0", 1.0, 1.0, (0.0, 0.0)))
        m.add(mb.Body("n1", 1.0, 1.0, (1.0, 0.0)))
        m.add(mb.Beam("e", "n0", "n1", 1e6, 1e3, 0.0, added))
        return m

    pair = np.array([[-1.0, 1.0], [1.0, -1.0]])
    assert model(np.kron(pair, np.eye(3)) / 3).compile().mass_coupling is not None  # 1/3, 2/3: still definite
    with pytest.raises(ValueError, match="symmetric 6 x 6"):
        model(np.triu(np.ones((6, 6)))).compile()
    with pytest.raises(ValueError, match="not positive definite"):
        model(np.kron(pair, np.eye(3)) * 0.6).compile()


@pytest.mark.parametrize("mass_matrix", ["consistent", "lumped"])
def test_integrator_rings_at_the_linear_first_frequency_with_either_mass(mass_matrix):
    """The cantilever started along its first mode shape (``modes``' linearisation, with the mass coupling) rings,
    through the integrator's own mass assembly, at that f1 less the trapezoidal rule's relative period
    elongation (omega h)^2 / 12 at rho_inf = 1 (Hughes, The Finite Element Method, ch. 9): 200 steps a period,
    -8.22e-5; measured -8.23e-5 with both masses, whose f1 differ by 1.6 % (6.566 against 6.463 Hz)."""
    m, _ = cantilever("fe", 6, link=SLENDER.model_copy(update={"mass_matrix": mass_matrix}))
    found = mb.modes(mb.linearize(m, mb.equilibrium(m)), 1)
    f1, shape = found.natural_frequency[0], found.shapes[:, 0]
    v0 = 1e-3 * 2 * math.pi * f1 * shape / np.max(np.abs(shape[1::3]))  # a 1 mm tip amplitude
    res = mb.simulate(m, 4 / f1, 1 / (200 * f1), v0=v0, rho_inf=1.0)
    assert res.success, res.message
    y, t = res.q[:, -2], res.t  # the tip node's transverse displacement
    k = np.nonzero(np.diff(np.sign(y)) != 0)[0]
    crossings = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    ringing = 1 / (2 * np.mean(np.diff(crossings)))
    assert ringing / f1 - 1 == pytest.approx(-(2 * math.pi / 200) ** 2 / 12, rel=0.05)


def test_six_bar_link_mass_matrix_at_its_default_leaves_the_dump_alone():
    """``mass_matrix: consistent`` (the default) is not dumped, so the study hash (provenance, the sweep's resume
    key) of a six-bar study is as before the field; ``lumped`` is, and round-trips."""
    from small_study import small_study_dict

    from fbl_cli.schema import Study

    study = Study.model_validate(small_study_dict())
    assert not any("mass_matrix" in link for link in study.model_dump(mode="json")["links"].values())
    lumped = study.model_copy(update={"links": study.links.model_copy(
        update={"b": study.links.b.model_copy(update={"mass_matrix": "lumped"})})})
    dumped = lumped.model_dump(mode="json")
    assert dumped["links"]["b"]["mass_matrix"] == "lumped" and Study.model_validate(dumped) == lumped


def tip(model: str, count: int, load: float) -> np.ndarray:
    """(deflection / L, shortening / L, tip rotation) of the cantilever at static equilibrium under the dead
    tip load P = load EI / L^2. The FE link is axially stiff (EA L^2 / EI = 3e6), so its equilibrium is
    followed along the load (PL^2/EI = 0.1, 0.3, 0.6, 1, 1.5, 2, 3, ...), each start extrapolated from the last two; the
    axially rigid LPM takes the load at once."""
    m, chain = cantilever(model, count, tip_load=load * EI / L ** 2)
    body, at = chain.point(L)
    steps = np.r_[0.1, 0.3, 0.6, 1.0, 1.5, np.arange(2.0, load + 1e-9), load]
    path = np.unique(steps[steps <= load]) / load if model == "fe" else [1.0]
    q, before, t_before = None, None, 0.0
    for k, t in enumerate(path):
        start = q if before is None else q + (q - before) * (t - path[k - 1]) / (path[k - 1] - t_before)
        eqm = mb.equilibrium(m, start, t)
        assert eqm.success, eqm.message
        before, t_before, q = q, path[k - 1] if k else 0.0, eqm.q
    z = np.zeros_like(q)
    x, y = (mb.PointCoordinate("tip", body=body, at=at, axis=k).value(m, q, z, eqm.lam) for k in (0, 1))
    return np.array([-y / L, 1.0 - x / L, -q[3 * m.body_index(body) + 2]])


@pytest.mark.parametrize("load", [1.0, 2.0, 5.0, 10.0])
def test_fe_and_lpm_cantilevers_follow_the_elastica(load):
    """Tip deflection, shortening and rotation at PL^2/EI = 1, 2, 5, 10, both discretisations: FE second order
    (deflection and rotation error ratio 6 -> 12 elements 4 +- 8 %), within 0.3 % at 12 elements; the LPM at 20 units within 0.15 %."""
    ref = np.array(elastica_tip(load))
    coarse, fine = (np.abs(tip("fe", n, load) / ref - 1) for n in (6, 12))
    assert np.all(fine < 3e-3)
    # deflection and rotation at second order; the shortening's smaller error is not yet asymptotic at PL^2/EI = 5
    # (its ratio goes 3.2, 3.7 over 5, 10, 20 elements)
    assert coarse[[0, 2]] / fine[[0, 2]] == pytest.approx(4.0, rel=0.08)
    assert np.all(np.abs(tip("lpm", 20, load) / ref - 1) < 1.5e-3)


# Kane, Ryan & Banerjee (1987)'s spin-up: L = 10 m, rho A = 1.2 kg/m, EI = 14000 N m^2, EA = 2.8e7 N,
# the hub to 6 rad/s in 15 s along omega = (W/T) (t - T/(2 pi) sin(2 pi t / T))
_W = math.sqrt(12 * 14000 / 2.8e7)  # the strip width for EA / EI = 12 / w^2
KANE = Link(length=10.0, width=_W, thickness=2.8e7 / (7e10 * _W), hole_diameter=0.0,
            density=1.2 / (_W * 2.8e7 / (7e10 * _W)), youngs_modulus=7e10)
SPIN, RAMP = 6.0, 15.0


def spin_up(t: float) -> tuple[float, float, float]:
    """Hub angle, rate and acceleration of the spin-up."""
    a = 2 * math.pi / RAMP
    if t < RAMP:
        return (SPIN / RAMP * (t * t / 2 + (math.cos(a * t) - 1) / a ** 2), SPIN / RAMP * (t - math.sin(a * t) / a),
                SPIN / RAMP * (1 - math.cos(a * t)))
    return SPIN * (t - RAMP / 2), SPIN, 0.0


def spun_tip_deflection(model: str, count: int, t_end: float = 16.0, step: float = 0.02):
    """Times and the tip's deflection [m] across the hub's radial line through the spin-up."""
    m, chain = cantilever(model, count, link=KANE, motion=spin_up)
    res = mb.simulate(m, t_end, step)
    assert res.success, res.message
    body, at = chain.point(KANE.length)
    x, y = (mb.PointCoordinate("tip", body=body, at=at, axis=k).evaluate(m, res.q, res.v, res.lam) for k in (0, 1))
    hub = np.array([spin_up(t)[0] for t in res.t])
    return res.t, -np.sin(hub) * x + np.cos(hub) * y


def test_beam_spun_up_on_a_hub_stays_bounded_and_fe_agrees_with_lpm():
    """Geometric stiffening: the tip lags by at most the quasi-static deflection under the inertial load
    rho A alpha x without stiffening, and by less where the hub already turns (measured 0.94 of it at the peak,
    -0.58 m at t = 6.8 s); after the spin-up it rings at a few mm. FE (consistent mass) and LPM (12 each) agree
    to 2 % of the peak (measured 1.2 %; 0.5 % with the lumped FE mass, the LPM's kind)."""
    t, fe = spun_tip_deflection("fe", 12)
    _, lpm = spun_tip_deflection("lpm", 12)
    peak = int(np.argmin(fe))
    alpha = spin_up(t[peak])[2]
    unstiffened = 11 * (1.2 * alpha * KANE.length) * KANE.length ** 4 / (120 * 14000)
    assert 0.85 * unstiffened < -fe[peak] < unstiffened
    assert np.max(np.abs(fe[t > RAMP])) < 0.02 * -fe[peak]  # bounded once the hub turns steadily
    assert np.max(np.abs(fe - lpm)) < 0.02 * -fe[peak]


@pytest.mark.parametrize("field, value, named", [
    ("elements", 0, "links.b.elements"), ("elements", -3, "links.b.elements"),
    ("youngs_modulus", 0.0, "links.b.youngs_modulus"), ("model", "beam", "links.b.model"),
    ("mass_matrix", "diagonal", "links.b.mass_matrix")])
def test_bad_fe_link_is_refused_in_one_line_and_nothing_is_written(tmp_path, field, value, named):
    from small_study import small_study_dict
    from test_cli import _stderr, invoke, write_study

    data = small_study_dict()
    data["links"]["b"].update({"model": "fe", field: value})
    out = tmp_path / "out"
    result = invoke("simulate", write_study(tmp_path, data), "-q", "-o", out)
    assert result.exit_code == 2
    lines = _stderr(result).strip().splitlines()
    assert len(lines) == 1 and named in lines[0]
    assert not out.exists()


def test_odd_fe_r1_is_refused_as_its_lpm_units_are(tmp_path):
    """r1 is two halves joined by its axial spring: an even number of elements, as of LPM units."""
    from small_study import small_study_dict
    from test_cli import _stderr, invoke, write_study

    data = small_study_dict()
    data["links"]["r1"].update({"model": "fe", "elements": 5})
    result = invoke("validate", write_study(tmp_path, data))
    assert result.exit_code == 2 and "r1.elements must be even" in _stderr(result)


def test_thesis_six_bar_with_fe_links_runs_and_agrees_with_the_lpm():
    """The short thesis move (0.3 rad in 0.1 s from the toggle), FFR-RR, a and b as 8 elements against 16 LPM
    units: the coupler's peak deflection agrees to 1 % (measured -0.64 %; -0.37 % with the lumped FE mass). The
    peak torque is 4.5 % higher with FE links (4.671 against 4.468 N m; lumped 4.667): they stretch (E w t / L
    of a is 3.3e7 N/m, beside the r1 spring's 1e7 N/m at the toggle) where the LPM's are axially rigid. With ten
    times their EA (EI kept) the gap shrinks (measured +0.20 %): the difference is the axial compliance, not the
    bending discretisation."""
    from small_study import small_study_dict

    from fbl_cli.dynamics.inverse import run_inverse_dynamics
    from fbl_cli.mechanism.fe import with_link_model
    from fbl_cli.schema import Study

    base = Study.model_validate(small_study_dict())

    def figures(model: str, count: int, axial: float = 1.0) -> np.ndarray:
        links = {n: getattr(base.links, n).model_copy(update={
            "elements": count, "lpm_units": count, "youngs_modulus": axial * getattr(base.links, n).youngs_modulus,
            "bending_stiffness": getattr(base.links, n).flexural_rigidity() / getattr(base.links, n).stiffness_scale})
            for n in "ab"}
        st = with_link_model(base.model_copy(update={"links": base.links.model_copy(update=links)}), model)
        res = run_inverse_dynamics(st, "FFR-RR")
        assert res.success, res.message
        columns = " ".join(res.frame.columns)
        assert "b_horizontal_deflection" in columns and "b_deflection_1" in columns  # FE nodes read as LPM's
        return np.array([res.metrics["peak_torque [N m]"], res.metrics["peak_deflection_b [m]"]])

    lpm, fe, stiff = figures("lpm", 16), figures("fe", 8), figures("fe", 8, axial=10.0)
    assert abs(fe[1] / lpm[1] - 1) < 0.01 and abs(stiff[1] / lpm[1] - 1) < 0.01
    assert 0.0 < fe[0] / lpm[0] - 1 < 0.06
    assert abs(stiff[0] / lpm[0] - 1) < 0.5 * (fe[0] / lpm[0] - 1)


def test_validate_shows_both_discretisations_at_home_and_target(tmp_path):
    from small_study import small_study_dict
    from test_cli import invoke, write_study

    data = small_study_dict()
    data["links"]["a"]["elements"] = 6
    result = invoke("validate", write_study(tmp_path, data))
    assert result.exit_code == 0
    lines = [ln for ln in result.stdout.splitlines() if ln.startswith(("  lpm (", "  fe ("))]
    assert [ln.split(" at ")[0].strip() for ln in lines] == ["lpm (a 4, b 4)"] * 2 + ["fe (a 6, b 10)"] * 2
    assert [ln.split(" at ")[1].split()[0] for ln in lines] == ["home", "target"] * 2
    for line in lines:  # three frequencies each
        assert line.endswith(" Hz") and len(line.split(": ")[1].split(", ")) == 3
    # the first: 1040.8 / 116.7 Hz (LPM) against 1062.5 / 109.8 Hz (FE, consistent mass), the FE links' axial
    # compliance (which the LPM lacks) lowering the loop's mode at 0.3 rad by 6 %
    first = [float(ln.split(": ")[1].split(",")[0]) for ln in lines]
    assert first[2] == pytest.approx(first[0], rel=0.03) and first[3] == pytest.approx(first[1], rel=0.1)


def test_free_fe_cantilever_keeps_its_energy_and_its_strain_energy_is_the_work_of_the_load():
    """Energy balance, two ways. Statics: the strain energy under a small tip load P equals half its work,
    P delta / 2 (Clapeyron). Dynamics: the undamped cantilever set swinging (a velocity field along it) keeps
    kinetic + strain energy (dynamics.forward.mechanical_energy) to 1e-6 over five periods with
    rho_inf = 1 (the trapezoidal rule; measured 6e-8 with the consistent mass)."""
    from fbl_cli.dynamics.forward import mechanical_energy

    m, chain = cantilever("fe", 6, tip_load=1e-3 * EI / L ** 2)
    eqm = mb.equilibrium(m, None, 1.0)
    body, at = chain.point(L)
    delta = -mb.PointCoordinate("tip", body=body, at=at, axis=1).value(m, eqm.q, 0 * eqm.q, eqm.lam)
    assert eq.beam_strain_energy(m, eqm.q)[0] == pytest.approx(0.5 * 1e-3 * EI / L ** 2 * delta, rel=1e-6)

    m, chain = cantilever("fe", 6)
    v0 = np.zeros(m.n_coordinates)
    x = m.initial_coordinates()[0::3]
    v0[1::3], v0[2::3] = 0.05 * (x / L) ** 2, 0.05 * 2 * x / L ** 2  # a smooth transverse velocity, root at rest
    period = 1 / clamped_free_frequencies(EI, RHO_A, L, 1)[0]
    res = mb.simulate(m, 5 * period, period / 200, v0=v0, rho_inf=1.0)
    assert res.success, res.message
    energy = mechanical_energy(m, res.q, res.v)
    assert energy[0] > 0 and np.max(np.abs(energy / energy[0] - 1)) < 1e-6


def test_the_mass_coupling_in_numpy_is_scipys_bit_for_bit():
    """``Model.coupling_times`` and ``dense_mass_matrix`` (numpy: a trim without scipy) against scipy's CSR
    product and dense mass matrix, bit for bit: the thesis six-bar with finite-element links on every pattern that
    has a flexible link, on gravity's vector and on random vectors spanning 16 decades; a coupling with an entry
    given three times (the order of scipy's sum is its sort's) goes through scipy and still gives its product."""
    from fbl_cli.dynamics.trim import ramp_reference
    from fbl_cli.mechanism import build
    from fbl_cli.mechanism.fe import with_link_model
    from fbl_cli.schema import ALL_PATTERNS
    from fbl_cli.schema.load import load_study

    study = with_link_model(load_study("studies/thesis.yaml"), "fe")
    rng = np.random.default_rng(0)
    checked = 0
    for pattern in ALL_PATTERNS:
        m = build(study, pattern, reference=ramp_reference(1.0)).model
        assert m.has_mass_coupling == ("F" in pattern)
        if not m.has_mass_coupling:
            assert m.mass_coupling is None
            continue
        vectors = [np.tile([*m.gravity, 0.0], m.n_bodies)] + [
            rng.standard_normal(m.n_coordinates) * 10.0 ** rng.integers(-8, 8, m.n_coordinates) for _ in range(5)]
        for x in vectors:
            assert m.coupling_times(x).tobytes() == (m.mass_coupling @ x).tobytes()
        assert m.dense_mass_matrix().tobytes() == m.mass_matrix().toarray().tobytes()
        checked += 1
    assert checked == 31
    three = mb.Model(gravity=(0.0, 0.0))  # three elements on the same two nodes: each coupling entry given 3 times
    three.add(mb.Body("n0", 1.0, 1.0, (0.0, 0.0)))
    three.add(mb.Body("n1", 1.0, 1.0, (1.0, 0.0)))
    coupling = np.kron(np.array([[-1.0, 1.0], [1.0, -1.0]]), np.eye(3)) / 10
    for name in ("e0", "e1", "e2"):
        three.add(mb.Beam(name, "n0", "n1", 1e6, 1e3, 0.0, coupling))
    three.compile()
    x = rng.standard_normal(6)
    assert np.array_equal(three.coupling_times(x), three.mass_coupling @ x)
    assert np.allclose(three.dense_mass_matrix(), np.eye(6) + 3 * coupling, rtol=0, atol=1e-15)
