"""The thesis six-bar (a four-bar a-b-c with the middle links r and r1, one motor) for any rigid/flexible pattern."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np

from fbl_cli.mechanism.generic import build_generic
from fbl_cli.mechanism.lpm import BuiltModel, centre_line
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import LINK_NAMES, Study, flexible_links
from fbl_cli.schema.generic import DriverSpec, GenericMechanism, JointSpec, SensorSpec, TorqueSpec
from fbl_cli.schema.generic_link import LinkAxialSpring, LinkMass, LinkSpec

CHAIN_ORDER = ("a", "b", "c", "r", "r1a", "r1b")
"""The six-bar's chains in ``BuiltModel.links``, as the analyses read them."""


def build_sixbar(study: Study, pattern: str | None = None, with_driver: bool = True,
                 motor_input: bool = False, reference: Reference | None = None,
                 reflected_inertia: float = 0.0, payloads=()) -> BuiltModel:
    """The thesis six-bar for a pattern (default: the study's), home pose q = 0 as the build pose: the study
    in the generic form (``sixbar_as_generic``) built by ``build_generic``.

    With ``with_driver`` the motor angle follows the reference (inverse dynamics);
    with ``motor_input`` a torque input acts at the motor (positive along q).
    ``reflected_inertia`` [kg m^2] (the rotor's J N^2) is added to the body of r at the motor.
    ``payloads``: (link, fraction of its centre-line length, mass [kg]) point masses carried as the pins'
    masses are (on the centre line, in the body of the piece that holds that point).
    """
    pattern = pattern or study.pattern
    spec = sixbar_as_generic(study, pattern, with_driver, motor_input, reflected_inertia, payloads, validate=False)
    generic = study.model_copy(update={"links": None, "mechanism": spec})
    built = build_generic(generic, reference or Reference.from_schema(study.reference))
    return replace(built, links={n: built.links[n] for n in CHAIN_ORDER}, pattern=pattern, sixbar=True)


def sixbar_as_generic(study: Study, pattern: str | None = None, with_driver: bool = True, motor_input: bool = False,
                      reflected_inertia: float = 0.0, payloads=(), validate: bool = True) -> GenericMechanism:
    """The six-bar of a ``links:`` study for a pattern in the generic ``mechanism:`` form (see ``build_sixbar``).

    The links in build order r, b, a, c, r1, each from its first pin towards the geometric second one
    with its own chord length (a link whose length does not quite close meets its joint's other pin
    ``at_j`` away; the assembly closes it); r1 as two halves with the axial spring-damper between them;
    the pins, payloads and the reflected rotor inertia as link masses; the motor a driver of O_r (motor
    angle q = theta_ground - theta_r + pi/2) and/or a clockwise torque input on r; the six-bar's sensors.
    ``validate``: check the result as a study file's would be; ``build_sixbar`` skips it (the six-bar study was
    checked when loaded, the check costs about 0.4 ms, a tenth of the build, and ``tests/test_sixbar.py``
    validates the translation).
    """
    make = _validated if validate else _constructed
    pattern = pattern or study.pattern
    flex = flexible_links(pattern)
    L, pins = study.links.as_built(flex), study.pins  # a rigid link takes its rigid build's section and mass
    half = study.base.length / 2
    O_a, O_c, O_r = np.array([-half, 0.0]), np.array([half, 0.0]), np.zeros(2)
    R = O_r + [0.0, L.r.length]
    M = R + [0.0, L.r1.length]
    A, C = M - [L.b.length / 2, 0.0], M + [L.b.length / 2, 0.0]
    ends = {"r": (O_r, R), "b": (A, C), "a": (O_a, A), "c": (O_c, C), "r1": (R, M)}
    masses = {n: [] for n in LINK_NAMES}
    masses["r"] = [make(LinkMass, at=1.0, mass=pins.R)]
    masses["b"] = [make(LinkMass, at=at, mass=m) for at, m in ((0.0, pins.A), (0.5, pins.M), (1.0, pins.C))]
    for link, at, mass in payloads:
        masses[link].append(make(LinkMass, at=at, mass=mass))
    if reflected_inertia:  # spins with r about O_r
        masses["r"].append(make(LinkMass, at=0.0, mass=0.0, inertia=reflected_inertia))
    axial = make(LinkAxialSpring, stiffness=study.r1_spring.stiffness, damping=study.r1_spring.damping)
    links = [_link_spec(make, n, getattr(L, n), *ends[n], flex[n], study.lpm_damping, masses[n],
                        axial if n == "r1" else None) for n in ("r", "b", "a", "c", "r1")]
    pin = {n: _point(getattr(L, n), *ends[n], getattr(L, n).centre_line_length()) for n in ("a", "c", "r", "r1")}
    mid_b = _point(L.b, A, C, L.b.centre_line_length() / 2)
    pins_at = (("O_r", "r", "ground", O_r, None), ("O_a", "a", "ground", O_a, None), ("O_c", "c", "ground", O_c, None),
               ("A", "a", "b", pin["a"], A), ("C", "c", "b", pin["c"], C), ("R", "r", "r1", pin["r"], R),
               ("M", "r1", "b", pin["r1"], mid_b))  # name, body_i, body_j, body_i's pin, body_j's when elsewhere
    joints = [_pin(make, *x) for x in pins_at]
    drivers, torques, sensors = _motor_and_sensors(with_driver, motor_input)
    return make(GenericMechanism, links=tuple(links), joints=tuple(joints), torques=torques, drivers=drivers,
                sensors=sensors)


