"""Planar multibody model in absolute coordinates.

Each body has the coordinates (x, y, theta) of its centre of mass, so the
mass matrix is constant and diagonal; beam elements may add a constant mass coupling
between their two node bodies (a consistent element mass), which keeps it constant. Joints are algebraic constraints
Phi(q, t) = 0 with Lagrange multipliers; springs, gravity and applied loads
are generalized forces Q(q, v, t, u). Ground is a body with index
``GROUND`` whose coordinates are fixed at zero.

All element data are compiled into index arrays (``Model.compile``) so the
residual, the constraint Jacobian and the force tangents are a handful of
vectorised numpy operations, whatever the number of bodies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:  # scipy.sparse (~0.1 s to import) where a model has a mass coupling or its mass matrix is asked for
    import scipy.sparse as sp

GROUND = "ground"

Motion = Callable[[float], tuple[float, float, float]]
"""Prescribed coordinate f(t) -> (value, first derivative, second derivative)."""


def _csr_entries(rows: np.ndarray, cols: np.ndarray, values: np.ndarray, n: int):
    """(rows, columns, values) in the order of scipy's CSR matrix of these entries (by row, then column), an
    entry given twice summed as scipy sums it (a + b); None where one is given more than twice (scipy's sum
    then depends on the order its sort leaves them in)."""
    order = np.lexsort((cols, rows))
    r, c, v = rows[order], cols[order], values[order]
    key = r * n + c
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    counts = np.diff(np.r_[starts, len(key)])
    if np.any(counts > 2):
        return None
    summed = v[starts]
    two = counts == 2
    summed[two] = v[starts[two]] + v[starts[two] + 1]
    return r[starts], c[starts], summed


def rot(theta: np.ndarray) -> np.ndarray:
    """Rotation matrices R(theta), shape (..., 2, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def rotate(theta: np.ndarray, s: np.ndarray) -> np.ndarray:
    """R(theta) @ s for arrays of angles (n,) and local vectors (n, 2)."""
    c, sn = np.cos(theta), np.sin(theta)
    return np.stack([c * s[..., 0] - sn * s[..., 1], sn * s[..., 0] + c * s[..., 1]], -1)


def perp(v: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 2) by +90 degrees: d/dtheta of R(theta) s is perp(R s)."""
    return np.stack([-v[..., 1], v[..., 0]], -1)


@dataclass
class Body:
    name: str
    mass: float
    inertia: float
    position: tuple[float, float]
    angle: float = 0.0
    points: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class Revolute:
    """Pin joint at global point ``at`` (initial pose); ``at_j`` if body j's pin sits elsewhere there."""

    name: str
    body_i: str
    body_j: str
    at: tuple[float, float]
    at_j: tuple[float, float] | None = None


@dataclass
class Prismatic:
    """Relative translation of body j along ``axis`` (global, initial pose) of body i."""

    name: str
    body_i: str
    body_j: str
    at: tuple[float, float]
    axis: tuple[float, float]


@dataclass
class RotationalSpring:
    """Torque -k*(phi - rest) - c*phi_dot on the relative angle phi = theta_j - theta_i."""

    name: str
    body_i: str
    body_j: str
    stiffness: float
    damping: float
    rest: float | None = None  # default: relative angle in the initial pose


@dataclass
class TranslationalSpring:
    """Point-to-point spring-damper between a point of body i and one of body j."""

    name: str
    body_i: str
    point_i: tuple[float, float]
    body_j: str
    point_j: tuple[float, float]
    stiffness: float
    damping: float
    rest: float | None = None  # default: distance in the initial pose


@dataclass
class Beam:
    """A co-rotational Euler-Bernoulli beam element (``beam.py``) whose two nodes are the reference points
    (x, y, theta) of bodies i and j; the bodies carry the element's mass, and ``added_mass`` (6, 6), if
    given, is added to the mass matrix on (x_i, y_i, theta_i, x_j, y_j, theta_j) [kg, kg m^2]: the
    consistent mass less the lumped share the bodies carry (the link builder's choice).

    Stress-free in the initial pose. ``damping`` is stiffness-proportional: the end forces
    B^T (damping D) B q' on the deformation rates, as the LPM's b = alpha k.
    """

    name: str
    body_i: str
    body_j: str
    axial_stiffness: float  # EA
    bending_stiffness: float  # EI
    damping: float = 0.0  # alpha
    added_mass: np.ndarray | None = None  # constant (6, 6) mass coupling of the two nodes; None: none


@dataclass
class Torque:
    """Applied torque on a body: constant, a function of time, or a model input."""

    name: str
    body: str
    value: float | Callable[[float], float] | None = None  # None: a model input
    direction: float = 1.0  # +1: counter-clockwise; -1 makes a positive value act clockwise


@dataclass
class Force:
    """Applied force at a point of a body (global direction), constant or a function of time."""

    name: str
    body: str
    at: tuple[float, float]
    value: tuple[float, float] | Callable[[float], tuple[float, float]]


@dataclass
class Driver:
    """Prescribe a joint's coordinate = f(t): theta_j - theta_i - offset for a revolute joint,
    the slide u.(p_j - p_i) - offset along the axis for a prismatic one (0 in the initial pose)."""

    name: str
    joint: str
    motion: Motion
    offset: float | None = None  # default: relative angle in the initial pose


class Model:
    """A planar multibody system: add elements, then ``compile()``.

    Coordinates are ordered body by body, (x, y, theta) each. Constraint rows: every revolute's
    x row, then every revolute's y row, prismatic normal rows, prismatic angle rows, then the
    drivers in ``driver_rows`` order (those on revolute joints first, then those on prismatic ones).
    """

    def __init__(self, gravity: tuple[float, float] = (0.0, -9.81)):
        self.gravity = np.asarray(gravity, float)
        self.bodies: list[Body] = []
        self.revolutes: list[Revolute] = []
        self.prismatics: list[Prismatic] = []
        self.rotational_springs: list[RotationalSpring] = []
        self.translational_springs: list[TranslationalSpring] = []
        self.torques: list[Torque] = []
        self.forces: list[Force] = []
        self.drivers: list[Driver] = []
        self.beams: list[Beam] = []
        self._compiled = False
        self._coupling_entries = None  # the mass coupling's (rows, columns, values) as the beams give them
        self._coupling_csr = None  # those in scipy's CSR order, repeats summed (``coupling_times``)
        self._coupling_matrix = None  # ``mass_coupling``, made on first use

    # ---- building -------------------------------------------------------
    def add(self, element):
        """Add a Body, joint, spring, beam element, load or driver; returns it."""
        kind = {
            Body: self.bodies, Revolute: self.revolutes, Prismatic: self.prismatics,
            RotationalSpring: self.rotational_springs,
            TranslationalSpring: self.translational_springs,
            Torque: self.torques, Force: self.forces, Driver: self.drivers, Beam: self.beams,
        }[type(element)]
        names = {e.name for e in kind}
        if element.name in names or element.name == GROUND:
            raise ValueError(f"duplicate name {element.name!r}")
        kind.append(element)
        self._compiled = False
        return element

    def body_index(self, name: str) -> int:
        """Index of a body; ground is ``n_bodies``."""
        if name == GROUND:
            return len(self.bodies)
        for k, b in enumerate(self.bodies):
            if b.name == name:
                return k
        raise KeyError(f"unknown body {name!r}")

    def joint(self, name: str) -> Revolute:
        for j in self.revolutes:
            if j.name == name:
                return j
        raise KeyError(f"unknown revolute joint {name!r}")

    def require_compiled(self):
        """Raise a clear error when elements were added after the last ``compile()``."""
        if not self._compiled:
            raise RuntimeError("the model changed since it was compiled: call model.compile() first")

    @property
    def kernel_arrays(self):
        """What the compiled residual reads, by name (``kernel.KernelArrays``), made on first use: numba is
        imported with the kernel, which a trim or linearisation without it (``compiled=False``) never needs."""
        self.require_compiled()
        if self._kernel_arrays is None:
            from fbl_cli.multibody.kernel import KernelArrays

            self._kernel_arrays = KernelArrays.of(self)
        return self._kernel_arrays

    @property
    def n_bodies(self) -> int:
        return len(self.bodies)

    @property
    def n_coordinates(self) -> int:
        return 3 * len(self.bodies)

    @property
    def n_constraints(self) -> int:
        return 2 * len(self.revolutes) + 2 * len(self.prismatics) + len(self.drivers)

    @property
    def inputs(self) -> list[Torque]:
        """Torques whose value is supplied each step (controller inputs), in order."""
        return [t for t in self.torques if t.value is None]

    def initial_coordinates(self) -> np.ndarray:
        """Coordinates of the (approximate) pose the bodies were added in."""
        return np.array([[*b.position, b.angle] for b in self.bodies], float).ravel()

    def local_point(self, body: str, at, q0: np.ndarray | None = None) -> np.ndarray:
        """Body-fixed coordinates of a global point given in the pose q0 (initial by default)."""
        if body == GROUND:
            return np.asarray(at, float)
        if q0 is None:
            q0 = self._q0 if self._compiled else self.initial_coordinates()
        k = self.body_index(body)
        x, y, th = q0[3 * k:3 * k + 3]
        return rotate(np.array([-th]), (np.asarray(at, float) - [x, y])[None])[0]

    # ---- compilation ----------------------------------------------------
    def compile(self) -> "Model":
        """Turn the element lists into index arrays used by the evaluators."""
        q0 = self.initial_coordinates()
        self._q0 = q0
        nb = self.n_bodies
        self.mass_diagonal = np.array([[b.mass, b.mass, b.inertia] for b in self.bodies], float).ravel()
        if np.any(self.mass_diagonal <= 0):
            bad = next(b.name for b in self.bodies if b.mass <= 0 or b.inertia <= 0)
            raise ValueError(f"body {bad!r}: mass and inertia must be > 0")
        idx = self.body_index
        angle0 = np.append(q0[2::3], 0.0)

        # one table of every body-fixed point the elements use
        pt_body, pt_local = [], []

        def point(body, at):
            pt_body.append(idx(body))
            pt_local.append(self.local_point(body, at, q0))
            return len(pt_body) - 1

        rv, pr, ts = self.revolutes, self.prismatics, self.translational_springs
        self.rv_i = np.array([idx(j.body_i) for j in rv], int)
        self.rv_j = np.array([idx(j.body_j) for j in rv], int)
        self.rv_pa = np.array([point(j.body_i, j.at) for j in rv], int)
        self.rv_pb = np.array([point(j.body_j, j.at if j.at_j is None else j.at_j) for j in rv], int)
        self.pr_i = np.array([idx(p.body_i) for p in pr], int)
        self.pr_j = np.array([idx(p.body_j) for p in pr], int)
        self.pr_pa = np.array([point(p.body_i, p.at) for p in pr], int)
        self.pr_pb = np.array([point(p.body_j, p.at) for p in pr], int)
        normals = []
        for p in pr:
            u = np.asarray(p.axis, float) / np.linalg.norm(p.axis)
            normals.append(rotate(np.array([-angle0[idx(p.body_i)]]), perp(u)[None])[0])
        # local unit normal to the sliding axis on body i, and the relative angle held fixed
        self.pr_normal = np.array(normals, float).reshape(-1, 2)
        self.pr_angle = np.array([angle0[idx(p.body_j)] - angle0[idx(p.body_i)] for p in pr], float)

        # drivers: on revolute joints (angle rows) first, then on prismatic joints (slide rows)
        revolute_names = {j.name for j in rv}
        prismatic = {p.name: k for k, p in enumerate(pr)}
        unknown = [d.joint for d in self.drivers if d.joint not in revolute_names and d.joint not in prismatic]
        if unknown:
            raise KeyError(f"driver on unknown joint {unknown[0]!r}")
        angle = [d for d in self.drivers if d.joint in revolute_names]
        slide = [d for d in self.drivers if d.joint in prismatic]
        self.driver_rows = angle + slide  # the drivers in constraint-row order (the user's list is kept)
        self.dr_i = np.array([idx(self.joint(d.joint).body_i) for d in angle], int)
        self.dr_j = np.array([idx(self.joint(d.joint).body_j) for d in angle], int)
        self.dr_offset = np.array([angle0[j] - angle0[i] if d.offset is None else d.offset
                                   for d, i, j in zip(angle, self.dr_i, self.dr_j)], float)
        # a slide driver prescribes u.(p_j - p_i), u the joint's axis carried by body i
        ks = [prismatic[d.joint] for d in slide]
        self.ds_i, self.ds_j = self.pr_i[ks], self.pr_j[ks]
        self.ds_pa, self.ds_pb = self.pr_pa[ks], self.pr_pb[ks]
        self.ds_axis = np.array([rotate(np.array([-angle0[idx(pr[k].body_i)]]),
                                        (np.asarray(pr[k].axis, float) / np.linalg.norm(pr[k].axis))[None])[0]
                                 for k in ks], float).reshape(-1, 2)
        self.ds_offset = np.array([0.0 if d.offset is None else d.offset for d in slide], float)

        rs = self.rotational_springs
        self.rs_i = np.array([idx(s.body_i) for s in rs], int)
        self.rs_j = np.array([idx(s.body_j) for s in rs], int)
        self.rs_k = np.array([s.stiffness for s in rs], float)
        self.rs_c = np.array([s.damping for s in rs], float)
        self.rs_rest = np.array([angle0[idx(s.body_j)] - angle0[idx(s.body_i)] if s.rest is None else s.rest
                                 for s in rs], float)

        self.ts_i = np.array([idx(s.body_i) for s in ts], int)
        self.ts_j = np.array([idx(s.body_j) for s in ts], int)
        self.ts_pa = np.array([point(s.body_i, s.point_i) for s in ts], int)
        self.ts_pb = np.array([point(s.body_j, s.point_j) for s in ts], int)
        self.ts_k = np.array([s.stiffness for s in ts], float)
        self.ts_c = np.array([s.damping for s in ts], float)
        self.ts_rest = np.array([np.linalg.norm(np.subtract(s.point_j, s.point_i)) if s.rest is None else s.rest
                                 for s in ts], float)
        if np.any(self.ts_rest <= 0):
            raise ValueError("translational springs need distinct end points (rest length > 0)")

        self._compile_beams(q0)
        self._compile_mass()

        # loads: constant part, and the coordinate index of every state-dependent term
        self.constant_force = np.zeros(self.n_coordinates)
        self.constant_force[0::3] = self.mass_diagonal[0::3] * self.gravity[0]
        self.constant_force[1::3] = self.mass_diagonal[1::3] * self.gravity[1]
        if self.has_mass_coupling:  # the weight of the coupled masses: M g (zero for a consistent mass)
            self.constant_force += self.coupling_times(np.tile([*self.gravity, 0.0], nb))
        for tq in self.torques:
            if tq.value is not None and not callable(tq.value) and tq.body != GROUND:
                self.constant_force[3 * idx(tq.body) + 2] += tq.direction * tq.value
        self.input_direction = np.array([t.direction for t in self.inputs], float)
        self.timed_torques = [t for t in self.torques if callable(t.value)]
        self.timed_forces = list(self.forces)
        self.force_points = np.array([point(fc.body, fc.at) for fc in self.timed_forces], int)
        ti, tj = 3 * self.ts_i, 3 * self.ts_j
        self.force_index = np.concatenate([
            3 * self.rs_j + 2, 3 * self.rs_i + 2, ti, ti + 1, ti + 2, tj, tj + 1, tj + 2,
            np.array([3 * idx(t.body) + 2 for t in self.inputs], int),
            np.array([3 * idx(t.body) + 2 for t in self.timed_torques], int),
            np.array([3 * idx(f.body) + c for f in self.timed_forces for c in range(3)], int),
        ]).astype(int)
        self.pt_body = np.array(pt_body, int)
        self.pt_local = np.array(pt_local, float).reshape(-1, 2)
        self._kernel_arrays = None  # ``kernel_arrays``, made on first use
        self.independent_poses: set[bytes] = set()  # poses whose constraint rows ``simulate`` found independent
        self._compiled = True
        return self

    def _compile_beams(self, q0: np.ndarray):
        """Node indices, sections and stress-free node coordinates (the initial pose) of the beam elements."""
        qe = np.append(q0, np.zeros(3)).reshape(-1, 3)
        self.be_i = np.array([self.body_index(e.body_i) for e in self.beams], int)
        self.be_j = np.array([self.body_index(e.body_j) for e in self.beams], int)
        self.be_rest_i, self.be_rest_j = qe[self.be_i].reshape(-1, 3), qe[self.be_j].reshape(-1, 3)
        self.be_length = np.hypot(*(self.be_rest_j[:, :2] - self.be_rest_i[:, :2]).T)
        self.be_EA = np.array([e.axial_stiffness for e in self.beams], float)
        self.be_EI = np.array([e.bending_stiffness for e in self.beams], float)
        self.be_alpha = np.array([e.damping for e in self.beams], float)
        for e, length in zip(self.beams, self.be_length):
            if not (length > 0 and e.axial_stiffness > 0 and e.bending_stiffness > 0 and e.damping >= 0):
                raise ValueError(f"beam {e.name!r}: needs distinct nodes, EA > 0, EI > 0 and damping >= 0")
        self.be_dofs = np.concatenate([3 * self.be_i[:, None] + np.arange(3),
                                       3 * self.be_j[:, None] + np.arange(3)], 1).reshape(-1, 6)

    def _compile_mass(self):
        """The beams' constant mass coupling (``Beam.added_mass``), none without any; the whole mass matrix must stay
        positive definite."""
        n = self.n_coordinates
        blocks = [(dofs, np.asarray(e.added_mass, float)) for e, dofs in zip(self.beams, self.be_dofs)
                  if e.added_mass is not None]
        self._coupling_entries = self._coupling_csr = self._coupling_matrix = None
        if not blocks:
            return
        for e, (_, block) in zip([e for e in self.beams if e.added_mass is not None], blocks):
            if block.shape != (6, 6) or not np.allclose(block, block.T, rtol=0, atol=1e-14 * np.abs(block).max()):
                raise ValueError(f"beam {e.name!r}: added_mass must be a symmetric 6 x 6 matrix")
        rows = np.concatenate([np.repeat(d, 6) for d, _ in blocks])
        cols = np.concatenate([np.tile(d, 6) for d, _ in blocks])
        vals = np.concatenate([b.ravel() for _, b in blocks])
        keep = (rows < n) & (cols < n)  # a node on ground holds nothing
        self._coupling_entries = (rows[keep], cols[keep], vals[keep])
        self._coupling_csr = _csr_entries(*self._coupling_entries, n)
        try:
            np.linalg.cholesky(self.dense_mass_matrix())
        except np.linalg.LinAlgError:
            raise ValueError("the beam elements' added masses leave the mass matrix not positive definite") from None

    @property
    def has_mass_coupling(self) -> bool:
        """Whether beam elements couple the masses of their nodes (``mass_coupling``)."""
        return self._coupling_entries is not None

    @property
    def mass_coupling(self) -> sp.csr_matrix | None:
        """The beams' constant mass coupling (``Beam.added_mass``) as a scipy CSR matrix (n, n), None without any;
        made on first use (scipy.sparse takes ~0.1 s to import, which a trim in numpy alone does without:
        ``coupling_times``, ``dense_mass_matrix``)."""
        if self._coupling_entries is None:
            return None
        if self._coupling_matrix is None:
            import scipy.sparse as sp

            n = self.n_coordinates
            self._coupling_matrix = sp.csr_matrix((self._coupling_entries[2], self._coupling_entries[:2]), shape=(n, n))
        return self._coupling_matrix

    def coupling_times(self, x: np.ndarray) -> np.ndarray:
        """M_c x for a vector x (n,): ``mass_coupling @ x`` bit for bit (scipy's CSR product: each row's products
        summed from zero in column order), in numpy; through scipy where an entry repeats more than twice."""
        if self._coupling_csr is None:
            return self.mass_coupling @ x
        rows, cols, values = self._coupling_csr
        return np.bincount(rows, values * x[cols], minlength=self.n_coordinates)

    def dense_mass_matrix(self) -> np.ndarray:
        """M (n, n) as a dense array: ``mass_matrix().toarray()`` without scipy where ``coupling_times`` does."""
        if self._coupling_entries is not None and self._coupling_csr is None:
            return self.mass_matrix().toarray()
        M = np.diag(self.mass_diagonal)
        if self._coupling_csr is not None:
            rows, cols, values = self._coupling_csr
            M[rows, cols] += values
        return M

    def mass_matrix(self) -> sp.csr_matrix:
        """The constant mass matrix M (n, n): the bodies' masses and inertias, and the beams' mass coupling."""
        import scipy.sparse as sp

        M = sp.diags(self.mass_diagonal, format="csr")
        return M if self.mass_coupling is None else (M + self.mass_coupling).tocsr()

    def mass_times(self, x: np.ndarray) -> np.ndarray:
        """M x for a vector (n,) or the rows of an array (k, n) of coordinates' rates or accelerations."""
        out = self.mass_diagonal * x
        if self.mass_coupling is not None:
            out = out + (self.mass_coupling @ np.asarray(x).T).T
        return out
