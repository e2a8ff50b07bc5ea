"""Shared pieces of the schema: the rigid/flexible pattern, link names, the strict base model."""

from __future__ import annotations

import itertools
import re

from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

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


MAX_NAME_LENGTH = 100
"""Longest name (characters) that becomes part of a file or folder name (study, controller, body, ...)."""

MAX_NAME_BYTES = 200
"""Longest such name in UTF-8 bytes: a file name is at most 255 bytes, and fbl adds a suffix to some."""

_SEPARATORS = ("/", "\\")


def path_component_problem(value: str) -> str | None:
    """Why ``value`` cannot be used as one file or folder name, or None.

    A name that becomes a path component (the study's results folder, a controller's time series,
    a sweep configuration's folder) must stay one component inside the output folder: no path
    separator, not '.' or '..' (nor containing '..'), no control character (newline, tab, NUL),
    printable, not blank, at most MAX_NAME_LENGTH characters and MAX_NAME_BYTES bytes in UTF-8.
    Printable unicode (accents, other scripts) is allowed.
    """
    if not isinstance(value, str):
        return "must be text"
    if not value.strip():
        return "must not be empty or blank"
    sep = next((s for s in _SEPARATORS if s in value), None)
    if sep is not None:
        return f"{value!r} contains the path separator {sep!r}: a name is one file or folder name"
    if ".." in value or value == ".":
        return f"{value!r} is or contains '..' (or is '.'): a name is one file or folder name inside the output folder"
    bad = next((c for c in value if not c.isprintable()), None)
    if bad is not None:
        return f"{value!r} contains the control character {bad!r}: a name is printable text on one line"
    if len(value) > MAX_NAME_LENGTH or len(value.encode("utf-8")) > MAX_NAME_BYTES:
        return (f"is {len(value)} characters ({len(value.encode('utf-8'))} bytes in UTF-8): a name is at most "
                f"{MAX_NAME_LENGTH} characters and {MAX_NAME_BYTES} bytes")
    return None


def check_path_component(value: str) -> str:
    """Return ``value`` if it can be one file or folder name; raise ValueError saying why not."""
    problem = path_component_problem(value)
    if problem:
        raise ValueError(problem)
    return value


SafeName = Annotated[str, AfterValidator(check_path_component)]
"""A name that may become one file or folder name (see ``path_component_problem``)."""


MAX_MAGNITUDE = 1e30
"""Largest magnitude of a number in a study, and the inverse of the smallest strictly positive quantity:
no SI quantity of a planar mechanism comes near, and products and ratios of a few such numbers stay
finite in float64 (a 1e-300 gear efficiency made the motor current overflow to inf)."""


def _numbers_only(annotation) -> bool:
    """Whether a field holds numbers only (float or int, optionally a tuple of them or None), not booleans."""
    if annotation in (float, int):
        return True
    args = [a for a in getattr(annotation, "__args__", ()) if a is not type(None) and a is not Ellipsis]
    return bool(args) and all(_numbers_only(a) for a in args)


def _floats(value) -> list[float]:
    """The floats in a field's value: itself, or the items of a tuple, list or dict (models check their own)."""
    items = value.values() if isinstance(value, dict) else value if isinstance(value, (tuple, list)) else (value,)
    return [x for x in items if type(x) is float]


