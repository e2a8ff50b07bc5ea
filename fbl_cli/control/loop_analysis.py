"""Linear analysis of each sampled loop as it is run (issue 14 item 3): poles, margins, Ms, Bode of L, S, T.

At each pose (a trim along the move) the released plant is linearised (``dynamics.trim.operating_point``,
rotor included), the motor's torque low-pass appended (x' = (u - T)/tau, the plant driven by the torque
constant factor times T) and the whole discretised exactly for the zero-order-held command at the
controller's sample time. The controller is its own ``linear_form(q)`` (written by each controller from
the filters and gains its ``update`` uses). Delays sit at the plant input as a scalar FIR on the command:
a measurement delay d = (m + f) Ts of every channel is what the loop does, the linear interpolation
(1 - f) y[k - m] + f y[k - m - 1] between samples (``closed_loop._Loop.measure``), and in a linear loop a
common scalar filter commutes to the input; a computation delay is z^-1.

Conventions
-----------
- Loop gain broken at the plant input (the torque command): L(z) = -W(z) K(z) P(z), W the delays' FIR,
  so the loop is stable when 1 + L has no zero outside the unit circle; S = 1/(1 + L), T = L/(1 + L).
- Stability from the eigenvalues of the sampled closed loop (spectral radius < 1). The plant is unstable
  in the open loop (one real pole at every pose, two at the toggle), so margins are not read off a Bode
  plot: a gain k (phase e^-j phi) changes stability only where a closed-loop pole crosses the unit circle,
  i.e. where k L = -1 (e^-j phi L = -1) on it. The critical gains are 1/|L| where L is real and negative
  (including z = 1 and z = -1), the critical phases arg L + pi where |L| = 1; the gain margins are the
  nearest critical gains above and below 1 [dB] (the lower one exists because the open loop is unstable),
  the phase margin the smallest critical phase in magnitude. This needs no encirclement count; the
  count Z = N + P is what the eigenvalues give directly.
- Delay margin [s]: the smallest added measurement delay (modelled as the loop applies it) that makes the
  sampled closed loop unstable, by eigenvalues: every whole number of samples up to ``DELAY_CAP``, then
  bisection inside the first unstable sample. ``phase_delay_margin [s]`` is the classical
  min over crossovers of phase lag budget / crossover frequency (an exact delay e^-j w d).
- A loop unstable at a pose is ``stable`` False, its margins and delay margin 0 and Ms inf (S is not
  bounded); a margin with no crossing is inf (no limit in that direction).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from fbl_cli.control.lti import Discrete

DELAY_CAP = 0.05  # [s] the delay margin search stops here (reported as at least this)
BISECTIONS = 12  # inside the first unstable sample: Ts / 2^12 resolution
GRID = 700  # frequencies of the Bode data, log-spaced from OMEGA_MIN to the Nyquist frequency
OMEGA_MIN = 0.1  # [rad/s]


@dataclass(frozen=True)
class SampledPlant:
    """The plant at a pose, discrete at the sample time: command held -> measured outputs at the samples."""

    plant: Discrete  # inputs: the torque command [N m]; outputs: ``outputs`` (SI units)
    outputs: tuple[str, ...]
    sample_time: float  # [s]
    angle: float  # [rad] the pose's motor angle
    continuous_unstable: np.ndarray  # poles of the released plant with Re > 0 [1/s]

    def rows(self, names: tuple[str, ...]) -> Discrete:
        """The plant with only the outputs ``names``, in that order."""
        idx = [self.outputs.index(n) for n in names]
        p = self.plant
        return Discrete(p.A, p.B, p.C[idx], p.D[idx])


def sampled_plant(A: np.ndarray, B: np.ndarray, C: np.ndarray, sample_time: float, filter_time: float = 0.0,
                  torque_factor: float = 1.0, outputs: tuple[str, ...] = (), angle: float = 0.0) -> SampledPlant:
    """A continuous plant x' = A x + B T, y = C x with the torque low-pass T' = (u - T)/filter_time in front
    (none for 0) and the torque-constant factor on T, discretised exactly for a held command u."""
    from fbl_cli.control.reduction import zoh_matrices

    A, B, C = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C))
    n = A.shape[0]
    poles = np.linalg.eigvals(A)
    if filter_time > 0:
        Aa = np.block([[A, torque_factor * B], [np.zeros((1, n)), -np.ones((1, 1)) / filter_time]])
        Ba = np.vstack([np.zeros((n, 1)), np.ones((1, 1)) / filter_time])
        Ca = np.hstack([C, np.zeros((C.shape[0], 1))])
    else:
        Aa, Ba, Ca = A, torque_factor * B, C
    Ad, Bd = zoh_matrices(Aa, Ba, sample_time)
    names = outputs or tuple(f"y{k}" for k in range(C.shape[0]))
    return SampledPlant(Discrete(Ad, Bd, Ca, np.zeros((Ca.shape[0], 1))), names, sample_time, angle,
                        np.sort_complex(poles[poles.real > 0]))


def delay_weights(delay: float, sample_time: float) -> np.ndarray:
    """FIR w (w[i] on u[k - i]) of a delay as the loop applies it: (1 - f) at m, f at m + 1, d = (m + f) Ts."""
    x = delay / sample_time
    m = math.floor(x + 1e-12)
    f = max(x - m, 0.0)
    w = np.zeros(m + 2)
    w[m], w[m + 1] = 1 - f, f
    return np.trim_zeros(w, "b") if f == 0 else w


def loop_delays(measurement_delay: float, computation_delay: bool, sample_time: float) -> np.ndarray:
    """The loop's own delays as one FIR on the command."""
    w = delay_weights(measurement_delay, sample_time)
    return np.concatenate([[0.0], w]) if computation_delay else w


