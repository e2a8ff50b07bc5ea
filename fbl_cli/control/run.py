"""`fbl control`: the study's controllers on the nonlinear six-bar with the motor, measured against the
thesis's stated result (rise 0.1 s, settling 0.2 s, no overshoot, vibration suppressed after 0.06 s).

``run_control(study)`` returns a ``ControlResult`` (one ``ControllerRun`` per controller); nothing here
touches the disk.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import pandas as pd

from fbl_cli.multibody import SolverOptions
from fbl_cli.schema import LINK_NAMES, Study, flexible_links
from fbl_cli.control.bounds import minimum_time_move
from fbl_cli.control.checks import ControlError, check_control, check_controllers  # noqa: F401 (their home before)
from fbl_cli.control.closed_loop import simulate_closed_loop
from fbl_cli.dynamics.inverse import quasi_static_cutoff
from fbl_cli.dynamics.metrics import deflection_size, load_metrics, quasi_static
from fbl_cli.control.controllers import PD, Designed, step_reference
from fbl_cli.control.gain_estimate import estimate_metrics, estimate_warnings
from fbl_cli.control.perturb import LoopImperfections, PlantError, plant_record, plant_study
from fbl_cli.schema.control import PlantPerturbation
from fbl_cli.control.status import judge
from fbl_cli.control.plant import Actuator, PoseTables, build_plant, pose_tables
from fbl_cli.control.response import StepMetrics, saturation_time, step_metrics, torque_within_limit, vibration_suppression_time

# the thesis's stated closed-loop result (docs/thesis.md#headline-results-figs-56-57)
THESIS_TARGETS = {"rise_time [s]": 0.1, "settling_time [s]": 0.2, "overshoot [%]": 2.0,
                  "vibration_suppression_time [s]": 0.06}
RUNAWAY = 2 * math.pi  # rad: a motor angle beyond a turn either way ends the run as unstable
BRANCH_TOLERANCE = 0.1  # rad: the other assembly branch sits ~0.8 rad away in coupler angle at q ~ 0


@dataclass
class ControllerRun:
    """One controller's closed-loop run: time series, metrics, design data; check ``success``."""

    name: str
    kind: str
    success: bool
    message: str
    frame: pd.DataFrame = field(default_factory=pd.DataFrame)
    metrics: dict[str, object] = field(default_factory=dict)
    design: dict[str, object] = field(default_factory=dict)  # e.g. Hankel values, closed-loop poles
    wall_time: float = 0.0
    status: str = ""  # ok, degraded, failed or error (control.status); "" before it is judged
    reason: str = ""  # why it is not ok ("" when ok)
    rest: tuple | None = None  # (coordinates, applied torque [N m]) where a bounded run ended, else None

    def __post_init__(self):
        if not self.status:  # a run built without a judgement: ran bounded or not
            self.status = "ok" if self.success else ("failed" if not self.frame.empty else "error")

    def to_frame(self) -> pd.DataFrame:
        return self.frame


@dataclass
class ControlResult:
    """Every controller's run on one pattern, plus the physical bound on the move."""

    pattern: str
    torque_limit: float  # at the output [N m]
    torque_limit_at: str
    runs: list[ControllerRun]
    bounds: dict[str, float] = field(default_factory=dict)
    plant: dict[str, object] = field(default_factory=dict)  # control.plant: nominal and plant values (perturb)
    loop_analysis: object = None  # control.loop_analysis.LoopAnalysis (margins per controller and pose), or None
    # what the controllers read as coupler_angle: the six-bar's coupler, a generic study's control.sensor
    second_angle: str = "coupler_angle"
    second_measured: bool = True  # False: a generic study names no control.sensor (the second angle is q's copy)

    @property
    def success(self) -> bool:
        """Every controller's run was done and judged (ok, degraded or failed); False if one could not be run."""
        return all(r.status != "error" for r in self.runs)

    @property
    def meets_targets(self) -> bool:
        """Every controller ran ok and meets the thesis's targets (what ``fbl control --check`` asks)."""
        return all(r.status == "ok" and bool(r.metrics.get("meets_thesis_targets [-]")) for r in self.runs)

    @property
    def message(self) -> str:
        bad = [f"{r.name}: {r.status}: {r.reason or r.message}" for r in self.runs if r.status != "ok"]
        return "; ".join(bad) if bad else f"{len(self.runs)} controllers ran ok"

    def to_frame(self) -> pd.DataFrame:
        """control_summary: one row per controller, metrics with units in the column names; ``message`` is the
        reason for a status other than ok."""
        rows = [{"controller": r.name, "type": r.kind, "status": r.status,
                 "message": r.reason or r.message, **r.metrics} for r in self.runs]
        return pd.DataFrame(rows)


