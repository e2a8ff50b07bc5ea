"""Study file schema: frozen pydantic models, data only (no numerics beyond scalar maths).

Units are SI throughout; each field's description states its unit once.
"""

from __future__ import annotations

import itertools
import math
import re
from typing import Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

LINK_NAMES: tuple[str, ...] = ("a", "b", "c", "r", "r1")
GROUND = "ground"

_PATTERN_RE = re.compile(r"^([RF]{3})-([RF]{2})-?$")
_PATTERN_HELP = (
    "pattern must be 3 letters for links a, b, c, a dash, then 2 letters for r, r1, "
    "each R (rigid) or F (flexible), e.g. FFR-RR; got {got}"
)


def parse_pattern(text: object) -> str:
    """Normalise a flexibility pattern such as 'ffr-rr-' to 'FFR-RR'; raise ValueError if malformed."""
    match = _PATTERN_RE.match(text.strip().upper()) if isinstance(text, str) else None
    if match is None:
        raise ValueError(_PATTERN_HELP.format(got=repr(text)))
    return f"{match.group(1)}-{match.group(2)}"


# Binary order with R=0, F=1, link a the most significant letter: RRR-RR, RRR-RF, ..., FFF-FF.
ALL_PATTERNS: tuple[str, ...] = tuple(
    "".join(bits[:3]) + "-" + "".join(bits[3:]) for bits in itertools.product("RF", repeat=5)
)


def flexible_links(pattern: str) -> dict[str, bool]:
    """Map each link name (a, b, c, r, r1) to True when the pattern marks it flexible."""
    letters = parse_pattern(pattern).replace("-", "")
    return {name: letter == "F" for name, letter in zip(LINK_NAMES, letters)}