def closed_loop_matrix(plant: Discrete, controller: Discrete, weights: np.ndarray) -> np.ndarray:
    """Phi of the sampled loop: plant x, controller s, the command's past values u[k-1..k-L];
    u = C_k s + D_k C_p x, u_c = sum w_i u[k-i], x+ = A x + B u_c, s+ = A_k s + B_k C_p x."""
    n, nk, L = plant.n_states, controller.n_states, len(weights) - 1
    Gx, Gs = controller.D @ plant.C, controller.C  # u = Gx x + Gs s (1 row)
    w0, B = weights[0], plant.B
    N = n + nk + L
    Phi = np.zeros((N, N))
    Phi[:n, :n] = plant.A + w0 * B @ Gx
    Phi[:n, n:n + nk] = w0 * B @ Gs
    for i in range(1, L + 1):
        Phi[:n, n + nk + i - 1] = weights[i] * B[:, 0]
    Phi[n:n + nk, :n] = controller.B @ plant.C
    Phi[n:n + nk, n:n + nk] = controller.A
    if L:
        Phi[n + nk, :n], Phi[n + nk, n:n + nk] = Gx[0], Gs[0]
        for i in range(1, L):
            Phi[n + nk + i, n + nk + i - 1] = 1.0
    return Phi


def spectral_radius(Phi: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(Phi)))) if Phi.size else 0.0


def _fir(weights: np.ndarray, z: np.ndarray) -> np.ndarray:
    return np.polyval(weights[::-1], 1 / z)  # sum w_i z^-i


def loop_gain(plant: Discrete, controller: Discrete, weights: np.ndarray, z: np.ndarray) -> np.ndarray:
    """L(z) = -W(z) K(z) P(z) at each z (complex array)."""
    P = plant.response(z)  # (nz, p, 1)
    K = controller.response(z)  # (nz, 1, p)
    return -_fir(weights, z) * (K @ P)[:, 0, 0]


def _crossings(f, omega: np.ndarray, values: np.ndarray) -> list[float]:
    """Roots of the real function f between grid points where ``values`` (f on the grid) changes sign."""
    out = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        out.append(brentq(f, omega[i], omega[i + 1], xtol=1e-12 * omega[i + 1], rtol=1e-12))
    return out


def _wrap(phi: float) -> float:
    return float((phi + math.pi) % (2 * math.pi) - math.pi)


