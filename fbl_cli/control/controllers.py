"""Sampled controllers of the six-bar: the thesis's PD, and this tool's shaped-feedforward design.

Every filter is discretised exactly at the sample time for a zero-order-held input: a first-order
low-pass x' = N (e - x) becomes x[k+1] = a x[k] + (1 - a) e[k] with a = exp(-N Ts).
"""

from __future__ import annotations

import copy
import math

import numpy as np
from scipy.optimize import brentq

from fbl_cli.control import lti
from fbl_cli.mechanism.motion import Move, Reference, evaluate_moves
from fbl_cli.schema import DesignedController, PDController, Study
from fbl_cli.control.plant import PoseTables, thesis_gravity_torque


def _step_moves(steps, move_time: float | tuple[float, ...], profile: str, start: float) -> Reference:
    """Each step (at, target) as a move from the previous target: a jump, or a smooth move of move_time (one
    duration for every step, or one per step)."""
    moves, q = [], start
    for k, s in enumerate(steps):
        end = steps[k + 1].at if k + 1 < len(steps) else math.inf
        d = move_time[k] if isinstance(move_time, tuple) else move_time
        moves.append(Move(q, s.target, s.at, d, end - s.at - d, profile, 0.25))
        q = s.target
    return Reference(start, math.inf, tuple(m.motion_end for m in moves), moves=tuple(moves))


def step_reference(steps, start: float = 0.0) -> Reference:
    """Piecewise-constant motor-angle reference from (at, target) steps."""
    return _step_moves(steps, 0.0, "step", start)


def shaped_reference(steps, move_time: float | tuple[float, ...], start: float = 0.0) -> Reference:
    """The same steps as quintic moves of ``move_time`` each, or of its k-th duration for step k (zero rate and
    acceleration at both ends)."""
    return _step_moves(steps, move_time, "quintic", start)


class FilteredDerivative:
    """Kd N s/(s + N) of a sampled signal, exact for a zero-order-held input; starts from ``initial``."""

    def __init__(self, gain: float, coefficient: float, sample_time: float, initial: float = 0.0):
        self.gain, self.N = gain, coefficient
        self.a = math.exp(-coefficient * sample_time)
        self.initial = initial
        self.x = initial

    def reset(self):
        self.x = self.initial

    def output(self, e: float) -> float:
        """The derivative estimate at this sample; then the filter state advances over the sample."""
        d = self.gain * self.N * (e - self.x)
        self.x = self.a * self.x + (1 - self.a) * e
        return d

    def state_space(self) -> lti.Discrete:
        """``output`` as a discrete block: x[k+1] = a x + (1 - a) e, d = Kd N (e - x)."""
        return lti.siso(self.a, 1 - self.a, -self.gain * self.N, self.gain * self.N)


def gravity_compensation(kind: str, study: Study, tables: PoseTables, q: float) -> float:
    """Motor torque that holds the pose against gravity at measured q: exact, thesis eq. 4.12, or 0.

    The thesis's T_mg is the torque gravity exerts; the compensation opposes it (sign -T_mg), so
    that at q = 0.785 rad both give about -0.08 N m along q.
    """
    if kind == "exact":
        return float(tables.at("gravity_torque", q))
    if kind == "thesis":
        return -thesis_gravity_torque(study, q, float(tables.at("r1_angle", q)))
    return 0.0


def gravity_slope(kind: str, study: Study, tables: PoseTables, q: float, step: float = 1e-5) -> float:
    """d/dq of ``gravity_compensation`` at q [N m/rad] (central difference of that function): the
    compensation feeds the measured q back, so the linear loop has this gain in it."""
    if kind == "none":
        return 0.0
    up, down = (gravity_compensation(kind, study, tables, q + s) for s in (step, -step))
    return (up - down) / (2 * step)


