"""Shared pieces of the schema: the rigid/flexible pattern, link names, the strict base model."""

from __future__ import annotations

import itertools
import re

from pydantic import BaseModel, ConfigDict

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


def validation_message(error) -> str:
    """One line 'links.a.length: msg; path: msg' for a pydantic ValidationError."""
    parts = []
    for e in error.errors():
        loc = ".".join(str(part) for part in e["loc"]) or "(top level)"
        # drop pydantic's 'Value error, ' prefix so custom messages read as written
        parts.append(f"{loc}: {e['msg'].removeprefix('Value error, ').replace(chr(10), ' ')}")
    return "; ".join(parts)
