"""Static equilibrium (trim) of unsymmetric six-bars at the toggle, against the rigid mechanism's virtual work.

At the home pose q = 0, r and r1 are collinear (a toggle). With a = c the four-bar's gravity has
no arm along the mechanism's remaining motion (the coupler's middle M moving across r1), so the
toggle is an equilibrium (unstable: gravity tips it, the r1 spring stiffens only with the square
of the tilt). With a != c it is not: the four-bar leans until the tilted r1 spring takes the
unbalance, a few mrad of crank angle, and the motor holds a torque. Three equilibria near the
toggle, or one past the fold when the unbalance is large. ``SprungSixBar`` (rigid links, r1 an
axial spring, 1-DOF energy in the crank angle; tests/reference_sixbar.py) finds them all by
bracketing dV/dphi = 0 and gives the holding torque dV/dq: the multibody trim must land on one of
them, the one nearest the toggle (Newton from the toggle) or the only one, with its torque and
its stability.
"""

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.dynamics.forward import mechanical_energy
from fbl_cli.dynamics.trim import trim_at
from fbl_cli.mechanism import build_sixbar
from fbl_cli.multibody.equations import JacobianAssembler
from fbl_cli.multibody.statics import FORCE_ROUNDOFF, force_floor
from fbl_cli.schema.load import load_study
from fbl_cli.sweep.grid import apply_values

from reference_sixbar import A_EXACT, THESIS_MASSES, SprungSixBar

R, B, BASE, R1 = 0.0675, 0.135, 0.27, 0.135


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


def _geometry(length):
    """a.length, and the c and r1 lengths that close the home pose with it.

    Within 1e-6 m of the synthesis value only a changes: the r1 spring then takes up the
    misclosure (a +-10 N preload; the build accepts 1e-4 of r1). Further away c = a and r1
    are changed with it, so that the home pose still closes as a toggle.
    """
    if abs(length - A_EXACT) <= 1e-6:
        return {"a": length, "c": A_EXACT, "r1": R1}
    return {"a": length, "c": length, "r1": float(np.sqrt(length ** 2 - ((BASE - B) / 2) ** 2)) - R}


def _crank_angle(built, eqm):
    sensor = {s.name: s for s in built.sensors}["crank_angle"]
    return float(sensor.value(built.model, eqm.q, np.zeros_like(eqm.q), eqm.lam))


@pytest.mark.parametrize("length", [A_EXACT - 1e-6, A_EXACT, A_EXACT + 1e-6, 0.20, 0.23])
@pytest.mark.parametrize("mass", [0.05, 0.06, 0.0615, 0.061852, 0.062, 0.07])
def test_unsymmetric_sixbar_trims_at_the_toggle_as_virtual_work_says(thesis, mass, length):
    """Every (a.mass, a.length) trims at q = 0 (rigid links), onto a root of the reference's dV/dphi.

    Tolerances: the crank angle to 1e-7 rad (the solver's pose tolerance, 1e-6 of its largest
    lever arm, 0.135 m); the torque to 1e-6 relative plus 1e-8 N m: the joints close to ~1e-12 m,
    which the 1e7 N/m spring turns into 1e-5 N along r1, times r (0.0675 m) and r1's tilt (< 1.2e-2).
    """
    geo = _geometry(length)
    study = apply_values(thesis, [("links.a.mass", mass), ("links.a.length", geo["a"]),
                                  ("links.c.length", geo["c"]), ("links.r1.length", geo["r1"])])
    built, eqm = trim_at(study, "RRR-RR", 0.0)
    assert eqm.success, eqm.message
    ref = SprungSixBar(a=geo["a"], c=geo["c"], r1=geo["r1"], masses=dict(THESIS_MASSES, a=mass),
                       stiffness=study.r1_spring.stiffness)
    roots = ref.equilibria(0.0, span=0.02, samples=801)
    assert len(roots) in (1, 3)
    nearest = roots[int(np.argmin(np.abs(np.array(roots) - ref.phi0)))]
    crank = _crank_angle(built, eqm)
    assert crank == pytest.approx(nearest, abs=1e-7)
    torque = float(eqm.driver_loads(built.model)[0])
    assert torque == pytest.approx(ref.holding_torque(nearest, 0.0), rel=1e-6, abs=1e-8)
    # stable exactly where the reference's potential is convex in the crank angle
    assert mb.stability(built.model, eqm).stable == (ref.stiffness_phi(nearest, 0.0) > 0)