class PD:
    """T = Kp e + Kd N s/(s+N) e + gravity; e on the motor angle or on the coupler angle theta2(q_ref)."""

    def __init__(self, spec: PDController, study: Study, tables: PoseTables, reference: Reference):
        self.spec, self.study, self.tables, self.reference = spec, study, tables, reference
        self.sample_time = spec.sample_time
        self.measures = ("motor_angle", "coupler_angle") if spec.feedback == "coupler" else ("motor_angle",)
        self.derivative = FilteredDerivative(spec.kd, spec.derivative_filter, spec.sample_time)
        self._last: dict[str, float] = {}

    def reset(self):
        self.derivative.reset()
        self._last = {}

    def tracked(self, t: float, y: dict[str, float]) -> tuple[float, float]:
        """(reference, measurement) of the fed-back angle."""
        q_ref = float(self.reference.evaluate(t)[0])
        if self.spec.feedback == "coupler":
            return float(self.tables.at("coupler_angle", q_ref)), y["coupler_angle"]
        return q_ref, y["motor_angle"]

    def update(self, t: float, y: dict[str, float]) -> float:
        r, m = self.tracked(t, y)
        e = r - m
        d = self.derivative.output(e if self.spec.derivative_on == "error" else -m)
        g = gravity_compensation(self.spec.gravity_compensation, self.study, self.tables, y["motor_angle"])
        self._last = {"error [rad]": e, "proportional [N m]": self.spec.kp * e, "derivative [N m]": d,
                      "gravity_compensation [N m]": g}
        return self.spec.kp * e + d + g

    def internals(self) -> dict[str, float]:
        return self._last

    def linear_form(self, q: float) -> lti.Discrete:
        """The command's deviation [N m] per deviation of the measurements (``measures``, [rad]) at a pose q
        held by the reference: Kp e + the filtered derivative of e (or of -m, the same for a held
        reference), e = -m, plus the gravity compensation's slope on the measured q."""
        e = -np.eye(len(self.measures))[self.measures.index(
            "coupler_angle" if self.spec.feedback == "coupler" else "motor_angle")]
        g = gravity_slope(self.spec.gravity_compensation, self.study, self.tables, q) \
            * np.eye(len(self.measures))[0]
        return lti.added(lti.static(self.spec.kp * e + g), lti.fed(self.derivative.state_space(), e))


def quintic_rise() -> float:
    """10-90 % rise of the quintic 10s^3 - 15s^4 + 6s^5 as a fraction of its duration (0.50673...).

    The two crossings of 0.1 and 0.9 on [0, 1], each by Brent's method to machine precision.
    """
    def level(s, value):
        return s ** 3 * (10 - 15 * s + 6 * s ** 2) - value

    def crossing(value):
        return brentq(level, 0.0, 1.0, args=(value,), xtol=1e-15, rtol=4 * np.finfo(float).eps)

    return crossing(0.9) - crossing(0.1)


QUINTIC_RISE = quintic_rise()


def feedforward_torque(tables: PoseTables, rotor: float, rotor_damping: float, reference: Reference,
                       t: np.ndarray) -> np.ndarray:
    """Rigid-mechanism torque along the reference: (J + J_r) q'' + J'/2 q'^2 + b_r q' + G(q) [N m]."""
    q, qd, qdd = evaluate_moves(reference.start, reference.moves, np.atleast_1d(np.asarray(t, float)))
    J = tables.at("inertia", q) + rotor
    return J * qdd + 0.5 * tables.slope("inertia", q) * qd ** 2 + rotor_damping * qd + tables.at("gravity_torque", q)


def shortest_move_time(tables: PoseTables, rotor: float, rotor_damping: float, steps, limit: float,
                       lower: float = 0.01, upper: float = 2.0) -> float:
    """Shortest quintic move time whose rigid feedforward torque stays within ``limit`` (bisection)."""
    def peak(T):
        ref = shaped_reference(steps, T)
        t = np.concatenate([np.linspace(s.at, s.at + T, 401) for s in steps])
        return float(np.max(np.abs(feedforward_torque(tables, rotor, rotor_damping, ref, t))))

    if peak(upper) > limit:
        return math.inf
    for _ in range(40):
        mid = 0.5 * (lower + upper)
        lower, upper = (lower, mid) if peak(mid) <= limit else (mid, upper)
    return upper


