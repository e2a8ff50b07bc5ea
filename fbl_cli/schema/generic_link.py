"""The links of the generic `mechanism:` form: rigid, lumped-parameter or finite-element flexible, between two
points; named points; the sensors a mechanism may name."""

from __future__ import annotations

import math
from typing import Literal, Optional

from pydantic import Field, field_validator, model_serializer, model_validator

from fbl_cli.schema.base import (BEAM_MODEL_DEFAULTS, BeamMass, BeamModel, SafeName, _Model, beam_elements_field,
                                  beam_mass_field, beam_model_field, drop_unset)


def _name_field(what: str):
    """Return a required non-empty name Field."""
    return Field(..., min_length=1, description=f"Name of the {what}; printable, no / \\ or '..', at most 100 "
                                                "characters (it names sensors and output columns) [-]")


class LinkMass(_Model):
    """Hardware carried by a generic link: a point mass (and its own inertia) at a point of its centre line."""

    at: float = Field(..., ge=0, le=1, description="Where, as a fraction of the centre-line length from the "
                                                   "link's start [-]")
    mass: float = Field(..., ge=0, description="Mass [kg]")
    inertia: float = Field(0.0, ge=0, description="Its own moment of inertia about that point (a hub, a "
                                                  "rotor) [kg m^2]")


class LinkAxialSpring(_Model):
    """An axial spring-damper inside a link: the link is built as two halves joined at its middle by a slide
    along its chord (``<link>.slide``) and this spring between its start and end points (``<link>.spring``)."""

    stiffness: float = Field(..., gt=0, description="Axial stiffness [N/m]")
    damping: float = Field(0.0, ge=0, description="Axial damping [N s/m]")


