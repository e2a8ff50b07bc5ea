"""The six-bar builder and its LPM links against beam theory and an independent rigid-body computation."""

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.dynamics.inverse import run_inverse_dynamics
from fbl_cli.dynamics.modes import run_modes
from fbl_cli.schema.load import load_study
from fbl_cli.mechanism import add_link, build_sixbar
from fbl_cli.schema import Link, RigidVariant

from reference_sixbar import RigidSixBar

STRIP = Link(length=0.5, width=0.02, thickness=0.005, hole_diameter=0.0, density=2700.0, youngs_modulus=70e9)
EI = 70e9 * 0.005 * 0.02 ** 3 / 12
RHO_A = 2700.0 * 0.02 * 0.005


def cantilever(units, tip_load=None, alpha=0.0):
    """A strip clamped at x = 0 (root piece pinned and held by a driver), along +x, no gravity."""
    m = mb.Model(gravity=(0.0, 0.0))
    chain = add_link(m, "beam", STRIP, (0.0, 0.0), (1.0, 0.0), True, alpha, units=units)
    m.add(mb.Revolute("root", mb.GROUND, chain.bodies[0], (0.0, 0.0)))
    m.add(mb.Driver("clamp", "root", motion=lambda t: (0.0, 0.0, 0.0)))
    if tip_load is not None:
        m.add(mb.Force("load", chain.bodies[-1], (STRIP.length, 0.0), (0.0, -tip_load)))
    return m.compile(), chain


def first_frequency(units, alpha=0.0):
    m, _ = cantilever(units, alpha=alpha)
    eqm = mb.equilibrium(m)
    return mb.modes(mb.linearize(m, eqm), 2)


EULER_BERNOULLI = 1.8751 ** 2 * np.sqrt(EI / (RHO_A * 0.5 ** 4)) / (2 * np.pi)


def test_lpm_cantilever_frequency_converges_to_beam_theory():
    errors = [abs(first_frequency(n).natural_frequency[0] / EULER_BERNOULLI - 1) for n in (10, 20, 40)]
    assert errors[1] < 0.02
    assert errors[0] > errors[1] > errors[2]


def test_lpm_damping_is_stiffness_proportional():
    """b_R = alpha k_R makes C = alpha K, so every mode has zeta = alpha*omega/2 (Rayleigh damping)."""
    alpha = 2.5781e-5
    md = first_frequency(20, alpha)
    assert list(md.kind) == ["oscillatory", "oscillatory"]
    omega = np.sqrt(md.omega_squared[:2])  # undamped: C = alpha K keeps the undamped shapes and |lambda| = omega
    assert 2 * np.pi * md.natural_frequency == pytest.approx(omega, rel=1e-9)
    assert md.damping_ratio == pytest.approx(alpha * omega / 2, rel=1e-4)
    assert np.all(md.damped_frequency < md.natural_frequency)


def test_lpm_cantilever_tip_deflection():
    P = 0.5
    m, chain = cantilever(20, tip_load=P)
    eqm = mb.equilibrium(m)
    assert eqm.success
    tip = mb.PointCoordinate("tip", body=chain.bodies[-1], at=(STRIP.length, 0.0), axis=1)
    deflection = -tip.value(m, eqm.q, np.zeros_like(eqm.q), eqm.lam)
    assert deflection == pytest.approx(P * 0.5 ** 3 / (3 * EI), rel=0.02)
    # the midpoint-rule LPM is P L^3/(3 EI) (1 - 1/(4 N^2)): check the formulation, not just the tolerance
    assert deflection == pytest.approx(P * 0.5 ** 3 / (3 * EI) * (1 - 1 / (4 * 20 ** 2)), rel=1e-3)


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


def test_builder_body_counts_and_mass(thesis):
    rigid = build_sixbar(thesis, "RRR-RR")
    assert rigid.model.n_bodies == 6  # a, b, c, r and the two halves of r1
    flex = build_sixbar(thesis, "FFR-RR")
    assert flex.model.n_bodies == 6 + thesis.links.a.lpm_units + thesis.links.b.lpm_units
    links = sum(getattr(thesis.links, k).link_mass() for k in ("a", "b", "c", "r", "r1"))
    pins = thesis.pins.A + thesis.pins.C + thesis.pins.R + thesis.pins.M
    assert flex.moving_mass == pytest.approx(links + pins, rel=1e-12)
    assert rigid.moving_mass == pytest.approx(links + pins, rel=1e-12)


