"""Inverse dynamics of one configuration: the motor angle follows the reference, the torque is recorded."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from fbl_cli import multibody as mb
from fbl_cli.mechanism import BuiltModel, build
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Link, Study
from fbl_cli.schema.sixbar import COARSE_STEPS_PER_MOVE
from fbl_cli.dynamics.history import MotionHistory, motion_history
from fbl_cli.dynamics.metrics import (deflection_dwell, deflection_size, load_metrics, overall_deflection,
                                      quasi_static, tail_rate)
from fbl_cli.dynamics.trim import trim_at


@dataclass
class InverseDynamicsResult:
    """Time series and headline metrics of one inverse-dynamics run."""

    success: bool
    message: str
    pattern: str
    frame: pd.DataFrame
    metrics: dict[str, float] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)
    frequencies: dict[str, mb.Modes | None] = field(default_factory=dict)  # "home"/"target" -> modes, drivers held
    history: MotionHistory | None = None  # coordinates every k-th sample, for animations
    phases: dict[str, float] = field(default_factory=dict)  # wall time [s] of build, trim, integration, metrics, modes

    def to_frame(self) -> pd.DataFrame:
        return self.frame


def column_name(frame: pd.DataFrame, name: str) -> str:
    """The full header ('driving_torque [N m]') of the column whose name, without its unit, is ``name``."""
    return next(c for c in frame.columns.tolist() if c.split(" [")[0] == name)


def column_block(frame: pd.DataFrame, names: list[str]) -> np.ndarray:
    """The columns named ``names`` (without their units), side by side (T, len(names)), as floats; the headers
    looked up once (a link's deflection sensors are many columns of a wide frame)."""
    headers: dict[str, str] = {}
    for c in frame.columns.tolist():
        headers.setdefault(c.split(" [")[0], c)  # the first of a name, as ``column_name`` finds it
    return np.column_stack([frame[headers[n]].to_numpy(float) for n in names])


def column_values(frame: pd.DataFrame, name: str) -> np.ndarray:
    """The values of the column named ``name`` (without its unit), as floats."""
    return frame[column_name(frame, name)].to_numpy(float)


def reference_column(built: BuiltModel) -> str:
    """Name and unit of the reference's column: the six-bar's motor angle, or a generic driver's coordinate."""
    if built.pattern or built.driver is None:
        return "motor_angle_reference [rad]"
    slide = built.driver in {d.name for d in built.model.drivers
                             if d.joint in {p.name for p in built.model.prismatics}}
    return "driver_reference [m]" if slide else "driver_reference [rad]"


def dwell_windows(reference: Reference) -> list[tuple[float, float]]:
    """The hold after each move: from the end of its motion to the start of the next move (or the end).

    For a table reference, the final stretch where the table's angle no longer changes.
    """
    if reference.moves:
        return [(m.motion_end, m.end) for m in reference.moves]
    if reference.spline is not None:  # a table: its final stretch at a constant angle
        t = reference.spline.x
        angle = reference.spline(t)
        moving = np.nonzero(np.abs(angle - angle[-1]) > 1e-12 * max(1.0, np.max(np.abs(angle))))[0]
        start = t[moving[-1] + 1] if len(moving) else t[0]
        return [(float(start), float(t[-1]))]
    return [(reference.end_time, reference.end_time)]


# The quasi-static part of a link's deflection is its content below this fraction of the link's
# first bending frequency: a mode forced at f responds 1/(1 - (f/f1)^2) times its static
# deflection, within 1 % of it for f <= f1/10, so content up to there is static bending.
QUASI_STATIC_FRACTION = 0.1
# A hold has settled as a mechanism when, over its last tenth, the coupler angle changes at a
# mean rate of at most 1 mrad/s and the r1 tension at most 1 N/s (for the thesis coupler, 1 N at
# its middle is 0.22 um of static bending); faster means the mechanism is still moving.
SETTLE_TAIL = 0.1
COUPLER_RATE_TOL = 1e-3  # [rad/s]
R1_TENSION_RATE_TOL = 1.0  # [N/s]


def first_bending_frequency(link: Link) -> float:
    """First bending frequency [Hz] of the link alone, pinned at both ends (Euler-Bernoulli, uniform)."""
    length = link.centre_line_length()
    return float(np.pi / (2.0 * length ** 2) * np.sqrt(link.flexural_rigidity() * length / link.link_mass()))


def quasi_static_cutoff(link: Link, t: np.ndarray) -> float:
    """Cutoff [Hz] between a link's quasi-static and oscillatory deflection: a tenth of its first
    bending frequency, at most half the Nyquist frequency of the record's median step.

    At the cap the oscillatory part holds only what the samples resolve between the cap and
    Nyquist: a bending mode above Nyquist shows aliased there, if the integrator kept it at all.
    """
    nyquist = 0.5 / float(np.median(np.diff(t))) if len(t) > 1 else np.inf
    return float(min(QUASI_STATIC_FRACTION * first_bending_frequency(link), 0.5 * nyquist))


def mechanism_settling(frame: pd.DataFrame, windows: list[tuple[float, float]]) -> dict[str, float]:
    """Whether each hold has settled as a mechanism, from the coupler angle and the r1 tension.

    Per hold k (1-based): ``hold_k_coupler_creep_rate [rad/s]`` and ``hold_k_r1_tension_rate [N/s]``,
    the mean |rate| over the hold's last tenth (nan under two samples), and ``hold_k_settled [-]``:
    1 if both are within COUPLER_RATE_TOL and R1_TENSION_RATE_TOL, 0 if not, nan if not computable.
    Overall: ``hold_settled [-]`` (0 if any hold has not settled, 1 if all have, nan if none could
    be judged) and the largest of each rate over the holds.
    """
    t, angle = column_values(frame, "time"), column_values(frame, "coupler_angle")
    tension = column_values(frame, "r1_spring_tension")
    out: dict[str, float] = {}
    flags, angle_rates, tension_rates = [], [], []
    for k, (a, b) in enumerate(windows, start=1):
        ra, rt = tail_rate(t, angle, a, b, SETTLE_TAIL), tail_rate(t, tension, a, b, SETTLE_TAIL)
        judged = np.isfinite(ra) and np.isfinite(rt)
        flag = float(ra <= COUPLER_RATE_TOL and rt <= R1_TENSION_RATE_TOL) if judged else np.nan
        out.update({f"hold_{k}_settled [-]": flag, f"hold_{k}_coupler_creep_rate [rad/s]": ra,
                    f"hold_{k}_r1_tension_rate [N/s]": rt})
        if judged:
            flags.append(flag)
            angle_rates.append(ra)
            tension_rates.append(rt)
    out["hold_settled [-]"] = float(min(flags)) if flags else np.nan
    out["coupler_creep_rate [rad/s]"] = max(angle_rates, default=np.nan)
    out["r1_tension_rate [N/s]"] = max(tension_rates, default=np.nan)
    return out


def shortest_move(reference: Reference) -> float:
    """Duration of the reference's shortest smooth move [s]; for a table, the span over which it moves.

    The end time when nothing moves (only steps, or a constant table).
    """
    if reference.moves:
        moves = [m.duration for m in reference.moves if m.profile != "step" and m.duration > 0]
        return min(moves) if moves else reference.end_time
    if reference.spline is not None:
        t = reference.spline.x
        angle = reference.spline(t)
        moving = np.nonzero(np.abs(np.diff(angle)) > 1e-12 * max(1.0, np.max(np.abs(angle))))[0]
        return float(t[moving[-1] + 1] - t[moving[0]]) if len(moving) else reference.end_time
    return reference.end_time


def coarse_step(reference: Reference, largest_step: float) -> str:
    """A warning when fewer than COARSE_STEPS_PER_MOVE steps of ``largest_step`` cover the shortest move, else ''."""
    move = shortest_move(reference)
    if largest_step <= 0 or move / largest_step >= COARSE_STEPS_PER_MOVE:
        return ""
    return (f"coarse step: {largest_step:.3g} s covers the shortest move ({move:.3g} s) in "
            f"{move / largest_step:.0f} steps, fewer than {COARSE_STEPS_PER_MOVE}: the driving load is not resolved")


def inverse_metrics(frame: pd.DataFrame, built: BuiltModel, reference: Reference, study: Study) -> dict[str, float]:
    """``motion_metrics`` of an inverse-dynamics run of ``built`` (its deflection sensors, its moving mass)."""
    return motion_metrics(frame, built.deflection_sensors, built.moving_mass, reference, study)


def motion_metrics(frame: pd.DataFrame, deflection_sensors: dict[str, list[str]], moving_mass: float,
                   reference: Reference, study: Study) -> dict[str, float]:
    """The metrics of a driven run, from its time series (``fbl_cli.dynamics.metrics`` defines each).

    Peak and RMS driving torque (or force); per link with deflection sensors its size (peak, RMS of
    the worst node) and, over the holds (``dwell_windows``), the residual vibration (peak of the
    oscillatory part), the quasi-static drift (range of the quasi-static part, below
    ``quasi_static_cutoff``) and the settling time (within ``study.residual_band`` of the link's
    peak); the worst link of each; for the six-bar, whether each hold has settled as a mechanism.
    The sweep's summary takes these as they are (``sweep.worker.configuration_metrics``).
    """
    t = column_values(frame, "time")
    out = {"moving_mass [kg]": float(moving_mass)}
    names = {c.split(" [")[0] for c in frame.columns}
    if "driving_torque" in names:
        out.update(load_metrics(t, column_values(frame, "driving_torque"), "torque", "N m"))
    if "driving_force" in names:  # a generic mechanism driven along a prismatic joint
        out.update(load_metrics(t, column_values(frame, "driving_force"), "force", "N"))
    windows = dwell_windows(reference)
    per_link = {}
    for link, sensor_names in deflection_sensors.items():
        defl = column_block(frame, sensor_names)
        slow = quasi_static(t, defl, quasi_static_cutoff(study.link(link), t))
        per_link[link] = {**deflection_size(t, defl, link),
                          **deflection_dwell(t, defl, slow, windows, study.residual_band, link)}
        out.update(per_link[link])
    out.update(overall_deflection(per_link))
    if {"coupler_angle", "r1_spring_tension"} <= names:
        out.update(mechanism_settling(frame, windows))
    return out


def _frequencies_at(model: mb.Model, q: np.ndarray, t: float) -> mb.Modes | None:
    """Every mode with the drivers held (stability needs all poles), after polishing q to equilibrium;
    None if that fails."""
    eqm = mb.equilibrium(model, q, t=t)
    return mb.modes(mb.linearize(model, eqm)) if eqm.success else None


def run_inverse_dynamics(study: Study, pattern: str | None = None, reference: Reference | None = None,
                         progress: Callable[[float], None] | None = None,
                         mode_count: int = 0,
                         series_ready: Callable[[InverseDynamicsResult], None] | None = None) -> InverseDynamicsResult:
    """Start from static equilibrium at the reference's start, then follow the reference to its end.

    With ``mode_count`` > 0 the result's ``frequencies`` holds the modes (drivers held) at the
    home pose (the start) and at the target pose (the end of the first move's hold, polished to
    static equilibrium there; None if it could not be). ``series_ready``: called once the run has
    succeeded with its time series alone (a result without metrics, history or modes, its frame the
    final result's), before those are computed: e.g. to start drawing it meanwhile.
    """
    ref = reference or Reference.from_schema(study.reference)
    clock = time.perf_counter()
    phases = {}

    def lap(name: str) -> None:  # the wall time since the last lap, as phase ``name``
        nonlocal clock
        now = time.perf_counter()
        phases[name] = phases.get(name, 0.0) + now - clock
        clock = now

    built = build(study, pattern, reference=ref)
    model = built.model
    pattern = built.pattern
    empty = pd.DataFrame()
    lap("build")
    try:
        first = ref.evaluate(0.0)[0]  # a step at t = 0 starts the run at its target
        if study.links is not None and first != 0.0:
            # start pose away from home: reach it quasi-statically, then polish in this model
            _, near = trim_at(study, pattern, first)
            start = mb.equilibrium(model, near.q, t=0.0) if near.success else near
        else:
            start = mb.equilibrium(model, t=0.0)
    except mb.AssemblyError as exc:
        return InverseDynamicsResult(False, str(exc), pattern, empty)
    if not start.success:
        return InverseDynamicsResult(False, f"initial static equilibrium: {start.message}", pattern, empty)
    lap("trim")
    res = mb.simulate(model, ref.end_time, q0=start.q, options=mb.SolverOptions.of(study.integrator),
                      progress=progress)
    lap("integration")
    frame = res.to_frame(model, built.sensors)
    frame.insert(1, reference_column(built), ref.evaluate(res.t)[0])
    if res.success and series_ready is not None:
        series_ready(InverseDynamicsResult(True, res.message, pattern, frame))
    warning = coarse_step(ref, res.stats.largest_step)
    stats = {"bodies": model.n_bodies, "coordinates": model.n_coordinates, "constraints": model.n_constraints,
             "steps": res.stats.steps, "newton_iterations": res.stats.iterations,
             "factorizations": res.stats.factorizations,
             "max_constraint_residual [m]": res.stats.max_constraint_residual,
             "largest_step [s]": res.stats.largest_step, "coarse_step": bool(warning)}
    message = f"{res.message}; warning: {warning}" if warning else res.message
    metrics = inverse_metrics(frame, built, ref, study) if res.success else {}
    history = motion_history(built, res.t, res.q, frame)
    lap("metrics")  # the time series, its metrics and the stored coordinates
    freqs = {}
    if mode_count and res.success:
        freqs["home"] = _frequencies_at(model, start.q, 0.0)
        moves = ref.moves
        t_target = moves[0].end if moves else ref.end_time
        k = int(np.argmin(np.abs(res.t - t_target)))
        freqs["target"] = _frequencies_at(model, res.q[k], float(res.t[k]))
    lap("modes")
    return InverseDynamicsResult(res.success, message, pattern, frame, metrics, stats, freqs, history, phases)