class _Model(BaseModel):
    """Base for all schema models: unknown keys refused, instances immutable, every float finite and in range.

    ``allow_inf_nan=False`` refuses inf and nan in every float field, nested ones included
    (tuples, dicts, optional fields), before any bound is checked: "must be a finite number".
    Every float must be at most MAX_MAGNITUDE in magnitude, and a strictly positive quantity
    (a field declared > 0: a mass, a stiffness, an efficiency, a time step) at least its inverse.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_numbers(cls, data):
        """``true`` is not a number: pydantic's lax mode would read it as 1 (a torque constant of 1 N m/A)."""
        if not isinstance(data, dict):
            return data
        for name, value in data.items():
            field = cls.model_fields.get(name) if isinstance(name, str) else None
            items = value if isinstance(value, (list, tuple)) else (value,)
            if field is not None and any(isinstance(x, bool) for x in items) and _numbers_only(field.annotation):
                error = PydanticCustomError("bool_number", f"must be a number; got {str(value).lower()}")
                raise ValidationError.from_exception_data(cls.__name__, [InitErrorDetails(
                    type=error, loc=(name,), input=value)])
        return data

    @field_validator("*", mode="after")
    @classmethod
    def _in_range(cls, value, info):
        field = cls.model_fields.get(info.field_name)
        positive = field is not None and any(getattr(m, "gt", None) is not None for m in field.metadata)
        for x in _floats(value):
            if abs(x) > MAX_MAGNITUDE:
                raise ValueError(f"{x:g} is out of range: a number's magnitude must be at most {MAX_MAGNITUDE:g}")
            if positive and x < 1.0 / MAX_MAGNITUDE:
                raise ValueError(f"{x:g} is out of range: a positive quantity must be at least {1 / MAX_MAGNITUDE:g}")
        return value


def _error_text(e: dict) -> str:
    """pydantic's message for one error, reworded where ours says more."""
    if e["type"] == "finite_number":
        return f"must be a finite number; got {e['input']!r}"
    # drop pydantic's 'Value error, ' prefix so custom messages read as written
    return e["msg"].removeprefix("Value error, ").replace(chr(10), " ")


_INTERNAL = re.compile(r"^\(.*\)$|^(function-\w+|tuple|list|dict|union|nullable|default|model|"
                       r"lax-or-strict|json-or-python|chain|constrained-\w+)\[")
"""Location parts that are the schema's internals (a union's branch), not fields: left out of messages."""


def _location(loc: tuple) -> str:
    return ".".join(str(part) for part in loc if not (isinstance(part, str) and _INTERNAL.match(part)))


def validation_message(error) -> str:
    """One line 'links.a.length: msg; path: msg' for a pydantic ValidationError."""
    parts = []
    errors = error.errors()
    for e in errors:
        if e["type"] == "too_short" and any(len(o["loc"]) > len(e["loc"]) and o["loc"][:len(e["loc"])] == e["loc"]
                                            for o in errors):
            continue  # a list whose only item was refused is not also "too short": its item's error says why
        loc = _location(e["loc"])
        # a study-level check has no location: its message names the fields itself
        parts.append(f"{loc}: {_error_text(e)}" if loc else _error_text(e))
    return "; ".join(parts)


def drop_unset(data, model, defaults: dict) -> dict:
    """A model's dump without the fields at the given defaults (fields added later: study hashes unchanged)."""
    if isinstance(data, dict):
        for key, default in defaults.items():
            if getattr(model, key) == default:
                data.pop(key, None)
    return data


BEAM_MODEL_DEFAULTS = {"model": "lpm", "elements": 10, "mass_matrix": "consistent"}
"""The defaults of a flexible link's discretisation fields (``beam_model_fields``), left out of a dump."""

BeamModel = Literal["lpm", "fe"]
BeamMass = Literal["consistent", "lumped"]


def beam_model_field():
    """A link's ``model`` (six-bar and generic links alike)."""
    return Field("lpm", description="Discretisation when the link is flexible: lpm (lumped-parameter units, "
                                    "k = EI/l) or fe (co-rotational beam elements, EA = E w t, mass as mass_matrix "
                                    "says) [-]")


def beam_elements_field():
    """A link's ``elements``."""
    return Field(10, ge=1, description="Number of beam elements when the link is flexible and its model is fe [-]")


def beam_mass_field():
    """A link's ``mass_matrix``."""
    return Field("consistent", description="Mass of the beam elements when the model is fe: consistent (the "
                                           "constant consistent mass of linear interpolation, rho A l / 6 [[2, 1], "
                                           "[1, 2]] for x and y and rho I l / 6 [[2, 1], [1, 2]] for the rotation) "
                                           "or lumped (node masses with their pieces' rotary inertia) [-]")