def test_rigid_sixbar_torque_matches_virtual_work(thesis):
    """RRR-RR with a stiff r1 spring against tau = J qdd + J'/2 qd^2 + V' from the kinematics alone.

    The move starts at q = 0.3 rad: leaving the toggle at q = 0 excites the mechanism mode
    (four-bar against the r1 spring, an unstable real pole pair at the toggle), which a rigid 1-DOF model lacks.
    """
    from fbl_cli.mechanism.motion import Reference
    from fbl_cli.schema import ReferenceMotion, Segment

    motion = ReferenceMotion(start=0.3, segments=(Segment(target=1.5, duration=0.5, hold=0.1),))
    stiff = thesis.model_copy(update={
        "r1_spring": thesis.r1_spring.model_copy(update={"stiffness": 1e9, "damping": 1e4}),
        "integrator": thesis.integrator.model_copy(update={"step": 5e-4}),
        "reference": motion,
    })
    res = run_inverse_dynamics(stiff, "RRR-RR")
    assert res.success and res.stats["max_constraint_residual [m]"] < 1e-8
    f = res.frame
    t = f["time [s]"].to_numpy()
    ref = RigidSixBar.of_study(thesis)
    q, qd, qdd = Reference.from_schema(motion).evaluate(t)
    expected = np.array([ref.driving_torque(*x) for x in zip(q, qd, qdd)])
    got = f["driving_torque [N m]"].to_numpy()
    assert np.max(np.abs(got - expected)) < 0.005 * np.max(np.abs(expected))


def test_static_holding_torque_matches_virtual_work(thesis):
    """Trim of the rigid six-bar at q = 0.8 rad: holding torque equals V'(q)."""
    res = run_modes(thesis, "RRR-RR", 0.8)
    assert res.success
    ref = RigidSixBar.of_study(thesis)
    assert res.holding_torque == pytest.approx(ref.dV(0.8), rel=1e-3)


def test_flexible_sixbar_free_motion_conserves_energy(thesis):
    """FFR-RR released, no gravity, no damping, spun from rest: kinetic + spring energy drift < 0.1 % in 1 s.

    Generalized-alpha with rho_inf = 1 conserves energy to O(h^2) on nonlinear systems: 1.7 % at
    h = 1 ms, 0.43 % at 0.5 ms, 0.07 % at 0.2 ms (measured), so the step, not the tolerance, is set here.
    """
    from fbl_cli.mechanism import r1_extension

    free = thesis.model_copy(update={"gravity": (0.0, 0.0), "lpm_damping": 0.0,
                                     "r1_spring": thesis.r1_spring.model_copy(update={"damping": 0.0})})
    built = build_sixbar(free, "FFR-RR", with_driver=False)
    m = built.model
    q = mb.assemble(m)
    k = m.body_index("r")
    v = np.zeros_like(q)
    v[3 * k:3 * k + 3] = [3.0 * q[3 * k + 1], -3.0 * q[3 * k], -3.0]  # r spinning about O_r
    res = mb.simulate(m, 1.0, step=2e-4, q0=q, v0=v, rho_inf=1.0)
    assert res.success and res.stats.max_constraint_residual < 1e-8
    kinetic = 0.5 * np.sum(m.mass_diagonal * res.v ** 2, axis=1)
    th = np.hstack([res.q[:, 2::3], np.zeros((len(res.t), 1))])
    bending = 0.5 * np.sum(m.rs_k * (th[:, m.rs_j] - th[:, m.rs_i] - m.rs_rest) ** 2, axis=1)
    axial = np.array([0.5 * m.ts_k[0] * r1_extension(built, x) ** 2 for x in res.q])
    E = kinetic + bending + axial
    assert np.ptp(E) / E[0] < 1e-3


def test_rigid_arc_link_mass_properties_match_the_thin_arc():
    """A quarter-circle link as one body: centroid and inertia of a thin circular arc (I = m R^2 - m d^2)."""
    phi, chord = np.pi / 2, 0.2
    arc = Link(length=chord, centre_line="arc", arc_angle=phi, width=1e-5, hole_diameter=0.0, mass=0.05)
    m = mb.Model(gravity=(0.0, 0.0))
    add_link(m, "arc", arc, (0.0, 0.0), (1.0, 0.0), False, 0.0)
    body = m.bodies[0]
    R = chord / (2 * np.sin(phi / 2))
    d = R * np.sin(phi / 2) / (phi / 2)  # centroid distance from the arc's centre
    centre_y = -R * np.cos(phi / 2)  # the arc bulges to the left (+y) of the chord along +x
    assert body.mass == pytest.approx(0.05, rel=1e-12)
    assert body.position == pytest.approx((chord / 2, centre_y + d), abs=1e-9)
    assert body.inertia == pytest.approx(0.05 * (R ** 2 - d ** 2), rel=1e-4)


