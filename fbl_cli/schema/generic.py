"""A planar linkage given directly as bodies, links (``generic_link``), joints, springs, torques and drivers."""

from __future__ import annotations

import math
from typing import Literal, Optional

from pydantic import ConfigDict, Field, field_validator, model_serializer, model_validator

from fbl_cli.schema.base import GROUND, SafeName, _Model, drop_unset
from fbl_cli.schema.generic_link import SENSOR_NEEDS, LinkSpec, PointSpec, SensorSpec, _name_field
from fbl_cli.schema.size import link_bodies


class BodySpec(_Model):
    """A rigid body of a generic planar mechanism."""

    name: SafeName = _name_field("body (not 'ground')")
    mass: float = Field(..., gt=0, description="Mass [kg]")
    inertia: float = Field(..., gt=0, description="Centroidal moment of inertia [kg m^2]")
    position: tuple[float, float] = Field(
        ..., description="Centre of mass in the initial approximate pose, global [m]"
    )
    angle: float = Field(0.0, description="Body orientation in the initial pose [rad]")

    @field_validator("name")
    @classmethod
    def _not_ground(cls, value: str) -> str:
        """'ground' is reserved for the fixed frame."""
        if value == GROUND:
            raise ValueError("'ground' is reserved and cannot name a body")
        return value


class JointSpec(_Model):
    """A lower pair between two bodies (either may be 'ground')."""

    name: SafeName = _name_field("joint")
    type: Literal["revolute", "prismatic", "fixed"] = Field(
        ..., description="Joint kind: 'fixed' welds the two (a revolute with its angle held; its reaction "
                         "moment is the sensor <name>_moment) [-]")
    body_i: str = Field(..., min_length=1, description="First body name or 'ground' [-]")
    body_j: str = Field(..., min_length=1, description="Second body name or 'ground' [-]")
    at: tuple[float, float] = Field(..., description="Joint point in the initial pose, global [m]")
    axis: Optional[tuple[float, float]] = Field(
        None, description="Sliding direction, global, prismatic only; normalised on load [-]"
    )
    at_j: Optional[tuple[float, float]] = Field(
        None, description="Revolute only: body_j's pin in the build pose when it is not at `at` (lengths that do not "
                          "quite close; the assembly brings the two together), global; None = at `at` [m]"
    )

    @field_validator("axis")
    @classmethod
    def _unit_axis(cls, value: Optional[tuple[float, float]]) -> Optional[tuple[float, float]]:
        """Normalise the axis to unit length; refuse a zero vector."""
        if value is None:
            return None
        norm = math.hypot(*value)
        if norm == 0.0 or not math.isfinite(norm):
            raise ValueError("axis must be a non-zero finite vector")
        return (value[0] / norm, value[1] / norm)

    @model_validator(mode="after")
    def _check_joint(self) -> "JointSpec":
        """Prismatic joints need an axis, revolute joints take none; bodies must differ."""
        if self.type == "prismatic" and self.axis is None:
            raise ValueError(f"joint '{self.name}': axis is required for a prismatic joint")
        if self.type != "prismatic" and self.axis is not None:
            raise ValueError(f"joint '{self.name}': axis is only for prismatic joints")
        if self.body_i == self.body_j:
            raise ValueError(f"joint '{self.name}': body_i and body_j must differ")
        if self.type != "revolute" and self.at_j is not None:
            raise ValueError(f"joint '{self.name}': at_j is only for revolute joints")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No `at_j` in the dump when not given: the hash of a study without it is as before."""
        return drop_unset(handler(self), self, {"at_j": None})


class SpringSpec(_Model):
    """A linear spring-damper: on a revolute joint's angle, or between two body points."""

    name: SafeName = _name_field("spring")
    type: Literal["rotational", "translational"] = Field(..., description="Spring kind [-]")
    joint: Optional[str] = Field(None, description="Revolute joint carrying a rotational spring [-]")
    body_i: Optional[str] = Field(None, description="Translational: first body or 'ground' [-]")
    point_i: Optional[tuple[float, float]] = Field(
        None, description="Translational: attachment on body_i in the initial pose, global [m]"
    )
    body_j: Optional[str] = Field(None, description="Translational: second body or 'ground' [-]")
    point_j: Optional[tuple[float, float]] = Field(
        None, description="Translational: attachment on body_j in the initial pose, global [m]"
    )
    stiffness: float = Field(..., ge=0, description="Stiffness [N m/rad rotational, N/m translational]")
    damping: float = Field(0.0, ge=0, description="Damping [N m s/rad rotational, N s/m translational]")
    rest: Optional[float] = Field(
        None, description="Rest angle/length; None = value in the initial pose [rad or m]"
    )

    @model_validator(mode="after")
    def _check_attachment(self) -> "SpringSpec":
        """Rotational springs name a joint only; translational springs name two bodies and points."""
        ends = (self.body_i, self.point_i, self.body_j, self.point_j)
        if self.type == "rotational":
            if self.joint is None or any(e is not None for e in ends):
                raise ValueError(f"spring '{self.name}': a rotational spring takes 'joint' only")
        elif self.joint is not None or any(e is None for e in ends):
            raise ValueError(
                f"spring '{self.name}': a translational spring needs body_i, point_i, body_j, "
                "point_j and no 'joint'"
            )
        elif self.rest is None and tuple(self.point_i) == tuple(self.point_j):
            raise ValueError(f"spring '{self.name}': point_i and point_j coincide, so give its 'rest' length "
                             "(a point-to-point spring needs a direction)")
        return self


