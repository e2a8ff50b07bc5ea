"""The closed loop's uncertainty study (``control.uncertainty``, issue 14 item 2): ranges or distributions of the
plant's perturbations (those of ``control.plant``) and how cases are drawn from them."""

from __future__ import annotations

import math
from typing import Literal, Optional

from pydantic import Field, field_validator, model_validator

from fbl_cli.schema.base import SafeName, _Model


class Range(_Model):
    """An uncertain quantity: a range, drawn uniformly, log-uniformly or from a normal distribution truncated
    to it (mean at its middle, standard deviation a quarter of its width: the range is +-2 sigma)."""

    low: float = Field(..., description="Lower end of the range [the quantity's unit]")
    high: float = Field(..., description="Upper end of the range [the quantity's unit]")
    distribution: Literal["uniform", "log_uniform", "normal"] = Field(
        "uniform", description="How Monte Carlo draws it; corners take low and high whatever it is [-]")

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise ValueError(f"low and high must be finite numbers; got {self.low}, {self.high}")
        if self.low > self.high:
            raise ValueError(f"the range inverts: low {self.low:g} is above high {self.high:g}")
        if self.distribution == "log_uniform" and self.low <= 0:
            raise ValueError(f"a log_uniform range needs low > 0; got {self.low:g}")
        return self

    def positive(self, what: str, strict: bool = True) -> None:
        """ValueError unless the range is above 0 (``strict``) or at least 0."""
        if self.low < 0 or (strict and self.low <= 0):
            raise ValueError(f"{what} must be {'above' if strict else 'at least'} 0; the range starts at "
                             f"{self.low:g}")


class FieldRange(Range):
    """Study fields (the paths of --set) drawn together, one number for all: values in the field's unit or
    factors on each field's nominal value."""

    paths: tuple[str, ...] = Field(..., min_length=1,
                                   description="Study fields that take the drawn number, e.g. "
                                               "[links.a.youngs_modulus, links.b.youngs_modulus] [-]")
    factor: bool = Field(False, description="low and high are factors on each field's nominal value [-]")

    @model_validator(mode="after")
    def _factor_positive(self) -> FieldRange:
        if self.factor:
            self.positive(f"the factor on {', '.join(self.paths)}")
        return self


class PayloadRange(_Model):
    """A point mass of uncertain size on a link of the plant (as ``control.plant.payloads``)."""

    link: str = Field(..., description="Link that carries it: a, b, c, r or r1 on the six-bar, one of the "
                                       "mechanism's links on a generic study [-]")
    at: float = Field(0.5, ge=0, le=1, description="Where along the link, a fraction of its length from its first "
                                                   "end (as Payload.at) [-]")
    mass: Range = Field(..., description="Its mass; 0 is no payload [kg]")

    @field_validator("mass")
    @classmethod
    def _mass(cls, value: Range) -> Range:
        value.positive("payload mass", strict=False)
        return value


class Uncertainty(_Model):
    """``fbl control --uncertainty``: the study's controllers on plants drawn from these ranges (each case on top
    of ``control.plant``), the controllers always built from the nominal study. Default: no range."""

    method: Literal["corners", "monte_carlo", "both"] = Field(
        "monte_carlo", description="Cases: every corner of the ranges (2^n for n ranges), seeded Monte Carlo "
                                   "draws, or both [-]")
    samples: int = Field(200, ge=1, le=100000, description="Monte Carlo cases [-]")
    seed: int = Field(0, description="Seed of the Monte Carlo draws: the same seed, the same cases [-]")
    controllers: tuple[SafeName, ...] = Field(
        (), description="Controllers of control.controllers to run on every case; empty: all [-]")
    fields: tuple[FieldRange, ...] = Field((), description="Study fields of the plant (units per FieldRange)")
    payloads: tuple[PayloadRange, ...] = Field((), description="Payloads on the plant (units per PayloadRange)")
    measurement_delay: Optional[Range] = Field(None, description="Measurement delay (as control.plant's) [s]")
    torque_constant_factor: Optional[Range] = Field(
        None, description="Actual over nominal torque constant (as control.plant's) [-]")
    encoder_counts: Optional[Range] = Field(
        None, description="Encoder counts per turn, rounded to a whole count (as control.plant's) [-]")

    @model_validator(mode="after")
    def _ranges(self) -> Uncertainty:
        if self.measurement_delay is not None:
            self.measurement_delay.positive("measurement_delay", strict=False)
        if self.torque_constant_factor is not None:
            self.torque_constant_factor.positive("torque_constant_factor")
        if self.encoder_counts is not None and self.encoder_counts.low < 1:
            raise ValueError(f"encoder_counts must be at least 1; the range starts at {self.encoder_counts.low:g}")
        paths = [p for f in self.fields for p in f.paths]
        dup = sorted({p for p in paths if paths.count(p) > 1})
        if dup:
            raise ValueError(f"fields: each path in one range only; repeated: {', '.join(dup)}")
        return self

    @property
    def dimensions(self) -> int:
        """How many independent ranges there are."""
        return (len(self.fields) + len(self.payloads) + (self.measurement_delay is not None)
                + (self.torque_constant_factor is not None) + (self.encoder_counts is not None))
