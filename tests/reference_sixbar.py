"""Independent reference: driving torque of the all-rigid six-bar by 1-DOF virtual work (numpy/scipy only)."""
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

# Exact synthesis value a = c = sqrt(0.0675^2 + 0.2025^2) = 0.0675*sqrt(10) = 0.2134537 (rounds to 0.213454).
# The rounded 0.213454 leaves a 2.7e-7 m closure gap at the toggle: the rigid branch then turns back at
# q ~ 2.6e-3 rad (J infinite there), so the consistency check below rejects it.
A_EXACT = 0.0675 * np.sqrt(10.0)
THESIS_MASSES = {"a": 0.061852, "b": 0.0370443, "c": 0.061852, "r": 0.0214228, "r1": 0.0386}
THESIS_PINS = {"A": 0.0015664, "C": 0.0015664, "M": 0.0109648, "R": 0.0015664}
LINKS = ("a", "b", "c", "r", "r1")
PINS = ("A", "C", "M", "R")


def _third_point(P, Q, to_p, to_q, side):
    """The point at distance to_p from P and to_q from Q, on the ``side`` (+1 left, -1 right) of P -> Q."""
    d = Q - P
    L = np.hypot(d[0], d[1])
    x = (to_p ** 2 - to_q ** 2 + L ** 2) / (2 * L)
    h2 = to_p ** 2 - x ** 2
    if h2 < 0:
        raise ValueError("four-bar cannot assemble")
    u = d / L
    return P + x * u + side * np.sqrt(h2) * np.array([-u[1], u[0]])


