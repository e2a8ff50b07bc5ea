"""Flexible links by finite elements: nodes joined by co-rotational Euler-Bernoulli beam elements.

A flexible link of N elements is N + 1 node bodies, each at its node (x, y, theta), joined by N
``multibody.Beam`` elements (EA = E w t, EI as the LPM's, damping alpha K as the LPM's b = alpha k).
Nodes sit where point masses are (the pins), so a joint meets a node exactly. The link's ``mass_matrix``
chooses the elements' mass:

- ``consistent`` (the default): the constant consistent mass of linear interpolation of the nodes'
  displacements and rotation (``beam.linear_consistent_mass``; Crisfield, Galvanetto & Jelenic 1997; Le,
  Battini & Hjiaj 2011), each element's mass rho A l_e on its chord and its section's rotary inertia
  rho A l_e w^2 / 12. The node bodies carry the lumped share (``beam.lumped_mass``) and the point masses,
  each element the difference as the core's mass coupling (``Beam.added_mass``), so the mass matrix is the
  consistent one, still constant. It holds each element's mass and its inertia about its centre exactly.
- ``lumped``: each node carries the centre-line piece around it (half an element each side, the end nodes
  half an element), with that piece's rotary inertia about the node, and the point masses on it; a
  diagonal mass matrix.

``tests/test_fe.py`` measures the cantilever's frequencies with both against Euler-Bernoulli, and their
convergence order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism.lpm import (
    LinkChain,
    _add_deflection_sensors,
    _piece_properties,
    add_link,
    centre_line,
)
from fbl_cli.mechanism.lpm import node_deflection_sensors as lpm_node_deflection_sensors
from fbl_cli.multibody.beam import linear_consistent_mass, lumped_mass
from fbl_cli.schema import LINK_NAMES, Link, Study


@dataclass
class NodeChain(LinkChain):
    """An FE link: ``bodies`` are its nodes, at arc lengths ``nodes``; ``breaks`` bound each node's mass piece."""

    nodes: np.ndarray = field(default_factory=lambda: np.zeros(0))


def shape_stations(chain: LinkChain) -> np.ndarray:
    """Arc lengths [m] where a link's deformed shape is read: an FE chain's nodes, an LPM chain's pins and
    unit joints (its piece boundaries)."""
    return chain.nodes if isinstance(chain, NodeChain) else chain.breaks


def node_stations(s_lo: float, s_hi: float, elements: int, stations=()) -> np.ndarray:
    """Arc lengths of the nodes: ``elements`` elements over [s_lo, s_hi], a node at every station inside it.

    The stations split the span; each part takes a share of the elements in proportion to its length
    (at least one), spread evenly over it.
    """
    tol = 1e-9 * (s_hi - s_lo)
    cuts = np.sort(np.concatenate([[s_lo, s_hi], [s for s in stations if s_lo + tol < s < s_hi - tol]]))
    cuts = cuts[np.r_[True, cuts[1:] != cuts[:-1]]]  # np.unique's values, without importing numpy.ma (~9 ms)
    spans = np.diff(cuts)
    share = np.maximum(1, np.floor(elements * spans / (s_hi - s_lo)).astype(int))
    while share.sum() < elements:  # the largest remainders take what is left
        share[np.argmax(elements * spans / (s_hi - s_lo) - share)] += 1
    parts = [np.linspace(a, b, k + 1)[:-1] for a, b, k in zip(cuts[:-1], cuts[1:], share)]
    return np.concatenate(parts + [[s_hi]])


