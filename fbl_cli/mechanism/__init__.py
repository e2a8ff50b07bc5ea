"""Multibody models of a study's mechanism: the thesis six-bar (any rigid/flexible pattern) or a generic linkage."""

from __future__ import annotations

from fbl_cli.mechanism.generic import build_generic
from fbl_cli.mechanism.lpm import BuiltModel, LinkChain, add_link, centre_line
from fbl_cli.mechanism.motion import Reference
from fbl_cli.mechanism.sixbar import build_sixbar, closure_error, r1_extension
from fbl_cli.schema import Study

__all__ = ["BuiltModel", "LinkChain", "Reference", "add_link", "build", "build_generic", "build_sixbar",
           "centre_line", "closure_error", "r1_extension"]


def build(study: Study, pattern: str | None = None, reference: Reference | None = None) -> BuiltModel:
    """The study's model: the six-bar when it gives ``links``, else its generic ``mechanism``."""
    if study.links is not None:
        return build_sixbar(study, pattern, reference=reference)
    return build_generic(study, reference, pattern=pattern)