class _Model(BaseModel):
    """Base for all schema models: unknown keys refused, instances immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)



class Link(_Model):
    """One strip link: geometry, section, material and LPM discretisation."""

    length: float = Field(..., gt=0, description="Pin-to-pin chord length [m]")
    centre_line: Literal["straight", "arc"] = Field(
        "straight", description="Centre-line shape: straight bar or circular arc through both pins [-]"
    )
    arc_angle: Optional[float] = Field(
        None, description="Angle subtended by the arc whose chord is `length`; arc only [rad]"
    )
    arc_side: Literal["left", "right"] = Field(
        "left", description="Side of the chord the arc bulges to, looking from the link's first pin "
                            "to its second (a: O_a->A, b: A->C, c: O_c->C, r: O_r->R, r1: R->M) [-]"
    )
    width: float = Field(0.02, gt=0, description="In-plane section width [m]")
    thickness: float = Field(0.005, gt=0, description="Out-of-plane section thickness [m]")
    hole_diameter: float = Field(0.008, ge=0, description="Diameter of each end pin hole [m]")
    density: float = Field(2700.0, gt=0, description="Material density [kg/m^3]")
    youngs_modulus: float = Field(70e9, gt=0, description="Young's modulus [Pa]")
    mass: Optional[float] = Field(
        None, gt=0, description="Total link mass; overrides density*volume when given [kg]"
    )
    second_moment: Optional[float] = Field(
        None, gt=0, description="In-plane second moment of area; default t*w^3/12 [m^4]"
    )
    bending_stiffness: Optional[float] = Field(
        None, gt=0, description="Flexural rigidity EI; overrides E*I when given [N m^2]"
    )
    stiffness_scale: float = Field(1.0, gt=0, description="Factor multiplying EI [-]")
    lpm_units: int = Field(
        10, ge=1, description="Number of LPM flexible units when the link is flexible [-]"
    )

    @model_validator(mode="after")
    def _check_shape(self) -> "Link":
        """Require arc_angle in (0, 2 pi) exactly for arcs, and holes narrower than the strip."""
        if self.centre_line == "arc":
            if self.arc_angle is None:
                raise ValueError("arc_angle is required when centre_line is 'arc'")
            if not 0.0 < self.arc_angle < 2.0 * math.pi:
                raise ValueError(f"arc_angle must be > 0 and < 2*pi rad; got {self.arc_angle}")
        elif self.arc_angle is not None:
            raise ValueError("arc_angle must be omitted when centre_line is 'straight'")
        if self.hole_diameter >= self.width:
            raise ValueError(
                f"hole_diameter ({self.hole_diameter}) must be smaller than width ({self.width})"
            )
        return self

    def second_moment_of_area(self) -> float:
        """In-plane second moment of area [m^4]: the given value, else t*w^3/12."""
        if self.second_moment is not None:
            return self.second_moment
        return self.thickness * self.width**3 / 12.0

    def flexural_rigidity(self) -> float:
        """Effective EI [N m^2]: bending_stiffness (or E*I) times stiffness_scale."""
        base = self.bending_stiffness
        if base is None:
            base = self.youngs_modulus * self.second_moment_of_area()
        return base * self.stiffness_scale

    def centre_line_length(self) -> float:
        """Length along the centre line [m]: the chord if straight, R*angle if an arc."""
        if self.centre_line == "straight" or self.arc_angle is None:
            return self.length
        radius = self.length / (2.0 * math.sin(self.arc_angle / 2.0))
        return radius * self.arc_angle

    def link_mass(self) -> float:
        """Link mass [kg]: `mass` if given, else density*t*(w*centre-line length - two end holes).

        The estimate is a plain strip of the centre-line length minus the area of the two
        pin holes; end bosses and rounded ends are ignored (the thesis masses include them).
        """
        if self.mass is not None:
            return self.mass
        hole_area = math.pi * self.hole_diameter**2 / 4.0
        area = self.width * self.centre_line_length() - 2.0 * hole_area
        return self.density * self.thickness * area


class Links(_Model):
    """The five links of the six-bar."""

    a: Link = Field(..., description="Crank a, O_a to A (units per Link fields)")
    b: Link = Field(..., description="Coupler b, A to C with middle hole M (units per Link fields)")
    c: Link = Field(..., description="Rocker c, O_c to C (units per Link fields)")
    r: Link = Field(..., description="Actuated middle link r, O_r to R (units per Link fields)")
    r1: Link = Field(..., description="Middle link r1, R to M, carries the axial spring (units per Link fields)")


class Base(_Model):
    """Ground link geometry."""

    length: float = Field(0.27, gt=0, description="Distance O_a..O_c; O_r sits midway [m]")


class PinMasses(_Model):
    """Point masses of joint hardware: A, C, M ride on the coupler b; R rides on the tip of r."""

    A: float = Field(0.0015664, ge=0, description="Joint A hardware, on coupler b [kg]")
    C: float = Field(0.0015664, ge=0, description="Joint C hardware, on coupler b [kg]")
    R: float = Field(0.0015664, ge=0, description="Joint R hardware, on the tip of r [kg]")
    M: float = Field(0.0109648, ge=0, description="Joint M hardware, on the coupler middle [kg]")


class AxialSpring(_Model):
    """Axial spring-damper inside link r1 (removes the toggle singularity at q = 0)."""

    stiffness: float = Field(1e7, gt=0, description="Axial stiffness [N/m]")
    damping: float = Field(1e5, ge=0, description="Axial damping [N s/m]")


class Motor(_Model):
    """Geared DC motor (thesis Table 5.2 and appendix)."""

    torque_constant: float = Field(18.4e-3, gt=0, description="Torque constant Kt [N m/A]")
    speed_constant: float = Field(
        520.0 * 2.0 * math.pi / 60.0, gt=0, description="Speed constant Kv (520 rpm/V) [rad/s/V]"
    )
    back_emf: bool = Field(False, description="Include back-EMF (the appendix sets it to zero) [-]")
    inductance: float = Field(1.2e-5, gt=0, description="Armature inductance La [H]")
    resistance: float = Field(1.0, gt=0, description="Armature resistance Ra [ohm]")
    rotor_inertia: float = Field(1e-6, ge=0, description="Rotor inertia, at the rotor [kg m^2]")
    rotor_damping: float = Field(0.0, ge=0, description="Rotor viscous damping, at the rotor [N m s/rad]")
    gear_ratio: float = Field(21.0, gt=0, description="Gearbox ratio, rotor speed / output speed [-]")
    rated_power: float = Field(24.0, gt=0, description="Rated power [W]")
    max_speed: float = Field(
        18000.0 * 2.0 * math.pi / 60.0, gt=0, description="Maximum speed at the rotor (18000 rpm) [rad/s]"
    )
    torque_limit: float = Field(0.45, gt=0, description="Torque saturation at the output shaft [N m]")
    torque_filter_time_constant: float = Field(
        6.07e-3, ge=0, description="Time constant of the first-order torque low-pass filter [s]"
    )



class Segment(_Model):
    """One move of the reference motion followed by a dwell."""

    target: float = Field(..., description="Motor angle at the end of the move [rad]")
    duration: float = Field(..., ge=0, description="Move duration; > 0 except for 'step' [s]")
    hold: float = Field(0.0, ge=0, description="Dwell after the move [s]")
    profile: Literal["quintic", "cycloidal", "trapezoidal", "step"] = Field(
        "quintic", description="Motion law over the move [-]"
    )
    accel_fraction: float = Field(
        0.25, gt=0, le=0.5, description="Trapezoidal only: fraction of duration spent accelerating [-]"
    )

    @model_validator(mode="after")
    def _check_duration(self) -> "Segment":
        """Smooth profiles need a positive duration; a step may be instantaneous."""
        if self.profile != "step" and self.duration <= 0:
            raise ValueError(f"duration must be > 0 for profile '{self.profile}'")
        return self


class ReferenceMotion(_Model):
    """Reference motor angle: chained segments, or a CSV table (time [s], angle [rad])."""

    start: float = Field(0.0, description="Motor angle before the first move [rad]")
    segments: tuple[Segment, ...] = Field(
        (), description="Moves in order; each starts at the previous target (units per Segment)"
    )
    table: Optional[str] = Field(
        None, description="CSV path with columns time [s], angle [rad]; relative to the study file"
    )

    @model_validator(mode="after")
    def _check_source(self) -> "ReferenceMotion":
        """Exactly one of segments / table must be given."""
        if bool(self.segments) == (self.table is not None):
            raise ValueError("give exactly one of 'segments' (non-empty) or 'table'")
        return self


class Integrator(_Model):
    """Time-integration settings (generalized-alpha)."""

    step: float = Field(1e-3, gt=0, description="Time step (initial step if adaptive) [s]")
    rho_inf: float = Field(0.6, ge=0, le=1, description="Spectral radius at infinity [-]")
    adaptive: bool = Field(False, description="Adapt the step to the error estimate [-]")
    rtol: float = Field(1e-4, gt=0, description="Relative error tolerance, adaptive only [-]")
    atol: float = Field(1e-7, gt=0, description="Absolute error tolerance, adaptive only [m or rad]")
    newton_tol: float = Field(1e-10, gt=0, description="Newton convergence tolerance on the scaled residual [-]")
    max_newton_iterations: int = Field(12, ge=1, description="Newton iteration limit per step [-]")
    output_step: Optional[float] = Field(
        None, gt=0, description="Output sampling interval; None = every step [s]"
    )



def _name_field(what: str):
    """Return a required non-empty name Field."""
    return Field(..., min_length=1, description=f"Name of the {what} [-]")


class BodySpec(_Model):
    """A rigid body of a generic planar mechanism."""

    name: str = _name_field("body (not 'ground')")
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

    name: str = _name_field("joint")
    type: Literal["revolute", "prismatic"] = Field(..., description="Joint kind [-]")
    body_i: str = Field(..., min_length=1, description="First body name or 'ground' [-]")
    body_j: str = Field(..., min_length=1, description="Second body name or 'ground' [-]")
    at: tuple[float, float] = Field(..., description="Joint point in the initial pose, global [m]")
    axis: Optional[tuple[float, float]] = Field(
        None, description="Sliding direction, global, prismatic only; normalised on load [-]"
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
        if self.type == "revolute" and self.axis is not None:
            raise ValueError(f"joint '{self.name}': axis is only for prismatic joints")
        if self.body_i == self.body_j:
            raise ValueError(f"joint '{self.name}': body_i and body_j must differ")
        return self


class SpringSpec(_Model):
    """A linear spring-damper: on a revolute joint's angle, or between two body points."""

    name: str = _name_field("spring")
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
        return self


