"""One sweep configuration, as a worker process runs it: inverse dynamics, its metrics, modes, motor sizing.

``run_configuration`` never raises: a failure comes back as a failed ``ConfigurationResult``
saying why, so one configuration cannot stop or corrupt the others (``fbl_cli.sweep.executors``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from typing import TYPE_CHECKING

from fbl_cli.schema import LINK_NAMES, Study, flexible_links
from fbl_cli.sweep.grid import SweepTask
from fbl_cli.dynamics.motor_sizing import MOTOR_COLUMNS, MotorSizing, size_motor_run
from fbl_cli.dynamics.metrics import DEFLECTION_DWELL, DEFLECTION_SIZE, energy_drawn, time_above

if TYPE_CHECKING:  # the model's modules (numba, scipy) load with a configuration to run, not with the result type
    from fbl_cli.dynamics.history import MotionHistory
    from fbl_cli.mechanism.motion import Reference
    from fbl_cli.multibody import Modes

MODE_COUNT = 3
# where a configuration's wall time goes, in order (``ConfigurationResult.phases``): the model built (and its
# geometry checked), the start trimmed to static equilibrium, the integration, the time series and its metrics,
# the modes at the home and target poses, the motor sizing, the closed loop (``--control`` only), and the
# configuration's files written (by the process that stores it, ``output.sweep_store.write_result``)
PHASES = ("build", "trim", "integration", "metrics", "modes", "motor_sizing", "control", "writing")


# ---------------------------------------------------------------- the geometry check, once per pattern and geometry

# fields that move no joint: masses, stiffness, damping, loads, the motor, the motion, the solver and the
# names; whatever a study holds besides these (lengths, shapes, LPM units, the base) is its geometry
KINEMATICALLY_FREE = {"name", "description", "pins", "lpm_damping", "gravity", "motor", "reference", "integrator",
                      "initial", "residual_band", "sweep", "control"}
LINK_KINEMATICALLY_FREE = {"mass", "density", "youngs_modulus", "second_moment", "bending_stiffness", "stiffness_scale",
                           "width", "thickness", "hole_diameter", "rigid"}
_GEOMETRY_CHECKS: dict[tuple[str, str], str | None] = {}  # in each worker process: geometry_key -> its verdict


def geometry_key(study: Study, pattern: str) -> tuple[str, str] | None:
    """(pattern, the six-bar's geometry as JSON): equal for two grid points whose joints sit alike (only
    masses, stiffness, damping, loads, motor, motion or solver differ); None for a generic mechanism."""
    if study.links is None:
        return None
    doc = study.model_dump(mode="json", exclude=KINEMATICALLY_FREE)
    doc["links"] = {n: {k: v for k, v in link.items() if k not in LINK_KINEMATICALLY_FREE}
                    for n, link in doc["links"].items()}
    doc["r1_spring"] = {}  # its stiffness and damping: the check assembles it at rest
    return pattern, json.dumps(doc, sort_keys=True)


def geometry_problem(study: Study, pattern: str, reference: Reference) -> str | None:
    """``dynamics.trim.geometry_problem``, imported when a configuration runs (not with this module)."""
    from fbl_cli.dynamics.trim import geometry_problem as problem

    return problem(study, pattern, reference)


def checked_geometry(study: Study, pattern: str, reference: Reference, cache: bool = True) -> str | None:
    """``dynamics.trim.geometry_problem`` of the configuration, kept per ``geometry_key`` in this process
    with ``cache``: a grid over stiffness or mass checks each pattern's geometry once."""
    key = geometry_key(study, pattern) if cache else None
    if key is None:
        return geometry_problem(study, pattern, reference)
    if key not in _GEOMETRY_CHECKS:
        _GEOMETRY_CHECKS[key] = geometry_problem(study, pattern, reference)
    return _GEOMETRY_CHECKS[key]


# ---------------------------------------------------------------- one configuration