class Integral:
    """Integral action with anti-windup: u[k] = x[k], x[k+1] = clamp(x[k] + rate Ts e[k], +-limit), not grown
    while the total command is at the torque limit in the direction e pushes (conditional integration)."""

    def __init__(self, rate: float, limit: float, sample_time: float):
        self.gain, self.limit = rate * sample_time, limit
        self.x = 0.0

    def reset(self) -> float:
        self.x = 0.0
        return 0.0

    def output(self, e: float, command: float, torque_limit: float) -> float:
        """The integral torque at this sample (``command``: the total command without it); then the state
        advances, unless the command with it is saturated and e would push it further."""
        u = self.x
        if not (abs(command + u) >= torque_limit and e * (command + u) > 0):
            self.x = min(max(self.x + self.gain * e, -self.limit), self.limit)
        return u

    def state_space(self) -> lti.Discrete:
        """``output`` inside its clamp as a discrete block: x[k+1] = x + rate Ts e, u = x."""
        return lti.siso(1.0, self.gain, 1.0, 0.0)


class DisturbanceObserver:
    """The lumped torque the nominal rigid model does not explain, estimated (an extended-state observer) for cancelling.

    The model: J e'' = T_f + d, e = q - q_ref the tracking error, T_f = F(s) v the command filter of the
    controller's model (F = 1/(tau s + 1)) on v, the feedback part of the torque actually commanded (the saturated
    command less feedforward and gravity compensation), and d every mismatch held constant: a torque-constant
    error (a factor on the whole command), a payload's weight, an inertia error. Written per unit inertia (inputs
    e and v/J, states e, e', T_f/J, d/J) it is discretised exactly for the held command; the observer
    x+ = Phi x + Gamma v/J + L (e - x_e) places the error poles of (e, e', d/J) at exp(-w Ts) three times
    (Ackermann's formula, w = 2 pi ``bandwidth``) and leaves the filter's own pole: so d_hat/d is, as Ts -> 0,
    the binomial low-pass w^3/(s + w)^3, a step d estimated as d (1 - e^(-w t) (1 + w t + (w t)^2/2)). The
    estimate at a sample comes from the inputs up to the one before (no algebraic loop with the command it
    corrects); fed the saturated command it estimates the real mismatch under saturation too, so it cannot wind
    up.
    """

    def __init__(self, bandwidth: float, filter_time: float, sample_time: float):
        from fbl_cli.control.reduction import zoh_matrices

        if filter_time > 0:  # states e, e', T_f/J, d/J
            A = np.array([[0, 1, 0, 0], [0, 0, 1, 1], [0, 0, -1 / filter_time, 0], [0, 0, 0, 0.0]])
            B = np.array([[0], [0], [1 / filter_time], [0.0]])
        else:  # states e, e', d/J: v acts directly
            A, B = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0.0]]), np.array([[0], [1], [0.0]])
        Phi, Gamma = zoh_matrices(A, B, sample_time)
        kept = [0, 1, A.shape[0] - 1]  # the observed error states; the filter's state is the model's own
        P, C = Phi[np.ix_(kept, kept)], np.array([[1.0, 0.0, 0.0]])
        a = math.exp(-2 * math.pi * bandwidth * sample_time)
        O = np.vstack([C, C @ P, C @ P @ P])
        M = P - a * np.eye(3)
        gain = np.zeros(A.shape[0])
        gain[kept] = (M @ M @ M @ np.linalg.solve(O, np.array([0.0, 0.0, 1.0])))
        self.A = Phi - np.outer(gain, np.eye(A.shape[0])[0])
        self.B = np.column_stack([gain, Gamma[:, 0]])  # inputs (e, v/J)
        self.x = np.zeros(A.shape[0])

    def reset(self):
        self.x[:] = 0.0

    def estimate(self, inertia: float) -> float:
        """d_hat [N m] at this sample (from the inputs up to the last one), for the model's inertia J [kg m^2]."""
        return inertia * float(self.x[-1])

    def advance(self, error: float, feedback_torque: float, inertia: float):
        """The state over one sample with this sample's tracking error e [rad] and commanded feedback v [N m]."""
        self.x = self.A @ self.x + self.B @ np.array([error, feedback_torque / inertia])

    def state_space(self, inertia: float) -> lti.Discrete:
        """inputs (e [rad], v [N m]) -> d_hat [N m] as a discrete block at a held inertia J (no direct term)."""
        c = np.zeros((1, self.x.size))
        c[0, -1] = inertia
        return lti.Discrete(self.A, self.B * np.array([1.0, 1 / inertia]), c, np.zeros((1, 2)))


