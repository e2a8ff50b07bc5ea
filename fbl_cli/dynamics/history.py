"""A run's coordinate history and mode shapes, kept small, with what it takes to draw the mechanism.

A mechanism is drawn as polylines ("chains") of body-fixed points: for the six-bar, one per
link from pin to pin through every LPM node (r1's two halves as one); for a generic mechanism,
one per body from its centre of mass to each of its joint points. A chain's first and last
points are its chord, from which a drawing magnifies the nodes' deflection
(``magnified_points``) without touching the rigid motion.

Storage: coordinates as float32 (absolute error ~2e-8 m on a 0.3 m mechanism), every k-th
sample with k the smallest that keeps the float32 payload under ``MAX_BYTES`` (a 2 s thesis run
at the 0.7 ms step: every 2nd sample, 1.4 ms). Float32 coordinates would put that error into a
magnified deflection, so the node deflections are kept separately: the timeseries' transverse
deflection columns (the sensors of ``mechanism._add_deflection_sensors``), float32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from fbl_cli.mechanism import BuiltModel, LinkChain
from fbl_cli.mechanism.fe import shape_stations
from fbl_cli.multibody import Model

MAX_BYTES = 1_000_000  # float32 payload (coordinates, deflections, signal) of one run's history
CURVED_SAMPLES = 9  # points drawn along a rigid curved link
SIGNALS = ("driving_torque", "driving_force")  # the load shown beside an animation, if the run has one


@dataclass
class Drawing:
    """How to draw a mechanism from its coordinates: chains of body-fixed points (see the module doc)."""

    chain_names: tuple[str, ...]  # (C,)
    point_chain: np.ndarray  # (P,) chain of each point; a chain's points are contiguous, pin to pin
    point_body: np.ndarray  # (P,) body index (n_bodies: ground)
    point_local: np.ndarray  # (P, 2) body-fixed coordinates [m]
    point_node: np.ndarray  # (P,) column of the point's deflection in MotionHistory.deflection, -1 if none
    ground: np.ndarray  # (G, 2) ground pivots [m]

    def chains(self) -> list[np.ndarray]:
        """The point indices of each chain, in order."""
        return [np.flatnonzero(self.point_chain == c) for c in range(len(self.chain_names))]

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"chain_names": np.array(self.chain_names, dtype=str), "point_chain": self.point_chain,
                "point_body": self.point_body, "point_local": self.point_local, "point_node": self.point_node, "ground": self.ground}

    @classmethod
    def from_arrays(cls, data) -> "Drawing":
        return cls(tuple(str(n) for n in data["chain_names"]), *(np.asarray(data[k]) for k in (
            "point_chain", "point_body", "point_local", "point_node", "ground")))


def _curved(chain: LinkChain) -> bool:
    """Whether the link's centre line leaves its chord (a quarter-circle crank, say)."""
    a, b = (np.asarray(chain.centre_line(x), float) for x in (chain.breaks[0], chain.breaks[-1]))
    mid = np.asarray(chain.centre_line(0.5 * (chain.breaks[0] + chain.breaks[-1])), float)
    return bool(np.hypot(*(mid - 0.5 * (a + b))) > 1e-9 * max(np.hypot(*(b - a)), 1e-12))


def _chain_points(chain: LinkChain) -> list[tuple[str, np.ndarray, int]]:
    """(body, build-pose point, node number or 0) along a link: pins and nodes (the deflection sensors')."""
    s, bodies = shape_stations(chain), chain.bodies
    out = [(bodies[0], np.asarray(chain.centre_line(s[0]), float), 0)]
    if len(bodies) == 1 and _curved(chain):  # a rigid arc: sampled, one body
        out += [(bodies[0], np.asarray(chain.centre_line(x), float), 0)
                for x in np.linspace(s[0], s[-1], CURVED_SAMPLES)[1:-1]]
    out += [(bodies[k], np.asarray(chain.centre_line(s[k]), float), k) for k in range(1, len(s) - 1)]
    out.append((bodies[-1], np.asarray(chain.centre_line(s[-1]), float), 0))
    return out


def sixbar_drawing(built: BuiltModel) -> Drawing:
    """Links a, b, c, r and r1 (its halves as one, as the deflection sensors read it), pin to pin through every node."""
    model, L = built.model, built.links
    r1a, r1b = L["r1a"], L["r1b"]
    r1 = LinkChain("r1", r1a.bodies + r1b.bodies, np.concatenate([r1a.breaks, r1b.breaks[1:]]),
                   r1a.centre_line, r1a.length)
    return _drawing(("a", "b", "c", "r", "r1"), _chain_rows(built, (L["a"], L["b"], L["c"], L["r"], r1)),
                    _ground(model))


