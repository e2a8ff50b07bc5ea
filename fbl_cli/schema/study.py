"""The study file's top level."""

from __future__ import annotations

from typing import Optional

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_serializer, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from fbl_cli.schema.base import LINK_NAMES, SafeName, _Model, parse_pattern
from fbl_cli.schema.control import Control
from fbl_cli.schema.generic import (GenericMechanism, InitialConditions, Statics, check_generic_control, check_initial,
                                    check_statics)
from fbl_cli.schema.sixbar import (AxialSpring, Base, Integrator, Links, Motor, PinMasses, ReferenceMotion,
                                   step_problem)
from fbl_cli.schema.size import bodies_problem, link_bodies, mass_spread_problem, run_problem
from fbl_cli.schema.sweep import Sweep

SIXBAR_ONLY = ("pattern", "base", "pins", "r1_spring", "lpm_damping", "residual_band", "sweep")
"""Top-level fields only the six-bar uses: refused in a generic study rather than ignored."""
CONTROL_FIELDS = ("motor", "control")
"""Fields a generic study uses only for `fbl control`: left out of its dump when they are the defaults."""


def _piece(link) -> str:
    """What a flexible link is cut into, for messages."""
    return "an FE element" if link.model == "fe" else "an LPM unit"


class Study(_Model):
    """A complete simulation study: six-bar (`links`) or generic (`mechanism`) plus settings."""

    name: SafeName = Field(..., min_length=1, description="Study name; names its results folder "
                                                          "results/<name>/ (one file name: printable, no / \\ "
                                                          "or '..', at most 100 characters) [-]")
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
    reference: ReferenceMotion = Field(
        ..., description="Reference motor angle or driven joint coordinate; for a generic mechanism without "
                         "drivers it only sets the simulated time span (units per ReferenceMotion)"
    )
    integrator: Integrator = Field(default_factory=Integrator, description="Solver settings (units per Integrator)")
    mechanism: Optional[GenericMechanism] = Field(
        None, description="Generic planar linkage instead of the six-bar (units per GenericMechanism)"
    )
    initial: Optional[InitialConditions] = Field(
        None, description="Start of the run; None = static equilibrium at rest (units per InitialConditions)"
    )
    statics: Optional[Statics] = Field(
        None, description="Static loads: `fbl simulate` solves the equilibrium under them; generic only "
                          "(units per Statics)"
    )
    residual_band: float = Field(
        0.05, gt=0, lt=1, description="Settling band as a fraction of peak deflection [-]"
    )
    sweep: Optional[Sweep] = Field(None, description="Axes and ranking of `fbl sweep` (units per Sweep)")
    control: Control = Field(default_factory=Control,
                             description="Closed-loop study of `fbl control` (units per Control)")

    @model_validator(mode="before")
    @classmethod
    def _generic_takes_no_sixbar_fields(cls, data: object) -> object:
        """A generic `mechanism:` study refuses the six-bar's fields (a `pattern:` there would be ignored)."""
        if isinstance(data, dict) and data.get("mechanism") is not None and data.get("links") is None:
            given = [k for k in SIXBAR_ONLY if k in data]
            if given[:1] == ["pattern"]:
                raise ValueError("pattern: only a six-bar study (`links:`) has a rigid/flexible pattern; "
                                 "this study gives a generic `mechanism:`")
            if given:
                raise ValueError(f"{given[0]}: only a six-bar study (`links:`) uses it; this study gives a "
                                 "generic `mechanism:`")
        return data

    @model_serializer(mode="wrap")
    def _dump(self, handler) -> dict:
        """A generic study's dump leaves out the six-bar fields it refuses, so it loads back; no `statics` when none."""
        data = handler(self)
        if self.links is None and isinstance(data, dict):
            for key in SIXBAR_ONLY:
                data.pop(key, None)
            for key in CONTROL_FIELDS:  # as before a generic study could take them: study hashes unchanged
                if getattr(self, key) == type(getattr(self, key))():
                    data.pop(key, None)
        if self.statics is None and isinstance(data, dict):  # as before statics existed: study hashes unchanged
            data.pop("statics", None)
        return data

    @field_validator("pattern", mode="before")
    @classmethod
    def _normalise_pattern(cls, value: object) -> str:
        """Accept any case and an optional trailing dash; store e.g. 'FFR-RR'."""
        return parse_pattern(value)

    @field_validator("initial")
    @classmethod
    def _initial_fits_mechanism(cls, value: Optional[InitialConditions],
                                info: ValidationInfo) -> Optional[InitialConditions]:
        """Given initial conditions are for a generic mechanism without drivers and name its joints and bodies."""
        if value is None:
            return value
        if value.start == "given" and info.data.get("links") is not None:
            raise ValueError("from 'given' is for a generic `mechanism:`; the six-bar starts from static "
                             "equilibrium at the reference's start")
        mechanism = info.data.get("mechanism")
        if mechanism is not None:
            check_initial(value, mechanism)
        return value

    @model_validator(mode="after")
    def _one_mechanism(self) -> "Study":
        """Exactly one of `links` (the six-bar) or `mechanism` (generic) must be given; statics is generic."""
        if (self.links is None) == (self.mechanism is None):
            raise ValueError("give exactly one of 'links' (six-bar) or 'mechanism' (generic)")
        if self.statics is not None:
            if self.mechanism is None:
                raise ValueError("statics: static loads are for a generic `mechanism:`")
            check_statics(self.statics, self.mechanism)
        if self.mechanism is not None:
            check_generic_control(self.control, self.mechanism)
        elif any(getattr(self.control, k) is not None for k in ("joint", "sensor", "branch_joint")):
            raise ValueError("control: joint, sensor and branch_joint are for a generic `mechanism:`; the six-bar's "
                             "are the motor, the coupler angle and the four-bar")
        names = LINK_NAMES if self.links is not None else tuple(x.name for x in self.mechanism.links)
        named = [(f"control.plant.payloads[{k}]", p.link) for k, p in enumerate(self.control.plant.payloads)]
        if self.control.disturbance is not None:
            named.append(("control.disturbance", self.control.disturbance.link))
        if self.control.uncertainty is not None:
            named += [(f"control.uncertainty.payloads[{k}]", p.link)
                      for k, p in enumerate(self.control.uncertainty.payloads)]
        for where, link in named:
            if link not in names:
                raise ValueError(f"{where}.link: no link '{link}'; the study's are {', '.join(names) or 'none'}")
        return self

    def link(self, name: str):
        """The link called ``name``: a six-bar ``Link`` or a generic ``LinkSpec`` (both give its section and mass)."""
        return getattr(self.links, name) if self.links is not None else self.mechanism.link(name)

    def model_bodies(self) -> int:
        """Bodies of the largest model the study builds: a six-bar with every link flexible, or the generic list."""
        if self.links is None:  # every link flexible: `-p` and a sweep may build any pattern
            return self.mechanism.body_count()
        return sum(link_bodies(getattr(self.links, n).pieces, True, halves=n == "r1") for n in LINK_NAMES)

    def _body_masses(self) -> tuple[list[tuple[str, float]], list[tuple[str, float]]]:
        """Candidates (field, mass [kg]) for the heaviest and the lightest body of any pattern's model."""
        if self.links is None:
            masses = [(f"mechanism.bodies.{k}.mass", b.mass) for k, b in enumerate(self.mechanism.bodies)]
            heavy = masses + [(f"mechanism.links.{k}", x.link_mass()) for k, x in enumerate(self.mechanism.links)]
            light = masses + [(f"half {_piece(x)} of link {x.name}", x.link_mass() / (2 * x.pieces))
                              for x in self.mechanism.links]
            return heavy, light
        heavy = [(f"pins.{k}", v) for k, v in self.pins.model_dump().items()]
        light = []
        for n in LINK_NAMES:
            link, share = getattr(self.links, n), 0.5 if n == "r1" else 1.0  # r1 is built as two halves
            field = f"links.{n}.mass" if link.mass is not None else f"links.{n}"
            heavy += [(field, share * link.link_mass()), (f"links.{n}.rigid", share * link.rigid_mass())]
            light += [(f"half {_piece(link)} of link {n}", link.link_mass() / (2 * link.pieces)),
                      (f"link {n} built rigid", share * link.rigid_mass())]
        return heavy, light

    @model_validator(mode="after")
    def _step_resolves_motion(self) -> "Study":
        """Refuse an integrator step too long for the reference motion; the error names integrator.step."""
        problem = step_problem(self.integrator.step, self.reference)
        if problem:
            error = PydanticCustomError("coarse_step", problem)
            raise ValidationError.from_exception_data(
                "Study", [InitErrorDetails(type=error, loc=("integrator", "step"), input=self.integrator.step)])
        return self

    @model_validator(mode="after")
    def _sample_times_resolved(self) -> "Study":
        """A controller cannot sample faster than the integrator steps (a 1e-6 s sample on a 2e-3 s step ran for
        minutes); the error names the controller's sample_time."""
        step = self.integrator.step
        for k, c in enumerate(self.control.controllers):
            if c.sample_time is not None and c.sample_time < step * (1 - 1e-9):
                error = PydanticCustomError(
                    "fast_sample", f"{c.sample_time:g} s is shorter than the integrator step ({step:g} s, "
                                   "integrator.step): the controller acts at most once a step; leave sample_time "
                                   f"out (every step) or give at least {step:g} s")
                raise ValidationError.from_exception_data("Study", [InitErrorDetails(
                    type=error, loc=("control", "controllers", k, "sample_time"), input=c.sample_time)])
        return self

    @model_validator(mode="after")
    def _bounded(self) -> "Study":
        """Refuse, before anything is built, a model or run too large to compute, with its estimated cost."""
        step, out, bodies = self.integrator.step, self.integrator.output_step, self.model_bodies()
        if self.links is not None:  # every link flexible: `-p` and a sweep may build any pattern
            origin = ("lpm_units " + ", ".join(f"{n} {getattr(self.links, n).lpm_units}" for n in LINK_NAMES)
                      + " give, with every link flexible (as -p or a sweep may build it), ")
            problem = bodies_problem(bodies, step, "links", origin)
        else:
            problem = bodies_problem(bodies, step, "mechanism.bodies")
        if problem is None:
            problem = mass_spread_problem(*self._body_masses())
        if problem is None and self.reference.segments:
            end = sum(s.duration + s.hold for s in self.reference.segments)
            problem = run_problem(bodies, end, step, out, "reference.segments")
        if problem is None and (self.links is not None or "control" in self.model_fields_set):  # generic: if given
            problem = run_problem(bodies, self.control.duration, step, None, "control.duration")
        if problem:
            raise ValueError(problem)
        return self