class TorqueSpec(_Model):
    """A constant external torque on one body."""

    name: SafeName = _name_field("torque")
    body: str = Field(..., min_length=1, description="Body receiving the torque [-]")
    value: Optional[float] = Field(None, description="Torque, counter-clockwise positive; None with `input` [N m]")
    input: Optional[Literal["counter-clockwise", "clockwise"]] = Field(
        None, description="The torque is the model's input u (a motor for the closed loop), positive in this sense, "
                          "instead of a constant `value`; None = the constant [-]"
    )

    @model_validator(mode="after")
    def _value_or_input(self) -> "TorqueSpec":
        """A torque is a constant value or an input, not both."""
        if (self.value is None) == (self.input is None):
            raise ValueError(f"torque '{self.name}': give exactly one of 'value' (a constant) or 'input'")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No `input` in the dump when not given (nor `value` for an input): study hashes as before."""
        return drop_unset(handler(self), self, {"input": None, "value": None})


class DriverSpec(_Model):
    """Prescribes one joint's coordinate along the study's reference motion."""

    name: SafeName = _name_field("driver")
    joint: str = Field(..., min_length=1, description="Driven joint [-]")
    offset: Optional[float] = Field(
        None, description="The driven coordinate is theta_j - theta_i - offset (revolute) or the slide - offset "
                          "(prismatic); None = its build-pose value, so the coordinate is 0 there [rad or m]"
    )

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No `offset` in the dump when not given: the hash of a study without it is as before."""
        return drop_unset(handler(self), self, {"offset": None})


