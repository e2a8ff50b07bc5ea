"""Minimum-time rest-to-rest move of a 1-DOF rigid mechanism under a torque limit (bang-bang).

The mechanism J(q) q'' + J'(q) q'^2 / 2 + V'(q) = T, |T| <= T_max, moves from rest at q0 to rest
at q1. Its kinetic energy obeys d(J q'^2 / 2)/dq = T - V'(q), so along any monotone move
J q'^2 / 2 <= E_f(q) (full torque forward from q0) and <= E_b(q) (full braking into q1):
q'(q) can be no faster than the bang-bang trajectory that follows E_f, then E_b, switching once
where they meet. That bound is reached, hence time-optimal, when T_max exceeds |V'| on the
way (E_f, E_b grow away from their ends); otherwise this module refuses and says why.
The time is the integral of dq / q'(q); q = q_end +- s^2 removes the 1/sqrt singularity at the
rest points, and Gauss-Legendre in s gives it to machine precision for smooth J and V.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from fbl_cli.control.rigid import RigidTable, tabulate_rigid
from fbl_cli.schema import Study

Function = Callable[[np.ndarray], np.ndarray]
_GAUSS = np.polynomial.legendre.leggauss(8)


@dataclass
class BangBangResult:
    """The time-optimal move: arrival, switch, 10-90 % rise and the trajectory.

    ``torque`` is the actuator's at the output shaft (it also accelerates the reflected rotor).
    """

    success: bool
    message: str
    start: float
    target: float
    torque_limit: float
    arrival_time: float = float("nan")
    switch_time: float = float("nan")
    switch_angle: float = float("nan")
    rise_time: float = float("nan")
    peak_rate: float = float("nan")
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict[str, float]:
        return {"start [rad]": self.start, "target [rad]": self.target, "torque_limit [N m]": self.torque_limit,
                "arrival_time [s]": self.arrival_time, "switch_time [s]": self.switch_time,
                "switch_angle [rad]": self.switch_angle, "rise_time [s]": self.rise_time,
                "peak_rate [rad/s]": self.peak_rate}

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"time [s]": self.t, "motor_angle [rad]": self.q, "motor_rate [rad/s]": self.rate,
                             "output_torque [N m]": self.torque})


def switch_angle(potential: Function, q0: float, q1: float, torque_limit: float) -> float:
    """Where E_f = E_b: sT(q - q0) - V(q) + V(q0) = sT(q1 - q) + V(q1) - V(q), V(q) cancels (s = sign(q1 - q0))."""
    s = np.sign(q1 - q0)
    return 0.5 * (q0 + q1) + s * (float(potential(q1)) - float(potential(q0))) / (2.0 * torque_limit)


def _phase_time(inertia: Function, energy: Function, end: float, direction: float, sigma: np.ndarray,
                ) -> np.ndarray:
    """Times to travel between rest at ``end`` and end + direction * sigma^2, for ascending sigma from 0.

    dt = dq / q' with q = end + direction s^2 and q' = sqrt(2 E / J) is sqrt(2 J / E) s ds, smooth
    in s (E ~ s^2 at the rest point): composite 8-point Gauss-Legendre between consecutive sigmas.
    """
    x, w = _GAUSS
    a, b = sigma[:-1, None], sigma[1:, None]
    s = 0.5 * (a + b) + 0.5 * (b - a) * x
    q = end + direction * s * s
    integrand = np.sqrt(2.0 * inertia(q) / energy(q)) * s
    panels = (0.5 * (b - a)[:, 0]) * (integrand @ w)
    return np.concatenate([[0.0], np.cumsum(panels)])


@dataclass(frozen=True)
class _Arcs:
    """The two arcs of a bang-bang move in the phase plane: full torque from q0, full braking into q1."""

    inertia: Function
    potential: Function
    q0: float
    q1: float
    torque_limit: float
    panels: int

    @property
    def direction(self) -> float:
        return float(np.sign(self.q1 - self.q0))

    @property
    def switch(self) -> float:
        return switch_angle(self.potential, self.q0, self.q1, self.torque_limit)

    def forward(self, q):
        """J q'^2 / 2 after accelerating from rest at q0 with torque direction * T_max."""
        return self.direction * self.torque_limit * (q - self.q0) - (self.potential(q) - self.potential(self.q0))

    def braking(self, q):
        """J q'^2 / 2 from which braking with -direction * T_max stops exactly at q1."""
        return self.direction * self.torque_limit * (self.q1 - q) + self.potential(self.q1) - self.potential(q)

    def sigmas(self, distance: float) -> np.ndarray:
        """Panel ends uniform in s = sqrt(|q - rest point|): dense in q near the rest point."""
        return np.sqrt(abs(distance)) * np.linspace(0.0, 1.0, self.panels + 1)

    def forward_times(self, sigma):
        return _phase_time(self.inertia, self.forward, self.q0, self.direction, sigma)

    def braking_times(self, sigma):
        return _phase_time(self.inertia, self.braking, self.q1, -self.direction, sigma)

    def time_at(self, q: float, arrival: float) -> float:
        """Time at which the move passes q."""
        if self.direction * (q - self.switch) <= 0:
            return float(self.forward_times(self.sigmas(q - self.q0))[-1])
        return float(arrival - self.braking_times(self.sigmas(self.q1 - q))[-1])


