"""Sensors: named outputs computed from a trajectory (vectorised over time).

Each sensor maps coordinates Q (T, n), velocities V (T, n) and multipliers
L (T, m) to one signal (T,). Points are given as (body, global point in the
model's initial pose), as for joints.
"""

from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from fbl_cli.multibody import springs
from fbl_cli.multibody.model import GROUND, Model, perp


def _point(model: Model, Q: np.ndarray, V: np.ndarray, body: str, at,
           local: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (T, 2) of a body-fixed point (``local``: its body-fixed coordinates, if known)."""
    s = model.local_point(body, at) if local is None else local
    if body == GROUND:
        T = Q.shape[0]
        return np.tile(s, (T, 1)), np.zeros((T, 2))
    k = model.body_index(body)
    c, sn = np.cos(Q[:, 3 * k + 2]), np.sin(Q[:, 3 * k + 2])
    ax, ay = c * s[0] - sn * s[1], sn * s[0] + c * s[1]
    w = V[:, 3 * k + 2]
    pos = np.column_stack([Q[:, 3 * k] + ax, Q[:, 3 * k + 1] + ay])
    vel = np.column_stack([V[:, 3 * k] - ay * w, V[:, 3 * k + 1] + ax * w])
    return pos, vel


def _point_at(model: Model, q: np.ndarray, body: str, at, local: np.ndarray | None = None) -> tuple[float, float]:
    """Position of a body-fixed point at one pose q, in floats (``local``: its body-fixed coordinates, if known)."""
    s = model.local_point(body, at) if local is None else local
    if body == GROUND:
        return float(s[0]), float(s[1])
    k = model.body_index(body)
    c, sn = math.cos(q[3 * k + 2]), math.sin(q[3 * k + 2])
    return q[3 * k] + c * s[0] - sn * s[1], q[3 * k + 1] + sn * s[0] + c * s[1]


def _kept_locals(sensor, model: Model, points) -> tuple:
    """The body-fixed coordinates of ``points`` ((body, global point) pairs) of ``sensor``, kept on it while the
    compiled model's initial pose (what ``Model.local_point`` reads them in) has the values they were worked out in;
    worked out each time on a model not compiled. A sampled controller reads its sensors every sample."""
    key = model._q0.tobytes() if model._compiled else None
    kept = sensor.__dict__.get("_locals_kept")
    if key is None or kept is None or kept[0] != key:
        found = tuple(model.local_point(body, at) for body, at in points)
        if key is None:
            return found
        sensor._locals_kept = (key, found)
    return sensor._locals_kept[1]


def _angle(model: Model, X: np.ndarray, body: str) -> np.ndarray:
    return np.zeros(X.shape[0]) if body == GROUND else X[:, 3 * model.body_index(body) + 2]


class UnknownSensorError(ValueError):
    """A sensor name the model's sensor list does not have (bad input, not a failed run)."""


def sensors_named(sensors, names, where: str = "") -> dict[str, "Sensor"]:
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

    def evaluate(self, model, Q, V, L):
        j = model.joint(self.joint)
        X = V if self.rate else Q
        return _angle(model, X, j.body_j) - _angle(model, X, j.body_i) - (0.0 if self.rate else self.offset)

    def value(self, model, q, v, lam):
        """The angle (or rate) at one state, in plain floats (a sampled controller reads it every sample)."""
        j = model.joint(self.joint)
        x = v if self.rate else q
        angle = lambda body: 0.0 if body == GROUND else float(x[3 * model.body_index(body) + 2])  # noqa: E731
        return angle(j.body_j) - angle(j.body_i) - (0.0 if self.rate else self.offset)


@dataclass
class JointSlide(Sensor):
    """Slide of a prismatic joint along its axis (m), 0 in the initial pose, or its rate (m/s)."""

    joint: str = ""
    rate: bool = False

    def evaluate(self, model, Q, V, L):
        p = next(j for j in model.prismatics if j.name == self.joint)
        pi, vi = _point(model, Q, V, p.body_i, p.at)
        pj, vj = _point(model, Q, V, p.body_j, p.at)
        u0 = np.asarray(p.axis, float) / np.linalg.norm(p.axis)
        u_local = model.local_point(p.body_i, u0) - model.local_point(p.body_i, (0.0, 0.0))
        th = _angle(model, Q, p.body_i)
        c, sn = np.cos(th), np.sin(th)
        u = np.column_stack([c * u_local[0] - sn * u_local[1], sn * u_local[0] + c * u_local[1]])
        if not self.rate:
            return np.einsum("ij,ij->i", u, pj - pi)
        w = _angle(model, V, p.body_i)
        du = np.column_stack([-u[:, 1] * w, u[:, 0] * w])
        return np.einsum("ij,ij->i", u, vj - vi) + np.einsum("ij,ij->i", du, pj - pi)


@dataclass
class PointCoordinate(Sensor):
    """x or y of a body point (m), or of its velocity (m/s)."""

    body: str = ""
    at: tuple[float, float] = (0.0, 0.0)
    axis: int = 0
    rate: bool = False

    def evaluate(self, model, Q, V, L):
        p, pv = _point(model, Q, V, self.body, self.at)
        return (pv if self.rate else p)[:, self.axis]


@dataclass
class ChordAngle(Sensor):
    """Angle from +x of the line from one body point to another (rad), unwrapped in time."""

    start: tuple = ("", (0.0, 0.0))
    end: tuple = ("", (0.0, 0.0))
    offset: float = 0.0

    def evaluate(self, model, Q, V, L):
        p0, _ = _point(model, Q, V, *self.start)
        p1, _ = _point(model, Q, V, *self.end)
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

    def _initial_offset(self, model) -> np.ndarray:
        """The offset in the model's initial pose, worked out once per initial pose and body numbering (a closed
        loop reads this sensor at every sample)."""
        q0 = model.initial_coordinates()[None]
        key = (q0.tobytes(), tuple(b if b == GROUND else model.body_index(b) for b, _ in (self.start, self.end,
                                                                                          self.node)))
        cached = self.__dict__.get("_initial")
        if cached is None or cached[0] != key:
            self._initial = (key, self._offset(model, q0, np.zeros_like(q0))[0])
        return self._initial[1]

    def _offset(self, model, Q, V):
        s0, s1, sn = _kept_locals(self, model, (self.start, self.end, self.node))
        p0, _ = _point(model, Q, V, *self.start, s0)
        p1, _ = _point(model, Q, V, *self.end, s1)
        pn, _ = _point(model, Q, V, *self.node, sn)
        e = p1 - p0
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        return np.einsum("ij,ij->i", pn - p0, perp(e)), perp(e)

    def evaluate(self, model, Q, V, L):
        d0 = self._initial_offset(model)
        d, normal = self._offset(model, Q, V)
        d = d - d0
        if self.component == "transverse":
            return d
        return d * normal[:, 0 if self.component == "x" else 1]


@dataclass
class DriverLoad(Sensor):
    """Torque (N m) or force the driver applies, positive along its coordinate."""

    driver: str = ""

    def evaluate(self, model, Q, V, L):
        k = [d.name for d in model.driver_rows].index(self.driver)
        return -L[:, model.n_constraints - len(model.driver_rows) + k]


@dataclass
class SpringLoad(Sensor):
    """Torque of a rotational spring-damper (N m) or tension of a translational one (N)."""

    spring: str = ""

    def evaluate(self, model, Q, V, L):
        for k, sp in enumerate(model.rotational_springs):
            if sp.name == self.spring:
                phi = _angle(model, Q, sp.body_j) - _angle(model, Q, sp.body_i) - model.rs_rest[k]
                rate = _angle(model, V, sp.body_j) - _angle(model, V, sp.body_i)
                return springs.rotational_torque(sp.stiffness, sp.damping, phi, rate)
        for k, sp in enumerate(model.translational_springs):
            if sp.name == self.spring:
                pi, vi = _point(model, Q, V, sp.body_i, sp.point_i)
                pj, vj = _point(model, Q, V, sp.body_j, sp.point_j)
                d = pj - pi
                length = np.linalg.norm(d, axis=1)
                rate = np.einsum("ij,ij->i", d, vj - vi) / length
                return springs.translational_tension(sp.stiffness, sp.damping, length - model.ts_rest[k], rate)
        raise KeyError(f"unknown spring {self.spring!r}")
