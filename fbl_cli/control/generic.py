"""`fbl control` on a generic study (`mechanism:`): the controllers on the driven joint and the sensors it names.

The plant is the study's pattern with a torque input at ``control.joint`` (the driver's joint) and the rotor's
J N^2 on the body it turns (``plant.build_joint_plant``); the rigid table is the study's rigid version along the
joint's angle (``rigid.tabulate_joint``): J(q) and V'(q) for gravity compensation, feedforward and the
minimum-time bound, and ``control.sensor`` / ``control.branch_joint``'s angle along q for the second
measurement and the branch check. The PD and designed controllers run as on the six-bar, reading
``motor_angle`` (the driven joint's angle) and ``coupler_angle`` (the plant's copy of ``control.sensor``).
Nothing here touches the disk.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable

import numpy as np

from fbl_cli.multibody import SolverOptions, sensors_named
from fbl_cli.schema import Study
from fbl_cli.schema.generic import control_joint

TABLE_MARGIN = 0.3  # rad: the rigid table reaches this far beyond the steps' targets (and the build pose)
SENSOR_ALIAS = "coupler_angle"  # the name the controllers read the second measurement by


def generic_problem(study: Study, specs) -> str | None:
    """Why the generic study's control block cannot be run with the controllers ``specs`` (one line), or None."""
    mech, cfg = study.mechanism, study.control
    if "control" not in study.model_fields_set:
        return ("control: the study gives no `control:` block; a generic study needs its own steps and controllers "
                "(the defaults are the six-bar thesis's)")
    joint = control_joint(cfg, mech)
    if joint is None:
        return "control.joint: the study has no driver; name the revolute joint the motor turns"
    if next(j for j in mech.joints if j.name == joint).type != "revolute":
        return f"control.joint: the driver moves '{joint}', a {next(j.type for j in mech.joints if j.name == joint)} "\
               "joint; the motor of `fbl control` turns a revolute joint"
    for k, spec in enumerate(cfg.controllers):
        if spec not in specs:
            continue
        where = f"control.controllers[{k}] ({spec.name})"
        if spec.type == "pd_lqr" and not any(x.flexible for x in mech.links):
            return (f"{where}: PD-LQR's estimator and LQR are for the flexible links' vibration; this pattern has "
                    "no flexible link (run the PD or the designed controller)")
        if spec.gravity_compensation == "thesis":
            return f"{where}.gravity_compensation: 'thesis' is the six-bar's eq. 4.12; use 'exact' or 'none'"
        if spec.type == "pd" and spec.feedback == "coupler" and cfg.sensor is None:
            return f"{where}.feedback: 'coupler' measures control.sensor, which the study does not name"
        if spec.type == "designed" and cfg.sensor is None and (spec.coupler_gain or spec.coupler_damping):
            return (f"{where}: its second loop measures control.sensor, which the study does not name; name one "
                    "or set coupler_gain and coupler_damping to 0")
    return None


def table_range(study: Study) -> tuple[float, float]:
    """[lo, hi] of the rigid table: the build pose q = 0 and every step's target, with ``TABLE_MARGIN``."""
    targets = [0.0] + [s.target for s in study.control.steps]
    return min(targets) - TABLE_MARGIN, max(targets) + TABLE_MARGIN


def second_sensor(study: Study) -> str:
    """The sensor the controllers read as ``coupler_angle``: ``control.sensor``, else the driven joint's own angle
    (the designed controller's second loop then has zero gains: ``generic_problem``)."""
    return study.control.sensor or f"{control_joint(study.control, study.mechanism)}_angle"


def table_sensors(study: Study) -> tuple[str, ...]:
    """The study sensors the rigid table carries: ``second_sensor`` and the branch joint's angle."""
    cfg = study.control
    names = [second_sensor(study)]
    if cfg.branch_joint:
        names.append(f"{cfg.branch_joint}_angle")
    return tuple(dict.fromkeys(names))


def joint_tables(study: Study):
    """The rigid table of the study along its driven joint (``rigid.tabulate_joint``); RuntimeError if it fails."""
    from fbl_cli.control.rigid import tabulate_joint

    table = tabulate_joint(study, control_joint(study.control, study.mechanism), *table_range(study),
                           table_sensors(study))
    if not table.success:
        raise RuntimeError(f"rigid table of the generic study: {table.message}")
    table.aliases[SENSOR_ALIAS] = second_sensor(study)
    return table