def _chain_rows(built: BuiltModel, chains) -> list:
    """Drawing rows of links drawn pin to pin through every node, numbered in the order given."""
    model = built.model
    columns = {name: k for k, name in enumerate(deflection_columns(built))}
    rows = []
    for c, chain in enumerate(chains):
        for body, at, node in _chain_points(chain):
            col = columns.get(f"{chain.name}_deflection_{node} [m]", -1) if node else -1
            rows.append((c, model.body_index(body), model.local_point(body, at), col))
    return rows


def generic_drawing(model: Model, built: BuiltModel | None = None) -> Drawing:
    """Each link of ``built`` pin to pin through its nodes (as the six-bar's), each other body as segments
    from its centre of mass to each of its joint (and spring, load) points."""
    links = built.links if built is not None else {}
    rows = _chain_rows(built, links.values()) if links else []
    names = list(links)
    pieces = {model.body_index(b) for chain in links.values() for b in chain.bodies}
    for p, b in enumerate(model.pt_body):
        if b == model.n_bodies or b in pieces:
            continue
        local = np.asarray(model.pt_local[p], float)
        for at in (np.zeros(2), local):
            rows.append((len(names), int(b), at, -1))
        names.append(model.bodies[b].name)
    return _drawing(tuple(names), rows, _ground(model))


def _ground(model: Model) -> np.ndarray:
    at = model.pt_local[model.pt_body == model.n_bodies]
    return np.unique(np.round(at, 12), axis=0).reshape(-1, 2)


def _drawing(names, rows, ground) -> Drawing:
    cols = list(zip(*rows)) if rows else [[]] * 4
    return Drawing(names, np.array(cols[0], int), np.array(cols[1], int), np.array(cols[2], float).reshape(-1, 2),
                   np.array(cols[3], int), ground)


def drawing(built: BuiltModel) -> Drawing:
    """The six-bar's link drawing when the model is one, else each body's stick figure."""
    return sixbar_drawing(built) if built.sixbar else generic_drawing(built.model, built)


def deflection_columns(built: BuiltModel) -> list[str]:
    """The timeseries columns of every LPM node's transverse deflection, link by link."""
    return [f"{name} [m]" for names in built.deflection_sensors.values() for name in names]


# ---------------------------------------------------------------- positions


def body_points(drawing: Drawing, q: np.ndarray) -> np.ndarray:
    """(P, 2) global position of every point at coordinates q (each carried by its body)."""
    qe = np.append(np.asarray(q, float), np.zeros(3)).reshape(-1, 3)  # the ground as a last body at rest
    x, y, th = qe[drawing.point_body].T
    c, s = np.cos(th), np.sin(th)
    lx, ly = drawing.point_local.T
    return np.column_stack([x + c * lx - s * ly, y + s * lx + c * ly])


def magnified_points(drawing: Drawing, q: np.ndarray, deflection: np.ndarray, magnify: float) -> np.ndarray:
    """(P, 2) points with each node's transverse deflection from its chain's chord drawn ``magnify`` times.

    The model's pose at q, each node moved by (magnify - 1) times its deflection (a ``deflection``
    entry: the timeseries' sensor, kept at full precision) along the chord's left normal, the
    chord running from the chain's first to its last point. At 1 it is the model's pose; the
    float32 rounding of q (~1e-8 m) is never magnified.
    """
    pts = body_points(drawing, q)
    if not len(deflection) or magnify == 1.0:
        return pts
    d = np.where(drawing.point_node >= 0, np.asarray(deflection, float)[drawing.point_node.clip(0)], 0.0)
    for idx in drawing.chains():
        chord = pts[idx[-1]] - pts[idx[0]]
        length = float(np.hypot(*chord))
        if length:
            pts[idx] += np.outer((magnify - 1.0) * d[idx], np.array([-chord[1], chord[0]]) / length)
    return pts


