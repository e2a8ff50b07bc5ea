"""The six-bar as a generic study (``sixbar_as_generic``) built by ``build_generic``: the translated study validates,
and the model it builds matches the geometry, the masses and the sensors worked out by hand."""

import numpy as np
import pytest

from fbl_cli import multibody as mb
from fbl_cli.mechanism import build_sixbar
from fbl_cli.mechanism.sixbar import sixbar_as_generic
from fbl_cli.schema import Study
from fbl_cli.schema.generic import GenericMechanism
from fbl_cli.schema.load import load_study

from reference_sixbar import A_EXACT, THESIS_MASSES, THESIS_PINS

J_ROTOR = 1e-6 * 21.0 ** 2  # the thesis motor's rotor inertia reflected through its 21:1 gearbox [kg m^2]
HOME = {"O_r": (0.0, 0.0), "O_a": (-0.135, 0.0), "O_c": (0.135, 0.0), "R": (0.0, 0.0675),
        "M": (0.0, 0.2025), "A": (-0.0675, 0.2025), "C": (0.0675, 0.2025)}  # the thesis geometry at q = 0 [m]


@pytest.fixture(scope="module")
def thesis():
    return load_study("studies/thesis.yaml")


def _point(model, q, body, local):
    """Global position of a body-fixed point at pose q."""
    if body == mb.GROUND:
        return np.asarray(local, float)
    x, y, th = q[3 * model.body_index(body):3 * model.body_index(body) + 3]
    c, s = np.cos(th), np.sin(th)
    return np.array([x + c * local[0] - s * local[1], y + s * local[0] + c * local[1]])


def test_translated_sixbar_validates_as_a_generic_study(thesis):
    spec = sixbar_as_generic(thesis, "FFR-RF", motor_input=True, reflected_inertia=J_ROTOR,
                             payloads=[("b", 0.25, 0.01), ("r1", 0.75, 0.002)])
    data = thesis.model_dump(exclude={"links", "pattern", "base", "pins", "r1_spring", "lpm_damping", "motor",
                                      "residual_band", "sweep", "control"})
    data["mechanism"] = spec.model_dump()
    study = Study.model_validate(data)  # a study file of the generic form would load the same
    assert study.mechanism == spec
    assert GenericMechanism.model_validate(spec.model_dump()) == spec
    # build_sixbar takes the translation without re-validating it: the same fields
    assert sixbar_as_generic(thesis, "FFR-RF", motor_input=True, reflected_inertia=J_ROTOR,
                             payloads=[("b", 0.25, 0.01), ("r1", 0.75, 0.002)], validate=False) == spec
    assert [x.name for x in spec.links] == ["r", "b", "a", "c", "r1"]
    assert spec.default_pattern() == "RFFRF"  # r, b, a, c, r1 of FFR-RF
    built = build_sixbar(thesis, "FFR-RF", motor_input=True, reflected_inertia=J_ROTOR)
    assert spec.body_count(every_link_flexible=False) == built.model.n_bodies