def _controller(spec, study: Study, tables: PoseTables, plant, limit: float, cache: dict):
    ref = step_reference(study.control.steps)
    if spec.type == "pd":
        return PD(spec, study, tables, ref)
    if spec.type == "designed":
        return Designed(spec, study, tables, study.control.steps, limit, plant.motor_link_inertia())
    from fbl_cli.control.pd_lqr import PDLQR  # builds a linear model: only when asked for
    return PDLQR(spec, study, tables, ref, plant, limit, cache)


def reference_step_metrics(t: np.ndarray, y: np.ndarray, steps, start: float = 0.0,
                           duration: float | None = None) -> list:
    """StepMetrics of y for each step of the reference (from the previous target), up to the next step.

    With ``duration`` (the run's intended length), a hold the record stops short of (a runaway) is not
    settled: staying in the band to the end of the hold cannot be shown."""
    out, y0 = [], start
    for k, s in enumerate(steps):
        end = steps[k + 1].at if k + 1 < len(steps) else float(t[-1])
        if np.count_nonzero((t >= s.at) & (t <= end)) < 2:  # a run that stopped before this step: n/a
            nan = float("nan")
            out.append(StepMetrics(s.at, end, y0, s.target, 0.02, False, nan, False, nan, nan, nan, nan, nan))
        else:
            m = step_metrics(t, y, s.at, y0, s.target, end)
            intended = steps[k + 1].at if k + 1 < len(steps) else duration
            if intended is not None and t[-1] < intended - 1e-9 * max(1.0, abs(intended)):
                m = replace(m, settled=False, settling_time=float("nan"))
            out.append(m)
        y0 = s.target
    return out