class Lead:
    """(tau s + 1)/(tau/ratio s + 1) = ratio - (ratio - 1)/(tau/ratio s + 1), exact for a held input."""

    def __init__(self, tau: float, ratio: float, sample_time: float):
        self.ratio = ratio
        self.a = math.exp(-sample_time * ratio / tau) if tau > 0 and ratio > 1 else 0.0
        self.x = 0.0

    def reset(self):
        self.x = 0.0

    def output(self, u: float) -> float:
        y = self.ratio * u + (1 - self.ratio) * self.x
        self.x = self.a * self.x + (1 - self.a) * u
        return y

    def state_space(self) -> lti.Discrete:
        """``output`` as a discrete block: x[k+1] = a x + (1 - a) u, y = ratio u + (1 - ratio) x."""
        return lti.siso(self.a, 1 - self.a, 1 - self.ratio, self.ratio)


def observed(base: lti.Discrete, observer: lti.Discrete, gravity_slope: float) -> lti.Discrete:
    """The command u = base(y) - d_hat with the disturbance observer closed around it (y = (q, theta2) deviations
    at a held pose): the observer reads e = q and v = u - gravity_slope q (the command less the gravity
    compensation's deviation), and its d_hat has no direct term, so the loop through it has no algebraic part."""
    if np.any(observer.D):
        raise ValueError("the observer must have no direct term")
    A0, B0, C0, D0 = base.A, base.B, base.C, base.D
    Ad, Bq, Bv, Cd = observer.A, observer.B[:, :1], observer.B[:, 1:], observer.C
    e1 = np.array([[1.0, 0.0]])
    A = np.block([[A0, np.zeros((A0.shape[0], Ad.shape[0]))], [Bv @ C0, Ad - Bv @ Cd]])
    B = np.vstack([B0, (Bq - gravity_slope * Bv) @ e1 + Bv @ D0])
    return lti.Discrete(A, B, np.hstack([C0, -Cd]), D0)