def test_unsymmetric_sixbar_trims_away_from_the_toggle(thesis):
    """At q = 0.5 rad the mechanism is no longer singular: the rigid six-bar's V'(q) (r1 rigid)."""
    from reference_sixbar import RigidSixBar

    study = apply_values(thesis, [("links.a.mass", 0.07)])
    built, eqm = trim_at(study, "RRR-RR", 0.5)
    assert eqm.success, eqm.message
    ref = RigidSixBar(masses=dict(THESIS_MASSES, a=0.07))
    # r1 stretches by tension / k ~ 1e-7 m: a relative effect of ~1e-6 on the torque
    assert float(eqm.driver_loads(built.model)[0]) == pytest.approx(ref.dV(0.5), rel=1e-5)
    assert _crank_angle(built, eqm) == pytest.approx(ref.crank_angle(0.5), abs=1e-5)


@pytest.mark.parametrize("mass", [0.06, 0.062, 0.07])
def test_thesis_pattern_with_an_unsymmetric_crank_trims_in_equilibrium_by_energy(thesis, mass):
    """The issue's cases: the thesis pattern FFR-RR with a.mass 0.06 / 0.062 / 0.07 (c 0.061852).

    With a and b flexible the rigid reference does not apply: b's bending at M (48 EI / b^3 =
    4.5e6 N/m) is as soft as the r1 spring, and micrometres of sag move the toggle's equilibrium
    by mrad. Instead the trim is checked with the model's potential energy (``mechanical_energy``,
    the energy formula, not the force law the solver balances): at the trimmed pose it is stationary
    along every direction the held mechanism can move, and its derivative along the motion that
    turns the motor is the holding torque (virtual work), both by central differences.
    """
    study = apply_values(thesis, [("links.a.mass", mass)])
    held, eqm = trim_at(study, None, 0.0)
    assert eqm.success, eqm.message
    torque = float(eqm.driver_loads(held.model)[0])
    free = build_sixbar(study, with_driver=False)  # the same bodies and joints, motor not held
    model = free.model
    jac = JacobianAssembler(model)
    G = jac.matrix(jac.values(model, eqm.q)).toarray()
    N = np.linalg.svd(G)[2][G.shape[0]:].T  # admissible motions of the released mechanism
    k = 3 * model.body_index(free.links["r"].bodies[0]) + 2  # r's rotation: -q (O_r measures ground - r)
    motor = -N[k]
    turn = N @ motor / (motor @ motor)  # unit motor rate, no component along motions that hold q
    held_motions = N - np.outer(turn, motor)  # motions with the motor still

    def energy(q):
        return float(mechanical_energy(model, q, np.zeros_like(q))[0])

    def slope(direction, h=1e-7):
        up = mb.assemble(model, eqm.q + h * direction)
        down = mb.assemble(model, eqm.q - h * direction)
        return (energy(up) - energy(down)) / (2 * h)

    weight = float(np.sum(model.mass_diagonal[1::3])) * 9.81
    scale = weight * 0.27  # the largest gravity moment over the model: 0.6 N m
    for j in range(held_motions.shape[1]):
        d = held_motions[:, j]
        assert abs(slope(d / np.max(np.abs(d)))) < 1e-6 * scale
    assert slope(turn) == pytest.approx(torque, abs=1e-6 * scale)