@dataclass
class LoopMargins:
    """One controller's loop at one pose: stability, margins, Ms and the Bode data (see the module's
    conventions). Frequencies in rad/s, margins in dB / rad / s."""

    controller: str
    pose: str
    angle: float  # [rad]
    stable: bool
    spectral_radius: float  # [-] of the sampled closed loop
    closed_loop_poles: np.ndarray  # s = ln z / Ts of the slowest (largest |z|) poles [1/s]
    open_loop_unstable: int  # plant + controller poles outside the unit circle
    gain_margin_upper: float  # [dB] (inf: none; nan: not defined, the closed loop is unstable, see margin_note)
    gain_margin_lower: float  # [dB] (-inf: none; the gain may go to zero)
    phase_margin: float  # [rad] signed, smallest in magnitude (inf: no gain crossover)
    crossover_frequency: float  # [rad/s] where that phase margin is read (nan-free: 0 when none)
    delay_margin: float  # [s] by eigenvalues (DELAY_CAP: at least that)
    phase_delay_margin: float  # [s] classical, exact delay e^-jwd (inf: no crossover)
    peak_sensitivity: float  # Ms [-] (inf when unstable)
    peak_sensitivity_frequency: float  # [rad/s]
    margin_note: str = ""  # why the margins are not defined (an unstable closed loop), or empty
    omega: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    L: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, complex))

    @property
    def delay_margin_capped(self) -> bool:
        return self.stable and self.delay_margin >= DELAY_CAP

    def row(self) -> dict[str, object]:
        """loop_margins.csv's row: a margin that is not defined (an unstable loop) is empty, ``margin_note`` says why."""
        slow = self.closed_loop_poles[:4]
        row = {"controller": self.controller, "pose": self.pose, "motor_angle [rad]": self.angle,
                "stable [-]": self.stable, "spectral_radius [-]": self.spectral_radius,
                "open_loop_unstable_poles [-]": self.open_loop_unstable,
                "gain_margin_upper [dB]": self.gain_margin_upper, "gain_margin_lower [dB]": self.gain_margin_lower,
                "phase_margin [deg]": math.degrees(self.phase_margin) if math.isfinite(self.phase_margin)
                else self.phase_margin,
                "crossover_frequency [rad/s]": self.crossover_frequency,
                "delay_margin [s]": self.delay_margin, "delay_margin_at_least [-]": self.delay_margin_capped,
                "phase_delay_margin [s]": self.phase_delay_margin,
                "peak_sensitivity [-]": self.peak_sensitivity,
                "peak_sensitivity_frequency [rad/s]": self.peak_sensitivity_frequency,
                "slowest_closed_loop_poles [1/s]": " ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in slow),
                "margin_note": self.margin_note}
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}


def unstable_note(count: int) -> str:
    """``margin_note`` of an unstable closed loop with ``count`` poles on or outside the unit circle (s = ln z / Ts
    in the closed right half plane)."""
    return f"not defined: closed loop unstable ({count} RHP pole{'s' if count != 1 else ''})"


def frequency_grid(sample_time: float) -> np.ndarray:
    """The Bode grid [rad/s]: ``GRID`` log-spaced points from ``OMEGA_MIN`` to just below the Nyquist frequency."""
    nyquist = math.pi / sample_time
    omega = np.logspace(math.log10(OMEGA_MIN), math.log10(nyquist), GRID)
    omega[-1] = nyquist * (1 - 1e-9)
    return omega