class TorqueSpec(_Model):
    """A constant external torque on one body."""

    name: str = _name_field("torque")
    body: str = Field(..., min_length=1, description="Body receiving the torque [-]")
    value: float = Field(..., description="Torque, counter-clockwise positive [N m]")


class DriverSpec(_Model):
    """Prescribes one joint's coordinate along the study's reference motion."""

    name: str = _name_field("driver")
    joint: str = Field(..., min_length=1, description="Driven joint [-]")


class GenericMechanism(_Model):
    """Any planar linkage given directly as bodies, joints and force elements."""

    bodies: tuple[BodySpec, ...] = Field(..., min_length=1, description="Moving bodies (units per BodySpec)")
    joints: tuple[JointSpec, ...] = Field(..., description="Joints (units per JointSpec)")
    springs: tuple[SpringSpec, ...] = Field((), description="Spring-dampers (units per SpringSpec)")
    torques: tuple[TorqueSpec, ...] = Field((), description="Constant torques (units per TorqueSpec)")
    drivers: tuple[DriverSpec, ...] = Field(
        (), max_length=1, description="At most one motion driver (units per DriverSpec)"
    )

    @model_validator(mode="after")
    def _check_references(self) -> "GenericMechanism":
        """Names are unique and every referenced body or joint exists."""
        _require_unique("body", [b.name for b in self.bodies])
        _require_unique("joint", [j.name for j in self.joints])
        _require_unique("spring", [s.name for s in self.springs])
        bodies = {b.name for b in self.bodies} | {GROUND}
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
        return self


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