class GenericMechanism(_Model):
    """Any planar linkage given directly as bodies, joints and force elements."""

    bodies: tuple[BodySpec, ...] = Field((), description="Rigid moving bodies (units per BodySpec)")
    links: tuple[LinkSpec, ...] = Field((), description="Links between two points, rigid or flexible (units per "
                                                        "LinkSpec)")
    joints: tuple[JointSpec, ...] = Field(..., description="Joints (units per JointSpec)")
    springs: tuple[SpringSpec, ...] = Field((), description="Spring-dampers (units per SpringSpec)")
    torques: tuple[TorqueSpec, ...] = Field((), description="Constant torques (units per TorqueSpec)")
    drivers: tuple[DriverSpec, ...] = Field(
        (), max_length=1, description="At most one motion driver (units per DriverSpec)"
    )
    points: tuple[PointSpec, ...] = Field((), description="Points whose position is reported (units per PointSpec)")
    sensors: Optional[tuple[SensorSpec, ...]] = Field(
        None, description="The run's sensors, in this order; None = every driver's load, revolute's angle, "
                          "prismatic's slide, body's and point's position and flexible link's node, mid-span and "
                          "tip deflections (units per SensorSpec)")

    @model_validator(mode="after")
    def _check_references(self) -> "GenericMechanism":
        """Names are unique and every referenced body or joint exists."""
        if not self.bodies and not self.links:
            raise ValueError("bodies: give at least one body or link")
        groups = {"body": self.bodies, "joint": self.joints, "spring": self.springs,
                  "torque": self.torques, "driver": self.drivers, "point": self.points}
        for kind, items in groups.items():
            _require_unique(kind, [x.name for x in items])
            if any(x.name == GROUND for x in items):
                raise ValueError(f"'{GROUND}' is reserved for the fixed frame: rename the {kind}")
        _require_unique("body or link", [x.name for x in self.bodies + self.links])
        if any(x.name == GROUND for x in self.links):
            raise ValueError(f"'{GROUND}' is reserved for the fixed frame: rename the link")
        bodies = {b.name for b in self.bodies} | {x.name for x in self.links} | {GROUND}
        joints = {j.name: j for j in self.joints}
        for joint in self.joints:
            _require_known("body", joint.body_i, bodies, f"joint '{joint.name}'")
            _require_known("body", joint.body_j, bodies, f"joint '{joint.name}'")
        for spring in self.springs:
            _check_spring_refs(spring, bodies, joints)
        for torque in self.torques:
            _require_known("body", torque.body, bodies - {GROUND}, f"torque '{torque.name}'")
        for driver in self.drivers:
            _require_known("joint", driver.joint, set(joints), f"driver '{driver.name}'")
            if joints[driver.joint].type == "fixed":
                raise ValueError(f"driver '{driver.name}': joint '{driver.joint}' is fixed (welded); drive a "
                                 "revolute or prismatic joint")
        for point in self.points:
            _require_known("body", point.body, bodies, f"point '{point.name}'")
        halves = [f"{x.name}{h}" for x in self.links if x.axial_spring is not None for h in "ab"]
        clash = next((h for h in halves if h in bodies), None)
        if clash is not None:
            raise ValueError(f"link '{clash[:-1]}' has an axial_spring: its halves are named '{clash[:-1]}a' and "
                             f"'{clash[:-1]}b', and '{clash}' names a body or link already")
        if self.sensors is not None:
            _check_sensor_refs(self)
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No `links` or `points` in the dump when there are none: the hash of a study without them is as before."""
        data = handler(self)
        for key in ("links", "points"):
            if isinstance(data, dict) and not getattr(self, key):
                data.pop(key, None)
        return drop_unset(data, self, {"sensors": None})

    def link(self, name: str) -> LinkSpec:
        """The link called ``name``."""
        return next(x for x in self.links if x.name == name)

    def flexible_capable(self) -> tuple[str, ...]:
        """Names of the links that may be built flexible, in the order given: a pattern has one letter each."""
        return tuple(x.name for x in self.links)

    def default_pattern(self) -> str:
        """The study's own pattern: F for each link given ``flexible: true``, R otherwise, in the order given."""
        return "".join("F" if x.flexible else "R" for x in self.links)

    def with_pattern(self, pattern: str) -> "GenericMechanism":
        """The mechanism with each link's ``flexible`` set by ``pattern`` (``parse_generic_pattern``'s letters)."""
        links = tuple(x.model_copy(update={"flexible": letter == "F"}) for x, letter in zip(self.links, pattern))
        return self.model_copy(update={"links": links})

    def body_count(self, every_link_flexible: bool = True) -> int:
        """Bodies of the model: the rigid ones plus each link's pieces (N + 1 flexible, 1 rigid)."""
        return len(self.bodies) + sum(link_bodies(x.pieces, x.flexible or every_link_flexible,
                                                  halves=x.axial_spring is not None) for x in self.links)


