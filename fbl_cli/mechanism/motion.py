"""Reference motor-angle motion: chained point-to-point profiles or an interpolated table.

All functions are vectorised over numpy time arrays; angles in rad, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from fbl_cli.schema import ReferenceMotion, Segment

if TYPE_CHECKING:  # scipy.interpolate (~0.3 s to import) only for a table reference, in ``table_spline``
    from scipy.interpolate import CubicSpline

# A normalised profile maps s in [0, 1] to (p, dp/ds, d2p/ds2) with p(0) = 0, p(1) = 1.
Profile = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def quintic(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 10s^3 - 15s^4 + 6s^5: zero rate and acceleration at both ends."""
    p = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    dp = 30.0 * s**2 * (1.0 - s) ** 2
    ddp = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return p, dp, ddp


def cycloidal(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cycloidal s - sin(2 pi s)/(2 pi): zero rate and acceleration at both ends."""
    w = 2.0 * np.pi
    p = s - np.sin(w * s) / w
    dp = 1.0 - np.cos(w * s)
    ddp = w * np.sin(w * s)
    return p, dp, ddp


def trapezoidal(s: np.ndarray, accel_fraction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trapezoidal velocity: constant acceleration for fraction f, cruise, symmetric deceleration."""
    f = accel_fraction
    v = 1.0 / (1.0 - f)
    a = v / f
    rising, falling = s < f, s > 1.0 - f
    p = np.where(rising, 0.5 * a * s**2, 0.5 * a * f**2 + v * (s - f))
    p = np.where(falling, 1.0 - 0.5 * a * (1.0 - s) ** 2, p)
    dp = np.where(rising, a * s, np.where(falling, a * (1.0 - s), v))
    ddp = np.where(rising, a, np.where(falling, -a, 0.0))
    return p, dp, ddp


def profile_function(profile: str, accel_fraction: float = 0.25) -> Profile:
    """Select the normalised profile function by name (step has none: it is a jump)."""
    if profile == "quintic":
        return quintic
    if profile == "cycloidal":
        return cycloidal
    if profile == "trapezoidal":
        return lambda s: trapezoidal(s, accel_fraction)
    raise ValueError(f"no smooth profile named '{profile}'")


@dataclass(frozen=True)
class Move:
    """One scheduled move: from q0 at t0 to q1 over duration (0 = step), then hold."""

    q0: float
    q1: float
    t0: float
    duration: float
    hold: float
    profile: str
    accel_fraction: float

    @property
    def motion_end(self) -> float:
        """Time at which the motion stops (before the hold); a step ends at its start."""
        return self.t0 if self.profile == "step" else self.t0 + self.duration

    @property
    def end(self) -> float:
        """Time at which the move and its hold are over."""
        return self.t0 + self.duration + self.hold


def schedule(start: float, segments: tuple[Segment, ...] | list[Segment]) -> tuple[Move, ...]:
    """Chain segments into timed moves; each starts at the previous target and end time."""
    moves: list[Move] = []
    q, t = start, 0.0
    for seg in segments:
        move = Move(q, seg.target, t, seg.duration, seg.hold, seg.profile, seg.accel_fraction)
        moves.append(move)
        q, t = seg.target, move.end
    return tuple(moves)


def evaluate_move(move: Move, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle, rate, acceleration of one move at times t >= move.t0 (clamped to its end values)."""
    h = move.q1 - move.q0
    if move.profile == "step":
        zeros = np.zeros_like(t)
        return np.full_like(t, move.q1), zeros, zeros.copy()
    T = move.duration
    s = np.clip((t - move.t0) / T, 0.0, 1.0)
    p, dp, ddp = profile_function(move.profile, move.accel_fraction)(s)
    inside = (t >= move.t0) & (t <= move.t0 + T)
    return move.q0 + h * p, np.where(inside, h * dp / T, 0.0), np.where(inside, h * ddp / T**2, 0.0)


def evaluate_moves(
    start: float, moves: tuple[Move, ...], t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Piecewise evaluation: hold `start` before the first move; each later move overrides from its t0."""
    angle = np.full_like(t, start, dtype=float)
    rate = np.zeros_like(angle)
    accel = np.zeros_like(angle)
    for move in moves:
        active = t >= move.t0
        if not np.any(active):
            break
        q, qd, qdd = evaluate_move(move, t[active])
        angle[active], rate[active], accel[active] = q, qd, qdd
    return angle, rate, accel


def table_spline(t: np.ndarray, angle: np.ndarray) -> CubicSpline:
    """Clamped cubic spline (zero end rates) through the table points."""
    from scipy.interpolate import CubicSpline

    return CubicSpline(np.asarray(t, float), np.asarray(angle, float), bc_type="clamped")


def evaluate_spline(spline: CubicSpline, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spline angle, rate, acceleration; constant (end values, zero rates) outside the table."""
    t0, t1 = spline.x[0], spline.x[-1]
    tc = np.clip(t, t0, t1)
    inside = (t >= t0) & (t <= t1)
    return spline(tc), np.where(inside, spline(tc, 1), 0.0), np.where(inside, spline(tc, 2), 0.0)


@dataclass(frozen=True)
class Reference:
    """Reference motor angle q_ref(t) with its first two derivatives."""

    start: float
    end_time: float
    move_end_times: tuple[float, ...]
    moves: tuple[Move, ...] = ()
    spline: Optional[CubicSpline] = None

    @classmethod
    def from_schema(
        cls, ref: ReferenceMotion, table: tuple[np.ndarray, np.ndarray] | None = None
    ) -> "Reference":
        """Build from the schema; a table reference needs the loaded (time, angle) arrays."""
        if ref.table is not None:
            if table is None:
                raise ValueError("reference uses a table: pass the arrays from io.load_motion_table")
            spline = table_spline(*table)
            t_end = float(spline.x[-1])
            return cls(float(spline(spline.x[0])), t_end, (t_end,), spline=spline)
        moves = schedule(ref.start, ref.segments)
        end_time = moves[-1].end if moves else 0.0
        return cls(ref.start, end_time, tuple(m.motion_end for m in moves), moves=moves)

    def evaluate(self, t: float | np.ndarray) -> tuple:
        """(angle [rad], rate [rad/s], acceleration [rad/s^2]) at t; floats for scalar t, arrays otherwise."""
        if isinstance(t, float) and self.spline is None:
            return self._evaluate_scalar(t)
        tt = np.asarray(t, dtype=float)
        flat = np.atleast_1d(tt).ravel()
        if self.spline is not None:
            out = evaluate_spline(self.spline, flat)
        else:
            out = evaluate_moves(self.start, self.moves, flat)
        if tt.ndim == 0:
            return tuple(float(x[0]) for x in out)
        return tuple(x.reshape(tt.shape) for x in out)

    def _evaluate_scalar(self, t: float) -> tuple[float, float, float]:
        """The same as ``evaluate`` for one time, in plain floats: the integrator calls it every step."""
        current = None
        for move in self.moves:
            if t >= move.t0:
                current = move
        if current is None:
            return self.start, 0.0, 0.0
        m = current
        if m.profile == "step":
            return m.q1, 0.0, 0.0
        if t > m.t0 + m.duration:
            return m.q1, 0.0, 0.0
        s = (t - m.t0) / m.duration
        p, dp, ddp = profile_function(m.profile, m.accel_fraction)(s)
        h, T = m.q1 - m.q0, m.duration
        return float(m.q0 + h * p), float(h * dp / T), float(h * ddp / T ** 2)