def metric_columns(links: Sequence[str] = LINK_NAMES) -> list[str]:
    """The summary's metric columns, in order, units in brackets.

    Per pose (home, target; motor held): ``f1..f3`` are the natural frequencies |lambda|/2pi of
    the three lowest oscillatory modes (complex pole pairs; nan if the model has fewer, e.g.
    RRR-RR at the toggle, whose one mode is an unstable real pair), ``unstable_poles`` how many
    poles have a positive real part and ``max_growth_rate`` the largest of those [1/s], 0.0 when
    the pose is stable. All are nan if the pose could not be polished to static equilibrium.
    """
    cols = ["moving_mass [kg]", "rigid_mass [kg]", "flexible_mass [kg]", "peak_torque [N m]",
            "rms_torque [N m]", "torque_over_limit [N m]", "time_over_limit [s]", "energy [J]",
            "peak_deflection [m]", "rms_deflection [m]", "residual_vibration [m]", "quasi_static_drift [m]",
            "settling_time [s]", "hold_settled [-]", "coupler_creep_rate [rad/s]", "r1_tension_rate [N/s]"]
    cols += MOTOR_COLUMNS
    return cols + link_and_mode_columns(links)


def link_and_mode_columns(links: Sequence[str]) -> list[str]:
    """The per-link deflection columns of ``links`` (in that order), then the modal columns at home and target."""
    cols = []
    for link in links:
        cols += [f"peak_deflection_{link} [m]", f"rms_deflection_{link} [m]", f"residual_vibration_{link} [m]",
                 f"quasi_static_drift_{link} [m]", f"settling_time_{link} [s]"]
    for pose in ("home", "target"):
        cols += [f"f{k}_{pose} [Hz]" for k in range(1, MODE_COUNT + 1)]
        cols += [f"unstable_poles_{pose} [-]", f"max_growth_rate_{pose} [1/s]"]
    return cols


NO_MOTOR = "n/a: no motor"
"""``motor_sizing [-]`` of a generic study's configuration: the generic form has no `motor:` to size."""


def generic_metric_columns(study: Study) -> list[str]:
    """The summary's metric columns for a generic (`mechanism:`) study, in order, units in brackets.

    As ``metric_columns`` where the quantity exists: masses of the study's links, the driving
    load's peak and RMS (torque for a revolute driver, force for a prismatic one) and the energy
    it handles, the deflection metrics overall and per link (the study's links, in the order
    given), the modes at home and target. ``motor_sizing [-]`` names why there is no motor sizing
    (``NO_MOTOR``); the six-bar's motor limit, hold-settling and r1 columns have no counterpart.
    """
    kinds = {j.name: j.type for j in study.mechanism.joints}
    loads = sorted({"torque" if kinds[d.joint] == "revolute" else "force" for d in study.mechanism.drivers},
                   key=["torque", "force"].index)
    cols = ["moving_mass [kg]", "rigid_mass [kg]", "flexible_mass [kg]"]
    for load in loads:
        unit = "N m" if load == "torque" else "N"
        cols += [f"peak_{load} [{unit}]", f"rms_{load} [{unit}]"]
    cols += ["energy [J]"] if study.mechanism.drivers else []
    cols += ["peak_deflection [m]", "rms_deflection [m]", "residual_vibration [m]", "quasi_static_drift [m]",
             "settling_time [s]", "motor_sizing [-]"]
    return cols + link_and_mode_columns(study.mechanism.flexible_capable())


def summary_columns(study: Study) -> list[str]:
    """The summary's metric columns of ``study``'s sweep: the six-bar's (``metric_columns``) or a generic
    study's (``generic_metric_columns``)."""
    return metric_columns() if study.links is not None else generic_metric_columns(study)