def add_fe_link(model: mb.Model, name: str, link: Link, start, direction, alpha: float,
                elements: int | None = None, span=(0.0, None), point_masses=()) -> NodeChain:
    """Add a link (or the part ``span`` of it) as a chain of beam elements; returns its chain.

    Parameters
    ----------
    model : Model
        The model to add the node bodies and elements to.
    name : str
        The link's name: nodes are ``name.k``, elements ``name.ek``.
    link : Link or LinkSpec
        Geometry, section (width, thickness, E, EI) and mass: the six-bar's ``Link`` or a generic ``LinkSpec``
        (``lpm.add_link``'s fields, and ``elements``, ``youngs_modulus``, ``thickness``).
    start, direction : array (2,)
        The first pin [m] and the chord's direction.
    alpha : float
        Stiffness-proportional damping [s].
    elements : int, optional
        Number of elements over the span; default ``link.elements``.
    span : (float, float or None)
        Arc lengths [m] of the part of the link built (None: its end).
    point_masses : sequence of (arc length [m], mass [kg])
        Masses carried on the centre line; each gets a node.
    """
    p = centre_line(link, np.asarray(start, float), np.asarray(direction, float))
    Lc = link.centre_line_length()
    s_lo, s_hi = span[0], Lc if span[1] is None else span[1]
    nodes = node_stations(s_lo, s_hi, elements or link.elements, [s for s, _ in point_masses])
    breaks = np.concatenate([[s_lo], 0.5 * (nodes[1:] + nodes[:-1]), [s_hi]])
    density = link.link_mass() / Lc
    if link.mass_matrix == "consistent":
        bodies, added = _consistent_nodes(model, name, p, Lc, nodes, breaks, density, link.width or 0.0,
                                          point_masses)
        return _add_elements(model, name, link, alpha, bodies, added, breaks, p, Lc, nodes)
    bodies = []
    for k, s in enumerate(nodes):
        a, b = breaks[k], breaks[k + 1]
        pms = [(p(sm), m) for sm, m in point_masses if a <= sm <= b and not (k > 0 and sm == a)]
        mass, com, inertia, _ = _piece_properties(p, a, b, density, link.width, pms)
        at = p(s)
        about_node = inertia + mass * float(np.sum((com - at) ** 2))  # the piece's mass lumped at its node
        bname = f"{name}.{k}"
        model.add(mb.Body(bname, mass, about_node, tuple(at), _node_angle(p, s, Lc)))
        bodies.append(bname)
    return _add_elements(model, name, link, alpha, bodies, [None] * (len(bodies) - 1), breaks, p, Lc, nodes)


def _node_angle(p, s: float, length: float) -> float:
    """The centre line's tangent angle at arc length s [rad]."""
    tangent = p(min(s + 1e-6 * length, length)) - p(max(s - 1e-6 * length, 0.0))
    return float(np.arctan2(tangent[1], tangent[0]))


def _consistent_nodes(model: mb.Model, name: str, p, Lc: float, nodes: np.ndarray, breaks: np.ndarray,
                      density: float, width: float, point_masses) -> tuple[list[str], list[np.ndarray]]:
    """Node bodies carrying the elements' lumped shares and the point masses, and each element's consistent
    mass less its lumped share (``Beam.added_mass``): together the consistent mass matrix."""
    ends = np.array([p(s) for s in nodes]).reshape(-1, 2)
    element_mass = density * np.diff(nodes)  # rho A times the element's centre-line length
    chord = np.hypot(*np.diff(ends, axis=0).T)
    rotary = element_mass * width ** 2 / 12.0  # rho I l_e of the strip's section, in the plane
    lumped = [np.diag(lumped_mass(m, le, j)) for m, le, j in zip(element_mass, chord, rotary)]
    added = [linear_consistent_mass(m, j) - np.diag(d) for m, j, d in zip(element_mass, rotary, lumped)]
    share = np.zeros((len(nodes), 3))
    for k, d in enumerate(lumped):
        share[k] += d[:3]
        share[k + 1] += d[3:]
    bodies = []
    for k, s in enumerate(nodes):
        a, b = breaks[k], breaks[k + 1]
        pms = [(p(sm), m) for sm, m in point_masses if a <= sm <= b and not (k > 0 and sm == a)]
        mass = share[k, 0] + sum(m for _, m in pms)
        inertia = share[k, 2] + sum(m * float(np.sum((at - ends[k]) ** 2)) for at, m in pms)
        model.add(mb.Body(f"{name}.{k}", mass, inertia, tuple(ends[k]), _node_angle(p, s, Lc)))
        bodies.append(f"{name}.{k}")
    return bodies, added