def _require_unique(kind: str, names: list[str]) -> None:
    """Raise ValueError naming the first duplicated name."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ValueError(f"duplicate {kind} name '{name}'")
        seen.add(name)


def _require_known(kind: str, name: str, known: set[str], where: str) -> None:
    """Raise ValueError if `name` is not among `known`, naming the referrer."""
    if name not in known:
        raise ValueError(f"{where} refers to unknown {kind} '{name}'")


def _check_sensor_refs(mechanism: GenericMechanism) -> None:
    """Raise ValueError if a sensor names an unknown joint, driver, link or spring, or two sensors share a name."""
    joints = {j.name: j.type for j in mechanism.joints}
    known = {"joint": {n for n, t in joints.items() if t == "revolute"}, "driver": {d.name for d in mechanism.drivers},
             "link": {x.name for x in mechanism.links},
             "spring": {s.name for s in mechanism.springs} | {f"{x.name}.spring" for x in mechanism.links
                                                              if x.axial_spring is not None}}
    kinds = {"joint": "revolute joint"}
    for sensor in mechanism.sensors:
        field = SENSOR_NEEDS[sensor.type]
        _require_known(kinds.get(field, field), getattr(sensor, field), known[field],
                       f"sensor '{sensor.name or sensor.link}'")
    _require_unique("sensor", [x.name for x in mechanism.sensors if x.name is not None]
                    + [f"deflections of {x.link}" for x in mechanism.sensors if x.name is None])


def _check_spring_refs(spring: SpringSpec, bodies: set[str], joints: dict[str, JointSpec]) -> None:
    """Check a spring's joint (must be revolute) or its two bodies exist."""
    where = f"spring '{spring.name}'"
    if spring.type == "rotational":
        _require_known("joint", spring.joint or "", set(joints), where)
        if joints[spring.joint or ""].type != "revolute":
            raise ValueError(f"{where}: joint '{spring.joint}' is not revolute")
    else:
        _require_known("body", spring.body_i or "", bodies, where)
        _require_known("body", spring.body_j or "", bodies, where)


class StaticForce(_Model):
    """A dead load at a point of a body or link: fixed in size and global direction, ramped in with the load steps."""

    name: SafeName = _name_field("force")
    body: str = Field(..., min_length=1, description="Body or link receiving the force [-]")
    at: tuple[float, float] = Field(..., description="Point of application in the build pose, global [m]")
    value: tuple[float, float] = Field(..., description="Force, global x and y [N]")


class Statics(_Model):
    """`fbl simulate` solves the static equilibrium under these loads and gravity instead of a motion.

    The loads, gravity included, are applied in ``load_steps`` equal increments, each equilibrium
    starting from the last, so that large deflections are followed along the load path.
    """

    forces: tuple[StaticForce, ...] = Field((), description="Dead loads besides gravity (units per StaticForce)")
    load_steps: int = Field(10, ge=1, le=1000, description="Equal load increments [-]")


def check_statics(statics: Statics, mechanism: GenericMechanism) -> None:
    """Raise ValueError if the statics block names unknown bodies or the mechanism has a driver."""
    if mechanism.drivers:
        raise ValueError("statics: a static study has no driver (weld a joint with type: fixed, or leave out "
                         "`drivers:`)")
    known = {b.name for b in mechanism.bodies} | {x.name for x in mechanism.links}
    _require_unique("force", [f.name for f in statics.forces])
    for force in statics.forces:
        _require_known("body", force.body, known, f"statics: force '{force.name}'")


class JointInitial(_Model):
    """The initial coordinate and rate of one joint; the coordinate is 0 in the pose the bodies are given in."""

    value: Optional[float] = Field(
        None, description="Relative angle theta_j - theta_i from the build pose (revolute) [rad] or slide "
                          "along the axis (prismatic) [m]; None = whatever the loops and the other values give"
    )
    rate: Optional[float] = Field(
        None, description="Its time derivative (revolute [rad/s], prismatic [m/s]); None = whatever the "
                          "other given velocities imply (at rest when none is given)"
    )

    @model_validator(mode="after")
    def _something(self) -> "JointInitial":
        """An entry gives a value, a rate or both."""
        if self.value is None and self.rate is None:
            raise ValueError("give 'value' and/or 'rate'")
        return self


