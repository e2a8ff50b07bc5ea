"""Online estimate of a sampled loop's gain from one move's response: how many times the model's acceleration
the plant really makes (issue 14 item 6: the designed controller's ``gain_window``).

The model of the controller: J(q) q'' + c = T_f, T_f' = (u - T_f)/tau, u the held (saturated) command, J the
inertia the motor sees and c the rest of the rigid model's torque (gravity, velocity terms), both taken at the
measured state and held over a sample. The plant: q'' = g (T_f - c)/J, g the loop gain to estimate (a torque
constant error, an inertia error: torque constant x model/true inertia). The model's filtered torque T_f runs
from the first sample (at rest: the filter holds the static torque c there); from the window's start the
model's displacement p and velocity v, both from zero, are propagated exactly over each sample (zero-order
hold of u and c). The measured motor angle is then, to first order in a measurement lag d,
q(t) = q(t0) + q'(t0) (t - t0) + g p(t) - g d v(t): least squares on the four regressors (p, v, 1, t - t0)
over the window (the recursive form with an uninformative start is the batch one: the sums are kept) gives
theta = (g, -g d, q(t0), q'(t0)); the estimate is theta_1, clipped to ``bounds``, frozen at the window's end.
On a plant that is the model times g (any input, no noise) it is g to round-off; with white measurement noise
of standard deviation sigma its standard deviation is sigma sqrt([(Phi^T Phi)^-1]_11), Phi the regressor
matrix.
"""

from __future__ import annotations

import math

import numpy as np


class GainEstimate:
    """Least-squares loop-gain estimate over the window [start, end) [s], frozen after it (see the module).

    ``advance`` once per sample; ``gain`` the frozen estimate (1 until the window has ended), ``scale`` its
    inverse (what the controller multiplies its feedforward and feedback by), ``estimated`` whether the
    window's data determined it (False: no excitation, the gain stays 1)."""

    def __init__(self, filter_time: float, sample_time: float, start: float, end: float,
                 bounds: tuple[float, float]):
        self.tau, self.sample_time = filter_time, sample_time
        self.start, self.end, self.bounds = start, end, bounds
        self.reset()

    def reset(self):
        self.x = np.zeros(3)  # model displacement p [rad], velocity v [rad/s], filtered torque T_f [N m]
        self.started = False  # T_f set at the first sample
        self.normal = np.zeros((4, 4))
        self.right = np.zeros(4)
        self.raw = math.nan  # the unclipped least-squares gain at the window's end (nan: not determined)
        self.gain, self.estimated, self.frozen = 1.0, False, False

    @property
    def scale(self) -> float:
        return 1.0 / self.gain

    def transition(self, inertia: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Gamma) of the model over one sample at a held inertia J: states (p, v, T_f), inputs (u, c)."""
        from fbl_cli.control.reduction import zoh_matrices

        if self.tau > 0:
            A = np.array([[0, 1, 0], [0, 0, 1 / inertia], [0, 0, -1 / self.tau]])
            B = np.array([[0, 0], [0, -1 / inertia], [1 / self.tau, 0]])
        else:  # no filter: T_f is the command itself (its state stays u)
            A = np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0.0]])
            B = np.array([[0, 0], [1 / inertia, -1 / inertia], [0, 0.0]])
        return zoh_matrices(A, B, self.sample_time)

    def advance(self, t: float, q: float, command: float, inertia: float, rest: float):
        """One sample: q the measured motor angle [rad] at t [s], ``command`` the held (saturated) command this
        sample sends [N m], ``inertia`` [kg m^2] and ``rest`` [N m] the model's J and c at the measured state."""
        if self.frozen:
            return
        if not self.started:  # at rest: the filter holds the static torque
            self.x[2], self.started = rest, True
        if t >= self.end:
            self._freeze()
            return
        if t >= self.start:  # (p, v) from zero at the window's start: the regressors at this sample
            phi = np.array([self.x[0], self.x[1], 1.0, t - self.start])
            self.normal += np.outer(phi, phi)
            self.right += phi * q
        else:
            self.x[:2] = 0.0
        Phi, Gamma = self.transition(inertia)
        self.x = Phi @ self.x + Gamma @ np.array([command, rest])
        if self.tau <= 0:
            self.x[2] = command

    def _freeze(self):
        self.frozen = True
        if not np.any(self.normal) or np.linalg.cond(self.normal) > 1e14:
            return
        theta = np.linalg.solve(self.normal, self.right)
        self.raw = float(theta[0])
        if not math.isfinite(self.raw) or self.raw <= 0:
            return
        self.gain = min(max(self.raw, self.bounds[0]), self.bounds[1])
        self.estimated = True

    def predicted_deviation(self, noise: float) -> float:
        """The least-squares standard deviation of the gain [-] for white measurement noise ``noise`` [rad] on q
        (the normal matrix so far): noise sqrt([(Phi^T Phi)^-1]_11)."""
        return noise * math.sqrt(float(np.linalg.inv(self.normal)[0, 0]))