@pytest.mark.parametrize("pattern", ["RRR-RR", "FFR-RR"])
def test_trim_without_gravity_is_the_unloaded_build_pose(thesis, pattern):
    """gravity [0, 0]: no load at all, so the assembled build pose (every spring at rest) is the
    equilibrium and the motor holds nothing. The force test is relative to the loads, which are
    zero here: it needs the round-off floor (stiffness times length) not to ask for 0 < 1e-18.
    The pose is compared to the solver's pose tolerance (1e-6 of its 0.135 m lever arm): without
    gravity the toggle mode has no stiffness at all (the spring's is quartic), so along it the
    round-off residual leaves the pose free to ~1e-11."""
    study = apply_values(thesis, [("gravity", [0.0, 0.0])])
    built, eqm = trim_at(study, pattern, 0.0)
    assert eqm.success, eqm.message
    np.testing.assert_allclose(eqm.q, mb.assemble(built.model), rtol=0, atol=1e-6 * 0.135)
    assert abs(float(eqm.driver_loads(built.model)[0])) < 1e-12
    assert force_floor(built.model) == pytest.approx(
        FORCE_ROUNDOFF * np.finfo(float).eps * study.r1_spring.stiffness * 0.135, rel=0.5)


def test_no_equilibrium_says_why():
    """A pinned arm under a constant torque and nothing else: the potential -T theta has no minimum."""
    m = mb.Model(gravity=(0.0, 0.0))
    m.add(mb.Body("arm", 1.0, 0.1, (0.5, 0.0), 0.0))
    m.add(mb.Revolute("pin", mb.GROUND, "arm", (0.0, 0.0)))
    m.add(mb.Torque("push", "arm", value=1.0))
    m.compile()
    eqm = mb.equilibrium(m, max_iterations=30)
    assert not eqm.success
    assert "(on arm " in eqm.message and "no equilibrium exists" in eqm.message


def test_a_spring_too_stiff_for_double_precision_is_refused(thesis):
    """r1 at 1e30 N/m: its force's round-off (eps k L = 3e13 N) swamps the 1 N loads, so no balance can
    be told from another; refused at once with the reason, not "converged" on a vacuous force test."""
    study = apply_values(thesis, [("r1_spring.stiffness", 1e30)])
    _, eqm = trim_at(study, "RRR-RR", 0.0)
    assert not eqm.success
    assert "too stiff to be resolved" in eqm.message and "1e+30 N/m" in eqm.message
    _, fine = trim_at(apply_values(thesis, [("r1_spring.stiffness", 1e10)]), "RRR-RR", 0.0)
    assert fine.success, fine.message


def test_fe_sixbar_of_a_second_geometry_trims_as_virtual_work_says():
    """studies/sixbar_large.yaml with FE a and b: Newton's first step takes out 99.98 % of the force, yet the
    simplified correction grows along the toggle's soft mode; the step is kept and the trim converges (it
    failed before). At q = 0.8 rad the holding torque is the rigid six-bar's V'(q) (the links' static
    deflection moves it by ~1e-5)."""
    from reference_sixbar import RigidSixBar

    study = load_study("studies/sixbar_large.yaml")
    study = apply_values(study, [("links.a.model", "fe"), ("links.b.model", "fe")])
    _, home = trim_at(study, None, 0.0)
    assert home.success, home.message
    built, eqm = trim_at(study, None, 0.8)
    assert eqm.success, eqm.message
    ref = RigidSixBar.of_study(study)
    assert float(eqm.driver_loads(built.model)[0]) == pytest.approx(ref.dV(0.8), rel=1e-3)


