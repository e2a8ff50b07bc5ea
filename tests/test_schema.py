"""Tests of the study schema and the study loader."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

from fbl_cli.schema.load import StudyError, load_motion_table, load_study, study_hash
from fbl_cli.output.files import atomic_path, atomic_write_text
from fbl_cli.schema import ALL_PATTERNS, Link, Study, flexible_links, parse_pattern

STUDIES = Path(__file__).resolve().parents[1] / "studies"
PATTERN_MSG = "pattern must be 3 letters for links a, b, c, a dash, then 2 letters for r, r1"


def _thesis_data() -> dict:
    """Raw mapping of the thesis study, for mutation in tests."""
    return yaml.safe_load((STUDIES / "thesis.yaml").read_text())


def _write(tmp_path: Path, data: dict | str, name: str = "s.yaml") -> Path:
    """Write a study mapping (or raw text) to a file and return its path."""
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def test_thesis_study_loads():
    study = load_study(STUDIES / "thesis.yaml")
    assert study.pattern == "FFR-RR"
    assert study.links is not None and study.mechanism is None
    assert study.links.a.length == pytest.approx(0.0675 * 10 ** 0.5, abs=1e-11)
    assert study.links.a.lpm_units == 20
    assert study.links.b.mass == pytest.approx(0.0370443)
    assert study.r1_spring.stiffness == 1e7


@pytest.mark.parametrize("name", ["thesis_soft.yaml", "thesis_curved.yaml", "fourbar.yaml", "pendulum.yaml",
                                  "cart_pendulum.yaml"])
def test_other_studies_load(name):
    assert load_study(STUDIES / name).name


def test_soft_study_second_moments():
    links = load_study(STUDIES / "thesis_soft.yaml").links
    assert links.b.second_moment_of_area() == pytest.approx(0.01 * 0.005**3 / 12)
    assert links.a.second_moment_of_area() == pytest.approx(0.213454 * 0.005**3 / 12)


@pytest.mark.parametrize("text", ["ffr-rr", "FFR-RR-", " Ffr-rR "])
def test_patterns_accepted(text):
    assert parse_pattern(text) == "FFR-RR"
    assert Study.model_validate({**_thesis_data(), "pattern": text}).pattern == "FFR-RR"


@pytest.mark.parametrize("text", ["FFX-RR", "FF-RR", "FFRRR", "FFR-RRR", ""])
def test_patterns_refused(text):
    with pytest.raises(ValueError, match=PATTERN_MSG):
        parse_pattern(text)


def test_pattern_error_message_names_input(tmp_path):
    path = _write(tmp_path, {**_thesis_data(), "pattern": "FFX-RR"})
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert str(info.value) == (
        f"{path}: pattern: pattern must be 3 letters for links a, b, c, a dash, then 2 letters "
        "for r, r1, each R (rigid) or F (flexible), e.g. FFR-RR; got 'FFX-RR'"
    )


def test_all_patterns():
    assert len(ALL_PATTERNS) == 32 == len(set(ALL_PATTERNS))
    assert ALL_PATTERNS[0] == "RRR-RR" and ALL_PATTERNS[1] == "RRR-RF" and ALL_PATTERNS[-1] == "FFF-FF"
    assert all(parse_pattern(p) == p for p in ALL_PATTERNS)


def test_flexible_links():
    assert flexible_links("ffr-rf-") == {"a": True, "b": True, "c": False, "r": False, "r1": True}


def test_negative_length_names_field(tmp_path):
    data = _thesis_data()
    data["links"]["a"]["length"] = -0.1
    path = _write(tmp_path, data)
    with pytest.raises(StudyError, match=r"links\.a\.length: Input should be greater than 0") as info:
        load_study(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)


def test_multiple_errors_joined_on_one_line(tmp_path):
    data = _thesis_data()
    data["links"]["a"]["length"] = -0.1
    data["links"]["c"]["width"] = 0
    message = str(pytest.raises(StudyError, load_study, _write(tmp_path, data)).value)
    assert "links.a.length: " in message and "; links.c.width: " in message


def test_unknown_key_names_it(tmp_path):
    data = _thesis_data()
    data["links"]["b"]["colour"] = "red"
    with pytest.raises(StudyError, match=r"links\.b\.colour: Extra inputs are not permitted"):
        load_study(_write(tmp_path, data))


def test_missing_required_field(tmp_path):
    data = _thesis_data()
    del data["reference"]
    with pytest.raises(StudyError, match=r"reference: Field required"):
        load_study(_write(tmp_path, data))


def test_python_tag_refused(tmp_path):
    path = _write(tmp_path, "name: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(StudyError, match=r"line 1:"):
        load_study(path)


def test_top_level_must_be_mapping(tmp_path):
    with pytest.raises(StudyError, match="top level must be a mapping"):
        load_study(_write(tmp_path, "- 1\n- 2\n"))


def test_exactly_one_mechanism_kind(tmp_path):
    data = _thesis_data()
    del data["links"]
    with pytest.raises(StudyError, match="exactly one of 'links'"):
        load_study(_write(tmp_path, data))


def test_arc_requires_angle():
    with pytest.raises(ValueError, match="arc_angle is required"):
        Link(length=0.2, centre_line="arc")
    with pytest.raises(ValueError, match="arc_angle must be omitted"):
        Link(length=0.2, arc_angle=1.0)
    with pytest.raises(ValueError, match="2\\*pi"):
        Link(length=0.2, centre_line="arc", arc_angle=7.0)


def test_hole_smaller_than_width():
    with pytest.raises(ValueError, match="hole_diameter"):
        Link(length=0.2, width=0.01, hole_diameter=0.01)


def test_default_section_methods():
    link = Link(length=0.2)
    assert link.second_moment_of_area() == pytest.approx(3.333e-9, rel=1e-3)
    assert link.second_moment_of_area() == pytest.approx(0.005 * 0.02**3 / 12)
    assert link.flexural_rigidity() == pytest.approx(70e9 * 0.005 * 0.02**3 / 12)
    assert Link(length=0.2, stiffness_scale=0.5, bending_stiffness=10.0).flexural_rigidity() == 5.0
    expected_mass = 2700 * 0.005 * (0.02 * 0.2 - 2 * math.pi * 0.008**2 / 4)
    assert link.link_mass() == pytest.approx(expected_mass)
    assert Link(length=0.2, mass=0.05).link_mass() == 0.05


def test_arc_centre_line_length_quarter_circle():
    radius = 0.2
    chord = radius * math.sqrt(2.0)
    link = Link(length=chord, centre_line="arc", arc_angle=math.pi / 2)
    assert link.centre_line_length() == pytest.approx(math.pi * radius / 2, rel=1e-12)


def test_models_frozen():
    link = Link(length=0.2)
    with pytest.raises(ValueError):
        link.length = 0.3  # type: ignore[misc]


def test_generic_mechanism_unknown_body(tmp_path):
    data = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    data["mechanism"]["joints"][1]["body_j"] = "coupla"
    with pytest.raises(StudyError, match=r"mechanism: joint 'A' refers to unknown body 'coupla'"):
        load_study(_write(tmp_path, data))


def test_generic_mechanism_unknown_driver_joint(tmp_path):
    data = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    data["mechanism"]["drivers"][0]["joint"] = "O9"
    with pytest.raises(StudyError, match=r"driver 'crank_drive' refers to unknown joint 'O9'"):
        load_study(_write(tmp_path, data))


def _pendulum_with(initial) -> dict:
    data = yaml.safe_load((STUDIES / "pendulum.yaml").read_text())
    data["initial"] = initial
    return data


def test_initial_conditions_load_in_order():
    study = load_study(STUDIES / "pendulum.yaml")
    assert study.initial.start == "given"
    assert study.initial.joints["pivot"].value == 0.0 and study.initial.joints["pivot"].rate == 0.0
    data = _pendulum_with({"from": "given", "joints": {"pivot": {"rate": 2.0}},
                           "bodies": {"bob": {"position": [0.0, -0.2], "angle": -1.5, "velocity": [0.1, 0.0]}}})
    st = Study.model_validate(data)
    assert st.initial.joints["pivot"].value is None and st.initial.bodies["bob"].rate is None
    assert Study.model_validate(st.model_dump()) == st  # dumped (`start`, not `from`) and reloaded
    assert load_study(STUDIES / "fourbar.yaml").initial is None  # default: static equilibrium


@pytest.mark.parametrize("initial, message", [
    ({"from": "given", "joints": {"pivto": {"value": 0.1}}},
     "initial: joints.pivto: the mechanism has no joint 'pivto'"),
    ({"from": "given", "bodies": {"bobb": {"rate": 1.0}}}, "initial: bodies.bobb: the mechanism has no body 'bobb'"),
    ({"from": "given", "joints": {"pivot": {}}}, "initial.joints.pivot: give 'value' and/or 'rate'"),
    ({"from": "given", "bodies": {"bob": {}}}, "initial.bodies.bob: give at least one of 'position'"),
    ({"from": "equilibrium", "joints": {"pivot": {"value": 0.1}}}, "initial: from 'equilibrium' takes no"),
    ({"joints": {"pivot": {"value": 0.1}}}, "initial.from: Field required"),
    ({"from": "rest"}, "initial.from: Input should be 'equilibrium' or 'given'"),
    ({"from": "given", "tolerance": 0.0}, "initial.tolerance: Input should be greater than 0"),
    ({"from": "given", "joints": {"pivot": {"value": 0.1, "speed": 1.0}}}, "initial.joints.pivot.speed"),
])
def test_initial_condition_errors_name_the_field(tmp_path, initial, message):
    with pytest.raises(StudyError) as info:
        load_study(_write(tmp_path, _pendulum_with(initial)))
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_given_initial_conditions_need_a_generic_mechanism_without_drivers(tmp_path):
    data = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    data["initial"] = {"from": "given", "joints": {"O2": {"value": 0.1}}}
    with pytest.raises(StudyError, match=r"initial: from 'given' is for a mechanism without drivers"):
        load_study(_write(tmp_path, data))
    data = {**_thesis_data(), "initial": {"from": "given"}}
    with pytest.raises(StudyError, match=r"initial: from 'given' is for a generic `mechanism:`"):
        load_study(_write(tmp_path, data))
    assert load_study(_write(tmp_path, {**_thesis_data(), "initial": {"from": "equilibrium"}})).initial.start \
        == "equilibrium"


def test_prismatic_needs_axis_and_is_normalised():
    from fbl_cli.schema import JointSpec

    with pytest.raises(ValueError, match="axis is required"):
        JointSpec(name="s", type="prismatic", body_i="ground", body_j="x", at=(0, 0))
    joint = JointSpec(name="s", type="prismatic", body_i="ground", body_j="x", at=(0, 0), axis=(3, 4))
    assert joint.axis == pytest.approx((0.6, 0.8))


def test_table_reference_resolved_and_loaded(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "q.csv").write_text("time,angle\n0,0\n0.5,1\n1.0,0.5\n")
    data = {**_thesis_data(), "reference": {"table": "data/q.csv"}}
    study = load_study(_write(tmp_path, data))
    assert Path(study.reference.table) == (tmp_path / "data" / "q.csv").resolve()
    t, angle = load_motion_table(study.reference.table)
    assert t.tolist() == [0.0, 0.5, 1.0] and angle.tolist() == [0.0, 1.0, 0.5]


def test_missing_table_names_field(tmp_path):
    data = {**_thesis_data(), "reference": {"table": "nope.csv"}}
    with pytest.raises(StudyError, match=r"reference\.table: file not found"):
        load_study(_write(tmp_path, data))


@pytest.mark.parametrize(
    "text, match",
    [
        ("t,angle\n0,0\n1,1\n", "columns time,angle"),
        ("time,angle\n0,0\n0,1\n", "strictly increasing"),
        ("time,angle\n0,0\n1,abc\n", "line 3: angle must be a finite number"),
        ("time,angle\n0,0\n", "at least 2 rows"),
    ],
)
def test_bad_motion_table(tmp_path, text, match):
    path = tmp_path / "q.csv"
    path.write_text(text)
    with pytest.raises(StudyError, match=match):
        load_motion_table(path)


def test_atomic_write_and_failure_cleanup(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "hello")
    assert target.read_text() == "hello"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert target.read_text() == "hello"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_study_hash_stable_and_sensitive():
    study = load_study(STUDIES / "thesis.yaml")
    again = load_study(STUDIES / "thesis.yaml")
    assert study_hash(study) == study_hash(again) and len(study_hash(study)) == 64
    changed = study.model_copy(update={"lpm_damping": 1e-5})
    assert study_hash(changed) != study_hash(study)


@pytest.mark.parametrize("change, message", [
    (lambda m: m["torques"].extend([{"name": "t", "body": "crank", "value": 0.0}] * 2), "duplicate torque name 't'"),
    (lambda m: m["joints"][0].update(name="ground"), "'ground' is reserved"),
    (lambda m: m["springs"].append({"name": "s", "type": "translational", "body_i": "crank", "point_i": [0, 0.05],
                                    "body_j": "coupler", "point_j": [0, 0.05], "stiffness": 1.0, "damping": 0.0}),
     "point_i and point_j coincide"),
])
def test_generic_mechanism_element_errors_name_the_element(tmp_path, change, message):
    data = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    data["mechanism"].setdefault("torques", [])
    data["mechanism"].setdefault("springs", [])
    change(data["mechanism"])
    with pytest.raises(StudyError, match=message):
        load_study(_write(tmp_path, data))


def test_r1_lpm_units_must_be_even(tmp_path):
    data = _thesis_data()
    data["links"]["r1"]["lpm_units"] = 3
    with pytest.raises(StudyError, match=r"links: .*r1.lpm_units must be even"):
        load_study(_write(tmp_path, data))


def test_thesis_motor_limit_read_at_the_motor_shaft():
    motor = load_study(STUDIES / "thesis.yaml").motor
    assert motor.torque_limit == 0.45 and motor.torque_limit_at == "motor_shaft"
    assert motor.output_torque_limit() == pytest.approx(0.45 * 21.0)  # 9.45 N m, gear efficiency 1
    assert motor.continuous_torque == 15.4e-3 and motor.supply_voltage == 24.0
    assert motor.reflected_inertia() == pytest.approx(1e-6 * 21.0**2)  # 4.41e-4 kg m^2
    assert motor.back_emf_constant() == pytest.approx(60.0 / (520.0 * 2.0 * math.pi), rel=1e-5)
    lossy = motor.model_copy(update={"gear_efficiency": 0.7})
    assert lossy.output_torque_limit() == pytest.approx(0.45 * 21.0 * 0.7)
    assert motor.model_copy(update={"torque_limit_at": "output"}).output_torque_limit() == 0.45
    assert lossy.model_copy(update={"torque_limit_at": "output"}).output_torque_limit() == 0.45


@pytest.mark.parametrize("field, value, message", [
    ("gear_efficiency", 0.0, "greater than 0"), ("gear_efficiency", 1.2, "less than or equal to 1"),
    ("torque_limit_at", "gearbox", "'motor_shaft' or 'output'"), ("continuous_torque", -1.0, "greater than 0"),
])
def test_bad_motor_fields_named(tmp_path, field, value, message):
    data = _thesis_data()
    data["motor"][field] = value
    with pytest.raises(StudyError, match=rf"motor\.{field}: .*{message}"):
        load_study(_write(tmp_path, data))


def test_rigid_build_mass_and_section():
    plain = Link(length=0.2)  # density estimate: 2700 * t * (w L - 2 holes)
    holes = 2 * math.pi * 0.008**2 / 4
    thick = Link(length=0.2, rigid={"thickness": 0.01, "width": 0.03})
    assert thick.rigid_mass() == pytest.approx(2700 * 0.01 * (0.03 * 0.2 - holes))
    assert thick.link_mass() == pytest.approx(plain.link_mass())  # the flexible build is unchanged
    # a given mass scales with the strip estimate: the bosses are built from the same plate
    given = Link(length=0.2, mass=0.05, rigid={"thickness": 0.01, "width": 0.03})
    assert given.rigid_mass() == pytest.approx(0.05 * (0.01 * (0.03 * 0.2 - holes)) / (0.005 * (0.02 * 0.2 - holes)))
    assert Link(length=0.2, mass=0.05, rigid={"mass": 0.08, "width": 0.03}).rigid_mass() == 0.08
    assert Link(length=0.2, mass=0.05).rigid_mass() == 0.05  # no rigid build: the same link
    built = given.as_built(flexible=False)
    assert (built.mass, built.width, built.thickness, built.rigid) == (given.rigid_mass(), 0.03, 0.01, None)
    assert given.as_built(flexible=True) is given
    with pytest.raises(ValueError, match="rigid.width"):
        Link(length=0.2, rigid={"width": 0.008})


# ---------------------------------------------------------------------- non-finite numbers and bounds


@pytest.mark.parametrize("set_value, where", [
    (lambda d, v: d["r1_spring"].update(stiffness=v), "r1_spring.stiffness"),
    (lambda d, v: d["links"]["a"].update(mass=v), "links.a.mass"),  # optional float
    (lambda d, v: d.update(gravity=[0.0, v]), "gravity.1"),  # inside a tuple
    (lambda d, v: d["reference"]["segments"][0].update(target=v), "reference.segments.0.target"),  # unbounded
    (lambda d, v: d["motor"].update(gear_efficiency=v), "motor.gear_efficiency"),
    (lambda d, v: d["control"]["steps"][0].update(target=v), "control.steps.0.target"),
])
@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, "inf", "1e400"])
def test_non_finite_numbers_refused_with_their_own_message(tmp_path, set_value, where, value):
    """inf, nan, and strings that parse to them: 'must be a finite number', never 'should be greater than 0'."""
    data = _thesis_data()
    data.setdefault("control", {})["steps"] = [{"at": 0.0, "target": 1.0}]
    set_value(data, value)
    with pytest.raises(StudyError) as info:
        load_study(_write(tmp_path, data))
    message = str(info.value)
    assert f"{where}: must be a finite number; got " in message
    assert "greater than" not in message


def test_non_finite_in_generic_mechanism_and_initial_conditions(tmp_path):
    data = yaml.safe_load((STUDIES / "pendulum.yaml").read_text())
    data["mechanism"]["bodies"][0]["inertia"] = math.nan
    data["initial"]["joints"]["pivot"]["rate"] = math.inf  # inside a dict of models
    with pytest.raises(StudyError, match=r"mechanism\.bodies\.0\.inertia: must be a finite number; got nan; "
                                         r"initial\.joints\.pivot\.rate: must be a finite number; got inf"):
        load_study(_write(tmp_path, data))


@pytest.mark.parametrize("key, value", [("pattern", "FFF-RR"), ("r1_spring", {"stiffness": 1e6}),
                                        ("lpm_damping", 0.0), ("sweep", {"patterns": "all"})])
def test_generic_study_refuses_six_bar_fields(tmp_path, key, value):
    """A generic mechanism would ignore them: refused, naming the field (`motor` and `control` it takes, for
    `fbl control`: tests/test_generic_control.py)."""
    data = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    data[key] = value
    with pytest.raises(StudyError, match=rf"s\.yaml: {key}: only a six-bar study \(`links:`\)"):
        load_study(_write(tmp_path, data))


def test_generic_study_dumps_and_loads_back():
    study = load_study(STUDIES / "cart_pendulum.yaml")
    dumped = study.model_dump()
    assert "pattern" not in dumped and "motor" not in dumped and "mechanism" in dumped
    assert Study.model_validate(dumped) == study
    assert "pattern" in load_study(STUDIES / "thesis.yaml").model_dump()  # a six-bar keeps every field


def test_model_size_bounded_before_building(tmp_path):
    """lpm_units 10000: refused at load with the estimated size (bodies, memory, time per simulated second)."""
    data = _thesis_data()
    for link in data["links"].values():
        link["lpm_units"] = 10
    data["links"]["a"]["lpm_units"] = 10000
    with pytest.raises(StudyError) as info:
        load_study(_write(tmp_path, data))
    message = str(info.value)
    # a: 10001 bodies, b, c, r: 11 each, r1: two halves of 5 units = 12 -> 10046 bodies, 30138 coordinates
    assert ": links: too large a model: lpm_units a 10000, b 10, c 10, r 10, r1 10 give" in message
    assert "10,046 bodies (30,138 coordinates)" in message
    assert "GB of memory" in message and "a simulated second about" in message
    assert message.endswith("fbl builds at most 1,000 bodies")


def test_model_size_bound_counts_bodies_as_the_builder_does():
    """The estimate's body count is the built model's (every link flexible)."""
    from fbl_cli.mechanism import build

    study = load_study(STUDIES / "thesis.yaml")
    for units in (2, 4, 6):
        links = {n: getattr(study.links, n).model_copy(update={"lpm_units": units}) for n in "a b c r r1".split()}
        st = study.model_copy(update={"links": study.links.model_copy(update=links)})
        assert st.model_bodies() == build(st, "FFF-FF").model.n_bodies


def test_run_length_bounded(tmp_path):
    data = _thesis_data()
    data["reference"]["segments"][0]["hold"] = 1e9
    with pytest.raises(StudyError, match=r"reference\.segments: too long a run: .* steps .*fbl takes at most "
                                         r"10,000,000 steps"):
        load_study(_write(tmp_path, data))


def test_body_mass_spread_bounded(tmp_path):
    """mass 1e30 next to 3 g bodies: refused with the bound, naming the field and the lightest body."""
    data = _thesis_data()
    data["links"]["a"]["mass"] = 1e30
    with pytest.raises(StudyError, match=r"links\.a\.mass: a body of 1e\+30 kg is .* times the lightest "
                                         r"\(half an LPM unit of link .*within a factor 1e\+06 of each other"):
        load_study(_write(tmp_path, data))
    data["links"]["a"]["mass"] = 100.0  # absurd for a 0.2 m strip, but computable: accepted
    assert load_study(_write(tmp_path, data)).links.a.mass == 100.0


@pytest.mark.parametrize("field, value, edge, message", [
    ("gear_efficiency", 1e-300, 1e-30, "a positive quantity must be at least 1e-30"),
    ("torque_constant", 1e-31, 1e-30, "a positive quantity must be at least 1e-30"),
    ("rated_power", 1e31, 1e30, r"a number's magnitude must be at most 1e\+30"),
])
def test_numbers_beyond_the_representable_range_refused(tmp_path, field, value, edge, message):
    """A 1e-300 gear efficiency made the motor current overflow to inf in an exit-0 run (found by test_fuzz)."""
    data = _thesis_data()
    data["motor"][field] = value
    with pytest.raises(StudyError, match=rf"motor\.{field}: {re.escape(f'{value:g}')} is out of range: {message}$"):
        load_study(_write(tmp_path, data))
    data["motor"][field] = edge  # the bounds themselves are accepted
    assert getattr(load_study(_write(tmp_path, data)).motor, field) == edge


def test_tiny_values_of_signed_quantities_are_fine():
    """An angle of 1e-73 rad is just about 0: only quantities declared > 0 (divisors) have the lower bound."""
    data = _thesis_data()
    data["reference"]["segments"][0]["target"] = 3.6e-73
    data["gravity"] = [1e-40, -9.81]
    assert Study.model_validate(data).reference.segments[0].target == 3.6e-73


def test_reference_of_zero_length_refused(tmp_path):
    """A 0 s step without its hold ran to an empty result with exit 0 (found by test_fuzz)."""
    data = yaml.safe_load((STUDIES / "pendulum.yaml").read_text())
    del data["reference"]["segments"][0]["hold"]
    with pytest.raises(StudyError, match=r"reference: segments: the motion lasts 0 s .*give a hold"):
        load_study(_write(tmp_path, data))


def test_step_longer_than_a_tenth_of_the_run_refused(tmp_path):
    """A 0.5 s step on a 1.2 s run took a few steps to the end (found by fuzzing): refused, since it
    cannot resolve the run's 1 s move (20 steps per move, the stricter of the two step checks)."""
    data = yaml.safe_load((STUDIES / "fourbar.yaml").read_text())
    data["integrator"]["step"] = 0.5  # the run is 1.2 s
    with pytest.raises(StudyError, match=r"integrator\.step: 0\.5 s cannot resolve the reference motion: "
                                         r"its shortest move lasts 1 s; give at most 0\.05 s"):
        load_study(_write(tmp_path, data))
    data["integrator"]["step"] = 0.024  # 50 steps over the 1.2 s run, 41 over its move
    assert load_study(_write(tmp_path, data)).integrator.step == 0.024