def joint_plant(study: Study, angle: float = 0.0):
    """The plant (``build_joint_plant``, at rest with the joint held at ``angle``) with ``coupler_angle``, a copy
    of ``second_sensor``, among its sensors."""
    from fbl_cli.control.plant import build_joint_plant

    plant = build_joint_plant(study, control_joint(study.control, study.mechanism), angle)
    name = second_sensor(study)
    plant.built.sensors.append(replace(sensors_named(plant.built.sensors, (name,), "control.sensor")[name],
                                       name=SENSOR_ALIAS))
    return plant


def joint_operating_point(study: Study, angle: float, outputs: list[str]):
    """``trim.operating_point`` of a generic study: the plant at rest with the joint held at ``angle`` [rad], the
    joint released with its holding torque as the input's operating value, linearised to ``outputs`` (the
    plant's sensor names, ``coupler_angle`` among them)."""
    from fbl_cli import multibody as mb
    from fbl_cli.dynamics.trim import OperatingPoint

    plant = joint_plant(study, angle)
    model, hold = plant.built.model, plant.holding_torque
    released = plant.equilibrium()
    chosen = list(sensors_named(plant.built.sensors, outputs, "pd_lqr outputs").values())
    return OperatingPoint(True, released.message, plant.built, released, hold,
                          mb.linearize(model, released, outputs=chosen))


def generic_metrics(frame, study: Study, tables, limit: float) -> dict[str, object]:
    """Step metrics of the driven joint's angle, torque use, the branch check on ``control.branch_joint``, and per
    flexible link its deflection size and the vibration suppression time after each step.

    As ``run.run_metrics`` on the six-bar: the branch check compares the branch joint's final angle with the
    rigid version's at the final joint angle (``BRANCH_TOLERANCE``); no branch joint, no check (True). The
    vibration is the link's ``vibration_sensor`` less its quasi-static part (filtered over each step's window
    alone), timed from each step into the ``residual_band`` of that step's peak.
    """
    from fbl_cli.control.response import saturation_time, torque_within_limit, vibration_suppression_time
    from fbl_cli.control.run import BRANCH_TOLERANCE, meets_targets, reference_step_metrics
    from fbl_cli.dynamics.inverse import quasi_static_cutoff
    from fbl_cli.dynamics.metrics import deflection_size, load_metrics, quasi_static

    cfg = study.control
    t = frame["time [s]"].to_numpy(float)
    q = frame["motor_angle [rad]"].to_numpy(float)
    u = frame["applied_torque [N m]"].to_numpy(float)
    dt = 1.5 * float(np.max(np.diff(t))) if len(t) > 1 else 0.0
    steps = reference_step_metrics(t, q, cfg.steps, duration=cfg.duration - dt)
    out: dict[str, object] = {}
    windows = []
    for k, m in enumerate(steps, start=1):
        out.update({f"step{k}_{key}": val for key, val in m.to_dict("rad").items()
                    if key.split(" [")[0] in ("rise_time", "settling_time", "overshoot", "steady_state_error",
                                              "settled", "risen")})
        intended = cfg.steps[k].at - dt if k < len(steps) else cfg.duration - dt
        windows.append((m.step_time, m.end_time, t[-1] >= intended - 1e-9))
        if not windows[-1][2]:
            out[f"step{k}_overshoot [%]"] = out[f"step{k}_steady_state_error [rad]"] = math.nan
    out.update(load_metrics(t, u, "applied_torque", "N m"))
    command = frame["saturated_command [-]"].to_numpy(float)
    out["time_saturated [s]"] = saturation_time(t, command, limit if cfg.command == "torque"
                                                else study.motor.supply_voltage)
    out["torque_within_limit [-]"] = torque_within_limit(u, limit, 1e-9)
    if cfg.branch_joint:
        name = f"{cfg.branch_joint}_angle"
        final = float(frame[f"{name} [rad]"].to_numpy(float)[-1])
        error = final - float(tables.at(name, q[-1]))
        out[f"final_{name} [rad]"] = final
        out["branch_error [rad]"] = error
        out["right_branch [-]"] = bool(abs(error) <= BRANCH_TOLERANCE)
    else:
        out["right_branch [-]"] = True
    worst = {}
    for link in study.mechanism.links:
        col = f"{link.name}_{vibration_sensor(link, study.mechanism)} [m]"
        if not link.flexible or col not in frame.columns:
            continue
        nodes = [c for c in frame.columns if c.startswith(f"{link.name}_deflection_")]
        if nodes:
            out.update(deflection_size(t, frame[nodes].to_numpy(float), link.name))
        tip, cutoff = frame[col].to_numpy(float), quasi_static_cutoff(link, t)
        for k, (a, b, whole) in enumerate(windows, start=1):
            w = (t >= a) & (t <= b)
            key = f"step{k}_vibration_suppression_time_{link.name} [s]"
            if np.count_nonzero(w) < 8 or not whole:
                out[key], worst[link.name] = math.nan, math.inf
                continue
            # the quasi-static part of this step's window alone: the zero-phase filter over the whole record
            # would carry the next step's ringing back into the end of this one
            wobble = tip[w] - quasi_static(t[w], tip[w][:, None], cutoff)[:, 0]
            s = vibration_suppression_time(t[w], wobble, a, study.residual_band * float(np.max(np.abs(tip[w]))))
            out[key] = s.time
            worst[link.name] = max(worst.get(link.name, 0.0), s.time if s.settled else math.inf)
    out["vibration_suppression_time [s]"] = max(worst.values(), default=0.0)
    out["meets_thesis_targets [-]"] = meets_targets(out, len(steps))
    return out