def run_metrics(frame: pd.DataFrame, study: Study, pattern: str, tables: PoseTables,
                limit: float) -> dict[str, object]:
    """Step metrics of q per step, torque use, the branch check, deflection per flexible link.

    The applied torque's peak and RMS are ``peak_applied_torque`` and ``rms_applied_torque``: the
    torque the motor applies at the output, which also accelerates the rotor (in the plant), not
    the mechanism's driving torque that ``peak_torque`` names elsewhere. Deflection size per link as
    in every command (``metrics.deflection_size``: the worst node's time-weighted RMS).

    Vibration suppression is measured as the thesis measures it (Fig. 5.6, "suppressed after about 0.06 s"):
    ``step<k>_vibration_suppression_time_<link> [s]`` is the time from step k to when the link's oscillatory
    deflection (less its quasi-static part) at its most vibrating node stays inside the band
    (``residual_band`` of the step's peak deflection) to the end of the hold; ``vibration_suppression_time
    [s]`` is the coupler's (b), the worst of its steps, or the worst flexible link's when b is rigid; inf
    when one never stays inside (the clock no longer starts when q has settled).
    """
    t = frame["time [s]"].to_numpy(float)
    q = frame["motor_angle [rad]"].to_numpy(float)
    u = frame["applied_torque [N m]"].to_numpy(float)
    out: dict[str, object] = {}
    dt = 1.5 * float(np.max(np.diff(t))) if len(t) > 1 else 0.0  # a whole run ends within a sample of its end
    steps = reference_step_metrics(t, q, study.control.steps, duration=study.control.duration - dt)
    windows = []
    for k, m in enumerate(steps, start=1):
        out.update({f"step{k}_{key}": val for key, val in m.to_dict("rad").items()
                    if key.split(" [")[0] in ("rise_time", "settling_time", "overshoot", "steady_state_error",
                                              "settled", "risen")})
        intended = study.control.steps[k].at - dt if k < len(steps) else study.control.duration - dt
        windows.append((m.step_time, m.end_time, t[-1] >= intended - 1e-9))  # False: the record stops short
        if not windows[-1][2]:  # a runaway ends the record: what it reached is no overshoot or error of the step
            out[f"step{k}_overshoot [%]"] = out[f"step{k}_steady_state_error [rad]"] = math.nan
    out.update(load_metrics(t, u, "applied_torque", "N m"))  # the motor's, rotor included (the plant has it)
    command = frame["saturated_command [-]"].to_numpy(float)
    out["time_saturated [s]"] = saturation_time(t, command, limit) if study.control.command == "torque" else \
        saturation_time(t, command, study.motor.supply_voltage)
    out["torque_within_limit [-]"] = torque_within_limit(u, limit, 1e-9)
    theta2 = frame["coupler_angle [rad]"].to_numpy(float)
    expected = float(tables.at("coupler_angle", q[-1]))
    out["final_coupler_angle [rad]"] = float(theta2[-1])
    out["coupler_branch_error [rad]"] = float(theta2[-1] - expected)
    out["right_branch [-]"] = bool(abs(theta2[-1] - expected) <= BRANCH_TOLERANCE)
    flex = flexible_links(pattern)
    worst = {}  # link -> its worst step
    for link in LINK_NAMES:
        cols = [c for c in frame.columns if c.startswith(f"{link}_deflection_")]
        if not flex[link] or not cols:
            continue
        d = frame[cols].to_numpy(float)
        out.update(deflection_size(t, d, link))
        # vibration is the oscillatory part, the deflection less its quasi-static part (as in the sweep)
        wobble = d - quasi_static(t, d, quasi_static_cutoff(getattr(study.links, link), t))
        for k, (a, b, whole) in enumerate(windows, start=1):
            w = (t >= a) & (t <= b)
            if np.count_nonzero(w) < 2 or not whole:  # the run stopped before
                out[f"step{k}_vibration_suppression_time_{link} [s]"] = math.nan
                worst[link] = math.inf
                continue
            node = np.argmax(np.max(np.abs(wobble[w]), axis=0))  # the node that vibrates most here
            band = study.residual_band * float(np.max(np.abs(d[w])))  # of the move's peak deflection
            s = vibration_suppression_time(t[w], wobble[w, node], a, band)  # from the step, as the thesis
            key = f"step{k}_vibration_suppression_time_{link} [s]"
            out[key] = s.time
            worst[link] = max(worst.get(link, 0.0), s.time if s.settled else math.inf)
    out["vibration_suppression_time [s]"] = worst["b"] if "b" in worst else max(worst.values(), default=0.0)
    out["meets_thesis_targets [-]"] = meets_targets(out, len(steps))
    return out


def design_metrics(design: dict) -> dict[str, object]:
    """Summary columns of a linear design (PD-LQR): orders, the reduction's bound, closed-loop poles."""
    if "closed_loop_poles_full" not in design:
        return {}
    full = np.asarray(design["closed_loop_poles_full"], complex)
    return {"reduced_order [-]": design["reduced_order"], "unstable_states_kept [-]": design["unstable_order"],
            "reduction_error_bound [-]": design["error_bound"],
            "linear_closed_loop_max_real_pole [1/s]": float(np.max(full.real)),
            "linear_closed_loop_stable [-]": bool(design["regulator_stable_on_full_model"])}