def over_first_move(window: tuple[float, float] | None, bounds: tuple[float, float], filter_time: float,
                    sample_time: float, at: float, move_time: float) -> GainEstimate | None:
    """The estimate over the shares ``window`` (start, end) of a move starting at ``at`` [s] of ``move_time`` [s],
    or None without a window."""
    if window is None:
        return None
    return GainEstimate(filter_time, sample_time, at + window[0] * move_time, at + window[1] * move_time, bounds)


def estimate_metrics(controller) -> dict[str, float]:
    """``loop_gain_estimate [-]``: the gain a controller with a loop-gain estimate (the designed controller's
    ``gain_window``) froze in its run, nan (not computed) where its window did not determine one (no excitation,
    or the run stopped before the window's end: it ran at 1); empty for any other."""
    estimate = getattr(controller, "gain_estimate", None)
    if estimate is None:
        return {}
    return {"loop_gain_estimate [-]": estimate.gain if estimate.estimated else math.nan}


def estimate_warnings(controller) -> list[str]:
    """What a run's message says of its loop-gain estimate when it is not what it claims to be: clipped to
    ``gain_range`` (the first move's response is not the rigid model's times one gain: a small first move, where
    torques the rigid model lacks dominate, or a plant beyond the range), or not computed (it ran at 1)."""
    estimate = getattr(controller, "gain_estimate", None)
    if estimate is None or not estimate.frozen:
        return []
    if not estimate.estimated:
        fit = "" if math.isnan(estimate.raw) else f" (least squares gave {estimate.raw:.3g})"
        return [f"loop-gain estimate not computed{fit}: the controller ran at gain 1"]
    if estimate.gain != estimate.raw:
        return [f"loop-gain estimate {estimate.raw:.3g} outside gain_range [{estimate.bounds[0]:g}, "
                f"{estimate.bounds[1]:g}], clipped to {estimate.gain:g}: the first move does not fit the rigid model "
                "times one gain (a small first move, or a plant beyond the range)"]
    return []


def as_ran(controller, metrics: dict):
    """``controller`` as its run ran it: with the loop-gain estimate its run froze (``estimate_metrics``) as a fixed
    gain (``Designed.with_gain``); the controller itself where it has none or none was computed (it ran at 1)."""
    gain = (metrics or {}).get("loop_gain_estimate [-]")
    if gain is None or not math.isfinite(gain) or not hasattr(controller, "with_gain"):
        return controller
    return controller.with_gain(gain)


def rigid_terms(tables, rotor: float, rotor_damping: float, q: float, rate: float) -> tuple[float, float]:
    """The rigid model's inertia J(q) + J_rotor [kg m^2] and its other torques G(q) + J'(q)/2 rate^2 + b rate [N m]
    at (q, rate) (``control.rigid`` tables: the feedforward's model)."""
    J = float(tables.at("inertia", q)) + rotor
    rest = float(tables.at("gravity_torque", q)) + 0.5 * float(tables.slope("inertia", q)) * rate ** 2 \
        + rotor_damping * rate
    return J, rest
