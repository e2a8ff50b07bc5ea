"""The `sweep:` block: axes over study fields, how they combine, and the ranking weights."""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from fbl_cli.schema.base import _Model, parse_pattern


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


def _axis_kind(value: object) -> str | None:
    if isinstance(value, (dict, SweepRange)):
        return "(range)"
    if isinstance(value, (list, tuple)):
        return "(values)"
    return None


GridAxis = Annotated[
    Union[Annotated[SweepRange, Tag("(range)")], Annotated[tuple[Any, ...], Tag("(values)")]],
    Discriminator(_axis_kind, custom_error_type="grid_axis",
                  custom_error_message="an axis is a list of values, e.g. [1e6, 1e7], or a range "
                                       "{start: .., stop: .., num: ..}")]
"""One axis of `sweep.grid`: a range (a mapping) or a list of values; the tags never show in messages."""

NOT_AXES = ("name", "description", "sweep", "pattern")
"""Study fields no sweep axis may set: the name and description (not inputs of a configuration), the sweep
block itself, and the pattern (set by sweep.patterns or --patterns)."""


def axis_path_problem(path: str) -> str | None:
    """Why ``path`` cannot be a sweep axis, or None (its existence is checked when the grid is applied)."""
    head = path.split(".", 1)[0]
    if head == "pattern":
        return "'pattern' is not a grid axis: use sweep.patterns (or --patterns)"
    if head in NOT_AXES:
        return (f"'{path}' is not a grid axis: a sweep varies the mechanism and its run, not the study's "
                f"{'sweep block' if head == 'sweep' else head}")
    return None


class RankingWeights(_Model):
    """Weights of the sweep ranking: each metric scores a configuration's distance from the best
    value seen over the largest value seen (0 = best; a distance below the metric's resolution,
    e.g. 1 nm or 0.1 % of the largest torque, is a tie), and the score is the weighted mean; lowest wins.

    Defaults: rigid mass, peak driving torque and residual vibration weigh 1 each, the rest 0.
    Rigid mass is the mass of the links kept rigid: a flexible link is one that may be built
    light, so a low rigid mass means more of the mechanism can be lightweight (the thesis's
    "weight contribution").
    """

    rigid_mass: float = Field(1.0, ge=0, description="Weight of the mass of the rigid links [-]")
    peak_torque: float = Field(1.0, ge=0, description="Weight of the peak driving torque [-]")
    residual_vibration: float = Field(
        1.0, ge=0, description="Weight of the residual vibration (oscillatory part of the deflection) in the holds [-]"
    )
    rms_torque: float = Field(0.0, ge=0, description="Weight of the RMS driving torque [-]")
    time_over_limit: float = Field(0.0, ge=0, description="Weight of the time above the motor torque limit [-]")
    energy: float = Field(0.0, ge=0, description="Weight of the energy drawn, integral of |tau qdot| [-]")
    peak_deflection: float = Field(0.0, ge=0, description="Weight of the peak transverse deflection [-]")
    settling_time: float = Field(0.0, ge=0, description="Weight of the settling time after the moves [-]")
    quasi_static_drift: float = Field(
        0.0, ge=0, description="Weight of the change of the quasi-static deflection during the holds [-]"
    )
    control_settling_time: float = Field(
        0.0, ge=0, description="Weight of the closed-loop settling time, worst step (`fbl sweep --control`) [-]"
    )
    control_peak_torque: float = Field(
        0.0, ge=0, description="Weight of the closed-loop peak torque (`fbl sweep --control`) [-]"
    )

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
    grid: dict[str, GridAxis] = Field(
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
            problem = axis_path_problem(path)
            if problem:
                raise ValueError(problem)
            if isinstance(values, tuple) and not values:
                raise ValueError(f"axis '{path}' has no values")
        return value
