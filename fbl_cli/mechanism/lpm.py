"""Links as multibody bodies: a rigid link, or a flexible one by the lumped-parameter method (LPM).

A flexible link of N lumped-parameter (LPM) units is N + 1 rigid pieces: a
half unit, N - 1 whole units and a half unit, joined by N revolute joints at
the unit centres, each with a torsion spring k_R = EI/l and damper
b_R = alpha*k_R (thesis eq. 3.7-3.10, l = L/N). This is the midpoint rule
for the beam's bending energy; the cantilever tip deflection it gives is
P L^3/(3 EI) * (1 - 1/(4 N^2)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Link

_SAMPLES = 64  # centre-line samples per piece for its mass properties
_MIDPOINTS = np.arange(_SAMPLES) + 0.5  # their places in the piece, in sample lengths


@dataclass
class LinkChain:
    """The pieces of one link, and how to find the body carrying a point at arc length s."""

    name: str
    bodies: list[str]
    breaks: np.ndarray  # arc lengths of the piece boundaries, len(bodies) + 1
    centre_line: callable
    length: float

    @cached_property
    def end_points(self) -> np.ndarray:
        """The centre line's first and last point in the build pose, global [m] (2 x 2)."""
        return np.atleast_2d(self.centre_line(np.array([self.breaks[0], self.breaks[-1]])))

    def body_at(self, s: float) -> str:
        k = int(np.clip(np.searchsorted(self.breaks, s, side="right") - 1, 0, len(self.bodies) - 1))
        return self.bodies[k]

    def point(self, s: float) -> tuple[str, tuple[float, float]]:
        """(body, global point in the build pose) of the centre-line point at arc length s."""
        return self.body_at(s), tuple(self.centre_line(s))


@dataclass
class BuiltModel:
    """A compiled model with the sensors every study reports and the names the analyses need."""

    model: mb.Model
    sensors: list[mb.Sensor]
    driver: str | None
    reference: Reference | None
    links: dict[str, LinkChain] = field(default_factory=dict)
    pattern: str = ""
    moving_mass: float = 0.0
    deflection_sensors: dict[str, list[str]] = field(default_factory=dict)
    sixbar: bool = False  # built by build_sixbar (a generic link may also have halves named r1a, r1b)


def centre_line(link: Link, start: np.ndarray, direction: np.ndarray):
    """Arc-length parametrised centre line p(s) of a link from ``start`` along the chord ``direction``."""
    e = direction / np.linalg.norm(direction)
    n = np.array([-e[1], e[0]])
    L = link.length
    if link.centre_line == "straight":
        return lambda s: start + np.multiply.outer(s, e) if np.ndim(s) else start + s * e
    phi = link.arc_angle
    if link.arc_side == "right":
        n = -n
    R = L / (2 * np.sin(phi / 2))
    centre = start + 0.5 * L * e - R * np.cos(phi / 2) * n  # the arc bulges to the +n side of the chord

    def p(s):
        ang = np.pi / 2 + phi / 2 - np.asarray(s) / R  # angle about the centre, in the (e, n) frame
        local = np.multiply.outer(R * np.cos(ang), e) + np.multiply.outer(R * np.sin(ang), n)
        return centre + local

    return p


def _piece_properties(p, s0, s1, line_density, width, point_masses):
    """Mass, centre of mass, centroidal inertia and chord angle of the centre-line piece [s0, s1]."""
    ds = (s1 - s0) / _SAMPLES
    s = s0 + _MIDPOINTS * ds
    at = np.atleast_2d(p(np.concatenate([s, s - ds / 2, s + ds / 2, [s0, s1]])))  # one call: each point as alone
    mid, ends = at[:_SAMPLES], 0.5 * (at[_SAMPLES:2 * _SAMPLES] + at[2 * _SAMPLES:3 * _SAMPLES])
    # each sample stands for a short element; its centroid sits 2/3 of the way from its chord to
    # its midpoint (a circular segment's, to O(ds^4)); for a straight element that is the midpoint
    pts = ends + 2.0 / 3.0 * (mid - ends)
    w = np.full(_SAMPLES, line_density * (s1 - s0) / _SAMPLES)
    if point_masses:
        pts = np.vstack([pts] + [at for at, _ in point_masses])
        w = np.concatenate([w, [m for _, m in point_masses]])
    mass = w.sum()
    com = (w[:, None] * pts).sum(0) / mass
    # each sample is a short straight element of length ds with its own ds^2/12 (exact for a straight
    # piece), and the strip's width adds w^2/12: I = m (L^2 + w^2)/12 for a uniform bar
    own = line_density * (s1 - s0) * (width ** 2 + ds ** 2) / 12
    inertia = float((w * ((pts - com) ** 2).sum(1)).sum() + own)
    d = at[-1] - at[-2]
    return mass, com, inertia, float(np.arctan2(d[1], d[0]))