def analyse(plant: SampledPlant, controller: Discrete, weights: np.ndarray, name: str = "",
            pose: str = "", plant_response: np.ndarray | None = None) -> LoopMargins:
    """Margins of one sampled loop (``plant`` with the controller's measured outputs, ``weights`` the
    loop's own delays as an FIR on the command); see the module's conventions. ``plant_response``: the
    plant's response on ``frequency_grid`` if already computed (shared by the controllers at a pose)."""
    Ts = plant.sample_time
    P = plant.plant
    Phi = closed_loop_matrix(P, controller, weights)
    z_cl = np.linalg.eigvals(Phi)
    radius = float(np.max(np.abs(z_cl)))
    stable = radius < 1.0
    order = np.argsort(-np.abs(z_cl))
    poles = np.log(z_cl[order][np.abs(z_cl[order]) > 1e-12].astype(complex)) / Ts
    n_unstable = int(np.sum(np.abs(np.linalg.eigvals(P.A)) > 1)
                     + (np.sum(np.abs(np.linalg.eigvals(controller.A)) > 1) if controller.n_states else 0))
    omega = frequency_grid(Ts)

    def L_at(w):
        return loop_gain(P, controller, weights, np.exp(1j * np.atleast_1d(w) * Ts))

    if plant_response is None:
        L = L_at(omega)
    else:
        z = np.exp(1j * omega * Ts)
        L = -_fir(weights, z) * (controller.response(z) @ plant_response)[:, 0, 0]
    base = {"controller": name, "pose": pose, "angle": plant.angle, "stable": stable, "spectral_radius": radius,
            "closed_loop_poles": poles, "open_loop_unstable": n_unstable, "omega": omega, "L": L}
    if not stable:  # a margin measures how far a stable loop is from instability: none is defined here
        nan = math.nan
        return LoopMargins(**base, gain_margin_upper=nan, gain_margin_lower=nan, phase_margin=nan,
                           crossover_frequency=nan, delay_margin=nan, phase_delay_margin=nan,
                           peak_sensitivity=nan, peak_sensitivity_frequency=nan,
                           margin_note=unstable_note(int(np.sum(np.abs(z_cl) >= 1.0))))
    # critical gains: L real and negative (phase crossovers, and z = 1, z = -1)
    critical = [w for w in _crossings(lambda w: float(L_at(w)[0].imag), omega, L.imag) if L_at(w)[0].real < 0]
    # a pole at z = 1 or -1 makes |L| infinite there: its critical gain is 0, no bound (a controller's
    # integrator here, a free rigid body's double integrator in _end_gain)
    held = np.linalg.eigvals(controller.A) if controller.n_states else np.zeros(0)
    ends = [v for v in (_end_gain(P, controller, weights, z) for z in (1.0, -1.0)
                        if not np.any(np.abs(held - z) < 1e-9)) if v is not None]
    gains = [1 / abs(float(L_at(w)[0].real)) for w in critical] + [1 / abs(v) for v in ends if v < 0]
    upper = min((k for k in gains if k > 1), default=math.inf)
    lower = max((k for k in gains if k < 1), default=0.0)
    # critical phases: |L| = 1
    crossovers = _crossings(lambda w: float(np.log(np.abs(L_at(w)[0]))), omega, np.log(np.abs(L)))
    phases = [(_wrap(float(np.angle(L_at(w)[0])) + math.pi), w) for w in crossovers]
    pm, wc = min(phases, key=lambda p: abs(p[0]), default=(math.inf, 0.0))
    lags = [((phi if phi >= 0 else phi + 2 * math.pi) / w) for phi, w in phases]
    S = 1 / (1 + L)
    k_peak = int(np.argmax(np.abs(S)))
    return LoopMargins(**base, gain_margin_upper=20 * math.log10(upper) if math.isfinite(upper) else math.inf,
                       gain_margin_lower=20 * math.log10(lower) if lower > 0 else -math.inf,
                       phase_margin=pm, crossover_frequency=wc,
                       delay_margin=delay_margin(P, controller, weights, Ts),
                       phase_delay_margin=min(lags, default=math.inf),
                       peak_sensitivity=float(np.abs(S[k_peak])), peak_sensitivity_frequency=float(omega[k_peak]))


def _end_gain(plant: Discrete, controller: Discrete, weights: np.ndarray, z: float) -> float | None:
    """Re L at z = 1 or z = -1 (L is real there), or None where the loop has a pole at z (a free rigid body's
    double integrator at z = 1: |L| is infinite there, no critical gain)."""
    try:
        return float(loop_gain(plant, controller, weights, np.array([complex(z)]))[0].real)
    except np.linalg.LinAlgError:
        return None


def delay_margin(plant: Discrete, controller: Discrete, weights: np.ndarray, sample_time: float,
                 cap: float = DELAY_CAP) -> float:
    """Smallest added measurement delay [s] (as the loop applies it) that makes the sampled loop unstable:
    whole samples up to ``cap``, then bisection inside the first unstable one; 0 if unstable already,
    ``cap`` if still stable there."""
    def stable(d):
        return spectral_radius(closed_loop_matrix(plant, controller, np.convolve(weights, delay_weights(
            d, sample_time)))) < 1.0

    if not stable(0.0):
        return 0.0
    m_max = math.floor(cap / sample_time)
    for m in range(1, m_max + 1):
        if not stable(m * sample_time):
            lo, hi = (m - 1) * sample_time, m * sample_time
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return lo
    return cap