@dataclass
class ConfigurationResult:
    """Outcome of one configuration: status, metrics (keys of metric_columns) and the time series."""

    key: str
    order: int
    pattern: str
    values: tuple[tuple[str, object], ...]
    hash: str
    success: bool
    message: str
    metrics: dict[str, float | str] = field(default_factory=dict)  # infeasible_reason is text
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)
    wall_time: float = 0.0
    cpu_time: float = 0.0
    history: MotionHistory | None = None  # coordinates every k-th sample, for animations
    phases: dict[str, float] = field(default_factory=dict)  # PHASES -> wall time [s]; those that ran
    series_stored: bool = False  # its frame and history written to its folder by the worker, and dropped

    @property
    def status(self) -> str:
        return "ok" if self.success else "failed"

    def to_frame(self) -> pd.DataFrame:
        return self.frame


def failed_result(task: SweepTask, message: str) -> ConfigurationResult:
    """A failed configuration with its reason."""
    return ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash, False, message)


def configuration_metrics(frame: pd.DataFrame, study: Study, pattern: str, reference: Reference,
                          inverse: dict[str, float], frequencies: dict[str, Modes | None],
                          sizing: MotorSizing | None = None) -> dict[str, float | str]:
    """Every summary metric of one inverse-dynamics run (keys and units of ``metric_columns``).

    ``inverse`` is the run's own metrics (``inverse.motion_metrics``: moving mass, the driving
    torque's peak and RMS, each flexible link's deflection metrics and the worst of each, the
    mechanism's settling): the summary takes those as they are, and adds what the sweep alone
    reports. Masses are of the links as built (a rigid link's `rigid:` build, if given). The
    torque limit is the study's reading at the output, against the torque with the rotor's
    reflected inertia (see ``motor_sizing``); ``peak_torque`` and ``rms_torque`` are the
    mechanism's, without it. Deflection metrics of a rigid link are 0; a flexible link without
    sensors (which the six-bar builder never makes) gets nan. ``sizing``: the run's motor sizing if already
    done (else it is done here).
    """
    from fbl_cli.dynamics.inverse import column_values

    t, tau, rate = column_values(frame, "time"), column_values(frame, "driving_torque"), column_values(frame, "motor_rate")
    flex = flexible_links(pattern)
    built = study.links.as_built(flex)
    masses = {n: getattr(built, n).link_mass() for n in LINK_NAMES}
    sizing = sizing or size_motor_run(frame, study.motor, reference)
    limit = study.motor.output_torque_limit()
    out = {"moving_mass [kg]": inverse["moving_mass [kg]"],
           "rigid_mass [kg]": float(sum(m for n, m in masses.items() if not flex[n])),
           "flexible_mass [kg]": float(sum(m for n, m in masses.items() if flex[n])),
           "peak_torque [N m]": inverse["peak_torque [N m]"], "rms_torque [N m]": inverse["rms_torque [N m]"],
           "torque_over_limit [N m]": max(0.0, sizing.peak_torque_with_rotor - limit),
           "time_over_limit [s]": time_above(t, sizing.output_torque, limit),
           "energy [J]": energy_drawn(t, tau, rate)}
    out.update(sizing.metrics())
    overall = [f"{name} [{'s' if name == 'settling_time' else 'm'}]" for name in DEFLECTION_SIZE + DEFLECTION_DWELL]
    out.update({k: inverse[k] for k in overall})
    out.update(link_deflection_metrics(inverse, {n: flex[n] for n in LINK_NAMES}))
    out.update({k: inverse[k] for k in ("hold_settled [-]", "coupler_creep_rate [rad/s]", "r1_tension_rate [N/s]")})
    for pose in ("home", "target"):
        out.update(modal_metrics(frequencies.get(pose), pose))
    return out


