"""Sensors: named outputs computed from a trajectory (vectorised over time).

Each sensor maps coordinates Q (T, n), velocities V (T, n) and multipliers
L (T, m) to one signal (T,). Points are given as (body, global point in the
model's initial pose), as for joints. ``evaluate_sensors`` reads many sensors
of one trajectory through one ``TrajectoryPoints``: each body's sine and cosine,
each point's position and each chord worked out once, velocities only for the
sensors that read them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fbl_cli.multibody import springs
from fbl_cli.multibody.model import GROUND, Model, perp


class TrajectoryPoints:
    """Body-fixed points along a trajectory, each worked out once and shared by the sensors that read it.

    Parameters
    ----------
    model : Model
        The model the trajectory is of.
    Q, V : np.ndarray
        Coordinates and velocities (T, n); V is read only by rate sensors.

    Each body's cos and sin are taken of its own column of Q (as one sensor alone takes them, so
    the numbers do not depend on which sensors share them), a point's position is computed once,
    its velocity only when a sensor reads it, and the body-fixed coordinates of a point given in
    the model's initial pose once (``Model.local_point``).
    """

    def __init__(self, model: Model, Q: np.ndarray, V: np.ndarray):
        self.model, self.Q, self.V = model, Q, V
        self._index: dict[str, int] = {}
        self._rotations: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._locals: dict[tuple[str, bytes], np.ndarray] = {}
        self._points: dict[tuple[str, bytes], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._velocities: dict[tuple[str, bytes], np.ndarray] = {}
        self._chords: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._initial: TrajectoryPoints | None = None

    def index(self, body: str) -> int:
        """The body's index in the model (``Model.body_index``)."""
        if body not in self._index:
            self._index[body] = self.model.body_index(body)
        return self._index[body]

    def angle(self, body: str, rate: bool = False) -> np.ndarray:
        """The body's angle (T,) [rad] (with ``rate``, its angular velocity [rad/s]); 0 for the ground."""
        X = self.V if rate else self.Q
        return np.zeros(X.shape[0]) if body == GROUND else X[:, 3 * self.index(body) + 2]

    def rotation(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the body's angle (T,)."""
        if body not in self._rotations:
            angle = self.angle(body)
            self._rotations[body] = np.cos(angle), np.sin(angle)
        return self._rotations[body]

    def local(self, body: str, at) -> np.ndarray:
        """Body-fixed coordinates of the global point ``at`` of the initial pose (``Model.local_point``)."""
        key = (body, np.asarray(at, float).tobytes())
        if key not in self._locals:
            self._locals[key] = self.model.local_point(body, at)
        return self._locals[key]

    def _point(self, body: str, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (T, 2) of the body-fixed point s and its rotated offset (ax, ay)."""
        key = (body, s.tobytes())
        if key not in self._points:
            if body == GROUND:
                T = self.Q.shape[0]
                self._points[key] = np.tile(s, (T, 1)), np.zeros(T), np.zeros(T)
            else:
                k = self.index(body)
                c, sn = self.rotation(body)
                ax, ay = c * s[0] - sn * s[1], sn * s[0] + c * s[1]
                self._points[key] = np.column_stack([self.Q[:, 3 * k] + ax, self.Q[:, 3 * k + 1] + ay]), ax, ay
        return self._points[key]

    def position(self, body: str, s: np.ndarray) -> np.ndarray:
        """Position (T, 2) [m] of the point with body-fixed coordinates ``s`` (``local``)."""
        return self._point(body, s)[0]

    def velocity(self, body: str, s: np.ndarray) -> np.ndarray:
        """Velocity (T, 2) [m/s] of the point with body-fixed coordinates ``s`` (``local``)."""
        key = (body, s.tobytes())
        if key not in self._velocities:
            if body == GROUND:
                self._velocities[key] = np.zeros((self.Q.shape[0], 2))
            else:
                k, (_, ax, ay) = self.index(body), self._point(body, s)
                w = self.V[:, 3 * k + 2]
                self._velocities[key] = np.column_stack([self.V[:, 3 * k] - ay * w, self.V[:, 3 * k + 1] + ax * w])
        return self._velocities[key]

    def chord(self, start: tuple[str, np.ndarray], end: tuple[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The start point (T, 2) and the unit left normal (T, 2) of the chord from ``start`` to ``end``
        ((body, body-fixed coordinates) each)."""
        key = (start[0], start[1].tobytes(), end[0], end[1].tobytes())
        if key not in self._chords:
            p0, p1 = self.position(*start), self.position(*end)
            e = p1 - p0
            e /= np.linalg.norm(e, axis=1, keepdims=True)
            self._chords[key] = p0, perp(e)
        return self._chords[key]

    def initial(self) -> TrajectoryPoints:
        """The points of the model's initial pose (one sample, at rest), shared as these are (and with these the
        body indices and body-fixed coordinates, which do not depend on the pose)."""
        if self._initial is None:
            q0 = self.model.initial_coordinates()[None]
            self._initial = TrajectoryPoints(self.model, q0, np.zeros_like(q0))
            self._initial._index, self._initial._locals = self._index, self._locals
        return self._initial


def evaluate_sensors(model: Model, sensors, Q: np.ndarray, V: np.ndarray, L: np.ndarray) -> list[np.ndarray]:
    """Every sensor of ``sensors`` along one trajectory, sharing the points they read.

    Parameters
    ----------
    model : Model
        The compiled model.
    sensors : sequence of Sensor
        The sensors, in the order wanted.
    Q, V : np.ndarray
        Coordinates and velocities (T, n).
    L : np.ndarray
        Multipliers (T, m).

    Returns
    -------
    list of np.ndarray
        Each sensor's signal (T,), equal bit for bit to its own ``evaluate``.
    """
    points = TrajectoryPoints(model, Q, V)
    return [s.read(points, L) for s in sensors]


def _point_at(model: Model, q: np.ndarray, body: str, at, local: np.ndarray | None = None) -> tuple[float, float]:
    """Position of a body-fixed point at one pose q, in floats (``local``: its body-fixed coordinates, if known)."""
    s = model.local_point(body, at) if local is None else local
    if body == GROUND:
        return float(s[0]), float(s[1])
    k = model.body_index(body)
    c, sn = math.cos(q[3 * k + 2]), math.sin(q[3 * k + 2])
    return q[3 * k] + c * s[0] - sn * s[1], q[3 * k + 1] + sn * s[0] + c * s[1]


def _kept_locals(sensor, model: Model, points, local=None) -> tuple:
    """The body-fixed coordinates of ``points`` ((body, global point) pairs) of ``sensor``, kept on it while the
    compiled model's initial pose (what ``Model.local_point`` reads them in) has the values they were worked out in;
    worked out each time on a model not compiled (by ``local(body, at)``, default ``Model.local_point``). A sampled
    controller reads its sensors every sample."""
    key = model._q0.tobytes() if model._compiled else None
    kept = sensor.__dict__.get("_locals_kept")
    if key is None or kept is None or kept[0] != key:
        found = tuple((local or model.local_point)(body, at) for body, at in points)
        if key is None:
            return found
        sensor._locals_kept = (key, found)
    return sensor._locals_kept[1]


class UnknownSensorError(ValueError):
    """A sensor name the model's sensor list does not have (bad input, not a failed run)."""


def sensors_named(sensors, names, where: str = "") -> dict[str, Sensor]:
    """The sensors called ``names`` (in that order), by name: the one check of sensor names.

    Raises UnknownSensorError naming what is missing (prefixed by ``where``, e.g. the study field)
    and what there is, so every command refuses a misspelt name with the same exception and text.
    """
    by_name = {s.name: s for s in sensors}
    missing = [n for n in names if n not in by_name]
    if missing:
        raise UnknownSensorError(f"{where + ': ' if where else ''}no sensor {', '.join(missing)}; "
                                 f"available: {', '.join(sorted(by_name))}")
    return {n: by_name[n] for n in names}


@dataclass
class Sensor:
    name: str
    unit: str = ""

    def evaluate(self, model: Model, Q: np.ndarray, V: np.ndarray, L: np.ndarray) -> np.ndarray:
        """The signal (T,) along the trajectory Q, V (T, n), L (T, m)."""
        return self.read(TrajectoryPoints(model, Q, V), L)

    def read(self, points: TrajectoryPoints, L: np.ndarray) -> np.ndarray:
        """The signal (T,) from the shared ``points`` of a trajectory and its multipliers L (T, m)."""
        raise NotImplementedError

    def value(self, model: Model, q: np.ndarray, v: np.ndarray, lam: np.ndarray) -> float:
        """The sensor at one state."""
        return float(self.evaluate(model, q[None], v[None], np.atleast_1d(lam)[None])[0])


@dataclass
class JointAngle(Sensor):
    """Relative angle theta_j - theta_i of a revolute joint minus ``offset`` (rad) or its rate (rad/s)."""

    joint: str = ""
    offset: float = 0.0
    rate: bool = False

    def read(self, points, L):
        j = points.model.joint(self.joint)
        return (points.angle(j.body_j, self.rate) - points.angle(j.body_i, self.rate)
                - (0.0 if self.rate else self.offset))

    def value(self, model, q, v, lam):
        """The angle (or rate) at one state, in plain floats (a sampled controller reads it every sample)."""
        j = model.joint(self.joint)
        x = v if self.rate else q
        angle = lambda body: 0.0 if body == GROUND else float(x[3 * model.body_index(body) + 2])
        return angle(j.body_j) - angle(j.body_i) - (0.0 if self.rate else self.offset)


@dataclass
class JointSlide(Sensor):
    """Slide of a prismatic joint along its axis (m), 0 in the initial pose, or its rate (m/s)."""

    joint: str = ""
    rate: bool = False

    def read(self, points, L):
        p = next(j for j in points.model.prismatics if j.name == self.joint)
        si, sj = points.local(p.body_i, p.at), points.local(p.body_j, p.at)
        pi, pj = points.position(p.body_i, si), points.position(p.body_j, sj)
        u0 = np.asarray(p.axis, float) / np.linalg.norm(p.axis)
        u_local = points.local(p.body_i, u0) - points.local(p.body_i, (0.0, 0.0))
        c, sn = points.rotation(p.body_i)
        u = np.column_stack([c * u_local[0] - sn * u_local[1], sn * u_local[0] + c * u_local[1]])
        if not self.rate:
            return np.einsum("ij,ij->i", u, pj - pi)
        vi, vj = points.velocity(p.body_i, si), points.velocity(p.body_j, sj)
        w = points.angle(p.body_i, rate=True)
        du = np.column_stack([-u[:, 1] * w, u[:, 0] * w])
        return np.einsum("ij,ij->i", u, vj - vi) + np.einsum("ij,ij->i", du, pj - pi)


@dataclass
class PointCoordinate(Sensor):
    """x or y of a body point (m), or of its velocity (m/s)."""

    body: str = ""
    at: tuple[float, float] = (0.0, 0.0)
    axis: int = 0
    rate: bool = False

    def read(self, points, L):
        s = points.local(self.body, self.at)  # a copy: the points are shared, the signal is the caller's
        return (points.velocity if self.rate else points.position)(self.body, s)[:, self.axis].copy()


@dataclass
class ChordAngle(Sensor):
    """Angle from +x of the line from one body point to another (rad), unwrapped in time."""

    start: tuple = ("", (0.0, 0.0))
    end: tuple = ("", (0.0, 0.0))
    offset: float = 0.0

    def read(self, points, L):
        p0 = points.position(self.start[0], points.local(*self.start))
        p1 = points.position(self.end[0], points.local(*self.end))
        d = p1 - p0
        return np.unwrap(np.arctan2(d[:, 1], d[:, 0])) - self.offset

    def value(self, model, q, v, lam):
        """The angle at one state, in plain floats (a sampled controller reads it every sample)."""
        s0, s1 = _kept_locals(self, model, (self.start, self.end))
        p0, p1 = _point_at(model, q, *self.start, s0), _point_at(model, q, *self.end, s1)
        return math.atan2(p1[1] - p0[1], p1[0] - p0[0]) - self.offset


@dataclass
class ChordDeflection(Sensor):
    """Displacement of a node from the chord between two points, minus its value in the initial pose (m).

    ``component`` is 'transverse' (signed, along the chord's left normal), 'x' or 'y'
    (components of the transverse displacement vector).
    """

    start: tuple = ("", (0.0, 0.0))
    end: tuple = ("", (0.0, 0.0))
    node: tuple = ("", (0.0, 0.0))
    component: str = "transverse"

    def _initial_offset(self, points: TrajectoryPoints) -> np.ndarray:
        """The offset in the model's initial pose, worked out once per initial pose and body numbering (a closed
        loop reads this sensor at every sample)."""
        initial = points.initial()
        key = (initial.Q.tobytes(), tuple(b if b == GROUND else points.index(b) for b, _ in (self.start, self.end,
                                                                                               self.node)))
        cached = self.__dict__.get("_initial")
        if cached is None or cached[0] != key:
            self._initial = (key, self._offset(initial)[0])
        return self._initial[1]

    def _offset(self, points: TrajectoryPoints) -> tuple[np.ndarray, np.ndarray]:
        s0, s1, sn = _kept_locals(self, points.model, (self.start, self.end, self.node), points.local)
        p0, normal = points.chord((self.start[0], s0), (self.end[0], s1))
        pn = points.position(self.node[0], sn)
        return np.einsum("ij,ij->i", pn - p0, normal), normal

    def read(self, points, L):
        d0 = self._initial_offset(points)
        d, normal = self._offset(points)
        d = d - d0
        if self.component == "transverse":
            return d
        return d * normal[:, 0 if self.component == "x" else 1]


@dataclass
class DriverLoad(Sensor):
    """Torque (N m) or force the driver applies, positive along its coordinate."""

    driver: str = ""

    def read(self, points, L):
        model = points.model
        k = [d.name for d in model.driver_rows].index(self.driver)
        return -L[:, model.n_constraints - len(model.driver_rows) + k]


@dataclass
class SpringLoad(Sensor):
    """Torque of a rotational spring-damper (N m) or tension of a translational one (N)."""

    spring: str = ""

    def read(self, points, L):
        model = points.model
        for k, sp in enumerate(model.rotational_springs):
            if sp.name == self.spring:
                phi = points.angle(sp.body_j) - points.angle(sp.body_i) - model.rs_rest[k]
                rate = points.angle(sp.body_j, rate=True) - points.angle(sp.body_i, rate=True)
                return springs.rotational_torque(sp.stiffness, sp.damping, phi, rate)
        for k, sp in enumerate(model.translational_springs):
            if sp.name == self.spring:
                si, sj = points.local(sp.body_i, sp.point_i), points.local(sp.body_j, sp.point_j)
                d = points.position(sp.body_j, sj) - points.position(sp.body_i, si)
                length = np.linalg.norm(d, axis=1)
                rate = np.einsum("ij,ij->i", d, points.velocity(sp.body_j, sj) - points.velocity(sp.body_i, si)) / length
                return springs.translational_tension(sp.stiffness, sp.damping, length - model.ts_rest[k], rate)
        raise KeyError(f"unknown spring {self.spring!r}")