@dataclass
class LoopAnalysis:
    """Every analysed loop: ``margins`` (one ``LoopMargins`` per controller and pose); check ``success``."""

    success: bool
    message: str
    margins: list[LoopMargins]
    wall_time: float = 0.0  # [s]
    model_states: int = 0  # sampled plant states (torque filter included)

    def to_frame(self) -> pd.DataFrame:
        """loop_margins.csv: one row per controller and pose."""
        return pd.DataFrame([m.row() for m in self.margins])

    def bode_frame(self) -> pd.DataFrame:
        """loop_bode.csv: per controller and pose, |L|, arg L, |S| and |T| on the frequency grid."""
        parts = []
        for m in self.margins:
            S = 1 / (1 + m.L)
            parts.append(pd.DataFrame({"controller": m.controller, "pose": m.pose, "omega [rad/s]": m.omega,
                                       "loop_gain_magnitude [dB]": 20 * np.log10(np.abs(m.L)),
                                       "loop_gain_phase [deg]": np.degrees(np.unwrap(np.angle(m.L))),
                                       "sensitivity_magnitude [dB]": 20 * np.log10(np.abs(S)),
                                       "complementary_sensitivity_magnitude [dB]": 20 * np.log10(np.abs(m.L * S))}))
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()

    def to_dict(self) -> dict:
        """control.json's ``loop_analysis``: the conventions in one line and the rows."""
        return {"success": self.success, "message": self.message, "model_states": self.model_states,
                "wall_time [s]": self.wall_time, "margins": self.to_frame().to_dict(orient="records"),
                "conventions": "L = -W K P broken at the torque command; stability and the delay margin from "
                               "eigenvalues of the sampled loop; gain/phase margins at the unit-circle crossings"}


def analysis_poses(steps, start: float = 0.0) -> list[tuple[str, float]]:
    """(label, motor angle) of the trims along the move: home, each move's middle and target; a pose at an
    angle already listed joins its label (the return to the toggle is the home trim unless the loop's own
    rest is given to ``analyse_loops``)."""
    poses: dict[float, list[str]] = {round(start, 9): ["home"]}
    q = start
    for k, s in enumerate(steps, start=1):
        for label, angle in ((f"mid-move {k}", 0.5 * (q + s.target)),
                             ("return" if abs(s.target - start) < 1e-9 else f"target {k}", s.target)):
            poses.setdefault(round(angle, 9), []).append(label)
        q = s.target
    return [("/".join(labels), angle) for angle, labels in poses.items()]


@dataclass(frozen=True)
class Rest:
    """Where a run ended: the plant it ran on, its coordinates and the applied torque there (the loop's
    own equilibrium at the return to the toggle, where the held-motor trim is not unique)."""

    built: object  # mechanism.BuiltModel
    q: np.ndarray
    torque: float  # [N m]


def _linear_at_rest(rest: Rest, names: tuple[str, ...]):
    """(A, B, C, motor angle, message) of the plant linearised at the static equilibrium nearest the rest under
    its torque, or None and why not."""
    from fbl_cli import multibody as mb

    model = rest.built.model
    eq = mb.equilibrium(model, rest.q, u=np.array([rest.torque]), max_iterations=30)  # a rest is close to it
    if not eq.success:
        return None, f"no equilibrium near the run's end: {eq.message}"
    sensors = mb.sensors_named(rest.built.sensors, names)
    lin = mb.linearize(model, eq, outputs=list(sensors.values()))
    angle = float(sensors["motor_angle"].value(model, eq.q, np.zeros_like(eq.q), eq.lam)) \
        if "motor_angle" in sensors else math.nan
    A, B, C, _ = lin.state_matrices()
    return (A, B, C, angle), ""


