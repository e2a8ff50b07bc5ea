"""What `fbl control` refuses of a study's control block before anything runs (``ControlError``).

Light on imports (no scipy.signal, pandas or python-control), so that `fbl validate` can check a
study's controllers as `fbl control` does without loading the closed-loop machinery.
"""

from __future__ import annotations

from fbl_cli.control.perturb import PlantError, plant_study
from fbl_cli.multibody import sensors_named
from fbl_cli.schema import Study


class ControlError(ValueError):
    """A controller or control setting that cannot be run as given (bad input)."""


def check_controllers(study: Study, specs, built) -> None:
    """Refuse, before anything runs, what a controller names that the plant does not have (ControlError;
    an unknown sensor name UnknownSensorError, the multibody core's one check).

    ``built``: the released plant's mechanism (``Plant.built``, or ``build_sixbar(.., with_driver=False,
    motor_input=True)``, which ``check_control`` builds without a trim).
    """
    model = built.model
    states = 2 * (model.n_coordinates - model.n_constraints)  # the released plant's linear model
    for k, spec in enumerate(study.control.controllers):
        if spec not in specs or spec.type != "pd_lqr":
            continue
        where = f"control.controllers[{k}] ({spec.name})"
        sensors_named(built.sensors, spec.outputs, f"{where}.outputs (pattern {built.pattern})")
        if spec.order is not None and spec.order > states:
            raise ControlError(f"{where}.order: {spec.order} is above the linear model's {states} states")
        tracked = "coupler_angle" if spec.feedback == "coupler" else "motor_angle"
        if spec.form == "deviation" and tracked not in spec.outputs:
            raise ControlError(f"{where}.outputs: the deviation form needs the fed-back angle {tracked}")


def check_control(study: Study, pattern: str | None = None) -> None:
    """What `fbl control` refuses of the study's control block before it runs, without a trim (ControlError)."""
    from fbl_cli.mechanism.sixbar import build_sixbar

    if study.links is None:  # a generic study: what its control block, if it gives one, names (control.generic)
        from fbl_cli.control.generic import generic_problem

        if "control" not in study.model_fields_set:
            return
        problem = generic_problem(study, study.control.controllers)
        if problem:
            raise ControlError(problem)
        return
    free = build_sixbar(study, pattern or study.pattern, with_driver=False, motor_input=True)
    check_controllers(study, study.control.controllers, free)
    try:
        plant_study(study)  # control.plant.fields: known paths, factors on numbers, valid plant values
    except PlantError as exc:
        raise ControlError(str(exc)) from None