def point_displacement(drawing: Drawing, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """(P, 2) first-order displacement of every point when the coordinates move by dq from q (a mode shape).

    Exact in dq (rotations linearised): d = (dx - dtheta * ry, dy + dtheta * rx), r the point's arm.
    """
    qe = np.append(np.asarray(q, float), np.zeros(3)).reshape(-1, 3)
    de = np.append(np.asarray(dq, float), np.zeros(3)).reshape(-1, 3)
    arm = body_points(drawing, q) - qe[drawing.point_body, :2]
    d = de[drawing.point_body]
    return np.column_stack([d[:, 0] - d[:, 2] * arm[:, 1], d[:, 1] + d[:, 2] * arm[:, 0]])


def size(drawing: Drawing, q: np.ndarray) -> float:
    """Largest extent [m] of the mechanism drawn at q (1 if it is a point)."""
    pts = np.vstack([body_points(drawing, q), drawing.ground])
    return float(np.ptp(pts, axis=0).max()) or 1.0


# ---------------------------------------------------------------- a run's history


@dataclass
class MotionHistory:
    """Every k-th sample of a run: time, coordinates, node deflections and the driving load; the drawing."""

    t: np.ndarray  # (S,) [s]
    q: np.ndarray  # (S, n) float32: x [m], y [m], angle [rad] of each body
    deflection: np.ndarray  # (S, D) float32 [m], columns ``deflection_names``
    deflection_names: tuple[str, ...]
    signal: np.ndarray  # (S,) float32 driving torque or force (empty if the run has none)
    signal_name: str  # its column name with the unit, e.g. 'driving_torque [N m]' ('' if none)
    drawing: Drawing
    pattern: str  # the six-bar's, '' for a generic mechanism
    every: int  # k: the run's samples kept
    run_step: float  # median sample step of the run [s]

    def to_arrays(self) -> dict[str, np.ndarray]:
        head = {"kind": np.array("motion"), "t": self.t, "q": self.q, "deflection": self.deflection,
                "deflection_names": np.array(self.deflection_names, dtype=str), "signal": self.signal,
                "signal_name": np.array(self.signal_name), "pattern": np.array(self.pattern),
                "every": np.array(self.every), "run_step": np.array(self.run_step)}
        return head | self.drawing.to_arrays()

    @classmethod
    def from_arrays(cls, data) -> "MotionHistory":
        return cls(np.asarray(data["t"], float), np.asarray(data["q"]), np.asarray(data["deflection"]),
                   tuple(str(n) for n in data["deflection_names"]), np.asarray(data["signal"]),
                   str(data["signal_name"]), Drawing.from_arrays(data), str(data["pattern"]), int(data["every"]),
                   float(data["run_step"]))


def decimation(samples: int, width: int, max_bytes: int = MAX_BYTES) -> int:
    """The smallest k such that every k-th of ``samples`` rows of ``width`` float32 values fits ``max_bytes``."""
    return max(1, math.ceil(samples * max(width, 1) * 4 / max_bytes))


def motion_history(built: BuiltModel, t: np.ndarray, q: np.ndarray, frame: pd.DataFrame,
                   max_bytes: int = MAX_BYTES) -> MotionHistory:
    """The history of a run (times ``t``, coordinates ``q``, its timeseries ``frame``) to store beside it."""
    names = [c for c in deflection_columns(built) if c in frame.columns]
    signal = next((c for c in frame.columns if c.split(" [")[0] in SIGNALS), "")
    k = decimation(len(t), q.shape[1] + len(names) + 1, max_bytes)
    keep = np.unique(np.append(np.arange(0, len(t), k), len(t) - 1)) if len(t) else np.zeros(0, int)
    defl = frame[names].to_numpy(float)[keep] if names else np.zeros((len(keep), 0))
    sig = frame[signal].to_numpy(float)[keep] if signal else np.zeros(0)
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return MotionHistory(np.asarray(t, float)[keep], np.asarray(q)[keep].astype(np.float32),
                         defl.astype(np.float32), tuple(names), sig.astype(np.float32), signal,
                         drawing(built), built.pattern, k, step)


@dataclass
class ModeShapes:
    """Mode shapes at a held pose, with their labels and the drawing."""

    q: np.ndarray  # (n,) the trimmed pose
    shapes: np.ndarray  # (n, modes), unit max-norm
    labels: tuple[str, ...]
    drawing: Drawing
    pattern: str
    angle: float  # motor angle held [rad]

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"kind": np.array("modes"), "q": self.q, "shapes": self.shapes,
                "labels": np.array(self.labels, dtype=str), "pattern": np.array(self.pattern),
                "angle": np.array(self.angle)} | self.drawing.to_arrays()

    @classmethod
    def from_arrays(cls, data) -> "ModeShapes":
        return cls(np.asarray(data["q"], float), np.asarray(data["shapes"], float),
                   tuple(str(x) for x in data["labels"]), Drawing.from_arrays(data), str(data["pattern"]),
                   float(data["angle"]))


def history_kind(data) -> str:
    """'motion' or 'modes': what a stored history holds."""
    return str(data["kind"]) if "kind" in data else "unknown"