@pytest.mark.parametrize("step, refused", [
    (0.025, False),  # the thesis's shortest move is 0.5 s: 20 steps over it are accepted
    (0.0251, True),
    (5.0, True),  # the case: "1 steps" over a 2 s motion
])
def test_step_that_cannot_resolve_the_motion_is_refused(tmp_path, step, refused):
    data = _thesis_data()
    data["integrator"]["step"] = step
    if not refused:
        assert load_study(_write(tmp_path, data)).integrator.step == step
        return
    with pytest.raises(StudyError, match=r"integrator\.step: .* cannot resolve the reference motion: "
                                         r"its shortest move lasts 0\.5 s; give at most 0\.025 s") as err:
        load_study(_write(tmp_path, data))
    assert "\n" not in str(err.value)


def test_step_check_uses_the_run_length_without_smooth_moves():
    """Only step profiles: no move to resolve, but 50 steps over the reference's duration."""
    from fbl_cli.schema import ReferenceMotion, Segment
    from fbl_cli.schema.sixbar import step_problem

    jump = ReferenceMotion(segments=(Segment(target=1.0, duration=0.0, hold=0.5, profile="step"),))
    assert step_problem(0.01, jump) is None
    assert "it lasts 0.5 s; give at most 0.01 s (50 steps per run)" in step_problem(0.011, jump)
    assert step_problem(1.0, ReferenceMotion(table="motion.csv")) is None  # known once the table is loaded