class LinkSpec(_Model):
    """A link of a generic mechanism between two points: one rigid body, a lumped-parameter (LPM) chain, or
    co-rotational beam elements (``model: fe``, as the six-bar's links: needs the section for EA = E w t).

    The stiffness is EI: ``bending_stiffness``, else ``youngs_modulus`` times the strip's
    thickness * width^3 / 12. The mass is ``mass``, else ``mass_per_length`` times the
    centre-line length, else ``density`` * width * thickness * centre-line length. Joints,
    springs, torques and points name the link like a body; a joint's point is carried by the
    LPM piece holding the nearest centre-line point (the first piece for the start, the
    last for the end); a torque on the link acts on its first piece.
    """

    name: SafeName = _name_field("link")
    start: tuple[float, float] = Field(..., description="First end of the centre line in the build pose, global [m]")
    end: tuple[float, float] = Field(..., description="Second end of the centre line in the build pose, global [m]")
    chord_length: Optional[float] = Field(
        None, gt=0, description="Chord length laid off from start towards end, when it is not their distance (lengths "
                                "that do not quite close: the assembly closes the joints); None = the distance [m]")
    centre_line: Literal["straight", "arc"] = Field(
        "straight", description="Centre-line shape: straight, or a circular arc through both ends [-]")
    arc_angle: Optional[float] = Field(None, description="Angle the arc subtends; arc only [rad]")
    arc_side: Literal["left", "right"] = Field(
        "left", description="Side of the chord the arc bulges to, looking from start to end [-]")
    flexible: bool = Field(True, description="Built as an LPM chain (true) or as one rigid body (false) [-]")
    lpm_units: int = Field(10, description="Number of LPM flexible units when flexible, at least 1 [-]")
    model: BeamModel = beam_model_field()
    elements: int = beam_elements_field()
    mass_matrix: BeamMass = beam_mass_field()
    damping: float = Field(0.0, ge=0, description="LPM damping constant alpha, b_R = alpha*k_R [s]")
    width: Optional[float] = Field(None, gt=0, description="In-plane section width; also its rotary inertia "
                                                            "w^2/12 per unit mass [m]")
    thickness: Optional[float] = Field(None, gt=0, description="Out-of-plane section thickness [m]")
    youngs_modulus: Optional[float] = Field(None, gt=0, description="Young's modulus [Pa]")
    density: Optional[float] = Field(None, gt=0, description="Material density [kg/m^3]")
    bending_stiffness: Optional[float] = Field(None, gt=0, description="Flexural rigidity EI; overrides the "
                                                                        "section's [N m^2]")
    mass_per_length: Optional[float] = Field(None, gt=0, description="Mass per centre-line length [kg/m]")
    mass: Optional[float] = Field(None, gt=0, description="Total mass of the link without its hardware [kg]")
    pins: tuple[float, float] = Field((0.0, 0.0), description="Hardware masses of the pins at start and end [kg]")
    masses: tuple[LinkMass, ...] = Field((), description="Further hardware on the link (units per LinkMass)")
    axial_spring: Optional[LinkAxialSpring] = Field(
        None, description="Built as two halves with this axial spring-damper between them (chains <name>a, <name>b; "
                          "even lpm_units or elements); None = one piece (units per LinkAxialSpring)")

    @field_validator("lpm_units")
    @classmethod
    def _units(cls, value: int) -> int:
        """At least one LPM unit."""
        if value < 1:
            raise ValueError(f"must be at least 1 (a flexible link of N units is N + 1 rigid pieces); got {value}")
        return value

    @field_validator("pins")
    @classmethod
    def _pins(cls, value: tuple[float, float]) -> tuple[float, float]:
        """Pin masses are not negative."""
        if min(value) < 0:
            raise ValueError(f"pin masses must be >= 0 kg; got {list(value)}")
        return value

    @model_validator(mode="after")
    def _check_link(self) -> "LinkSpec":
        """Distinct ends, arc_angle exactly for arcs, a stiffness and a mass."""
        where = f"link '{self.name}'"
        if self.start == self.end:
            raise ValueError(f"{where}: start and end coincide")
        if self.centre_line == "arc":
            if self.arc_angle is None or not 0.0 < self.arc_angle < 2.0 * math.pi:
                raise ValueError(f"{where}: arc_angle must be given, > 0 and < 2*pi rad, for an arc")
        elif self.arc_angle is not None:
            raise ValueError(f"{where}: arc_angle is only for centre_line 'arc'")
        section = (self.width, self.thickness)
        if self.bending_stiffness is None and None in (*section, self.youngs_modulus):
            raise ValueError(f"{where}: no section: give width, thickness and youngs_modulus, or bending_stiffness")
        if self.model == "fe" and None in (*section, self.youngs_modulus):
            raise ValueError(f"{where}: model fe needs the section for its axial stiffness E w t: give width, "
                             "thickness and youngs_modulus")
        if self.mass is not None and self.mass_per_length is not None:
            raise ValueError(f"{where}: give mass or mass_per_length, not both")
        if self.mass is None and self.mass_per_length is None and None in (*section, self.density):
            raise ValueError(f"{where}: no mass: give mass, mass_per_length, or width, thickness and density")
        if self.axial_spring is not None and (self.lpm_units % 2 or (self.model == "fe" and self.elements % 2)):
            raise ValueError(f"{where}: a link with an axial_spring is two halves: give an even number of "
                             f"{'elements' if self.model == 'fe' else 'lpm_units'}")
        return self

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """No `model`, `elements`, `mass_matrix`, `chord_length` or `axial_spring` in the dump at their defaults:
        the hash of a study without them is as before."""
        return drop_unset(handler(self), self, {**BEAM_MODEL_DEFAULTS, "chord_length": None, "axial_spring": None})

    @property
    def length(self) -> float:
        """Chord length [m]: ``chord_length``, else the distance from start to end."""
        if self.chord_length is not None:
            return self.chord_length
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def centre_line_length(self) -> float:
        """Length along the centre line [m]: the chord if straight, R*angle if an arc."""
        if self.centre_line == "straight":
            return self.length
        return self.length / (2.0 * math.sin(self.arc_angle / 2.0)) * self.arc_angle

    def flexural_rigidity(self) -> float:
        """EI [N m^2]: bending_stiffness, else E t w^3 / 12."""
        if self.bending_stiffness is not None:
            return self.bending_stiffness
        return self.youngs_modulus * self.thickness * self.width ** 3 / 12.0

    @property
    def pieces(self) -> int:
        """What a flexible build cuts the link into: ``lpm_units`` (LPM) or ``elements`` (FE)."""
        return self.elements if self.model == "fe" else self.lpm_units

    def link_mass(self) -> float:
        """Mass of the link without hardware [kg]: mass, mass_per_length * length, or density * w * t * length."""
        if self.mass is not None:
            return self.mass
        if self.mass_per_length is not None:
            return self.mass_per_length * self.centre_line_length()
        return self.density * self.width * self.thickness * self.centre_line_length()

    def hardware(self) -> list[tuple[float, float, float]]:
        """(arc length [m], mass [kg], own inertia [kg m^2]) of every pin and further mass on the link."""
        Lc = self.centre_line_length()
        out = [(0.0, self.pins[0], 0.0), (Lc, self.pins[1], 0.0)]
        return [x for x in out if x[1] > 0] + [(m.at * Lc, m.mass, m.inertia) for m in self.masses]