class BodyInitial(_Model):
    """The initial pose and velocity of one body's centre of mass, global."""

    position: Optional[tuple[float, float]] = Field(None, description="Centre of mass [m]")
    angle: Optional[float] = Field(None, description="Orientation [rad]")
    velocity: Optional[tuple[float, float]] = Field(None, description="Velocity of the centre of mass [m/s]")
    rate: Optional[float] = Field(None, description="Angular velocity, counter-clockwise positive [rad/s]")

    @model_validator(mode="after")
    def _something(self) -> "BodyInitial":
        """An entry gives at least one quantity."""
        if all(x is None for x in (self.position, self.angle, self.velocity, self.rate)):
            raise ValueError("give at least one of 'position', 'angle', 'velocity', 'rate'")
        return self


class InitialConditions(_Model):
    """Where a generic mechanism without drivers starts its forward-dynamics run.

    ``from: equilibrium`` starts at rest in static equilibrium (found from the build pose).
    ``from: given`` starts from the build pose (the bodies' position/angle), with the body
    poses below replacing it, then closes the loops holding the joint values below in the
    order given (a value the loops and the earlier ones do not allow is adjusted); the
    velocities likewise (at rest where none is given). The run lasts to the reference's end time.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)  # `start` once dumped

    start: Literal["equilibrium", "given"] = Field(
        ..., alias="from", description="'equilibrium' (at rest, in static equilibrium) or 'given' [-]"
    )
    joints: dict[str, JointInitial] = Field(
        default_factory=dict, description="Initial joint coordinates and rates by joint name (units per JointInitial)"
    )
    bodies: dict[str, BodyInitial] = Field(
        default_factory=dict, description="Initial body poses and velocities by body name (units per BodyInitial)"
    )
    tolerance: float = Field(
        1e-6, gt=0, description="A given value moved by more than this to close the loops is reported "
                                "[m, rad, m/s or rad/s, as the value]"
    )

    @model_validator(mode="after")
    def _values_only_when_given(self) -> "InitialConditions":
        """Static equilibrium decides the pose and is at rest: it takes no values."""
        if self.start == "equilibrium" and (self.joints or self.bodies):
            raise ValueError("from 'equilibrium' takes no 'joints' or 'bodies' values (use from: given)")
        return self


MAX_INITIAL_ANGLE = 20.0 * math.pi
"""Largest given initial angle of a revolute joint from the build pose: 10 turns [rad]."""


def check_initial(initial: InitialConditions, mechanism: GenericMechanism) -> None:
    """Raise ValueError if the initial conditions name unknown joints or bodies, or the mechanism has a driver."""
    if initial.start == "given" and mechanism.drivers:
        raise ValueError("from 'given' is for a mechanism without drivers (a driver's joint follows the "
                         "reference from static equilibrium)")
    joints = {j.name: j for j in mechanism.joints}
    bodies = {b.name for b in mechanism.bodies}
    for name, given in initial.joints.items():
        if name not in joints:
            raise ValueError(f"joints.{name}: the mechanism has no joint '{name}'")
        if joints[name].type == "fixed":
            raise ValueError(f"joints.{name}: joint '{name}' is fixed (welded): it has no coordinate to give")
        if joints[name].type == "revolute" and given.value is not None and abs(given.value) > MAX_INITIAL_ANGLE:
            raise ValueError(f"joints.{name}.value: {given.value:g} rad is more than 10 turns "
                             f"({MAX_INITIAL_ANGLE:.4g} rad) from the build pose; the loops are closed turning "
                             "the joint there in small steps, so give the angle within 10 turns")
    for name in initial.bodies:
        if name not in bodies:
            raise ValueError(f"bodies.{name}: the mechanism has no body '{name}'")


def parse_generic_pattern(text: object, mechanism: GenericMechanism) -> str:
    """Normalise a generic study's rigid/flexible pattern to one R/F letter per link, in the order given.

    Accepted: the letters themselves (any case, e.g. 'rf'), or the names of the flexible links
    separated by commas ('rod', 'crank,rod'; 'none' for all rigid). Raise ValueError naming what is wrong.
    """
    names = mechanism.flexible_capable()
    if not names:
        raise ValueError("pattern: the mechanism has no links (`links:`) to make rigid or flexible")
    given = text.strip() if isinstance(text, str) else None
    if given is None or not given:
        raise ValueError(f"pattern: give one R/F letter per link ({', '.join(names)}) or flexible link names")
    if len(given) == len(names) and set(given.upper()) <= {"R", "F"} and given not in names:
        return given.upper()
    chosen = [] if given.lower() == "none" else [n.strip() for n in given.split(",")]
    unknown = [n for n in chosen if n not in names]
    if unknown:
        raise ValueError(f"pattern: no link '{unknown[0]}'; give one R/F letter per link ({', '.join(names)}) "
                         "or the flexible links' names separated by commas")
    return "".join("F" if n in chosen else "R" for n in names)


def pose_sensor_names(mechanism: GenericMechanism) -> tuple[str, ...]:
    """The sensors of a generic mechanism that its rigid version has along a pose: each revolute's ``<joint>_angle``,
    each prismatic's ``<joint>_slide``, each body's and point's ``<name>_x`` and ``<name>_y``."""
    out = [f"{j.name}_angle" for j in mechanism.joints if j.type == "revolute"]
    out += [f"{j.name}_slide" for j in mechanism.joints if j.type == "prismatic"]
    out += [f"{b.name}_{c}" for b in tuple(mechanism.bodies) + tuple(mechanism.points) for c in "xy"]
    return tuple(out)