def vibration_sensor(link, mechanism) -> str:
    """Which deflection of a flexible link its vibration is timed on: ``tip_deflection`` (from the root's tangent)
    when its second end is free, ``mid_deflection`` (from the chord) when a joint holds it there."""
    held = any(math.dist(j.at, link.end) <= 1e-9 * max(1.0, link.centre_line_length()) for j in mechanism.joints)
    return "mid_deflection" if held else "tip_deflection"


def generic_bounds(study: Study, tables, limit: float) -> dict[str, float]:
    """The fastest first move the motor allows on the rigid version (``bounds.bang_bang``, rotor included), with the
    torque limit read at the output and at the motor shaft, as ``run.move_bounds``."""
    from fbl_cli.control.bounds import bang_bang

    target, m = study.control.steps[0].target, study.motor
    rotor = m.reflected_inertia()
    out = {}
    shaft = m.torque_limit * m.gear_ratio * m.gear_efficiency
    for reading, lim in (("output", m.torque_limit), ("motor_shaft", shaft)):
        bb = bang_bang(lambda q: tables.inertia(q) + rotor, tables.gravity_torque, tables.potential, 0.0, target,
                       lim) if target != 0.0 else None
        out[f"minimum_time_arrival_{reading}_reading [s]"] = bb.arrival_time if bb and bb.success else math.inf
        out[f"minimum_time_rise_{reading}_reading [s]"] = bb.rise_time if bb and bb.success else math.inf
    return out


def check_outputs(study: Study, specs, plant) -> None:
    """Refuse, before anything runs, a PD-LQR whose outputs the plant lacks (UnknownSensorError) or whose order is
    above the linear model's states (ControlError), as ``run.check_controllers`` on the six-bar."""
    from fbl_cli.control.run import ControlError

    model = plant.built.model
    states = 2 * (model.n_coordinates - model.n_constraints)
    for k, spec in enumerate(study.control.controllers):
        if spec not in specs or spec.type != "pd_lqr":
            continue
        where = f"control.controllers[{k}] ({spec.name})"
        sensors_named(plant.built.sensors, spec.outputs, f"{where}.outputs")
        if spec.order is not None and spec.order > states:
            raise ControlError(f"{where}.order: {spec.order} is above the linear model's {states} states")
        tracked = SENSOR_ALIAS if spec.feedback == "coupler" else "motor_angle"
        if spec.form == "deviation" and tracked not in spec.outputs:
            raise ControlError(f"{where}.outputs: the deviation form needs the fed-back angle {tracked}")