# ---------------------------------------------------------------- names that become file and folder names

_BAD_NAMES = {"parent": "../../escaped", "absolute": "/abs/path", "backslash": "a\\b", "dot": ".", "dots": "..",
              "newline": "two\nlines", "tab": "a\tb", "nul": "a\x00b", "long": "x" * 300, "blank": "   "}


def _pendulum_data() -> dict:
    return yaml.safe_load((STUDIES / "pendulum.yaml").read_text())


def _set_name(data: dict, where: str, value: str) -> dict:
    if where == "name":
        data["name"] = value
    elif where == "controller":
        data["control"] = {"controllers": [{"name": value, "type": "pd"}]}
    elif where == "sensor":
        data["control"] = {"controllers": [{"name": "lqr", "type": "pd_lqr", "outputs": ["motor_angle", value]}]}
    elif where == "body":
        data["mechanism"]["bodies"][0]["name"] = value
    return data


@pytest.mark.parametrize("kind", sorted(_BAD_NAMES))
@pytest.mark.parametrize("where, field", [("name", "name:"), ("controller", "control.controllers.0.pd.name:"),
                                          ("sensor", "control.controllers.0.pd_lqr.outputs.1:"),
                                          ("body", "mechanism.bodies.0.name:")])
def test_names_that_become_paths_are_one_safe_component(tmp_path, kind, where, field):
    """A name that becomes a file or folder name is refused at load unless it is one printable component of
    at most 100 characters; the error names the field and the rule broken."""
    data = _pendulum_data() if where == "body" else _thesis_data()
    path = _write(tmp_path, _set_name(data, where, _BAD_NAMES[kind]))
    with pytest.raises(StudyError) as info:
        load_study(path)
    text = str(info.value)
    assert "\n" not in text and field in text, text
    rule = {"parent": "path separator", "absolute": "path separator", "backslash": "path separator",
            "dot": "'..'", "dots": "'..'", "newline": "control character", "tab": "control character",
            "nul": "control character", "long": "at most 100 characters", "blank": "empty or blank"}[kind]
    assert rule in text, text