def generic_configuration_metrics(frame: pd.DataFrame, study: Study, pattern: str, reference: Reference,
                                  inverse: dict[str, float],
                                  frequencies: dict[str, Modes | None]) -> dict[str, float | str]:
    """Every summary metric of one inverse-dynamics run of a generic study (``generic_metric_columns``).

    The driving load's and the deflection metrics are the run's own (``inverse.motion_metrics``, as
    `fbl simulate` reports them); the energy is the integral of |load x the driven coordinate's
    rate|, the rate the reference's (the driver prescribes the coordinate). Masses are of the
    study's links (``LinkSpec.link_mass``), split by ``pattern``; a rigid link's deflection metrics
    are 0, a flexible link's without sensors nan.
    """
    from fbl_cli.dynamics.inverse import column_values

    flex = dict(zip(study.mechanism.flexible_capable(), (letter == "F" for letter in pattern)))
    masses = {x.name: x.link_mass() for x in study.mechanism.links}
    out: dict[str, float | str] = {
        "moving_mass [kg]": inverse["moving_mass [kg]"],
        "rigid_mass [kg]": float(sum(m for n, m in masses.items() if not flex[n])),
        "flexible_mass [kg]": float(sum(m for n, m in masses.items() if flex[n]))}
    t = column_values(frame, "time")
    for load, unit in (("torque", "N m"), ("force", "N")):
        if f"peak_{load} [{unit}]" in inverse:
            out.update({k: inverse[k] for k in (f"peak_{load} [{unit}]", f"rms_{load} [{unit}]")})
            out["energy [J]"] = energy_drawn(t, column_values(frame, f"driving_{load}"), reference.evaluate(t)[1])
    overall = [f"{name} [{'s' if name == 'settling_time' else 'm'}]" for name in DEFLECTION_SIZE + DEFLECTION_DWELL]
    out.update({k: inverse[k] for k in overall})
    out["motor_sizing [-]"] = NO_MOTOR
    out.update(link_deflection_metrics(inverse, flex))
    for pose in ("home", "target"):
        out.update(modal_metrics(frequencies.get(pose), pose))
    return out


def link_deflection_metrics(inverse: dict[str, float], flexible: dict[str, bool]) -> dict[str, float]:
    """Each link's deflection metrics as the run gives them; a rigid link's 0, a flexible link's without
    sensors nan (``flexible``: link -> built flexible, in column order)."""
    out = {}
    for link, flex in flexible.items():
        for name in DEFLECTION_SIZE + DEFLECTION_DWELL:
            key = f"{name}_{link} [{'s' if name == 'settling_time' else 'm'}]"
            out[key] = float(inverse.get(key, math.nan if flex else 0.0))
    return out


def modal_metrics(modes: Modes | None, pose: str) -> dict[str, float]:
    """f1..f3, unstable pole count and largest growth rate at one pose (see ``metric_columns``)."""
    f = modes.oscillatory_frequencies() if modes is not None else np.zeros(0)
    out = {f"f{k + 1}_{pose} [Hz]": float(f[k]) if k < len(f) else math.nan for k in range(MODE_COUNT)}
    out[f"unstable_poles_{pose} [-]"] = float(len(modes.unstable_poles)) if modes is not None else math.nan
    out[f"max_growth_rate_{pose} [1/s]"] = modes.max_growth_rate if modes is not None else math.nan
    return out


# closed-loop columns of `fbl sweep --control NAME` (see ``closed_loop_metrics``)
CONTROL_COLUMNS = ["control_status [-]", "control_meets_thesis_targets [-]", "control_rise_time [s]",
                   "control_settling_time [s]", "control_overshoot [%]", "control_peak_torque [N m]",
                   "control_right_branch [-]", "control_vibration_suppression_time [s]"]