def add_link(model: mb.Model, name: str, link: Link, start, direction, flexible: bool, alpha: float,
             units: int | None = None, span=(0.0, None), point_masses=()) -> LinkChain:
    """Add a link (or the part ``span`` of it) as one rigid body or an LPM chain; returns its chain.

    ``link`` is the six-bar's ``Link`` or a generic ``LinkSpec``: anything with its centre-line
    fields (``length``, ``centre_line``, ``arc_angle``, ``arc_side``), ``width`` (None: no rotary
    inertia of the section), ``lpm_units``, ``centre_line_length()``, ``link_mass()`` and
    ``flexural_rigidity()``.
    """
    p = centre_line(link, np.asarray(start, float), np.asarray(direction, float))
    Lc = link.centre_line_length()
    s_lo, s_hi = span[0], Lc if span[1] is None else span[1]
    density = link.link_mass() / Lc
    n = (units or link.lpm_units) if flexible else 0
    l = (s_hi - s_lo) / n if n else 0.0
    breaks = np.array([s_lo] + [s_lo + (k - 0.5) * l for k in range(1, n + 1)] + [s_hi]) if n else \
        np.array([s_lo, s_hi])
    bodies = []
    for k in range(len(breaks) - 1):
        a, b = breaks[k], breaks[k + 1]
        pms = [(p(s), m) for s, m in point_masses if a <= s <= b and not (k > 0 and s == a)]
        mass, com, inertia, angle = _piece_properties(p, a, b, density, link.width or 0.0, pms)
        bname = f"{name}.{k}" if n else name
        model.add(mb.Body(bname, mass, inertia, tuple(com), angle))
        bodies.append(bname)
    kR = link.flexural_rigidity() / l if n else 0.0
    for k in range(1, len(bodies)):
        at = tuple(p(breaks[k]))
        model.add(mb.Revolute(f"{name}.j{k}", bodies[k - 1], bodies[k], at))
        model.add(mb.RotationalSpring(f"{name}.k{k}", bodies[k - 1], bodies[k], kR, alpha * kR))
    return LinkChain(name, bodies, breaks, p, Lc)


def node_deflection_sensors(chain: LinkChain, sensors: list, out: dict):
    """Transverse deflection of every LPM node from the link's pin-to-pin chord, ``<link>_deflection_<k>``;
    their names go to ``out[link]``."""
    start, end = chain.point(chain.breaks[0]), chain.point(chain.breaks[-1])
    names = []
    for k, s in enumerate(chain.breaks[1:-1], start=1):
        node = (chain.bodies[k], tuple(chain.centre_line(s)))
        sensors.append(mb.ChordDeflection(f"{chain.name}_deflection_{k}", "m", start, end, node))
        names.append(sensors[-1].name)
    out[chain.name] = names


def _add_deflection_sensors(chain: LinkChain, sensors: list, out: dict):
    """The node deflections (``node_deflection_sensors``), and the x component of the link midpoint's
    transverse deflection (the thesis's "horizontal deflection")."""
    node_deflection_sensors(chain, sensors, out)
    start, end = chain.point(chain.breaks[0]), chain.point(chain.breaks[-1])
    mid = chain.point(0.5 * (chain.breaks[0] + chain.breaks[-1]))
    sensors.append(mb.ChordDeflection(f"{chain.name}_horizontal_deflection", "m", start, end, mid, "x"))
