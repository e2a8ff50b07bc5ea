"""What a report says of a study file: its links, model size, and the modes at the home and target poses.

Computed from the study as `fbl validate` does (trim, linearisation), so the report layer only formats it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from fbl_cli.dynamics.modes import ModalResult, run_modes
from fbl_cli.mechanism import build
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import LINK_NAMES, Study, flexible_links
from fbl_cli.schema.load import study_hash

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class PoseModes:
    """Modes with the motor held at one pose: first natural frequencies and the stability, or why not."""

    name: str
    angle: float
    success: bool
    message: str
    frequencies: list[float] = field(default_factory=list)  # [Hz], lowest oscillatory modes
    stability: str = ""
    unstable_poles: int = 0
    max_growth_rate: float = math.nan  # [1/s], 0 when stable


@dataclass
class StudyFacts:
    """The study file's name, hash, pattern, links table and model size, and modes at home and target."""

    path: Path
    study: Study
    hash: str
    pattern: str
    links: pd.DataFrame
    size: dict[str, float]
    poses: list[PoseModes]


def target_angle(ref: Reference) -> float:
    """The motor angle at the end of the reference's first move (its start when it has none)."""
    return float(ref.evaluate(ref.moves[0].end)[0]) if ref.moves else ref.start


def links_table(study: Study, pattern: str) -> pd.DataFrame:
    """A row per link: role in the pattern, length, mass, EI, LPM units, section."""
    if study.links is None:
        return _generic_links_table(study, pattern)
    import pandas as pd

    flex = flexible_links(pattern)
    rows = []
    for name in LINK_NAMES:
        link = getattr(study.links, name)
        rows.append({"link": name, "in the pattern": "flexible" if flex[name] else "rigid",
                     "length [m]": link.length, "mass [kg]": link.link_mass(),
                     "EI [N m^2]": link.flexural_rigidity(), "width [m]": link.width,
                     "thickness [m]": link.thickness, "E [Pa]": link.youngs_modulus,
                     "LPM units [-]": link.lpm_units if flex[name] else 0,
                     "centre line": link.centre_line})
    return pd.DataFrame(rows)


def _generic_links_table(study: Study, pattern: str) -> pd.DataFrame:
    """A row per link of a generic mechanism (the same columns; a section not given is left empty)."""
    import pandas as pd

    rows = []
    for link, letter in zip(study.mechanism.links, pattern):
        rows.append({"link": link.name, "in the pattern": "flexible" if letter == "F" else "rigid",
                     "length [m]": link.length, "mass [kg]": link.link_mass(),
                     "EI [N m^2]": link.flexural_rigidity(), "width [m]": link.width,
                     "thickness [m]": link.thickness, "E [Pa]": link.youngs_modulus,
                     "LPM units [-]": link.lpm_units if letter == "F" else 0, "centre line": link.centre_line})
    return pd.DataFrame(rows, columns=["link", "in the pattern", "length [m]", "mass [kg]", "EI [N m^2]", "width [m]",
                                       "thickness [m]", "E [Pa]", "LPM units [-]", "centre line"])


def pose_modes(study: Study, pattern: str, name: str, angle: float, count: int = 3) -> PoseModes:
    """The ``count`` first natural frequencies and the stability with the motor held at ``angle``."""
    return summarise_modes(run_modes(study, pattern, angle, count=None), name, count)


def summarise_modes(res: ModalResult, name: str, count: int = 3) -> PoseModes:
    """A ``run_modes`` result (every mode) as the pose's first ``count`` frequencies and its stability."""
    angle = res.angle
    if not res.success:
        return PoseModes(name, angle, False, res.message)
    md = res.modes
    return PoseModes(name, angle, True, res.message, [float(f) for f in md.oscillatory_frequencies()[:count]],
                     md.stability_message, len(md.unstable_poles), float(md.max_growth_rate))


def study_facts(study: Study, path: Path, reference: Reference, pattern: str | None = None) -> StudyFacts:
    """Links, model size and the modes at the home and target poses (motor held) of a six-bar study.

    ``path`` is only recorded (the report's provenance); ``reference`` is the study's reference motion
    (``Reference.from_schema``, with its motion table if it has one).
    """
    if study.links is not None:
        pattern = pattern or study.pattern
    else:  # generic: its links' letters; without a driver only the static equilibrium ("home") has modes
        pattern = pattern or study.mechanism.default_pattern() or None
    ref = reference
    built = build(study, pattern, reference=ref)
    m = built.model
    size = {"bodies [-]": m.n_bodies, "coordinates [-]": m.n_coordinates, "constraints [-]": m.n_constraints,
            "degrees of freedom, motor held [-]": m.n_coordinates - m.n_constraints,
            "moving mass [kg]": built.moving_mass}
    home = run_modes(study, pattern, ref.start if built.driver or study.links is not None else 0.0, count=None)
    poses = [summarise_modes(home, "home")]
    if built.driver is not None:  # the target's trim starts from the home equilibrium found for the first
        poses.append(summarise_modes(run_modes(study, pattern, target_angle(ref), count=None, home=home.home), "target"))
    return StudyFacts(path, study, study_hash(study), built.pattern, links_table(study, built.pattern), size, poses)