def closed_loop_metrics(task: SweepTask) -> dict[str, float | str]:
    """The configuration under ``task.controller`` (``fbl_cli.control.run``): per metric the worse of the
    reference's steps (longest rise and settling, largest overshoot; nan when a step never rises or
    settles), peak torque, the branch check and the vibration suppression time; status 'ok' or
    '<degraded|failed|error>: <reason>' (``fbl_cli.control.status``)."""
    from fbl_cli.control.run import ControlError, run_control  # the closed loop only when a sweep asks for it

    try:
        run = run_control(task.study, task.pattern, [task.controller]).runs[0]
    except ControlError as exc:  # this configuration cannot run the controller (a generic pattern): say why
        return {**dict.fromkeys(CONTROL_COLUMNS, math.nan), "control_status [-]": f"error: {exc}"}
    m = run.metrics
    steps = range(1, len(task.study.control.steps) + 1)
    worst = lambda key: max((m.get(f"step{k}_{key}", math.nan) for k in steps), key=lambda v: (math.isnan(v), v))  # noqa: E731
    return {"control_status [-]": "ok" if run.status == "ok" else f"{run.status}: {run.reason or run.message}",
            "control_meets_thesis_targets [-]": float(bool(m.get("meets_thesis_targets [-]", False))),
            "control_rise_time [s]": worst("rise_time [s]"), "control_settling_time [s]": worst("settling_time [s]"),
            "control_overshoot [%]": worst("overshoot [%]"),
            "control_peak_torque [N m]": m.get("peak_applied_torque [N m]", math.nan),
            "control_right_branch [-]": float(bool(m.get("right_branch [-]", False))),
            "control_vibration_suppression_time [s]": m.get("vibration_suppression_time [s]", math.nan)}


def run_configuration(task: SweepTask, cache: bool = True) -> ConfigurationResult:
    """Inverse dynamics of one configuration with its metrics; any exception becomes a failed result.

    With ``cache`` the geometry check is done once per pattern and geometry in this process
    (``checked_geometry``); the results are the same without.
    """
    from fbl_cli.dynamics.inverse import run_inverse_dynamics
    from fbl_cli.mechanism.motion import Reference

    wall, cpu = time.perf_counter(), time.process_time()
    phases: dict[str, float] = {}
    try:
        ref = Reference.from_schema(task.study.reference, task.table)
        # a grid point may change lengths: the r1 slide would absorb a bad closure as a huge preload
        problem = checked_geometry(task.study, task.pattern, ref, cache)
        phases["build"] = time.perf_counter() - wall
        res = None if problem else run_inverse_dynamics(task.study, task.pattern, reference=ref,
                                                        mode_count=MODE_COUNT)
        if res is not None:
            phases.update({k: phases.get(k, 0.0) + v for k, v in res.phases.items()})
        if problem:
            out = failed_result(task, f"geometry: {problem}")
        elif not res.success:
            out = failed_result(task, res.message)
        else:
            start = time.perf_counter()
            if task.study.links is None:  # a generic study: no motor to size
                metrics = generic_configuration_metrics(res.frame, task.study, task.pattern, ref, res.metrics,
                                                        res.frequencies)
            else:
                sizing = size_motor_run(res.frame, task.study.motor, ref)
                phases["motor_sizing"] = time.perf_counter() - start
                metrics = configuration_metrics(res.frame, task.study, task.pattern, ref, res.metrics,
                                                res.frequencies, sizing)
            phases["metrics"] += time.perf_counter() - start - phases.get("motor_sizing", 0.0)
            bad = [k for k in ("peak_torque [N m]", "peak_force [N]", "peak_deflection [m]")
                   if k in metrics and not math.isfinite(metrics[k])]
            if task.controller and not bad:
                start = time.perf_counter()
                metrics.update(closed_loop_metrics(task))
                phases["control"] = time.perf_counter() - start
            out = (failed_result(task, f"non-finite {', '.join(bad)}") if bad else
                   ConfigurationResult(task.key, task.order, task.pattern, task.values, task.hash, True,
                                       res.message, metrics, res.frame, history=res.history))
    except Exception as exc:  # a worker must report, never raise: the sweep goes on
        out = failed_result(task, f"{type(exc).__name__}: {' '.join(str(exc).split())}")
    out.wall_time, out.cpu_time = time.perf_counter() - wall, time.process_time() - cpu
    out.phases = {k: phases[k] for k in PHASES if k in phases}
    return out