def _add_elements(model: mb.Model, name: str, link: Link, alpha: float, bodies: list[str], added: list,
                  breaks: np.ndarray, p, Lc: float, nodes: np.ndarray) -> NodeChain:
    """The beam elements between consecutive nodes (EA = E w t, EI the link's), with their added masses."""
    EA = link.youngs_modulus * link.width * link.thickness
    EI = link.flexural_rigidity()
    for k in range(len(bodies) - 1):
        model.add(mb.Beam(f"{name}.e{k}", bodies[k], bodies[k + 1], EA, EI, alpha, added[k]))
    return NodeChain(name, bodies, breaks, p, Lc, nodes)


def add_modelled_link(model: mb.Model, name: str, link: Link, start, direction, flexible: bool, alpha: float,
                      units: int | None = None, span=(0.0, None), point_masses=()) -> LinkChain:
    """A link as its ``model`` field says when flexible (``fe``: ``add_fe_link``), else ``lpm.add_link``.

    ``units`` is the LPM's unit count or the FE's element count over the span (default the link's own).
    """
    if flexible and link.model == "fe":
        return add_fe_link(model, name, link, start, direction, alpha, units, span, point_masses)
    return add_link(model, name, link, start, direction, flexible, alpha, units, span, point_masses)


def node_deflection_sensors(chain: LinkChain, sensors: list, out: dict):
    """Transverse deflection of every inner node from the pin-to-pin chord (``name_deflection_k``), their
    names to ``out[name]``: an FE chain's beam nodes, an LPM chain's as ``lpm.node_deflection_sensors``."""
    if not isinstance(chain, NodeChain):
        return lpm_node_deflection_sensors(chain, sensors, out)
    ends = [(chain.bodies[k], tuple(chain.centre_line(chain.nodes[k]))) for k in (0, -1)]
    names = []
    for k in range(1, len(chain.bodies) - 1):
        node = (chain.bodies[k], tuple(chain.centre_line(chain.nodes[k])))
        sensors.append(mb.ChordDeflection(f"{chain.name}_deflection_{k}", "m", *ends, node))
        names.append(sensors[-1].name)
    out[chain.name] = names


def add_deflection_sensors(chain: LinkChain, sensors: list, out: dict):
    """The deflection sensors of a flexible link: for an FE chain every inner node's transverse deflection
    from the pin-to-pin chord (``name_deflection_k``) and the x component of the midpoint's
    (``name_horizontal_deflection``, at the node nearest the midpoint); an LPM chain's as ``lpm`` adds them."""
    if not isinstance(chain, NodeChain):
        return _add_deflection_sensors(chain, sensors, out)
    node_deflection_sensors(chain, sensors, out)
    ends = [(chain.bodies[k], tuple(chain.centre_line(chain.nodes[k]))) for k in (0, -1)]
    k = int(np.argmin(np.abs(chain.nodes - 0.5 * (chain.nodes[0] + chain.nodes[-1]))))
    mid = (chain.bodies[k], tuple(chain.centre_line(chain.nodes[k])))
    sensors.append(mb.ChordDeflection(f"{chain.name}_horizontal_deflection", "m", *ends, mid, "x"))


def joined_chain(name: str, first: LinkChain, second: LinkChain, length: float) -> LinkChain:
    """Two chains of one link (r1's halves) read as one, for its sensors; an FE pair keeps its nodes
    (the two at the joint, at one point, both count)."""
    bodies, breaks = first.bodies + second.bodies, np.concatenate([first.breaks, second.breaks[1:]])
    if isinstance(first, NodeChain) and isinstance(second, NodeChain):
        return NodeChain(name, bodies, breaks, first.centre_line, length, np.concatenate([first.nodes, second.nodes]))
    return LinkChain(name, bodies, breaks, first.centre_line, length)


def with_link_model(study: Study, model: str) -> Study:
    """The six-bar study with every link's ``model`` set to ``lpm`` or ``fe`` (its units and elements kept)."""
    links = study.links.model_copy(update={n: getattr(study.links, n).model_copy(update={"model": model})
                                           for n in LINK_NAMES})
    return study.model_copy(update={"links": links})