@pytest.mark.parametrize("link_model", ["lpm", "fe"])
@pytest.mark.parametrize("pattern,angle", [("FFR-RR", np.pi / 2), ("FFF-FF", 1.0), ("RFR-FR", 0.7854)])
def test_trim_from_the_rigid_motion_is_the_trim_from_home(thesis, link_model, pattern, angle):
    """The rigid six-bar's motion as the trim's start (``rigid_start``) ends in the equilibrium that Newton from
    the home pose finds (the second path: the start it replaces), same pose, multipliers and holding torque, in
    a few iterations instead of 20-35 (thesis FFR-RR at pi/2: 22 -> 1 with LPM links, 34 -> 2 with FE)."""
    from fbl_cli.dynamics.trim import home_equilibrium, ramp_reference, rigid_start, trim
    from fbl_cli.mechanism import build
    from fbl_cli.mechanism.fe import with_link_model

    study = with_link_model(thesis, link_model)
    built = build(study, pattern, reference=ramp_reference(angle))
    home = home_equilibrium(built)
    start = rigid_start(study, pattern, built, angle, home)
    moved, old = trim(built, angle, home=home, start=start), trim(built, angle, home=home)
    assert moved.success and old.success
    assert np.max(np.abs(moved.q - old.q)) < 1e-10
    assert moved.driver_loads(built.model)[0] == pytest.approx(old.driver_loads(built.model)[0], rel=1e-8, abs=1e-12)
    assert moved.iterations <= 3 < old.iterations


def test_rigid_start_moves_each_link_as_a_rigid_body(thesis):
    """Every link's bodies keep their distances and relative rotations (a rigid motion of the home pose), and a
    rigid link's body lands on the rigid six-bar's trim; an all-rigid pattern has no start of its own."""
    from fbl_cli.dynamics.trim import RIGID, home_equilibrium, ramp_reference, rigid_start, trim
    from fbl_cli.mechanism import build

    angle = 1.2
    built = build(thesis, "FFR-RR", reference=ramp_reference(angle))
    home = home_equilibrium(built)
    q = rigid_start(thesis, "FFR-RR", built, angle, home)
    index = {b.name: 3 * k for k, b in enumerate(built.model.bodies)}
    for chain in built.links.values():
        rows = np.array([index[b] for b in chain.bodies])
        xy0, xy1 = home.q[rows[:, None] + [0, 1]], q[rows[:, None] + [0, 1]]
        d0, d1 = xy0[:, None] - xy0[None], xy1[:, None] - xy1[None]
        assert np.allclose(np.linalg.norm(d0, axis=2), np.linalg.norm(d1, axis=2), atol=1e-14)
        turn = q[rows + 2] - home.q[rows + 2]
        assert np.allclose(turn, turn[0], atol=1e-14)
    rigid = build(thesis, RIGID, reference=ramp_reference(angle))
    target = trim(rigid, angle)
    k, j = index[built.links["c"].bodies[0]], 3 * [b.name for b in rigid.model.bodies].index(rigid.links["c"].bodies[0])
    assert np.allclose(q[k:k + 3], target.q[j:j + 3], atol=1e-12)
    assert rigid_start(thesis, RIGID, rigid, angle, home_equilibrium(rigid)) is None


def test_trim_at_stays_on_the_driven_branch_of_an_unsymmetric_six_bar():
    """thesis_curved FRF-RF at 1.78 rad: Newton from the home pose alone ends with the coupler turned 4.4 rad
    (holding torque -0.060 against -0.10 N m either side), a branch the closure test does not tell; ``trim_at``
    starts from the rigid six-bar's motion and keeps the coupler where the rigid six-bar's closed-form
    kinematics put it (the links' flexibility moves it by ~1e-5 rad, not radians)."""
    from reference_sixbar import RigidSixBar

    study = load_study("studies/thesis_curved.yaml")
    ref = RigidSixBar.of_study(study)
    _, home = trim_at(study, "FRF-RF", 0.0)
    for q in (1.7, 1.78, 1.85):
        built, eqm = trim_at(study, "FRF-RF", q)
        assert eqm.success, eqm.message
        b = 3 * [body.name for body in built.model.bodies].index("b") + 2
        turned = eqm.q[b] - home.q[b]
        assert turned == pytest.approx(ref.coupler_angle(q) - ref.coupler_angle(0.0), abs=1e-3), q