class Designed:
    """This tool's controller (docs/thesis.md#what-closed-loop-control-meets-on-this-model says why each part is there).

    - Reference: each step becomes a quintic move (no overshoot in the reference itself), as short as
      ``target_rise_time`` asks, never shorter than the torque limit allows for the rigid feedforward.
    - Feedforward: the rigid mechanism's inverse dynamics along it, rotor included, with the command
      filter's first-order lag inverted (T + tau dT/dt); gravity at the measured q.
    - Feedback: PD on q with gains for the smallest inertia the motor sees (rotor and r alone, at the
      toggle, where the four-bar decouples), so the loop cannot ring there; plus PD on the coupler
      angle's error from theta2(q_ref), which holds the four-bar at the toggle where gravity would tip
      it onto its other assembly branch, scheduled on q_ref (``coupler_span``) so that away from the
      toggle, where it is not needed, it no longer eats the delay margin; a lead network cancels the
      command filter's pole.
    """

    def __init__(self, spec: DesignedController, study: Study, tables: PoseTables, steps,
                 limit: float, motor_link_inertia: float):
        self.spec, self.study, self.tables, self._steps = spec, study, tables, steps
        m = study.motor
        self.rotor = m.reflected_inertia()
        self.rotor_damping = m.reflected_damping()
        fastest = shortest_move_time(tables, self.rotor, self.rotor_damping, steps, spec.torque_margin * limit)
        self.move_time = spec.move_time or max(fastest, spec.target_rise_time / QUINTIC_RISE)
        # a move into the toggle (q = 0, where the schedules are centred) may take longer: toggle_move_time
        self.move_times = tuple(max(self.move_time, spec.toggle_move_time or 0.0) if s.target == 0.0
                                else self.move_time for s in steps)
        self.reference = shaped_reference(steps, self.move_times)
        self.sample_time = spec.sample_time
        self.measures = ("motor_angle", "coupler_angle")
        self.toggle_inertia = self.rotor + motor_link_inertia
        tau = m.torque_filter_time_constant if study.control.command_filter else 0.0
        self.lead_time = tau  # [s] the command filter's time constant the lead cancels
        # the inertial feedforward on a fine grid (gravity is taken at the measured q), lag inverted
        grid = np.arange(0.0, steps[-1].at + max(self.move_times) + 1.0, 1e-4)
        inertial = feedforward_torque(tables, self.rotor, self.rotor_damping, self.reference, grid) \
            - tables.at("gravity_torque", self.reference.evaluate(grid)[0])
        self._grid, self._feedforward = grid, inertial + tau * np.gradient(inertial, grid)
        q_s, qd_s, _ = self.reference.evaluate(grid)  # the coupler's reference theta2(q_s) and its rate
        self._coupler, self._coupler_rate = tables.at("coupler_angle", q_s), tables.slope("coupler_angle", q_s) * qd_s
        self.limit = limit
        self._moves = tuple((s.at, s.at + d) for s, d in zip(steps, self.move_times))
        self._feedback_from(spec)
        self._last: dict[str, float] = {}

    def _feedback_from(self, spec: DesignedController) -> None:
        """The feedback parts ``spec`` sets (gains, rate filters, lead, integral, observer, loop-gain estimate over
        the ``gain_window`` part of the first move), on this one's toggle inertia, filter lag and moves."""
        from fbl_cli.control.gain_estimate import over_first_move

        w, J = 2 * math.pi * spec.bandwidth, self.toggle_inertia
        self.kp, self.kd = J * w ** 2, 2 * spec.damping_ratio * w * J
        self.rate = FilteredDerivative(1.0, spec.derivative_filter, spec.sample_time)
        self.coupler_rate = FilteredDerivative(1.0, spec.derivative_filter, spec.sample_time)
        self.lead = Lead(self.lead_time, spec.lead_ratio, spec.sample_time)
        self.integral = Integral(spec.integral_rate, spec.integral_limit, spec.sample_time)
        self.observer = (DisturbanceObserver(spec.observer_bandwidth, self.lead_time, spec.sample_time)
                         if spec.observer_bandwidth else None)
        self.gain_estimate = over_first_move(spec.gain_window, spec.gain_range, self.lead_time, spec.sample_time,
                                             self._steps[0].at, self.move_times[0])

    def with_gain(self, gain: float) -> Designed:
        """A copy whose loop-gain estimate is frozen at ``gain`` (where its run froze it: the loop analysis of that
        run's loop); this one if it has no estimate."""
        if self.gain_estimate is None:
            return self
        out = copy.copy(self)
        out.gain_estimate = copy.deepcopy(self.gain_estimate)
        out.gain_estimate.gain, out.gain_estimate.frozen = gain, True
        return out

    def gain_scale(self, q_ref: float) -> float:
        """What the feedforward is multiplied by at q_ref: 1 / the frozen loop-gain estimate (1 without
        ``gain_window``, and until its window has ended); with ``gain_fade`` w + (1 - w) / estimate, w the inertia
        schedule's weight (none of the estimate at the toggle)."""
        if self.gain_estimate is None:
            return 1.0
        w = self.inertia_weight(q_ref) if self.spec.gain_fade else 0.0
        return w + (1 - w) * self.gain_estimate.scale

    def feedback_scale(self, q_ref: float) -> float:
        """What the feedback is multiplied by at q_ref: ``gain_scale``, or 1 with ``gain_feedback`` False."""
        return self.gain_scale(q_ref) if self.spec.gain_feedback else 1.0

    def retuned(self, spec: DesignedController) -> Designed:
        """A copy whose feedback (gains, rate filters, lead, integral, observer) is ``spec``'s while its shaped
        reference and feedforward stay this one's (for comparing feedback designs on one move; the move's own
        fields of ``spec`` are not used)."""
        out = copy.copy(self)
        out.spec = spec
        out._feedback_from(spec)
        out._last = {}
        return out

    def reset(self):
        for part in (self.rate, self.coupler_rate, self.lead, self.integral) + tuple(
                p for p in (self.observer, self.gain_estimate) if p is not None):
            part.reset()
        self._last = {}

    def update(self, t: float, y: dict[str, float]) -> float:
        q_s, qd_s, _ = self.reference.evaluate(float(t))
        q, theta2 = y["motor_angle"], y["coupler_angle"]
        rate, coupler_rate = self.rate.output(q), self.coupler_rate.output(theta2)
        ff = float(np.interp(t, self._grid, self._feedforward))
        theta2_s = float(np.interp(t, self._grid, self._coupler))
        theta2_rate_s = float(np.interp(t, self._grid, self._coupler_rate))
        w = self.coupler_weight(q_s)
        kp, kd = self.motor_gains(q_s)
        pd = kp * (q_s - q) + kd * (qd_s - rate) + w * self.spec.coupler_gain * (theta2_s - theta2)
        fb = self.lead.output(pd) + w * self.spec.coupler_damping * (theta2_rate_s - coupler_rate)
        g = gravity_compensation(self.spec.gravity_compensation, self.study, self.tables, q)
        held = not any(start <= t < end for start, end in self._moves)
        band = self.spec.integral_band  # outside it the integrator holds its value (conditional integration)
        grows = band is None or abs(q_s - q) < band
        e_i = self.integral_weight(q_s) * pd if grows else 0.0
        s = self.feedback_scale(q_s)  # saturation judged on the command sent, s_ff ff + s (fb + integral) + g: / s
        pre = ff + fb + g if self.gain_estimate is None else (self.gain_scale(q_s) * ff + s * fb + g) / s
        integral = self.integral.output(e_i, pre, self.limit / s) if held else self.integral.reset()
        self._last = {"shaped_reference [rad]": q_s, "feedforward [N m]": ff, "feedback [N m]": fb,
                      "gravity_compensation [N m]": g}
        if self.spec.integral_rate > 0:
            self._last["integral [N m]"] = integral
        command = (ff + fb + g + integral if self.gain_estimate is None
                   else self.gain_scale(q_s) * ff + self.feedback_scale(q_s) * (fb + integral) + g)
        if self.observer is not None:  # cancel the estimated mismatch; the observer sees what is really commanded
            J = self.model_inertia(q_s)
            d = self.observer.estimate(J)
            command -= self.observer_weight(q_s) * d
            self.observer.advance(q - q_s, min(max(command, -self.limit), self.limit) - ff - g, J)
            self._last["disturbance_estimate [N m]"] = d
        if self.gain_estimate is not None:  # fed what is really sent: the saturated command, the observer's included
            self._estimate(t, q, qd_s, min(max(command, -self.limit), self.limit))
        return command

    def _estimate(self, t: float, q: float, rate: float, command: float):
        """Advance the loop-gain estimate with the rigid model's J(q) + J_rotor and its other torques at (q, rate), the
        rate the shaped reference's (noise-free, not lagging as the filtered rate estimate does)."""
        from fbl_cli.control.gain_estimate import rigid_terms

        self.gain_estimate.advance(t, q, command, *rigid_terms(self.tables, self.rotor, self.rotor_damping, q, rate))
        self._last["loop_gain_estimate [-]"] = self.gain_estimate.gain

    def internals(self) -> dict[str, float]:
        return self._last

    def coupler_weight(self, q_ref: float) -> float:
        """The coupler feedback's schedule on the shaped reference: 1/(1 + (q_ref/coupler_span)^2), or 1."""
        span = self.spec.coupler_span
        return 1.0 if span is None else 1.0 / (1.0 + (q_ref / span) ** 2)

    def inertia_weight(self, q_ref: float) -> float:
        """The inertia schedule's weight w at q_ref: 1 at the toggle, 1/(1 + (q_ref/span)^2) with ``inertia_span``,
        or the coupler schedule's (``coupler_weight``)."""
        span = self.spec.inertia_span
        return self.coupler_weight(q_ref) if span is None else 1.0 / (1.0 + (q_ref / span) ** 2)

    def integral_weight(self, q_ref: float) -> float:
        """The share of the PD error the integral integrates at q_ref: 1, or with ``integral_fade`` 1 - ``coupler_weight``
        (none at the toggle: driving the error to zero there drives the loop onto the branch point, where every loop
        here is linearly unstable)."""
        return 1.0 - self.coupler_weight(q_ref) if self.spec.integral_fade else 1.0

    def observer_weight(self, q_ref: float) -> float:
        """The share of the disturbance estimate cancelled at q_ref: 1, or with ``observer_fade`` 1 - ``coupler_weight``
        (none at the toggle, where the rigid model's decoupled four-bar is least like the plant)."""
        return 1.0 - self.coupler_weight(q_ref) if self.spec.observer_fade else 1.0

    def model_inertia(self, q_ref: float) -> float:
        """The inertia [kg m^2] of the disturbance observer's model at q_ref: the toggle's (rotor and r alone) blended
        with the rigid mechanism's J(q_ref) + J_rotor by ``inertia_weight``, as the inertia schedule blends them."""
        w = self.inertia_weight(q_ref)
        return w * self.toggle_inertia + (1 - w) * (float(self.tables.at("inertia", q_ref)) + self.rotor)

    def motor_gains(self, q_ref: float) -> tuple[float, float]:
        """(Kp [N m/rad], Kd [N m s/rad]) of the motor loop at the shaped reference q_ref.

        Without ``inertia_schedule``: J_t w_n^2 and 2 zeta w_n J_t everywhere, J_t the toggle's inertia (rotor and
        r alone), w_n = 2 pi ``bandwidth``. With it: w J_t w_t^2 + (1 - w) J w_n^2 and 2 zeta (w J_t w_t +
        (1 - w) J w_n), J the whole rigid mechanism's J(q_ref) + J_rotor, w ``inertia_weight``, w_t = 2 pi
        ``toggle_bandwidth``: the loop rings at w_t on the toggle's inertia there and at w_n on the mechanism's
        inertia away from it."""
        if not self.spec.inertia_schedule:
            return self.kp, self.kd
        w_n = 2 * math.pi * self.spec.bandwidth
        w_t = 2 * math.pi * (self.spec.toggle_bandwidth or self.spec.bandwidth)
        J, Jt, w = float(self.tables.at("inertia", q_ref)) + self.rotor, self.toggle_inertia, self.inertia_weight(q_ref)
        return (w * Jt * w_t ** 2 + (1 - w) * J * w_n ** 2,
                2 * self.spec.damping_ratio * (w * Jt * w_t + (1 - w) * J * w_n))

    def linear_form(self, q: float) -> lti.Discrete:
        """The command's deviation [N m] per deviation of (q, theta2) [rad] at a pose q held by the reference
        (the feedforward, the shaped reference and so the coupler schedule w are fixed there): the lead on
        -(Kp q + Kd rate(q) + w coupler_gain theta2), minus w coupler_damping times the coupler rate, plus the
        gravity compensation's slope on q."""
        w = self.coupler_weight(q)
        kp, kd = self.motor_gains(q)
        rate = lti.fed(self.rate.state_space(), [1.0, 0.0])
        coupler_rate = lti.fed(self.coupler_rate.state_space(), [0.0, 1.0])
        pd = lti.added(lti.static([-kp, -w * self.spec.coupler_gain]), lti.series(rate, lti.static(-kd)))
        g = gravity_slope(self.spec.gravity_compensation, self.study, self.tables, q)
        on_pd = self.lead.state_space()
        if self.spec.integral_rate > 0:  # held pose: the integrator runs on the same PD error (within its clamp)
            on_pd = lti.added(on_pd, lti.series(self.integral.state_space(), lti.static(self.integral_weight(q))))
        scale = self.feedback_scale(q)  # the frozen loop-gain estimate's inverse on the feedback (1 before it is frozen)
        if scale != 1.0:
            on_pd = lti.series(on_pd, lti.static(scale))
        base = lti.added(lti.series(pd, on_pd),
                         lti.series(coupler_rate, lti.static(-scale * w * self.spec.coupler_damping)),
                         lti.static([g, 0.0]))
        if self.observer is None:
            return base
        block = self.observer.state_space(self.model_inertia(q))
        block = lti.Discrete(block.A, block.B, self.observer_weight(q) * block.C, block.D)
        return observed(base, block, g)