def meets_targets(m: dict[str, object], steps: int) -> bool:
    """Rise, settling and overshoot on every step within the thesis's figures, on the right branch,
    torque within the limit and vibration suppressed in time."""
    ok = bool(m["right_branch [-]"]) and bool(m["torque_within_limit [-]"])
    for k in range(1, steps + 1):
        rise, settle = m[f"step{k}_rise_time [s]"], m[f"step{k}_settling_time [s]"]
        ok &= bool(m[f"step{k}_settled [-]"]) and rise <= THESIS_TARGETS["rise_time [s]"]
        ok &= settle <= THESIS_TARGETS["settling_time [s]"]
        ok &= m[f"step{k}_overshoot [%]"] <= THESIS_TARGETS["overshoot [%]"]
    return bool(ok and m["vibration_suppression_time [s]"] <= THESIS_TARGETS["vibration_suppression_time [s]"])


def run_control(study: Study, pattern: str | None = None, names: list[str] | None = None,
                progress: Callable[[str, float], None] | None = None, margins: bool = True,
                runner=None) -> ControlResult:
    """Run the study's controllers (all, or those named) closed loop on the pattern's plant, as ``fbl control``.

    Each controller is a sampled loop on the nonlinear flexible six-bar with the motor (its
    electrical filter, gearbox, torque limit and rotor), judged against the thesis's targets
    (rise 0.1 s, settling 0.2 s, no overshoot) and for the assembly branch it ends on.

    Parameters
    ----------
    study : Study
        A six-bar study with a ``control:`` block (steps, sample time, controllers), or a generic one
        (``control.generic.run_generic_control``: its links' ``flexible`` is the pattern).
    pattern : str, optional
        Rigid/flexible pattern of the six-bar plant (default: the study's).
    names : list of str, optional
        The controllers to run (default: all of the study's, in order).
    progress : callable, optional
        Called with (controller name, simulated time [s]) as each run advances (with ``runner``: once, at
        the end of each run).
    margins : bool, optional
        Analyse every loop linearly at the poses along the move (``control.loop_analysis``; default True).
    runner : callable, optional
        ``sweep.executors.open_runner``'s ``(tasks, on_result)``: the controllers, each built here once, run as
        tasks on its worker pool (``control.tasks``, the PD-LQR ones first) while a thread here analyses each loop
        as its run comes back (``control.loop_queue``): the same numbers as the serial run. Default: one after
        another here, then the analysis.

    Returns
    -------
    ControlResult
        ``success`` (every controller could be run and was judged), ``meets_targets`` (every one ok and
        within the thesis's targets), ``message``, ``runs`` (each with its time series, metrics and
        ``status``: ok, degraded, failed or error, with its ``reason``; ``control.status``), ``bounds``
        (the minimum-time move), ``plant`` (what ``control.plant`` changed: nominal and plant values) and
        ``to_frame()``: a row per controller, the columns of ``control_summary.csv``.

    The controllers are always built from the nominal study; the plant from the study with
    ``control.plant`` applied (fields by value or factor, payloads, delays, quantisation, torque constant).

    Raises
    ------
    ControlError
        The study cannot be controlled as asked (an unknown controller name, a ``control.plant`` entry that
        cannot be applied, a generic study's control block that names what it cannot run).

    Examples
    --------
    >>> from fbl_cli import load_study
    >>> result = run_control(load_study("studies/thesis.yaml"), names=["designed"])
    >>> row = result.to_frame().iloc[0]
    >>> row["status"], bool(row["step1_rise_time [s]"] <= 0.1)
    ('ok', True)
    """
    specs = study.control.controllers
    if names:
        known = {c.name for c in specs}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ControlError(f"--controller: no controller named {', '.join(unknown)} in the study; "
                               f"it has {', '.join(sorted(known))}")
        specs = [c for c in specs if c.name in names]
    if study.links is None:  # a generic study: its driven joint and named sensors (control.generic)
        from fbl_cli.control.generic import run_generic_control

        return run_generic_control(study, names, progress, margins, runner)
    pattern = pattern or study.pattern
    try:
        real = plant_study(study)  # the plant's study: the nominal one with control.plant.fields applied
    except PlantError as exc:
        raise ControlError(str(exc)) from None
    cfg = study.control
    limit = Actuator(study.motor, cfg.command, cfg.command_filter).limit
    setup = NominalSetup.of(study, pattern)
    check_controllers(study, specs, setup.plant.built)
    plant = setup.plant_for(cfg.plant, real)
    built = {spec.name: prebuilt(setup, spec) for spec in specs}  # each design made once, here
    # the analysis of each loop as its run ends
    from fbl_cli.control.loop_queue import LoopQueue

    loops = LoopQueue(setup, built, plant, real, background=runner is not None) if margins else None
    if runner is not None:  # each controller a task on the worker pool (control.tasks), longest first
        from fbl_cli.control.tasks import run_tasks

        runs = run_tasks(study, pattern, [s.name for s in specs], runner, progress, setup.tables,
                         {n: copy.deepcopy(c) for n, c in built.items()}, None if loops is None else loops.add)
    else:  # one after another here, then the analysis
        runs = [run_controller(setup, spec, real, plant, cfg.plant, progress, copy.deepcopy(built[spec.name]))
                for spec in specs]
    analysis = loops.result(runs) if margins else None
    return ControlResult(pattern, limit, study.motor.torque_limit_at, runs, move_bounds(study, setup.tables),
                         plant_record(study), analysis)