def test_home_pose_joints_sit_at_the_thesis_geometry(thesis):
    built = build_sixbar(thesis, "FFF-FF")
    m = built.model
    q = mb.assemble(m)
    for j in m.revolutes:
        if j.name in HOME:
            pi = _point(m, q, j.body_i, m.local_point(j.body_i, j.at))
            pj = _point(m, q, j.body_j, m.local_point(j.body_j, j.at if j.at_j is None else j.at_j))
            assert pi == pytest.approx(HOME[j.name], abs=1e-9), j.name
            assert pj == pytest.approx(pi, abs=1e-12), j.name
    # the links' given lengths are the synthesis's to 1e-11, so the build pose is the home pose already
    assert q == pytest.approx(m.initial_coordinates(), abs=1e-9)
    assert thesis.links.a.length == pytest.approx(A_EXACT, abs=1e-10)
    motor = next(s for s in built.sensors if s.name == "motor_angle")
    assert motor.value(m, q, np.zeros_like(q), np.zeros(m.n_constraints)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("pattern", ["RRR-RR", "FFR-RR", "FFF-FF"])
def test_moving_mass_is_the_links_and_pins(thesis, pattern):
    built = build_sixbar(thesis, pattern, payloads=[("c", 0.5, 0.004)])
    expected = sum(THESIS_MASSES.values()) + sum(THESIS_PINS.values()) + 0.004
    assert built.moving_mass == pytest.approx(expected, rel=1e-12)
    assert sum(b.mass for b in built.model.bodies) == pytest.approx(expected, rel=1e-12)


def test_rigid_r_body_is_a_bar_with_its_pin_and_the_rotor(thesis):
    """Rigid r: a uniform strip O_r-R (m (L^2 + w^2)/12), the R pin at its tip, the rotor's J N^2 at O_r."""
    with_rotor = build_sixbar(thesis, "RRR-RR", reflected_inertia=J_ROTOR)
    r = with_rotor.model.bodies[with_rotor.model.body_index("r")]
    m_r, pin, L, w = THESIS_MASSES["r"], THESIS_PINS["R"], 0.0675, thesis.links.r.width
    y = (m_r * L / 2 + pin * L) / (m_r + pin)
    inertia = m_r * (L ** 2 + w ** 2) / 12 + m_r * (L / 2 - y) ** 2 + pin * (L - y) ** 2
    assert r.mass == pytest.approx(m_r + pin, rel=1e-12)
    assert r.position == pytest.approx((0.0, y), abs=1e-12)
    assert r.inertia == pytest.approx(inertia + J_ROTOR, rel=1e-9)
    b = with_rotor.model.bodies[with_rotor.model.body_index("b")]  # A, M, C pins symmetric about M
    m_b, Lb = THESIS_MASSES["b"], 0.135
    assert b.position == pytest.approx(HOME["M"], abs=1e-12)
    assert b.inertia == pytest.approx(m_b * (Lb ** 2 + thesis.links.b.width ** 2) / 12
                                      + (THESIS_PINS["A"] + THESIS_PINS["C"]) * (Lb / 2) ** 2, rel=1e-9)


def test_names_the_analyses_read(thesis):
    built = build_sixbar(thesis, "FFR-RR")
    assert list(built.links) == ["a", "b", "c", "r", "r1a", "r1b"]
    assert built.driver == "motor" and built.pattern == "FFR-RR"
    names = [s.name for s in built.sensors]
    assert names[:7] == ["motor_angle", "motor_rate", "driving_torque", "coupler_angle", "crank_angle",
                         "rocker_angle", "r1_spring_tension"]
    a_nodes = [f"a_deflection_{k}" for k in range(1, thesis.links.a.lpm_units + 1)]
    b_nodes = [f"b_deflection_{k}" for k in range(1, thesis.links.b.lpm_units + 1)]
    assert names[7:] == a_nodes + ["a_horizontal_deflection"] + b_nodes + ["b_horizontal_deflection"]
    assert built.deflection_sensors == {"a": a_nodes, "b": b_nodes}
    assert [s.name for s in built.model.translational_springs] == ["r1.spring"]
    assert [p.name for p in built.model.prismatics] == ["r1.slide"]
    free = build_sixbar(thesis, "FFR-RR", with_driver=False, motor_input=True)
    assert free.driver is None and not free.model.drivers
    assert "driving_torque" not in [s.name for s in free.sensors]
    (u,) = free.model.inputs  # positive along q = theta_ground - theta_r + pi/2: clockwise on r
    assert (u.name, u.body, u.direction) == ("motor_torque", "r", -1.0)


def test_r1_flexible_reads_its_halves_as_one_link(thesis):
    built = build_sixbar(thesis, "RRR-RF")
    half = thesis.links.r1.lpm_units // 2
    assert len(built.links["r1a"].bodies) == len(built.links["r1b"].bodies) == half + 1
    # from R to M: each half's unit joints and the slide between them
    assert built.deflection_sensors["r1"] == [f"r1_deflection_{k}" for k in range(1, 2 * half + 2)]
    assert built.links["r1a"].length == built.links["r1b"].length == pytest.approx(0.135)