def bang_bang(inertia: Function, gravity_torque: Function, potential: Function, q0: float, q1: float,
              torque_limit: float, panels: int = 200) -> BangBangResult:
    """Time-optimal rest-to-rest move q0 -> q1 of J(q) q'' + J' q'^2 / 2 + V'(q) = T, |T| <= torque_limit.

    ``inertia``, ``gravity_torque`` and ``potential`` are J, V' and V (V' = dV/dq), vectorised over
    angles. Refused (success False) unless torque_limit > |V'| on [q0, q1] (then the move is
    bang-bang with one switch) and q0 != q1. The trajectory has ``panels`` + 1 points per arc.
    """
    fail = lambda msg: BangBangResult(False, msg, q0, q1, torque_limit)
    if q1 == q0:
        return fail("start and target are the same angle: no move")
    if torque_limit <= 0:
        return fail(f"torque_limit must be positive, got {torque_limit}")
    probe = np.linspace(q0, q1, 2001)
    worst = int(np.argmax(np.abs(gravity_torque(probe))))
    gmax = float(abs(gravity_torque(probe[worst])))
    if gmax >= torque_limit:
        return fail(f"torque_limit {torque_limit:.4g} N m does not exceed the gravity torque "
                    f"{gmax:.4g} N m at q = {probe[worst]:.4g} rad: the mechanism cannot be held there, "
                    "so the time-optimal move is not a single-switch bang-bang")
    arcs = _Arcs(inertia, potential, q0, q1, torque_limit, panels)
    d, qs = arcs.direction, arcs.switch
    sig1, sig2 = arcs.sigmas(qs - q0), arcs.sigmas(q1 - qs)
    t1, t2 = arcs.forward_times(sig1), arcs.braking_times(sig2)
    ts, tf = t1[-1], t1[-1] + t2[-1]
    qa, qb = q0 + d * sig1 ** 2, (q1 - d * sig2 ** 2)[::-1]
    energy = np.maximum(np.concatenate([arcs.forward(qa), arcs.braking(qb)]), 0.0)
    q = np.concatenate([qa, qb])
    rate = d * np.sqrt(2.0 * energy / inertia(q))
    t = np.concatenate([t1, tf - t2[::-1]])
    torque = np.concatenate([np.full(len(qa), d * torque_limit), np.full(len(qb), -d * torque_limit)])
    rise = arcs.time_at(q0 + 0.9 * (q1 - q0), tf) - arcs.time_at(q0 + 0.1 * (q1 - q0), tf)
    return BangBangResult(True, "bang-bang, one switch", q0, q1, torque_limit, float(tf), float(ts), float(qs),
                          float(rise), float(np.max(np.abs(rate))), t, q, rate, torque)


def minimum_time_move(study: Study, q0: float, q1: float, torque_limit: float,
                      table: RigidTable | None = None, count: int = 32) -> BangBangResult:
    """Fastest rest-to-rest motor move q0 -> q1 of the rigid six-bar with |T| <= torque_limit at the output.

    The rotor's reflected inertia rotor_inertia * gear_ratio^2 (study.motor) is added to the
    mechanism's J(q); ``table`` (``control.rigid.tabulate_rigid``, covering [q0, q1]) saves
    tabulating the rigid six-bar again.
    """
    reach = max(abs(q0), abs(q1))
    table = table or tabulate_rigid(study, max(reach, 0.1), count)
    if not table.success:
        return BangBangResult(False, table.message, q0, q1, torque_limit)
    if reach > table.q_max + 1e-12:
        raise ValueError(f"table covers [{-table.q_max:.4g}, {table.q_max:.4g}] rad, the move "
                         f"[{min(q0, q1):.4g}, {max(q0, q1):.4g}] rad")
    rotor = study.motor.reflected_inertia()
    return bang_bang(lambda q: table.inertia(q) + rotor, table.gravity_torque, table.potential, q0, q1,
                     torque_limit)