class SweepRange(_Model):
    """A range of values for one sweep axis: `num` points from `start` to `stop` inclusive."""

    start: float = Field(..., description="First value [unit of the swept field]")
    stop: float = Field(..., description="Last value [unit of the swept field]")
    num: int = Field(..., ge=1, description="Number of values [-]")
    spacing: Literal["linear", "log"] = Field(
        "linear", description="Even steps in the value, or in its logarithm (start, stop > 0) [-]"
    )

    @model_validator(mode="after")
    def _check_log(self) -> "SweepRange":
        """A log range needs positive ends."""
        if self.spacing == "log" and (self.start <= 0 or self.stop <= 0):
            raise ValueError("a log range needs start > 0 and stop > 0")
        return self


class RankingWeights(_Model):
    """Weights of the sweep ranking: each metric is scaled to [0, 1] over the successful
    configurations (0 = best, 1 = worst), and the score is the weighted mean; lowest wins.

    Defaults: rigid mass, peak driving torque and residual vibration weigh 1 each, the rest 0.
    Rigid mass is the mass of the links kept rigid: a flexible link is one that may be built
    light, so a low rigid mass means more of the mechanism can be lightweight (the thesis's
    "weight contribution").
    """

    rigid_mass: float = Field(1.0, ge=0, description="Weight of the mass of the rigid links [-]")
    peak_torque: float = Field(1.0, ge=0, description="Weight of the peak driving torque [-]")
    residual_vibration: float = Field(1.0, ge=0, description="Weight of the residual vibration after the moves [-]")
    rms_torque: float = Field(0.0, ge=0, description="Weight of the RMS driving torque [-]")
    time_over_limit: float = Field(0.0, ge=0, description="Weight of the time above the motor torque limit [-]")
    energy: float = Field(0.0, ge=0, description="Weight of the energy drawn, integral of |tau qdot| [-]")
    peak_deflection: float = Field(0.0, ge=0, description="Weight of the peak transverse deflection [-]")
    settling_time: float = Field(0.0, ge=0, description="Weight of the settling time after the moves [-]")

    @model_validator(mode="after")
    def _some_weight(self) -> "RankingWeights":
        """At least one weight must be positive."""
        if not any(v > 0 for v in self.model_dump().values()):
            raise ValueError("at least one ranking weight must be > 0")
        return self


