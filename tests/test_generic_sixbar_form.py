"""What the generic `mechanism:` form gained to describe the six-bar: a link with an axial spring between two
halves, a revolute joint whose pins do not quite meet (``at_j``), a driver's offset, a torque input and the
sensors a study names (``sensors:``). Checked against statics worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from fbl_cli import multibody as mb
from fbl_cli.mechanism import build_generic
from fbl_cli.schema import Study
from fbl_cli.schema.generic import DriverSpec

G, L, MASS, TIP, K = 9.81, 0.4, 0.2, 0.05, 2.0e4  # gravity, the link's length, mass, tip pin, axial stiffness (SI)


def _study(link: dict | None = None, **mechanism) -> Study:
    """A link hanging from a ground pin at its top, (0, 0) down to (0, -L), with an axial spring in it."""
    hanging = {"name": "rod", "start": [0.0, 0.0], "end": [0.0, -L], "flexible": False, "lpm_units": 4,
               "bending_stiffness": 50.0, "mass": MASS, "width": 0.01, "pins": [0.0, TIP],
               "axial_spring": {"stiffness": K, "damping": 1.0}, **(link or {})}
    spec = {"links": [hanging], "joints": [{"name": "top", "type": "revolute", "body_i": "ground",
                                            "body_j": hanging["name"],
                                            "at": [0.0, 0.0]}], **mechanism}
    return Study.model_validate({"name": "hanging", "gravity": [0.0, -G], "mechanism": spec,
                                 "reference": {"segments": [{"target": 0.0, "duration": 1.0}]}})


@pytest.mark.parametrize("flexible", [False, True])
def test_axial_spring_carries_the_lower_half(flexible):
    """At rest the spring holds the lower half and the tip pin: tension (m/2 + m_tip) g, stretch tension / k."""
    named = [{"type": "spring_load", "name": "tension", "spring": "rod.spring"},
             {"type": "chord_angle", "name": "rod_angle", "link": "rod"},
             {"type": "joint_angle", "name": "swing", "joint": "top", "offset": 0.25},
             {"type": "deflections", "link": "rod"}]
    built = build_generic(_study({"flexible": flexible}, sensors=named))
    m = built.model
    assert list(built.links) == ["roda", "rodb"]
    assert [p.name for p in m.prismatics] == ["rod.slide"]
    eqm = mb.equilibrium(m)
    assert eqm.success, eqm.message
    tension = (MASS / 2 + TIP) * G
    values = {s.name: s.value(m, eqm.q, np.zeros_like(eqm.q), eqm.lam) for s in built.sensors}
    assert values["tension"] == pytest.approx(tension, rel=1e-6)
    assert values["rod_angle"] == pytest.approx(-math.pi / 2, abs=1e-9)
    assert values["swing"] == pytest.approx(-math.pi / 2 - 0.25, abs=1e-9)  # the body angles, less the offset
    q0 = m.initial_coordinates()
    lower = m.body_index(built.links["rodb"].bodies[-1])  # every piece of the lower half drops by the stretch
    assert q0[3 * lower + 1] - eqm.q[3 * lower + 1] == pytest.approx(tension / K, rel=1e-5)
    names = [s.name for s in built.sensors]
    nodes = [f"rod_deflection_{k}" for k in range(1, 6)] if flexible else []  # 2 x 2 unit joints and the slide
    assert names == ["tension", "rod_angle", "swing"] + nodes + (["rod_horizontal_deflection"] if flexible else [])
    assert built.deflection_sensors == ({"rod": nodes} if flexible else {})
    assert built.moving_mass == pytest.approx(MASS + TIP, rel=1e-12)


def test_default_sensors_read_a_split_link_as_one():
    built = build_generic(_study({"flexible": True}))
    names = [s.name for s in built.sensors]
    assert "top_angle" in names and "rod_mid_deflection" in names and "rod_tip_deflection" in names
    assert built.deflection_sensors == {"rod": [f"rod_deflection_{k}" for k in range(1, 6)]}


def test_torque_input_and_driver_offset():
    """A horizontal rigid bar pinned at its end: a clockwise input of -m g L/2 (counter-clockwise m g L/2) holds it."""
    bar = {"name": "bar", "start": [0.0, 0.0], "end": [L, 0.0], "flexible": False, "bending_stiffness": 50.0,
           "mass": MASS}
    joint = {"name": "pivot", "type": "revolute", "body_i": "bar", "body_j": "ground", "at": [0.0, 0.0]}
    study = Study.model_validate({
        "name": "bar", "gravity": [0.0, -G], "reference": {"segments": [{"target": 0.0, "duration": 1.0}]},
        "mechanism": {"links": [bar], "joints": [joint],
                      "torques": [{"name": "motor", "body": "bar", "input": "clockwise"}]}})
    m = build_generic(study).model
    (u,) = m.inputs
    assert (u.name, u.direction) == ("motor", -1.0)
    eqm = mb.equilibrium(m, u=np.array([-MASS * G * L / 2]))
    assert eqm.success, eqm.message
    assert eqm.q[2] == pytest.approx(0.0, abs=1e-7)  # held level
    for offset, expected in ((-0.3, -0.3), (None, 0.0)):  # None: the build pose's theta_ground - theta_bar
        driven = study.mechanism.model_copy(update={"torques": (), "drivers": (
            DriverSpec(name="turn", joint="pivot", offset=offset),)})
        m = build_generic(study.model_copy(update={"mechanism": driven})).model
        assert m.dr_offset.tolist() == [expected]


def test_at_j_is_the_second_pin():
    """Two rigid bars pinned end to end with a 1e-6 m gap: the assembly closes it."""
    gap = 1e-6
    bars = [{"name": n, "start": s, "end": e, "flexible": False, "bending_stiffness": 50.0, "mass": MASS}
            for n, s, e in (("one", [0.0, 0.0], [L, 0.0]), ("two", [L + gap, 0.0], [2 * L, 0.0]))]
    joints = [{"name": "root", "type": "revolute", "body_i": "ground", "body_j": "one", "at": [0.0, 0.0]},
              {"name": "knee", "type": "revolute", "body_i": "one", "body_j": "two", "at": [L, 0.0],
               "at_j": [L + gap, 0.0]}]
    study = Study.model_validate({"name": "gap", "reference": {"segments": [{"target": 0.0, "duration": 1.0}]},
                                  "mechanism": {"links": bars, "joints": joints}})
    m = build_generic(study).model
    q = mb.assemble(m)
    two = m.body_index("two")
    assert q[3 * two] - m.initial_coordinates()[3 * two] == pytest.approx(-gap, rel=1e-6)


@pytest.mark.parametrize("change, field", [
    ({"link": {"lpm_units": 5}}, "even number of lpm_units"),
    ({"sensors": [{"type": "joint_angle", "name": "x"}]}, "takes 'joint'"),
    ({"sensors": [{"type": "spring_load", "name": "x", "spring": "nope"}]}, "unknown spring 'nope'"),
    ({"sensors": [{"type": "chord_angle", "link": "rod"}]}, "give a name"),
    ({"sensors": [{"type": "chord_angle", "name": "x", "link": "rod", "offset": 1.0}]}, "offset is only"),
    ({"torques": [{"name": "t", "body": "rod", "value": 1.0, "input": "clockwise"}]}, "exactly one of 'value'"),
    ({"bodies": [{"name": "roda", "mass": 1.0, "inertia": 1.0, "position": [1.0, 1.0]}]}, "its halves are named"),
    ({"joints": [{"name": "s", "type": "prismatic", "body_i": "ground", "body_j": "rod", "at": [0.0, 0.0],
                  "axis": [0.0, 1.0], "at_j": [0.0, 0.0]}]}, "at_j is only for revolute"),
])
def test_bad_input_is_refused_naming_the_field(change, field):
    link = change.pop("link", None)
    with pytest.raises(ValidationError, match=field):
        _study(link, **change)


def test_a_generic_link_named_r1_is_drawn_and_trimmed_as_a_generic_link():
    """A generic study's split link named r1 has halves r1a, r1b as the six-bar's r1 does: it is still drawn
    as its bodies' stick figure and trimmed along its driven path, not taken for the six-bar (which would look
    for links a, b, c and r). The trim is the hanging link's statics: tension (m/2 + m_tip) g."""
    from fbl_cli.dynamics.history import drawing
    from fbl_cli.dynamics.trim import trim
    from fbl_cli.mechanism import build_sixbar
    from fbl_cli.schema.load import load_study

    named = [{"type": "spring_load", "name": "tension", "spring": "r1.spring"}]
    built = build_generic(_study({"name": "r1"}, sensors=named))
    assert list(built.links) == ["r1a", "r1b"] and not built.sixbar
    figure = drawing(built)
    assert not {"a", "b", "c", "r"} & set(figure.chain_names)
    assert set(figure.point_body) == set(range(len(built.model.bodies)))
    eqm = trim(built, 0.0)
    assert eqm.success, eqm.message
    tension = built.sensors[0].value(built.model, eqm.q, np.zeros_like(eqm.q), eqm.lam)
    assert tension == pytest.approx((MASS / 2 + TIP) * G, rel=1e-6)
    assert build_sixbar(load_study("studies/thesis.yaml")).sixbar