class PointSpec(_Model):
    """A named point of a body or link whose global position the run reports (``<name>_x``, ``<name>_y``)."""

    name: SafeName = _name_field("point")
    body: str = Field(..., min_length=1, description="Body or link carrying the point [-]")
    at: tuple[float, float] = Field(..., description="The point in the build pose, global [m]")


SENSOR_NEEDS = {"joint_angle": "joint", "joint_rate": "joint", "driver_load": "driver", "chord_angle": "link",
                "spring_load": "spring", "deflections": "link"}
"""The field each sensor type reads."""


class SensorSpec(_Model):
    """A measurement the run reports as a time-series column, for a mechanism that names its own (`sensors:`).

    joint_angle: theta_j - theta_i - offset of a revolute joint [rad]; joint_rate: its rate [rad/s];
    driver_load: a driver's torque [N m] or force [N]; chord_angle: the angle from +x of a link's chord, start
    to end [rad]; spring_load: a spring's tension [N] or torque [N m]; deflections: a flexible link's node
    deflections from its chord (<link>_deflection_k) and the x component of its mid-span deflection
    (<link>_horizontal_deflection) [m], none when the pattern builds it rigid.
    """

    type: Literal["joint_angle", "joint_rate", "driver_load", "chord_angle", "spring_load", "deflections"] = Field(
        ..., description="What is measured (see SensorSpec) [-]")
    name: Optional[SafeName] = Field(None, description="Column name; not for deflections (named after the link) [-]")
    joint: Optional[str] = Field(None, description="joint_angle, joint_rate: the revolute joint [-]")
    offset: float = Field(0.0, description="joint_angle: subtracted from theta_j - theta_i [rad]")
    driver: Optional[str] = Field(None, description="driver_load: the driver [-]")
    link: Optional[str] = Field(None, description="chord_angle, deflections: the link [-]")
    spring: Optional[str] = Field(None, description="spring_load: the spring, or a link's axial spring "
                                                    "<link>.spring [-]")

    @model_validator(mode="after")
    def _fields_of_type(self) -> "SensorSpec":
        """Each type names what it reads and nothing else; every type but deflections has a name."""
        needs = SENSOR_NEEDS[self.type]
        given = [k for k in set(SENSOR_NEEDS.values()) if getattr(self, k) is not None]
        where = f"sensor '{self.name or self.link}'"
        if given != [needs]:
            raise ValueError(f"{where}: a {self.type} sensor takes '{needs}' (and no "
                             f"{', '.join(sorted(set(given) - {needs})) or 'other'})")
        if (self.name is None) != (self.type == "deflections"):
            raise ValueError(f"{where}: {'deflections are named after the link' if self.name else 'give a name'}")
        if self.offset and self.type != "joint_angle":
            raise ValueError(f"{where}: offset is only for joint_angle")
        return self
