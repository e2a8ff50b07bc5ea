"""What `fbl validate` says of a study beyond its model: each controller with its settings, and hints on units."""

from __future__ import annotations

import math

from fbl_cli.schema import Study


def controller_lines(study: Study) -> list[str]:
    """A line per controller of ``control.controllers``: its kind and settings, and which were left to default.

    A controller given as ``{type: pd}`` takes the thesis's gains: the line says so instead of hiding it.
    Settings that are None (e.g. ``sample_time``: the control block's) are not listed.
    """
    lines = []
    for spec in study.control.controllers:
        parts, defaults = [], []
        for field, info in type(spec).model_fields.items():
            value = getattr(spec, field)
            if field in ("name", "type") or value is None:
                continue
            description = info.description or ""
            unit = description.rsplit("[", 1)[-1].rstrip("]") if description.endswith("]") else "-"
            shown = (f"{value:g}" if isinstance(value, float) else value if not isinstance(value, tuple)
                     else "+".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value))  # e.g. a (low, high)
            parts.append(f"{field} {shown}" + ("" if unit == "-" else f" {unit}"))
            if field not in spec.model_fields_set:
                defaults.append(field)
        given = ("every setting its default (the thesis's where it gives one)" if len(defaults) == len(parts)
                 else f"defaults: {', '.join(defaults)}" if defaults else "every setting given")
        lines.append(f"controller {spec.name} ({spec.type}; {given}): " + ", ".join(parts))
    return lines


def angle_hints(study: Study) -> list[str]:
    """Warnings for the six-bar's motor angles beyond a turn: degrees where radians were meant (90 is 14 turns).

    A generic mechanism's driver may be a slide (metres): it gets none.
    """
    if study.links is None:
        return []
    targets = [("reference.start", study.reference.start)]
    targets += [(f"reference.segments[{k}].target", s.target) for k, s in enumerate(study.reference.segments)]
    targets += [(f"control.steps[{k}].target", s.target) for k, s in enumerate(study.control.steps)]
    return [f"{where} = {value:g} rad is {abs(value) / (2 * math.pi):.3g} turns: angles are in radians "
            f"({value:g} degrees would be {math.radians(value):.4g} rad)"
            for where, value in targets if abs(value) > 2 * math.pi]