def test_flexible_arc_link_keeps_mass_and_centroid():
    """An LPM arc chain carries the rigid arc's mass and centre of mass, and bulges to ``arc_side``."""
    arc = Link(length=0.2, centre_line="arc", arc_angle=np.pi / 2, arc_side="right", mass=0.05, lpm_units=12)
    rigid, flexible = mb.Model(), mb.Model()
    add_link(rigid, "r", arc, (0.0, 0.0), (1.0, 0.0), False, 0.0)
    add_link(flexible, "f", arc, (0.0, 0.0), (1.0, 0.0), True, 0.0)
    masses = np.array([b.mass for b in flexible.bodies])
    com = (masses[:, None] * np.array([b.position for b in flexible.bodies])).sum(0) / masses.sum()
    assert masses.sum() == pytest.approx(0.05, rel=1e-12)
    assert com == pytest.approx(rigid.bodies[0].position, abs=1e-9)
    assert com[1] < 0  # right of the chord along +x


def test_flexible_sixbar_torque_matches_exudyn(thesis):
    """FFF-RR at N = 10 against Exudyn (C++, its own rigid-body, joint and spring formulation).

    tests/reference holds Exudyn's driving torque for the same model, start state and step,
    written by ``benchmarks/exudyn_compare.py --save-reference`` (Exudyn is not needed here).
    """
    import re
    from pathlib import Path

    import pandas as pd

    from fbl_cli.mechanism.motion import Reference
    from fbl_cli.schema import ReferenceMotion, Segment

    path = Path(__file__).parent / "reference" / "exudyn_sixbar_FFF-RR_N10.csv"
    step = float(re.search(r"step ([0-9.e-]+) s", path.read_text().splitlines()[0]).group(1))
    exu = pd.read_csv(path, comment="#")
    links = {k: getattr(thesis.links, k).model_copy(update={"lpm_units": 10}) for k in ("a", "b", "c", "r", "r1")}
    motion = ReferenceMotion(start=0.0, segments=(Segment(target=np.pi / 2, duration=0.5, hold=0.5),))
    study = thesis.model_copy(update={"links": thesis.links.model_copy(update=links), "reference": motion})
    built = build_sixbar(study, "FFF-RR", reference=Reference.from_schema(motion))
    start = mb.equilibrium(built.model)
    res = mb.simulate(built.model, 1.0, step=step, q0=start.q, rho_inf=study.integrator.rho_inf)
    assert res.success
    tau = np.interp(exu["time [s]"], res.t, res.sensor(built.model, mb.DriverLoad("tau", driver="motor")))
    ref = exu["driving_torque [N m]"].to_numpy()
    assert np.max(np.abs(ref)) > 0.8  # the toggle-departure ringing is in the reference
    assert np.max(np.abs(tau - ref)) < 1e-4 * np.max(np.abs(ref))  # measured: 4.5e-7


def test_rigid_build_changes_the_rigid_pattern_only(thesis):
    """A heavier, wider rigid build of link a: RRR-RR gains its extra mass, FRR-RR (a flexible) does not,
    and the rigid body's inertia is that of the rigid strip, m (L^2 + w^2) / 12."""
    heavy = thesis.links.a.model_copy(update={"rigid": RigidVariant(mass=0.09, width=0.03)})
    study = thesis.model_copy(update={"links": thesis.links.model_copy(update={"a": heavy})})
    gain = 0.09 - thesis.links.a.link_mass()
    assert build_sixbar(study, "RRR-RR").moving_mass == pytest.approx(
        build_sixbar(thesis, "RRR-RR").moving_mass + gain, rel=1e-12)
    assert build_sixbar(study, "FRR-RR").moving_mass == pytest.approx(
        build_sixbar(thesis, "FRR-RR").moving_mass, rel=1e-12)
    body = build_sixbar(study, "RRR-RR").model.bodies
    a = next(b for b in body if b.name == "a")
    assert a.mass == pytest.approx(0.09, rel=1e-12)
    assert a.inertia == pytest.approx(0.09 * (thesis.links.a.length**2 + 0.03**2) / 12, rel=1e-9)