def test_printable_unicode_names_are_allowed():
    data = _thesis_data()
    data["name"] = "Ünïcødé 研究 (v2)"
    data["control"] = {"controllers": [{"name": "régulateur", "type": "pd"}]}
    study = Study.model_validate(data)
    assert study.name == "Ünïcødé 研究 (v2)" and study.control.controllers[0].name == "régulateur"
    data["name"] = "研" * 70  # 70 characters but 210 bytes: past what a file name takes with fbl's suffixes
    with pytest.raises(ValueError, match="200 bytes"):
        Study.model_validate(data)


# ---------------------------------------------------------------- the control block as `fbl control` runs it

def test_sample_time_below_the_integrator_step_refused():
    data = _thesis_data()
    data["control"] = {"controllers": [{"name": "fast", "type": "pd", "sample_time": 1e-6}]}
    with pytest.raises(ValueError) as info:
        Study.model_validate(data)
    text = str(info.value)
    assert "control.controllers.0.sample_time" in text and "shorter than the integrator step (0.0007 s" in text
    data["control"]["controllers"][0]["sample_time"] = 0.0007  # one step: fine
    assert Study.model_validate(data).control.controllers[0].sample_time == 0.0007


@pytest.mark.parametrize("field, message", [("steps", "control.steps: give at least one step"),
                                            ("controllers", "control.controllers: give at least one controller")])
