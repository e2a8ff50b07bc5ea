"""Multibody models of a study's mechanism: the thesis six-bar (any rigid/flexible pattern) or a generic linkage.

Each name loads its module when first asked for (PEP 562): ``fbl_cli.mechanism.motion`` alone (the
reference motion) does not build the multibody core.
"""

from __future__ import annotations

import importlib

_HOME = {"build_generic": "generic", "BuiltModel": "lpm", "LinkChain": "lpm", "add_link": "lpm",
         "centre_line": "lpm", "Reference": "motion", "build_sixbar": "sixbar", "closure_error": "sixbar",
         "r1_extension": "sixbar"}

__all__ = ["BuiltModel", "LinkChain", "Reference", "add_link", "build", "build_generic", "build_sixbar",
           "centre_line", "closure_error", "r1_extension"]


def build(study, pattern: str | None = None, reference=None):
    """The study's model (``BuiltModel``): the six-bar when it gives ``links``, else its generic ``mechanism``.

    ``reference``: the ``Reference`` the driver follows (default: the study's).
    """
    if study.links is not None:
        from fbl_cli.mechanism.sixbar import build_sixbar

        return build_sixbar(study, pattern, reference=reference)
    from fbl_cli.mechanism.generic import build_generic

    return build_generic(study, reference, pattern=pattern)


def __getattr__(name: str):
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'fbl_cli.mechanism' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"fbl_cli.mechanism.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
