"""Plant != model (issue 14 item 1): the study the plant is built from, and the loop's imperfections.

The controllers (feedforward, gravity tables, gains, the PD-LQR design) are always built from the nominal
study; ``control.plant`` changes only the plant: study fields by value or by a factor on the nominal value
(the paths of ``--set``), point payloads on links, and the loop's measurement delay, computation delay,
encoder quantisation and torque-constant error (``LoopImperfections``, applied in ``closed_loop._Loop``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fbl_cli.schema import Study
from fbl_cli.schema.control import PlantPerturbation, parse_factor


class PlantError(ValueError):
    """A ``control.plant`` entry that cannot be applied (bad input)."""


@dataclass(frozen=True)
class LoopImperfections:
    """What the sampled loop does differently from the ideal one (all off by default)."""

    measurement_delay: float = 0.0  # [s], interpolated between the plant's samples
    computation_delay: bool = False  # the command applied one sample after it is computed
    encoder_counts: int | None = None  # counts per turn; every [rad] measurement rounded to 2 pi / counts
    torque_factor: float = 1.0  # actual over nominal torque constant: the plant gets this times the torque

    @classmethod
    def of(cls, spec: PlantPerturbation) -> "LoopImperfections":
        return cls(spec.measurement_delay, spec.computation_delay, spec.encoder_counts, spec.torque_constant_factor)

    @property
    def quantum(self) -> float:
        """The encoder's step [rad] (0: none)."""
        return 2 * math.pi / self.encoder_counts if self.encoder_counts else 0.0

    @property
    def any(self) -> bool:
        return self != LoopImperfections()


def plant_values(study: Study) -> list[tuple[str, object, object]]:
    """(path, nominal value, plant value) of each ``control.plant.fields`` entry (PlantError when a path is
    unknown or a factor meets a value that is not a number)."""
    from fbl_cli.sweep.grid import SweepError, _lists, get_path

    data = _lists(study.model_dump())
    out = []
    for path, value in study.control.plant.fields.items():
        if path.split(".")[0] in ("control", "name", "pattern"):
            raise PlantError(f"control.plant.fields.{path}: the plant block changes the plant's data, not the "
                             "control study, the study's name or its pattern (use -p)")
        try:
            nominal = get_path(data, path)
        except SweepError as exc:
            raise PlantError(f"control.plant.fields.{path}: {str(exc).split(': ', 1)[-1]}") from None
        factor = parse_factor(value)
        if factor is not None:
            if isinstance(nominal, bool) or not isinstance(nominal, (int, float)):
                raise PlantError(f"control.plant.fields.{path}: a factor {value!r} needs a number; the study has "
                                 f"{nominal!r}")
            if nominal <= 0:
                raise PlantError(f"control.plant.fields.{path}: a factor applies to a positive quantity; the "
                                 f"nominal value is {nominal!r}")
            value = nominal * factor
            if isinstance(nominal, int):
                value = int(round(value))
        out.append((path, nominal, value))
    return out


def plant_study(study: Study) -> Study:
    """The study the plant is built from: the nominal one with ``control.plant.fields`` applied (and no plant
    block of its own); the nominal study itself when nothing is changed. PlantError for bad input."""
    from fbl_cli.sweep.grid import SweepError, apply_values

    values = plant_values(study)
    if not values:
        return study
    bare = study.model_copy(update={"control": study.control.model_copy(update={"plant": PlantPerturbation()})})
    try:
        return apply_values(bare, [(p, v) for p, _, v in values])
    except SweepError as exc:
        raise PlantError(f"control.plant.fields: {exc}") from None


def plant_record(study: Study) -> dict:
    """What control.json records of the plant: nominal and plant value of each changed field, the payloads
    and the loop's imperfections."""
    spec = study.control.plant
    return {"perturbed": spec.perturbed,
            "fields": {p: {"nominal": n, "plant": v} for p, n, v in plant_values(study)},
            "payloads": [p.model_dump() for p in spec.payloads],
            "measurement_delay [s]": spec.measurement_delay, "computation_delay [-]": spec.computation_delay,
            "encoder_counts [-]": spec.encoder_counts,
            "encoder_step [rad]": LoopImperfections.of(spec).quantum or None,
            "torque_constant_factor [-]": spec.torque_constant_factor,
            "models_from": "the nominal study: feedforward, gravity tables, gains and the PD-LQR design"}