def analyse_loops(study, pattern: str, controllers: dict, reflected_inertia: float,
                  poses: list[tuple[str, float]] | None = None, rests: dict[str, Rest] | None = None,
                  plant_study=None, trim=None, outputs: tuple[str, ...] | None = None,
                  cache: dict | None = None) -> LoopAnalysis:
    """Each controller (name -> the object that runs, with ``measures``, ``sample_time`` and
    ``linear_form(q)``) closed on the study's plant linearised at each pose (default ``analysis_poses``),
    with the torque filter, the torque-constant factor, the measurement and computation delay of
    ``control.plant``. ``rests`` (name -> ``Rest``): each run's end, analysed as that loop's "return" pose
    (the plant linearised where that loop rests near the toggle). A pose whose trim fails is named in the
    message and skipped. ``plant_study``: the study the plant is built from (``perturb.plant_study``; default
    ``study``), trimmed at the poses, with its torque filter; ``reflected_inertia``: that plant's rotor
    (``plant_study.motor.reflected_inertia()``); ``study`` gives the loop's settings and imperfections.
    ``trim``: ``(angle, outputs) -> OperatingPoint`` of another plant (a generic study's driven joint,
    ``control.generic.joint_operating_point``); default the six-bar's ``dynamics.trim.operating_point``.
    ``outputs``: the sensors linearised at the poses (default: every controller's ``measures``). ``cache``: a dict
    kept between calls on one plant and study: each pose's trim and sampled plant, each rest's linearisation and each
    loop's margins, so that controllers analysed one at a time (e.g. as their runs end, with the ``outputs`` of
    all) cost nothing more when then analysed together: the same numbers as one call.

    The held-motor trim at the toggle q = 0 itself is where the four-bar's two assembly branches cross:
    the released plant has two unstable poles there and every loop here is linearly unstable at it (a
    pitchfork: the loops rest just off it, on their branch). That is what the "home" row reports; the
    "return" row, at the loop's own rest, is the toggle as the loop holds it.
    """
    from fbl_cli.control.perturb import LoopImperfections
    from fbl_cli.dynamics.trim import operating_point

    wall = time.perf_counter()
    cfg = study.control
    imp = LoopImperfections.of(cfg.plant)
    tau = (plant_study or study).motor.torque_filter_time_constant if cfg.command_filter else 0.0  # the plant's
    names = tuple(outputs) if outputs is not None else tuple(dict.fromkeys(n for c in controllers.values()
                                                                             for n in c.measures))
    rests, cache = rests or {}, {} if cache is None else cache
    chosen = analysis_poses(cfg.steps) if poses is None else poses
    if rests and poses is None:  # the return is analysed at each loop's rest; home keeps its own label
        chosen = [(label.replace("home/return", "home"), q) for label, q in chosen]
    margins, notes, states = [], [], 0

    def one(name, ctl, A, B, C, angle, label, outputs, shared, key):
        if key not in cache:  # (the loop's margins, the sampled plant's states), the pose's label set below
            Ts = ctl.sample_time
            if Ts not in shared:  # the plant and its response on the grid, once per pose and sample time
                sp = sampled_plant(A, B, C, Ts, tau, imp.torque_factor, outputs, angle)
                shared[Ts] = sp, sp.plant.response(np.exp(1j * frequency_grid(Ts) * Ts))
            sp, response = shared[Ts]
            rows = [outputs.index(n) for n in ctl.measures]
            weights = loop_delays(imp.measurement_delay, imp.computation_delay, Ts)
            cache[key] = (analyse(SampledPlant(sp.rows(ctl.measures), ctl.measures, Ts, angle,
                                               sp.continuous_unstable),
                                  ctl.linear_form(angle), weights, name, label, response[:, rows]), sp.plant.n_states)
        margins.append(replace(cache[key][0], pose=label))
        return cache[key][1]

    for label, angle in chosen:
        if ("pose", angle, names) not in cache:  # ((A, B, C), the sampled plants by sample time) or why not
            op = (operating_point(plant_study or study, pattern, angle, list(names), reflected_inertia) if trim is None
                  else trim(angle, list(names)))
            cache["pose", angle, names] = (op.linear.state_matrices()[:3], {}) if op.success else op.message
        if isinstance(cache["pose", angle, names], str):
            notes.append(f"{label} (q = {angle:.4g} rad): trim failed: {cache['pose', angle, names]}")
            continue
        (A, B, C), shared = cache["pose", angle, names]
        for name, ctl in controllers.items():
            states = one(name, ctl, A, B, C, angle, label, names, shared, ("loop", name, angle))
    for name, rest in rests.items():
        if ("rest", name) not in cache:
            cache["rest", name] = _linear_at_rest(rest, controllers[name].measures)
        linear, why = cache["rest", name]
        if linear is None:
            notes.append(f"{name} return: {why}")
            continue
        A, B, C, angle = linear
        one(name, controllers[name], A, B, C, angle, "return (the loop's rest)", controllers[name].measures, {},
            ("loop", name, "rest"))
    bad = [f"{m.controller} unstable at {m.pose}" for m in margins if not m.stable]
    message = "; ".join(notes + bad) or f"{len(margins)} loops analysed, all stable"
    return LoopAnalysis(not notes, message, margins, time.perf_counter() - wall, states)