@dataclass(frozen=True)
class RigidSixBar:
    """All-rigid six-bar; q = angle of r from +y, positive toward +x; tau is the generalized force on q."""

    base: float = 0.27
    a: float = A_EXACT
    b: float = 0.135
    c: float = A_EXACT
    r: float = 0.0675
    r1: float = 0.135
    masses: dict = field(default_factory=lambda: dict(THESIS_MASSES))
    width: float = 0.02
    pins: dict = field(default_factory=lambda: dict(THESIS_PINS))
    gravity: float = 9.81

    @classmethod
    def of_study(cls, study) -> "RigidSixBar":
        """The reference for a six-bar study's geometry, link masses and pin masses (read as plain numbers)."""
        L, pins = study.links, study.pins
        return cls(base=study.base.length, a=L.a.length, b=L.b.length, c=L.c.length, r=L.r.length, r1=L.r1.length,
                   masses={k: getattr(L, k).link_mass() for k in LINKS},
                   pins={k: getattr(pins, k) for k in PINS}, gravity=abs(study.gravity[1]))

    def __post_init__(self):
        """Check that the home pose (coupler horizontal at r + r1, r-r1 in toggle) closes exactly."""
        H = self.r + self.r1
        ea = np.hypot((self.base - self.b) / 2, H) - self.a
        ec = np.hypot((self.base - self.b) / 2, H) - self.c
        if max(abs(ea), abs(ec)) > 1e-9:
            raise ValueError(f"home pose does not close (a err {ea:.3g}, c err {ec:.3g} m); "
                             "use a = c = hypot((base-b)/2, r+r1)")

    @property
    def phi0(self):
        """Crank angle (from +x, CCW) in the home pose."""
        return np.arctan2(self.r + self.r1, (self.base - self.b) / 2)

    def _fourbar(self, phi):
        """A and C for crank angle phi on the uncrossed branch with the coupler above the base."""
        Oa, Oc = np.array([-self.base / 2, 0.0]), np.array([self.base / 2, 0.0])
        A = Oa + self.a * np.array([np.cos(phi), np.sin(phi)])
        try:
            return A, _third_point(A, Oc, self.b, self.c, 1.0)
        except ValueError:
            raise ValueError(f"four-bar cannot assemble at phi={phi}") from None

    def _fourbar_from_rocker(self, psi):
        """A and C for rocker angle psi, the same assembly seen from O_c (the crank's construction mirrored)."""
        Oa, Oc = np.array([-self.base / 2, 0.0]), np.array([self.base / 2, 0.0])
        C = Oc + self.c * np.array([np.cos(psi), np.sin(psi)])
        try:
            return _third_point(C, Oa, self.b, self.a, -1.0), C
        except ValueError:
            raise ValueError(f"four-bar cannot assemble at psi={psi}") from None

    def _closure(self, phi, q):
        """|M - R|^2 - r1^2 for crank angle phi and motor angle q."""
        return self._closure_of(self._fourbar(phi), q)

    def _closure_of(self, ends, q):
        A, C = ends
        M = 0.5 * (A + C)
        R = self.r * np.array([np.sin(q), np.cos(q)])
        return (M[0] - R[0]) ** 2 + (M[1] - R[1]) ** 2 - self.r1 ** 2

    def _branch_root(self, ends, angle0, q):
        """The link angle angle0 + q*u closing r1 at motor angle q, on the slow branch through the toggle.

        Blow-up angle = angle0 + q*u: the two branches crossing at the toggle become simple roots in u
        (slow branch u ~ -0.6, the other u ~ -3); g(0) > 0, the first sign change below 0 is the slow
        one. Steps of 0.05 in u; one that lands where the four-bar cannot assemble (near its own
        limit) is halved, so the walk closes in on that limit instead of jumping past it.
        """
        g = lambda u: self._closure_of(ends(angle0 + q * u), q) / q ** 2
        u_hi, g_hi, step = 0.0, g(0.0), 0.05
        for _ in range(200):
            u_lo = u_hi - step
            try:
                g_lo = g(u_lo)
            except ValueError:
                step /= 2
                if step < 1e-13:
                    break
                continue
            if np.sign(g_lo) != np.sign(g_hi):
                u = brentq(g, u_lo, u_hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
                return angle0 + q * u
            u_hi, g_hi = u_lo, g_lo
        raise ValueError(f"no closure root found for q={q}")

    def _ends(self, q):
        """A and C at motor angle q on the branch through the toggle that the motor drives.

        For q > 0 the crank angle parametrises it; for q < 0 the rocker angle does (there the crank
        reaches the four-bar's limit, b and c in line, and turns back, while the rocker keeps going):
        each side is its own root search, nothing is mirrored, so a != c in mass is handled as it is.
        """
        q = float(q)
        if q == 0.0:
            return self._fourbar(self.phi0)
        if q > 0:
            return self._fourbar(self._branch_root(self._fourbar, self.phi0, q))
        return self._fourbar_from_rocker(self._branch_root(self._fourbar_from_rocker, np.pi - self.phi0, q))

    def crank_angle(self, q):
        """Crank angle phi(q) (from +x, CCW) on the branch through the toggle whose coupler angle rises to
        90 deg at q = pi/2."""
        A, _ = self._ends(q)
        return float(np.arctan2(A[1], A[0] + self.base / 2))

    def pose(self, q):
        """Positions A, C, M, R and link angles a, b, c, r, r1 (rad, from +x, CCW) at motor angle q."""
        A, C = self._ends(q)
        M = 0.5 * (A + C)
        R = self.r * np.array([np.sin(q), np.cos(q)])
        Oa, Oc = np.array([-self.base / 2, 0.0]), np.array([self.base / 2, 0.0])
        ang = lambda p, s: np.arctan2(s[1] - p[1], s[0] - p[0])
        return {"A": A, "C": C, "M": M, "R": R, "a": ang(Oa, A), "b": ang(A, C), "c": ang(Oc, C),
                "r": ang(np.zeros(2), R), "r1": ang(R, M)}

    def coupler_angle(self, q):
        """Angle of the chord A->C from horizontal (rad)."""
        return self.pose(q)["b"]

    def _coords(self, q):
        """Flat vector: link centroids (x, y, theta) for a, b, c, r, r1, then pin positions (x, y)."""
        p = self.pose(q)
        Oa, Oc, Or = np.array([-self.base / 2, 0.0]), np.array([self.base / 2, 0.0]), np.zeros(2)
        ends = {"a": (Oa, p["A"]), "b": (p["A"], p["C"]), "c": (Oc, p["C"]), "r": (Or, p["R"]),
                "r1": (p["R"], p["M"])}
        out = []
        for k in LINKS:
            cen = 0.5 * (ends[k][0] + ends[k][1])
            out += [cen[0], cen[1], p[k]]
        for k in PINS:
            out += [p[k][0], p[k][1]]
        return np.array(out)

    def _velocity_coeffs(self, q, h=1e-3):
        """d(coords)/dq by central differences with one Richardson step (error ~h^4)."""
        angles = np.arange(2, 3 * len(LINKS), 3)

        def d(s):
            diff = self._coords(q + s) - self._coords(q - s)
            diff[angles] = (diff[angles] + np.pi) % (2 * np.pi) - np.pi  # an angle across +-pi (r at q = -pi/2)
            return diff / (2 * s)
        return (4 * d(h / 2) - d(h)) / 3

    def _lengths(self):
        """Pin-to-pin length of every link."""
        return {"a": self.a, "b": self.b, "c": self.c, "r": self.r, "r1": self.r1}

    def generalized_inertia(self, q):
        """J(q) = sum m|dv_c/dq|^2 + I (dtheta/dq)^2 over links, plus point-mass pins."""
        v = self._velocity_coeffs(q)
        L, J = self._lengths(), 0.0
        for i, k in enumerate(LINKS):
            m = self.masses[k]
            J += m * (v[3 * i] ** 2 + v[3 * i + 1] ** 2) + m * (L[k] ** 2 + self.width ** 2) / 12 * v[3 * i + 2] ** 2
        for j, k in enumerate(PINS):
            J += self.pins[k] * (v[15 + 2 * j] ** 2 + v[16 + 2 * j] ** 2)
        return J

    def potential(self, q):
        """V(q) = g * sum m y over link centroids and pins (zero at y = 0)."""
        x = self._coords(q)
        V = sum(self.masses[k] * x[3 * i + 1] for i, k in enumerate(LINKS))
        V += sum(self.pins[k] * x[16 + 2 * j] for j, k in enumerate(PINS))
        return self.gravity * V

    def _ddq(self, fun, q, h=2e-3):
        """Central difference of a scalar function of q, one Richardson step."""
        d = lambda s: (fun(q + s) - fun(q - s)) / (2 * s)
        return (4 * d(h / 2) - d(h)) / 3

    def dJ(self, q):
        """J'(q)."""
        return self._ddq(self.generalized_inertia, q)

    def dV(self, q):
        """V'(q), the static (gravity) torque."""
        return self._ddq(self.potential, q)

    def driving_torque(self, q, qd, qdd):
        """tau = J qdd + J' qd^2 / 2 + V' (generalized force on q; motor torque about +z is -tau)."""
        q, qd, qdd = np.broadcast_arrays(*(np.asarray(x, float) for x in (q, qd, qdd)))
        out = np.empty(q.shape)
        for i in np.ndindex(q.shape):
            out[i] = (self.generalized_inertia(q[i]) * qdd[i] + 0.5 * self.dJ(q[i]) * qd[i] ** 2
                      + self.dV(q[i]))
        return out if out.ndim else float(out)


@dataclass(frozen=True)
class SprungSixBar:
    """Rigid links a, b, c, r with r1 an axial spring (rest length r1, stiffness k): the six-bar at a held
    motor angle q by its potential energy V(phi, q), phi the crank angle (from +x, CCW).

    No closure check: a and c may differ in length or mass (the spring takes up any misclosure).
    Its equilibria at q solve dV/dphi = 0; the torque that holds the motor there is dV/dq
    (virtual work, phi held), positive along q as the model's driver load. Gravity is
    differentiated by central differences with one Richardson step, the spring exactly as
    k * ext * d(ext) with d(ext) by central differences, so that the 1e7 N/m spring's large
    energy does not swamp the gravity terms in round-off.
    """

    base: float = 0.27
    a: float = A_EXACT
    b: float = 0.135
    c: float = A_EXACT
    r: float = 0.0675
    r1: float = 0.135
    masses: dict = field(default_factory=lambda: dict(THESIS_MASSES))
    pins: dict = field(default_factory=lambda: dict(THESIS_PINS))
    stiffness: float = 1.0e7
    gravity: float = 9.81

    @property
    def phi0(self):
        """Crank angle of the home pose of the build: A at (-b/2, r + r1)."""
        return np.arctan2(self.r + self.r1, (self.base - self.b) / 2)

    def points(self, phi, q):
        """A, C, M, R at crank angle phi (four-bar branch with the coupler above the base) and motor angle q."""
        A, C = RigidSixBar._fourbar(self, phi)
        return A, C, 0.5 * (A + C), self.r * np.array([np.sin(q), np.cos(q)])

    def height_potential(self, phi, q):
        """g * sum m y over the link centroids (chord midpoints) and the pins."""
        A, C, M, R = self.points(phi, q)
        y = {"a": A[1] / 2, "b": M[1], "c": C[1] / 2, "r": R[1] / 2, "r1": (R[1] + M[1]) / 2}
        V = sum(self.masses[k] * y[k] for k in LINKS)
        V += self.pins["A"] * A[1] + self.pins["C"] * C[1] + self.pins["M"] * M[1] + self.pins["R"] * R[1]
        return self.gravity * V

    def extension(self, phi, q):
        """Stretch of the r1 spring [m]."""
        _, _, M, R = self.points(phi, q)
        return np.hypot(*(M - R)) - self.r1

    def _partial(self, fun, phi, q, which, h):
        def d(s):
            dp, dq = (s, 0.0) if which == "phi" else (0.0, s)
            return (fun(phi + dp, q + dq) - fun(phi - dp, q - dq)) / (2 * s)
        return (4 * d(h / 2) - d(h)) / 3

    def dV(self, phi, q, which):
        """dV/dphi or dV/dq (which = "phi" or "q")."""
        spring = self.stiffness * self.extension(phi, q) * self._partial(self.extension, phi, q, which, 1e-4)
        return self._partial(self.height_potential, phi, q, which, 1e-3) + spring

    def equilibria(self, q, span=0.05, samples=4001):
        """Every crank angle within phi0 +- span where dV/dphi = 0 at motor angle q (bracketed, then brentq)."""
        grid = self.phi0 + np.linspace(-span, span, samples)
        g = np.array([self.dV(p, q, "phi") for p in grid])
        out = []
        for k in np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:])):
            out.append(brentq(lambda p: self.dV(p, q, "phi"), grid[k], grid[k + 1], xtol=1e-14, rtol=1e-15))
        return out

    def stiffness_phi(self, phi, q, h=1e-6):
        """d2V/dphi2 at (phi, q): > 0 for a stable equilibrium with the motor held."""
        return (self.dV(phi + h, q, "phi") - self.dV(phi - h, q, "phi")) / (2 * h)

    def holding_torque(self, phi, q):
        """dV/dq at (phi, q) [N m]."""
        return self.dV(phi, q, "q")


def quintic(t, q1=np.pi / 2, T=0.5):
    """Quintic rest-to-rest q(t), qd(t), qdd(t) from 0 to q1 in time T."""
    s = np.clip(np.asarray(t, float) / T, 0.0, 1.0)
    return (q1 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5), q1 / T * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4),
            q1 / T ** 2 * (60 * s - 180 * s ** 2 + 120 * s ** 3))


if __name__ == "__main__":
    sb = RigidSixBar()
    for deg in (45.0, 89.9):
        print(f"q = {deg:5.1f} deg -> coupler angle {np.degrees(sb.coupler_angle(np.radians(deg))):.4f} deg")
    t = np.linspace(0.0, 0.5, 10)
    q, qd, qdd = quintic(t)
    tau = sb.driving_torque(q, qd, qdd)
    print("   t (s)    q (rad)   qd (rad/s)  qdd (rad/s2)   J (kg m2)     V' (N m)    tau (N m)")
    for k in range(t.size):
        print(f"{t[k]:8.4f} {q[k]:10.6f} {qd[k]:11.6f} {qdd[k]:13.6f} {sb.generalized_inertia(q[k]):12.6e} "
              f"{sb.dV(q[k]):12.6e} {tau[k]:12.6e}")