@cache
def _motor_and_sensors(with_driver: bool, motor_input: bool) -> tuple[tuple, tuple, tuple]:
    """The six-bar's drivers, torques and sensors (the same for every study: made once, validated)."""
    # joint O_r measures theta_ground - theta_r; the offset makes the coordinate the motor angle q
    drivers = (DriverSpec(name="motor", joint="O_r", offset=-np.pi / 2),) if with_driver else ()
    torques = (TorqueSpec(name="motor_torque", body="r", input="clockwise"),) if motor_input else ()
    sensors = [SensorSpec(type="joint_angle", name="motor_angle", joint="O_r", offset=-np.pi / 2),
               SensorSpec(type="joint_rate", name="motor_rate", joint="O_r")]
    sensors += [SensorSpec(type="driver_load", name="driving_torque", driver="motor")] if with_driver else []
    sensors += [SensorSpec(type="chord_angle", name=f"{what}_angle", link=n)
                for what, n in (("coupler", "b"), ("crank", "a"), ("rocker", "c"))]
    sensors += [SensorSpec(type="spring_load", name="r1_spring_tension", spring="r1.spring")]
    sensors += [SensorSpec(type="deflections", link=n) for n in LINK_NAMES]
    return drivers, torques, tuple(sensors)


def _link_spec(make, name: str, link, start, end, flexible: bool, alpha: float, masses, axial) -> LinkSpec:
    """A six-bar ``Link`` as a generic link from ``start`` towards ``end`` with its own chord length, EI and mass."""
    return make(LinkSpec, name=name, start=_xy(start), end=_xy(end), chord_length=link.length,
                centre_line=link.centre_line, arc_angle=link.arc_angle, arc_side=link.arc_side,
                flexible=flexible, lpm_units=link.lpm_units, model=link.model, elements=link.elements,
                mass_matrix=link.mass_matrix,
                damping=alpha, width=link.width, thickness=link.thickness, youngs_modulus=link.youngs_modulus,
                bending_stiffness=link.flexural_rigidity(), mass=link.link_mass(), masses=tuple(masses),
                axial_spring=axial)


def _point(link, start, end, s: float) -> np.ndarray:
    """The centre-line point at arc length ``s`` [m] of a link laid from ``start`` towards ``end``."""
    return centre_line(link, np.asarray(start, float), np.asarray(end, float) - np.asarray(start, float))(s)


def _pin(make, name: str, body_i: str, body_j: str, at, at_j=None) -> JointSpec:
    """A revolute joint; ``at_j``: body_j's pin when it is not at ``at``."""
    return make(JointSpec, name=name, type="revolute", body_i=body_i, body_j=body_j, at=_xy(at),
                at_j=None if at_j is None else _xy(at_j))


def _validated(cls, **fields):
    """A schema model, checked as a study file's would be."""
    return cls(**fields)


def _constructed(cls, **fields):
    """A schema model taken as given (its fields already checked), without pydantic's validation."""
    return cls.model_construct(**fields)


def _xy(p) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def r1_extension(built: BuiltModel, q: np.ndarray) -> float:
    """Stretch of the r1 axial spring from its rest length at pose q [m]."""
    from fbl_cli.multibody.equations import Kinematics

    m = built.model
    k = [s.name for s in m.translational_springs].index("r1.spring")
    kin = Kinematics(m, q)
    a, b = m.ts_pa[k], m.ts_pb[k]
    return float(np.hypot(kin.px[b] - kin.px[a], kin.py[b] - kin.py[a]) - m.ts_rest[k])


def closure_error(built: BuiltModel, q: np.ndarray, tolerance: float = 1e-4) -> str | None:
    """Why the six-bar's lengths do not close at the home pose, or None.

    The r1 slide lets any geometry assemble by stretching the r1 spring, so a stretch of more
    than ``tolerance`` times r1's length means the link lengths themselves are inconsistent.
    """
    if "r1.spring" not in [s.name for s in built.model.translational_springs]:
        return None
    stretch = r1_extension(built, q)
    rest = built.links["r1a"].length
    if abs(stretch) > tolerance * rest:
        return (f"links a, b, c, r, r1 and base.length do not close: at the home pose the r1 spring "
                f"would be {'stretched' if stretch > 0 else 'compressed'} by {abs(stretch):.4g} m "
                f"({abs(stretch) / rest:.2%} of r1); check the lengths")
    return None