def _controller(spec, study: Study, tables, ref, plant, limit: float, designs: dict):
    """The controller of ``spec`` on the generic study's table and plant (as ``run._controller``)."""
    from fbl_cli.control.controllers import PD, Designed

    if spec.type == "pd":
        return PD(spec, study, tables, ref)
    if spec.type == "designed":
        return Designed(spec, study, tables, study.control.steps, limit, plant.motor_link_inertia())
    from fbl_cli.control.pd_lqr import PDLQR

    return PDLQR(spec, study, tables, ref, plant, limit, designs)


def generic_loop_analysis(study: Study, specs, runs, tables, plant, limit: float, real: Study, real_plant):
    """``loop_analysis.analyse_loops`` of the generic study's controllers that could be designed: each built
    afresh on the study (its gains and filters, not the state a run left, on the nominal ``plant``) and closed
    on the plant of ``real`` (``control.plant.fields`` applied) linearised at the driven joint's trims along the
    steps (``joint_operating_point``, its rotor included), each bounded run's end on ``real_plant`` its "return"
    pose; None when no controller could be designed."""
    from fbl_cli.control.controllers import step_reference
    from fbl_cli.control.gain_estimate import as_ran
    from fbl_cli.control.loop_analysis import Rest, analyse_loops
    from fbl_cli.control.run import with_sample_time

    ran, ref = {r.name: r for r in runs}, step_reference(study.control.steps)
    built = {spec.name: as_ran(_controller(with_sample_time(spec, study), study, tables, ref, plant, limit, {}),
                               ran[spec.name].metrics)  # a loop-gain estimate as its run froze it
             for spec in specs if ran[spec.name].status != "error"}
    if not built:
        return None
    rests = {name: Rest(real_plant.built, ran[name].rest[0], ran[name].rest[1])
             for name in built if ran[name].rest is not None}
    return analyse_loops(study, "", built, real.motor.reflected_inertia(), rests=rests, plant_study=real,
                         trim=lambda angle, outputs: joint_operating_point(real, angle, outputs))


def with_payloads(study: Study, payloads) -> Study:
    """``study`` with each ``control.plant.payloads`` entry carried as hardware of its link (a point mass, no
    inertia of its own, at its fraction of the centre line: a ``LinkMass``, as the six-bar's payloads are its
    links' masses); ``study`` itself when there are none."""
    from fbl_cli.schema.generic_link import LinkMass

    if not payloads:
        return study
    links = [x.model_copy(update={"masses": tuple(x.masses) + tuple(LinkMass(at=p.at, mass=p.mass)
                                                                   for p in payloads if p.link == x.name)})
             for x in study.mechanism.links]
    return study.model_copy(update={"mechanism": study.mechanism.model_copy(update={"links": tuple(links)})})