def control_joint(control, mechanism: GenericMechanism) -> str | None:
    """The joint a generic study's ``control`` turns: ``control.joint``, else its driver's, else None."""
    if control.joint is not None:
        return control.joint
    return mechanism.drivers[0].joint if mechanism.drivers else None


def check_generic_control(control, mechanism: GenericMechanism) -> None:
    """Raise ValueError naming the field when a generic study's ``control:`` block names a joint or sensor the
    mechanism lacks (``control.joint`` a revolute on the frame, the driver's if it has one; ``control.sensor``
    one of ``pose_sensor_names``; ``control.branch_joint`` another revolute)."""
    joints = {j.name: j for j in mechanism.joints}
    revolutes = sorted(n for n, j in joints.items() if j.type == "revolute")
    if control.joint is not None:
        j = joints.get(control.joint)
        if j is None or j.type != "revolute":
            raise ValueError(f"control.joint: no revolute joint '{control.joint}'; the mechanism has "
                             f"{', '.join(revolutes) or 'none'}")
        if mechanism.drivers and mechanism.drivers[0].joint != control.joint:
            raise ValueError(f"control.joint: '{control.joint}' is not the joint the study's driver moves "
                             f"('{mechanism.drivers[0].joint}'); the motor is there")
        if GROUND not in (j.body_i, j.body_j):
            raise ValueError(f"control.joint: '{control.joint}' joins two moving bodies; the motor needs one side "
                             "on the frame (ground)")
    if control.sensor is not None and control.sensor not in pose_sensor_names(mechanism):
        raise ValueError(f"control.sensor: no sensor '{control.sensor}' of the rigid pose; there are "
                         f"{', '.join(pose_sensor_names(mechanism))}")
    if control.branch_joint is not None:
        if control.branch_joint not in revolutes:
            raise ValueError(f"control.branch_joint: no revolute joint '{control.branch_joint}'; the mechanism "
                             f"has {', '.join(revolutes)}")
        if control.branch_joint == control_joint(control, mechanism):
            raise ValueError(f"control.branch_joint: '{control.branch_joint}' is the driven joint itself; name a "
                             "joint of the loop it closes")
