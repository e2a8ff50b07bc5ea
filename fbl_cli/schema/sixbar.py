"""The six-bar's links, joint hardware, r1 spring, motor, reference motion and solver settings."""

from __future__ import annotations

import math
from typing import Literal, Optional

from pydantic import Field, model_serializer, model_validator

from fbl_cli.schema.base import (BEAM_MODEL_DEFAULTS, LINK_NAMES, BeamMass, BeamModel, _Model, beam_elements_field,
                                  beam_mass_field, beam_model_field, drop_unset)


class RigidVariant(_Model):
    """How a link is built when the pattern makes it rigid: a stiffer, heavier section or mass.

    Omitted fields keep the link's own value. Without ``mass`` the rigid build's mass follows
    from its section: the link's density estimate with the rigid width and thickness, or, when
    the link gives its ``mass`` explicitly, that mass scaled by the ratio of the two strip
    estimates (bosses and holes scale with the strip).
    """

    mass: Optional[float] = Field(None, gt=0, description="Mass of the rigid build [kg]")
    width: Optional[float] = Field(None, gt=0, description="In-plane section width of the rigid build [m]")
    thickness: Optional[float] = Field(
        None, gt=0, description="Out-of-plane section thickness of the rigid build [m]"
    )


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
    model: BeamModel = beam_model_field()
    elements: int = beam_elements_field()
    mass_matrix: BeamMass = beam_mass_field()
    rigid: Optional[RigidVariant] = Field(
        None, description="Section or mass of the link when built rigid; None: the same build as the "
                          "flexible link, so only its stiffness differs (units per RigidVariant)"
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
        if self.rigid is not None and self.rigid.width is not None and self.hole_diameter >= self.rigid.width:
            raise ValueError(f"hole_diameter ({self.hole_diameter}) must be smaller than rigid.width "
                             f"({self.rigid.width})")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No `mass_matrix` in the dump at its default: the hash of a study without it is as before."""
        return drop_unset(handler(self), self, {"mass_matrix": BEAM_MODEL_DEFAULTS["mass_matrix"]})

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

    @property
    def pieces(self) -> int:
        """What a flexible build cuts the link into: ``lpm_units`` (LPM) or ``elements`` (FE)."""
        return self.elements if self.model == "fe" else self.lpm_units

    def link_mass(self) -> float:
        """Link mass [kg]: `mass` if given, else density*t*(w*centre-line length - two end holes).

        The estimate is a plain strip of the centre-line length minus the area of the two
        pin holes; end bosses and rounded ends are ignored (the thesis masses include them).
        """
        if self.mass is not None:
            return self.mass
        return self._strip_mass(self.width, self.thickness)

    def _strip_mass(self, width: float, thickness: float) -> float:
        """Density * thickness * (width * centre-line length - two end holes) [kg]."""
        hole_area = math.pi * self.hole_diameter**2 / 4.0
        return self.density * thickness * (width * self.centre_line_length() - 2.0 * hole_area)

    def rigid_mass(self) -> float:
        """Mass of the rigid build [kg]: rigid.mass, else scaled to the rigid section (see RigidVariant)."""
        rv = self.rigid
        if rv is None:
            return self.link_mass()
        if rv.mass is not None:
            return rv.mass
        ratio = (self._strip_mass(rv.width or self.width, rv.thickness or self.thickness)
                 / self._strip_mass(self.width, self.thickness))
        return self.link_mass() * ratio

    def as_built(self, flexible: bool) -> "Link":
        """The link as the pattern builds it: itself if flexible, else with the rigid build's width and mass."""
        if flexible or self.rigid is None:
            return self
        rv = self.rigid
        return self.model_copy(update={"mass": self.rigid_mass(), "width": rv.width or self.width,
                                       "thickness": rv.thickness or self.thickness, "rigid": None})


class Links(_Model):
    """The five links of the six-bar."""

    a: Link = Field(..., description="Crank a, O_a to A (units per Link fields)")
    b: Link = Field(..., description="Coupler b, A to C with middle hole M (units per Link fields)")
    c: Link = Field(..., description="Rocker c, O_c to C (units per Link fields)")
    r: Link = Field(..., description="Actuated middle link r, O_r to R (units per Link fields)")
    r1: Link = Field(..., description="Middle link r1, R to M, carries the axial spring (units per Link fields)")

    def as_built(self, flexible: dict[str, bool]) -> "Links":
        """The five links as built for a pattern (``flexible_links(pattern)``): rigid ones take their rigid build."""
        return self.model_copy(update={n: getattr(self, n).as_built(flexible[n]) for n in flexible})

    def have_rigid_builds(self) -> bool:
        """True when some link gives a rigid build of its own (`rigid:`), so mass depends on the pattern."""
        return any(getattr(self, n).rigid is not None for n in LINK_NAMES)

    @model_validator(mode="after")
    def _r1_halves(self) -> "Links":
        """r1 is built as two halves with its axial spring between them: an even number of LPM units."""
        if self.r1.lpm_units % 2:
            raise ValueError(f"r1.lpm_units must be even (r1 is two halves joined by its axial spring); "
                             f"got {self.r1.lpm_units}")
        if self.r1.model == "fe" and self.r1.elements % 2:
            raise ValueError(f"r1.elements must be even (r1 is two halves joined by its axial spring); "
                             f"got {self.r1.elements}")
        return self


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
    """Geared DC motor (thesis Table 5.2 and appendix).

    Inverse dynamics reports the torque the mechanism demands at the output shaft (after the
    gearbox), without the rotor. Motor sizing (``fbl_cli.dynamics.motor_sizing``) adds the rotor's
    reflected inertia and damping, refers the torque to the motor shaft and checks it, the
    speed and the voltage against this block. The electrical and rotor data also serve the
    closed-loop motor model.
    """

    torque_constant: float = Field(18.4e-3, gt=0, description="Torque constant Kt [N m/A]")
    speed_constant: float = Field(
        520.0 * 2.0 * math.pi / 60.0, gt=0, description="Speed constant Kv (520 rpm/V) [rad/s/V]"
    )
    back_emf: bool = Field(
        False, description="Include back-EMF in the closed-loop motor model (the appendix sets it to zero); "
                           "motor sizing always counts it [-]"
    )
    inductance: float = Field(1.2e-5, gt=0, description="Armature inductance La [H]")
    resistance: float = Field(1.0, gt=0, description="Armature resistance Ra [ohm]")
    rotor_inertia: float = Field(1e-6, ge=0, description="Rotor inertia, at the rotor [kg m^2]")
    rotor_damping: float = Field(0.0, ge=0, description="Rotor viscous damping, at the rotor [N m s/rad]")
    gear_ratio: float = Field(21.0, gt=0, description="Gearbox ratio, rotor speed / output speed [-]")
    gear_efficiency: float = Field(
        1.0, gt=0, le=1, description="Gearbox efficiency, output power / input power, in (0, 1] [-]"
    )
    rated_power: float = Field(24.0, gt=0, description="Rated power [W]")
    max_speed: float = Field(
        18000.0 * 2.0 * math.pi / 60.0, gt=0, description="Maximum speed at the rotor (18000 rpm) [rad/s]"
    )
    supply_voltage: float = Field(24.0, gt=0, description="Supply voltage available to the armature [V]")
    torque_limit: float = Field(
        0.45, gt=0, description="Peak torque the motor may give, at the shaft `torque_limit_at` names [N m]"
    )
    torque_limit_at: Literal["motor_shaft", "output"] = Field(
        "motor_shaft", description="Where `torque_limit` applies: the motor shaft (output limit = "
                                   "limit * gear_ratio * gear_efficiency) or the output shaft [-]"
    )
    continuous_torque: float = Field(
        15.4e-3, gt=0, description="Continuous (thermal) torque rating, at the motor shaft [N m]"
    )
    torque_filter_time_constant: float = Field(
        6.07e-3, ge=0, description="Time constant of the first-order torque low-pass filter [s]"
    )

    def output_torque_limit(self, at: Literal["motor_shaft", "output"] | None = None) -> float:
        """Peak torque limit at the output shaft [N m]: limit * N * eta at the motor shaft, else the limit.

        ``at`` reads ``torque_limit`` at that shaft instead of ``torque_limit_at`` (to compare readings).
        """
        if (at or self.torque_limit_at) == "motor_shaft":
            return self.torque_limit * self.gear_ratio * self.gear_efficiency
        return self.torque_limit

    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the output shaft, rotor_inertia * gear_ratio^2 [kg m^2]."""
        return self.rotor_inertia * self.gear_ratio**2

    def reflected_damping(self) -> float:
        """Rotor viscous damping seen at the output shaft, rotor_damping * gear_ratio^2 [N m s/rad]."""
        return self.rotor_damping * self.gear_ratio**2

    def back_emf_constant(self) -> float:
        """Back-EMF constant Ke = 1/Kv [V s/rad] (equal to Kt in SI for an ideal motor)."""
        return 1.0 / self.speed_constant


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
        if self.segments and sum(s.duration + s.hold for s in self.segments) == 0.0:
            raise ValueError("segments: the motion lasts 0 s (every duration and hold is 0), so there is "
                             "nothing to simulate; give a hold")
        return self


MIN_STEPS_PER_MOVE = 20
"""A step longer than the shortest smooth move / this is refused: at 20 steps per quintic move the
peak driving torque is ~2.6 % off (rho_inf 0.8, a driven pendulum against its exact torque), at 10
steps ~66 %; below this the result is not a resolved motion."""
MIN_STEPS_PER_RUN = 50
"""A step longer than the reference's total duration / this is refused: fewer samples cannot show a
move, its hold and the settling after it."""
COARSE_STEPS_PER_MOVE = 50
"""A run with fewer steps over its shortest move is flagged coarse (the peak torque ~0.2 % off there)."""


class Integrator(_Model):
    """Time-integration settings (generalized-alpha)."""

    step: float = Field(
        1e-3, gt=0, description="Time step (initial step if adaptive); at most 1/20 of the shortest move "
                                "and 1/50 of the reference's duration [s]"
    )
    rho_inf: float = Field(
        0.6, ge=0, le=1, description="Spectral radius at infinity; < 1 for second-order driver loads "
                                     "(at 1 their error is undamped and grows) [-]"
    )
    adaptive: bool = Field(False, description="Adapt the step to the error estimate [-]")
    rtol: float = Field(1e-4, gt=0, description="Relative error tolerance, adaptive only [-]")
    atol: float = Field(1e-7, gt=0, description="Absolute error tolerance, adaptive only [m or rad]")
    newton_tol: float = Field(
        1e-9, gt=0, description="Newton's relative tolerance: the equations of motion hold to newton_tol "
                                "times the run's largest applied load or inertial force, and the last "
                                "correction moves coordinates by less than newton_tol times the mechanism's "
                                "size (m) or 1 rad and inertial forces by less than newton_tol times that "
                                "load, beyond round-off; independent of the step [-]"
    )
    max_newton_iterations: int = Field(12, ge=1, description="Newton iteration limit per step [-]")
    output_step: Optional[float] = Field(
        None, gt=0, description="Output sampling interval; None = every step [s]"
    )


def step_problem(step: float, reference: ReferenceMotion) -> str | None:
    """Why ``step`` cannot resolve the reference motion (see MIN_STEPS_PER_MOVE, MIN_STEPS_PER_RUN), or None.

    Checks segment references only: a table's times are known once the file is loaded.
    """
    if not reference.segments:
        return None
    moves = [s.duration for s in reference.segments if s.profile != "step" and s.duration > 0]
    total = sum(s.duration + s.hold for s in reference.segments)
    if moves and step > min(moves) / MIN_STEPS_PER_MOVE:
        return (f"{step:g} s cannot resolve the reference motion: its shortest move lasts {min(moves):g} s; "
                f"give at most {min(moves) / MIN_STEPS_PER_MOVE:g} s ({MIN_STEPS_PER_MOVE} steps per move)")
    if total > 0 and step > total / MIN_STEPS_PER_RUN:
        return (f"{step:g} s cannot resolve the reference motion: it lasts {total:g} s; give at most "
                f"{total / MIN_STEPS_PER_RUN:g} s ({MIN_STEPS_PER_RUN} steps per run)")
    return None
