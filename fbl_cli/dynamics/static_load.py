"""Static equilibrium of a generic mechanism under the study's `statics` loads: the deformed shape and every sensor."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build_generic
from fbl_cli.mechanism.fe import shape_stations
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Study


@dataclass
class StaticResult:
    """The equilibrium under the full loads: the links' deformed centre lines and every sensor's value there."""

    success: bool
    message: str
    shape: pd.DataFrame
    values: dict[str, float] = field(default_factory=dict)
    built: BuiltModel | None = None
    q: np.ndarray | None = None

    def to_frame(self) -> pd.DataFrame:
        """One row per pin and LPM node of each link: link, node, arc length, build-pose and deformed x, y [m]."""
        return self.shape


def deformed_shape(built: BuiltModel, q: np.ndarray) -> pd.DataFrame:
    """Each link's pins and nodes (``fe.shape_stations``) at pose ``q``, next to their build-pose positions."""
    rows = []
    Q, V = q[None], np.zeros((1, q.size))
    for name, chain in built.links.items():
        for k, s in enumerate(shape_stations(chain)):
            body, at = chain.point(float(s))
            x, y = (mb.PointCoordinate("", body=body, at=at, axis=a).evaluate(built.model, Q, V, None)[0]
                    for a in (0, 1))
            rows.append({"link": name, "node [-]": k, "arc_length [m]": float(s), "x0 [m]": at[0], "y0 [m]": at[1],
                         "x [m]": float(x), "y [m]": float(y)})
    return pd.DataFrame(rows)


def run_statics(study: Study, reference: Reference | None = None) -> StaticResult:
    """Ramp the study's static loads in over ``statics.load_steps`` increments and solve each equilibrium.

    The reference only sets nothing here (a static study has no driver); the result holds the deformed
    shape and every sensor (joint angles, fixed joints' reaction moments, link deflections, points).
    """
    empty = pd.DataFrame()
    if study.mechanism is None or study.statics is None:
        return StaticResult(False, "statics needs a generic `mechanism:` with a `statics:` block", empty)
    built = build_generic(study, reference or Reference.from_schema(study.reference), static_loads=True)
    model = built.model
    try:
        eqm = mb.load_path_equilibrium(model, study.statics.load_steps)
    except mb.AssemblyError as exc:
        return StaticResult(False, str(exc), empty, built=built)
    if not eqm.success:
        return StaticResult(False, eqm.message, deformed_shape(built, eqm.q), built=built, q=eqm.q)
    v = np.zeros(model.n_coordinates)
    values = {f"{s.name} [{s.unit}]": s.value(model, eqm.q, v, eqm.lam) for s in built.sensors}
    return StaticResult(True, eqm.message, deformed_shape(built, eqm.q), values, built, eqm.q)