def test_empty_steps_or_controllers_refused(tmp_path, field, message):
    data = _thesis_data()
    data["control"] = {field: []}
    with pytest.raises(StudyError, match=re.escape(message)):
        load_study(_write(tmp_path, data))


@pytest.mark.parametrize("where, value, field", [(("motor", "torque_constant"), True, "motor.torque_constant"),
                                                 (("links", "a", "lpm_units"), False, "links.a.lpm_units"),
                                                 (("gravity",), [True, 0.0], "gravity")])
def test_booleans_are_not_numbers(tmp_path, where, value, field):
    data = _thesis_data()
    node = data
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    with pytest.raises(StudyError, match=re.escape(f"{field}: must be a number; got ")):
        load_study(_write(tmp_path, data))


# ---------------------------------------------------------------- the sweep block's messages

@pytest.mark.parametrize("axis, message", [
    (3, "sweep.grid.links.a.mass: an axis is a list of values, e.g. [1e6, 1e7], or a range"),
    ({"start": 1, "stop": 2}, "sweep.grid.links.a.mass.num: Field required"),
    ({"start": -1, "stop": 2, "num": 3, "spacing": "log"}, "sweep.grid.links.a.mass: a log range needs start > 0"),
])
def test_grid_errors_show_no_schema_internals(tmp_path, axis, message):
    data = _thesis_data()
    data["sweep"] = {"grid": {"links.a.mass": axis}}
    with pytest.raises(StudyError) as info:
        load_study(_write(tmp_path, data))
    text = str(info.value)
    assert message in text and not re.search(r"function-after|tuple\[|SweepRange|\(range\)|\(values\)", text), text