def prebuilt(setup: NominalSetup, spec):
    """The controller of ``spec`` built on the nominal study, or None when its design raises (its run then says
    why: ``run_controller`` builds it again)."""
    try:
        return setup.controller(spec)
    except ControlError:
        raise
    except Exception:  # noqa: BLE001  a design that cannot be made is that controller's run's error
        return None


@dataclass
class NominalSetup:
    """What every controller is built from, once: the nominal study's plant, rigid tables, torque limit and the
    PD-LQR designs shared by controllers of one design point (``designs``)."""

    study: Study
    pattern: str
    plant: object  # control.plant.Plant, the nominal one
    tables: PoseTables
    limit: float  # the model's torque limit at the output [N m], for the designs
    designs: dict = field(default_factory=dict)
    plants: dict = field(default_factory=dict)  # perturbed plants built so far (plant_for)

    @classmethod
    def of(cls, study: Study, pattern: str, tables: PoseTables | None = None) -> NominalSetup:
        """Build it (``tables``: the study's rigid tables when already made, e.g. by the process that sent a task)."""
        cfg = study.control
        return cls(study, pattern, build_plant(study, pattern), tables if tables is not None else pose_tables(study),
                   Actuator(study.motor, cfg.command, cfg.command_filter).limit)

    def plant_for(self, spec: PlantPerturbation, real: Study):
        """The plant of ``real`` (the study with ``spec.fields`` applied) with ``spec.payloads`` and the study's
        ``control.disturbance``: the nominal plant when none of them changes anything."""
        payloads = tuple((p.link, p.at, p.mass) for p in spec.payloads)
        disturbed = self.study.control.disturbance is not None
        if real is self.study and not payloads and not disturbed:
            return self.plant
        key = (real.model_dump_json(), payloads)
        if key not in self.plants:
            self.plants.clear()  # one perturbed plant at a time: a case's plant is rarely met again
            self.plants[key] = build_plant(real, self.pattern, payloads)
            if disturbed:
                from fbl_cli.control.disturbance import add_disturbance

                add_disturbance(self.plants[key].built, self.study)
        return self.plants[key]

    def controller(self, spec):
        """The controller of ``spec`` built on the nominal study (sample time defaulted to the integrator step)."""
        return _controller(with_sample_time(spec, self.study), self.study, self.tables, self.plant, self.limit,
                           self.designs)