def run_generic_control(study: Study, names: list[str] | None = None,
                        progress: Callable[[str, float], None] | None = None, margins: bool = False,
                        runner=None):
    """Run a generic study's controllers (all, or those named) closed loop on its plant, as ``fbl control``.

    Parameters
    ----------
    study : Study
        A generic study (`mechanism:`, its links' ``flexible`` the pattern) with a ``control:`` block.
    names : list of str, optional
        The controllers to run (default: all of the study's, in order).
    progress : callable, optional
        Called with (controller name, simulated time [s]) as each run advances.
    margins : bool, optional
        Analyse every loop linearly at the driven joint's trims along the steps (``generic_loop_analysis``).
    runner : callable, optional
        ``sweep.executors.open_runner``'s ``(tasks, on_result)``: each controller a task on its worker pool
        (``control.tasks``, each the serial run of that controller alone: the same numbers). Default: here.

    Returns
    -------
    run.ControlResult
        As on the six-bar (``success``, ``message``, ``runs``, ``bounds``, ``to_frame()``, ``loop_analysis``).

    Raises
    ------
    run.ControlError
        The control block cannot be run on this study (``generic_problem``: one line naming the field).
    """
    from fbl_cli.control.controllers import step_reference
    from fbl_cli.control.closed_loop import simulate_closed_loop
    from fbl_cli.control.gain_estimate import estimate_metrics, estimate_warnings
    from fbl_cli.control.perturb import LoopImperfections, PlantError, plant_record, plant_study
    from fbl_cli.control.plant import Actuator
    from fbl_cli.control.run import (RUNAWAY, ControlError, ControllerRun, ControlResult, design_metrics,
                                     with_sample_time)
    from fbl_cli.control.status import judge

    cfg = study.control
    specs = [c for c in cfg.controllers if not names or c.name in names]
    problem = generic_problem(study, specs)
    if problem:
        raise ControlError(problem)
    try:
        real = with_payloads(plant_study(study), cfg.plant.payloads)  # the plant's study (the controllers: nominal)
    except PlantError as exc:
        raise ControlError(str(exc)) from None
    limit = Actuator(study.motor, cfg.command, cfg.command_filter).limit
    tables, plant = joint_tables(study), joint_plant(study)
    check_outputs(study, specs, plant)
    real_plant = plant if real is study and cfg.disturbance is None else joint_plant(real)
    if cfg.disturbance is not None:  # on the plant only (control.disturbance): the controllers know nothing of it
        from fbl_cli.control.disturbance import add_disturbance

        add_disturbance(real_plant.built, study)
    ref = step_reference(cfg.steps)
    runs, designs = [], {}
    if runner is not None:  # each controller a task: the worker runs it alone, as below (control.tasks)
        from fbl_cli.control.tasks import run_tasks

        runs = run_tasks(study, "generic", [s.name for s in specs], runner, progress)
    for spec in specs if runner is None else ():
        spec = with_sample_time(spec, study)
        wall = time.perf_counter()
        try:
            ctl = _controller(spec, study, tables, ref, plant, limit, designs)
        except Exception as exc:  # a design that cannot be made is that controller's failure
            runs.append(ControllerRun(spec.name, spec.type, False, f"design: {exc}", status="error",
                                      reason=f"design: {exc}"))
            continue
        res = simulate_closed_loop(real_plant, ctl, Actuator(real.motor, cfg.command, cfg.command_filter),
                                   lambda t: float(ref.evaluate(float(t))[0]), cfg.duration,
                                   SolverOptions.of(study.integrator), noise=cfg.noise, seed=cfg.seed,
                                   bounds={"motor_angle": RUNAWAY},
                                   progress=None if progress is None else (lambda t, n=spec.name: progress(n, t)),
                                   imperfections=LoopImperfections.of(cfg.plant))
        frame = res.to_frame(real_plant)
        unit = frame.columns[frame.columns.str.startswith(f"{SENSOR_ALIAS} [")][0].split(" [")[1]
        frame.insert(2, f"{SENSOR_ALIAS}_reference [{unit}", tables.at(SENSOR_ALIAS, frame["reference [rad]"]))
        metrics = generic_metrics(frame, study, tables, limit)
        if hasattr(ctl, "move_time"):
            metrics["shaped_move_time [s]"] = ctl.move_time
        metrics.update(estimate_metrics(ctl))  # the designed controller's gain_window: as it froze it
        design = getattr(ctl, "design", {})
        metrics.update(design_metrics(design))
        if cfg.disturbance is not None:
            from fbl_cli.control.disturbance import disturbance_metrics

            metrics.update(disturbance_metrics(frame["time [s]"].to_numpy(float),
                                               frame["motor_angle [rad]"].to_numpy(float), study))
        judged = {**metrics, "coupler_branch_error [rad]": metrics.get("branch_error [rad]", 0.0)}
        status, reason = judge(res.success, res.message, frame, judged, cfg.steps, cfg.duration, limit)
        if not metrics["right_branch [-]"]:
            reason = reason.replace("the coupler ends", f"joint {cfg.branch_joint} ends")
        rest = (res.trajectory.q[-1].copy(), float(res.trajectory.u[-1, 0])) if res.success else None
        message = "; ".join([res.message] + list(design.get("warnings", [])) + estimate_warnings(ctl))
        runs.append(ControllerRun(spec.name, spec.type, res.success, message, frame, metrics, design,
                                  time.perf_counter() - wall, status, "" if status == "ok" else reason, rest))
    analysis = generic_loop_analysis(study, specs, runs, tables, plant, limit, real, real_plant) if margins else None
    return ControlResult(study.mechanism.default_pattern() or "generic", limit, study.motor.torque_limit_at, runs,
                         generic_bounds(study, tables, limit), plant_record(study), analysis, second_sensor(study),
                         cfg.sensor is not None)