@pytest.mark.parametrize("path", ["name", "description", "sweep.combine", "sweep.ranking.energy"])
def test_grid_axes_over_the_name_or_the_sweep_block_refused(tmp_path, path):
    data = _thesis_data()
    data["sweep"] = {"grid": {path: [1, 2]}}
    with pytest.raises(StudyError, match=re.escape(f"sweep.grid: '{path}' is not a grid axis")):
        load_study(_write(tmp_path, data))


@pytest.mark.parametrize("steps, number", [([{"at": 0.0, "target": 0.0}, {"at": 0.5, "target": 1.57}], 1),
                                           ([{"at": 0.0, "target": 1.0}, {"at": 0.5, "target": 1.0}], 2)])
def test_a_step_to_the_angle_it_starts_from_is_refused(tmp_path, steps, number):
    """A step whose target is the angle it starts from (home q = 0 for the first, the previous target after it)
    has no rise or settling to measure, and gives the designed controller's loop-gain estimate no first move:
    `fbl control` failed on it with exit 1 ("step_metrics: the step has zero size"); it is bad input, named."""
    data = _thesis_data()
    data.setdefault("control", {})["steps"] = steps
    with pytest.raises(StudyError, match=rf"control: .*step {number}'s target .* is the angle it starts from"):
        load_study(_write(tmp_path, data))