def with_sample_time(spec, study: Study):
    """``spec`` with its sample time, the integrator step when it gives none."""
    return spec if spec.sample_time is not None else spec.model_copy(update={"sample_time": study.integrator.step})


def run_controller(setup: NominalSetup, spec, real: Study, plant, perturbation: PlantPerturbation,
                   progress: Callable[[str, float], None] | None = None, ctl=None) -> ControllerRun:
    """One controller closed loop on ``plant`` (built from ``real``, with ``perturbation``'s payloads and loop
    imperfections), judged on the nominal study's steps and targets; ``ctl``: the controller already built on
    the nominal study (default: built here, ``setup.controller``). A design that raises is that run's error."""
    study, cfg = setup.study, setup.study.control
    spec = with_sample_time(spec, study)
    wall = time.perf_counter()
    actuator = Actuator(real.motor, cfg.command, cfg.command_filter)  # the plant's motor
    try:
        ctl = ctl if ctl is not None else setup.controller(spec)
    except ControlError:
        raise
    except Exception as exc:  # a design that cannot be made is that controller's failure
        return ControllerRun(spec.name, spec.type, False, f"design: {exc}", status="error", reason=f"design: {exc}")
    ref = step_reference(cfg.steps)
    res = simulate_closed_loop(plant, ctl, actuator, lambda t: float(ref.evaluate(float(t))[0]), cfg.duration,
                               SolverOptions.of(study.integrator), noise=cfg.noise,
                               seed=cfg.seed, bounds={"motor_angle": RUNAWAY},
                               progress=None if progress is None else (lambda t, n=spec.name: progress(n, t)),
                               imperfections=LoopImperfections.of(perturbation))
    frame = res.to_frame(plant)
    frame.insert(2, "coupler_angle_reference [rad]", setup.tables.at("coupler_angle", frame["reference [rad]"]))
    design = getattr(ctl, "design", {})
    # a run that ran away still has its metrics up to there (n/a where the record stops short)
    metrics = run_metrics(frame, study, setup.pattern, setup.tables, setup.limit)
    if hasattr(ctl, "move_time"):
        metrics["shaped_move_time [s]"] = ctl.move_time
    metrics.update(estimate_metrics(ctl))  # the designed controller's gain_window: as it froze it
    metrics.update(design_metrics(design))
    if cfg.disturbance is not None:
        from fbl_cli.control.disturbance import disturbance_metrics

        metrics.update(disturbance_metrics(frame["time [s]"].to_numpy(float), frame["motor_angle [rad]"].to_numpy(float),
                                           study))
    status, reason = judge(res.success, res.message, frame, metrics, cfg.steps, cfg.duration, setup.limit)
    message = "; ".join([res.message] + list(design.get("warnings", []))  # e.g. a channel not represented
                        + estimate_warnings(ctl))
    rest = (res.trajectory.q[-1].copy(), float(res.trajectory.u[-1, 0])) if res.success else None
    return ControllerRun(spec.name, spec.type, res.success, message, frame, metrics, design,
                         time.perf_counter() - wall, status, "" if status == "ok" else reason, rest)


def move_bounds(study: Study, tables: PoseTables) -> dict[str, float]:
    """The fastest first move the motor allows (rigid bang-bang, ``minimum_time_move``, rotor included)
    under both readings of the torque limit: at the output, and at the motor shaft through the gear."""
    target = study.control.steps[0].target
    m = study.motor
    table = tables if abs(target) <= tables.q_max else None  # beyond the table: tabulate the move's own
    out = {}
    for reading, limit in (("output", m.torque_limit), ("motor_shaft", m.torque_limit * m.gear_ratio * m.gear_efficiency)):
        bb = minimum_time_move(study, 0.0, target, limit, table=table) if target != 0.0 else None
        out[f"minimum_time_arrival_{reading}_reading [s]"] = bb.arrival_time if bb and bb.success else math.inf
        out[f"minimum_time_rise_{reading}_reading [s]"] = bb.rise_time if bb and bb.success else math.inf
    return out