class Sweep(_Model):
    """Sweep axes beside the pattern: any study field by its dotted path, e.g. links.a.youngs_modulus."""

    patterns: Union[Literal["all"], tuple[str, ...]] = Field(
        "all", description="Patterns to run: 'all' (the 32) or a list such as [FFR-RR, FRF-RR] [-]"
    )
    grid: dict[str, Union[SweepRange, tuple[Any, ...]]] = Field(
        default_factory=dict, description="Axis path -> list of values or a range (units of the field)"
    )
    combine: Literal["product", "zip"] = Field(
        "product", description="Axes combined full-factorial (product) or element-wise (zip) [-]"
    )
    ranking: RankingWeights = Field(
        default_factory=RankingWeights, description="Ranking weights (see RankingWeights) [-]"
    )

    @field_validator("patterns", mode="before")
    @classmethod
    def _normalise_patterns(cls, value: object) -> object:
        """Normalise each listed pattern, e.g. 'ffr-rr' -> 'FFR-RR'; keep 'all'."""
        if isinstance(value, (list, tuple)):
            return tuple(parse_pattern(v) for v in value)
        return value

    @field_validator("grid")
    @classmethod
    def _check_axes(cls, value: dict) -> dict:
        """Axis lists must not be empty; 'pattern' is set by `patterns`, not by the grid."""
        for path, values in value.items():
            if path == "pattern":
                raise ValueError("'pattern' is not a grid axis: use sweep.patterns")
            if isinstance(values, tuple) and not values:
                raise ValueError(f"axis '{path}' has no values")
        return value


class Study(_Model):
    """A complete simulation study: six-bar (`links`) or generic (`mechanism`) plus settings."""

    name: str = Field(..., min_length=1, description="Study name [-]")
    description: str = Field("", description="Free text [-]")
    pattern: str = Field("FFR-RR", description="Flexibility pattern of a,b,c-r,r1, R/F letters [-]")
    links: Optional[Links] = Field(None, description="Six-bar links (units per Link fields)")
    base: Base = Field(default_factory=Base, description="Ground link (units per Base)")
    pins: PinMasses = Field(default_factory=PinMasses, description="Joint hardware masses [kg]")
    r1_spring: AxialSpring = Field(
        default_factory=AxialSpring, description="Axial spring-damper in r1 (units per AxialSpring)"
    )
    lpm_damping: float = Field(
        2.5781e-5, ge=0, description="LPM damping constant alpha, b_R = alpha*k_R (eq. 3.10) [s]"
    )
    gravity: tuple[float, float] = Field((0.0, -9.81), description="Gravity vector in the plane [m/s^2]")
    motor: Motor = Field(default_factory=Motor, description="Actuator (units per Motor)")
    reference: ReferenceMotion = Field(..., description="Reference motor angle (units per ReferenceMotion)")
    integrator: Integrator = Field(default_factory=Integrator, description="Solver settings (units per Integrator)")
    mechanism: Optional[GenericMechanism] = Field(
        None, description="Generic planar linkage instead of the six-bar (units per GenericMechanism)"
    )
    residual_band: float = Field(
        0.05, gt=0, lt=1, description="Settling band as a fraction of peak deflection [-]"
    )
    sweep: Optional[Sweep] = Field(None, description="Axes and ranking of `fbl sweep` (units per Sweep)")

    @field_validator("pattern", mode="before")
    @classmethod
    def _normalise_pattern(cls, value: object) -> str:
        """Accept any case and an optional trailing dash; store e.g. 'FFR-RR'."""
        return parse_pattern(value)

    @model_validator(mode="after")
    def _one_mechanism(self) -> "Study":
        """Exactly one of `links` (the six-bar) or `mechanism` (generic) must be given."""
        if (self.links is None) == (self.mechanism is None):
            raise ValueError("give exactly one of 'links' (six-bar) or 'mechanism' (generic)")
        return self
