"""A generic planar linkage given directly in the study as bodies, links, joints, springs, torques and drivers."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism.fe import add_deflection_sensors, add_modelled_link, joined_chain, node_deflection_sensors
from fbl_cli.mechanism.lpm import BuiltModel, LinkChain
from fbl_cli.mechanism.motion import Reference
from fbl_cli.multibody.model import Motion
from fbl_cli.schema import Study
from fbl_cli.schema.generic import parse_generic_pattern

_NEAREST_SAMPLES = 2001  # centre-line samples searched for the point nearest a joint


def build_generic(study: Study, reference: Reference | None = None,
                  held: Sequence[tuple[str, Motion]] = (), pattern: str | None = None,
                  static_loads: bool = False) -> BuiltModel:
    """A model given directly as bodies, links, joints, springs, torques and drivers in the study.

    ``held`` adds a driver per (joint, motion) after the study's own, named 'held <joint>' and
    with no sensor: it places a joint at a given coordinate and rate (initial conditions).
    ``pattern`` (one R/F letter per link in the order given, or the flexible links' names) decides
    which links are LPM chains; default: each link's ``flexible``. ``static_loads`` adds the study's
    ``statics`` forces and gravity (as a force on each body's centre of mass), scaled by the time t
    read as the load factor (0 to 1).
    A fixed joint is a revolute whose angle a driver '<joint>.fixed' holds (after the study's drivers).
    A mechanism that names its ``sensors`` gets those (``named_sensors``), in its order, instead of the default set.
    ``BuiltModel.links`` holds the chains built: a link's own, a link with an axial spring's two halves.
    """
    spec = study.mechanism
    reference = reference or Reference.from_schema(study.reference)
    pattern = parse_generic_pattern(pattern, spec) if pattern is not None else spec.default_pattern()
    statics = static_loads and study.statics is not None
    model = mb.Model(gravity=(0.0, 0.0) if statics else tuple(study.gravity))  # statics: gravity ramped, below
    for bd in spec.bodies:
        model.add(mb.Body(bd.name, bd.mass, bd.inertia, tuple(bd.position), bd.angle))
    parts: dict[str, LinkChain] = {}  # the chains built: a link's own, or its two halves
    chains = {link.name: _add_generic_link(model, link, letter == "F", parts)
              for link, letter in zip(spec.links, pattern)}
    carrier = lambda name, at: _carrier(chains, name, at)
    for j in spec.joints:
        bi, bj = carrier(j.body_i, j.at), carrier(j.body_j, j.at if j.at_j is None else j.at_j)
        if j.type != "prismatic":
            model.add(mb.Revolute(j.name, bi, bj, tuple(j.at), None if j.at_j is None else tuple(j.at_j)))
        else:
            model.add(mb.Prismatic(j.name, bi, bj, tuple(j.at), tuple(j.axis)))
    joints = {j.name: j for j in model.revolutes + model.prismatics}
    for s in spec.springs:
        if s.type == "rotational":
            jt = joints[s.joint]
            model.add(mb.RotationalSpring(s.name, jt.body_i, jt.body_j, s.stiffness, s.damping, s.rest))
        else:
            model.add(mb.TranslationalSpring(s.name, carrier(s.body_i, s.point_i), tuple(s.point_i),
                                             carrier(s.body_j, s.point_j), tuple(s.point_j),
                                             s.stiffness, s.damping, s.rest))
    for tq in spec.torques:
        model.add(mb.Torque(tq.name, chains[tq.body].bodies[0] if tq.body in chains else tq.body, tq.value,
                            direction=-1.0 if tq.input == "clockwise" else 1.0))
    sensors: list[mb.Sensor] = []
    driver = None
    kinds = {j.name: j.type for j in spec.joints}
    for d in spec.drivers:
        model.add(mb.Driver(d.name, d.joint, motion=lambda t: reference.evaluate(t), offset=d.offset))
        driver = d.name
        if spec.sensors is None:
            sensors.append(mb.DriverLoad("driving_torque", "N m", driver=d.name) if kinds[d.joint] == "revolute"
                           else mb.DriverLoad("driving_force", "N", driver=d.name))
    for j in spec.joints:
        if j.type == "fixed":
            model.add(mb.Driver(f"{j.name}.fixed", j.name, motion=_held_still))
    for joint, motion in held:
        model.add(mb.Driver(f"held {joint}", joint, motion=motion))
    if statics:  # every load, gravity too, scaled by the load factor t
        for f in study.statics.forces:
            model.add(mb.Force(f.name, carrier(f.body, f.at), tuple(f.at),
                               lambda t, v=tuple(f.value): (t * v[0], t * v[1])))
        gx, gy = study.gravity
        for bd in list(model.bodies) if (gx or gy) else ():
            model.add(mb.Force(f"gravity {bd.name}", bd.name, tuple(bd.position),
                               lambda t, w=(bd.mass * gx, bd.mass * gy): (t * w[0], t * w[1])))
    model.compile()
    deflections: dict[str, list[str]] = {}
    if spec.sensors is not None:
        flexible = {link.name: letter == "F" for link, letter in zip(spec.links, pattern)}
        sensors += named_sensors(spec, model, chains, flexible, deflections)
        return BuiltModel(model, sensors, driver, reference, parts, pattern, sum(bd.mass for bd in model.bodies),
                          deflections)
    for j in spec.joints:
        if j.type == "revolute":
            jt = joints[j.name]
            sensors.append(mb.JointAngle(f"{j.name}_angle", "rad", joint=j.name,
                                         offset=_initial_relative_angle(model, jt.body_i, jt.body_j)))
        elif j.type == "fixed":
            sensors.append(mb.DriverLoad(f"{j.name}_moment", "N m", driver=f"{j.name}.fixed"))
        else:
            sensors.append(mb.JointSlide(f"{j.name}_slide", "m", joint=j.name))
    for bd in spec.bodies:
        sensors.append(mb.PointCoordinate(f"{bd.name}_x", "m", body=bd.name, at=tuple(bd.position), axis=0))
        sensors.append(mb.PointCoordinate(f"{bd.name}_y", "m", body=bd.name, at=tuple(bd.position), axis=1))
    for pt in spec.points:
        body = carrier(pt.body, pt.at)
        sensors += [mb.PointCoordinate(f"{pt.name}_{c}", "m", body=body, at=tuple(pt.at), axis=k)
                    for k, c in enumerate("xy")]
    for chain, letter in zip(chains.values(), pattern):
        if letter == "F":
            node_deflection_sensors(chain, sensors, deflections)
            sensors += link_deflection_sensors(chain)
    moving = sum(bd.mass for bd in model.bodies)
    return BuiltModel(model, sensors, driver, reference, parts, pattern, moving, deflections)


def _add_generic_link(model: mb.Model, link, flexible: bool, parts: dict) -> LinkChain:
    """One link of the generic form through the six-bar's construction (``fe.add_modelled_link``: LPM units or
    beam elements as its ``model`` says), with its hardware; its chains go to ``parts``.

    A link with an ``axial_spring`` is two halves (``<name>a``, ``<name>b``, half the units each, the
    hardware on the half holding it) joined at mid-length by a slide along the chord (``<name>.slide``) and the
    spring between the link's start and end points (``<name>.spring``); it returns the halves read as one."""
    start, end = np.asarray(link.start, float), np.asarray(link.end, float)
    hardware = link.hardware()
    if link.axial_spring is None:
        parts[link.name] = add_modelled_link(model, link.name, link, start, end - start, flexible, link.damping,
                                             point_masses=[(s, m) for s, m, _ in hardware])
        halves = [parts[link.name]]
    else:
        Lc, units = link.centre_line_length(), max(1, link.pieces // 2)
        halves = []
        for h, (lo, hi) in zip("ab", ((0.0, Lc / 2), (Lc / 2, Lc))):
            held = [(s, m) for s, m, _ in hardware if (s < Lc / 2) == (h == "a")]
            parts[link.name + h] = add_modelled_link(model, link.name + h, link, start, end - start, flexible,
                                                     link.damping, units=units, span=(lo, hi), point_masses=held)
            halves.append(parts[link.name + h])
        first, second = halves
        axis = tuple(first.centre_line(Lc) - first.centre_line(0.0))
        model.add(mb.Prismatic(f"{link.name}.slide", first.bodies[-1], second.bodies[0],
                               tuple(first.centre_line(Lc / 2)), axis))
        model.add(mb.TranslationalSpring(f"{link.name}.spring", first.bodies[-1], tuple(link.start),
                                         second.bodies[0], tuple(link.end), link.axial_spring.stiffness,
                                         link.axial_spring.damping))
    for s, _, inertia in hardware:
        half = halves[0] if len(halves) == 1 or s < halves[0].breaks[-1] else halves[1]
        model.bodies[model.body_index(half.body_at(s))].inertia += inertia
    return halves[0] if len(halves) == 1 else joined_chain(link.name, *halves, link.centre_line_length())


def named_sensors(spec, model: mb.Model, chains: dict[str, LinkChain], flexible: dict[str, bool],
                  deflections: dict[str, list[str]]) -> list[mb.Sensor]:
    """The sensors a mechanism names (``sensors:``), in its order; a flexible link's deflection names go to
    ``deflections``.

    Parameters
    ----------
    spec : GenericMechanism
        The mechanism, with ``sensors`` given.
    model : Model
        Its compiled model.
    chains : dict
        Each link's chain by link name (a link with an axial spring: its halves read as one).
    flexible : dict
        Whether the pattern builds each link flexible.
    deflections : dict
        Filled with each flexible link's node-deflection sensor names.
    """
    kinds = {j.name: j.type for j in spec.joints}
    translational = {s.name for s in model.translational_springs}
    driven = {d.name: kinds[d.joint] for d in spec.drivers}
    out: list[mb.Sensor] = []
    for x in spec.sensors:
        if x.type in ("joint_angle", "joint_rate"):
            rate = x.type == "joint_rate"
            out.append(mb.JointAngle(x.name, "rad/s" if rate else "rad", joint=x.joint, offset=x.offset, rate=rate))
        elif x.type == "driver_load":
            out.append(mb.DriverLoad(x.name, "N m" if driven[x.driver] == "revolute" else "N", driver=x.driver))
        elif x.type == "chord_angle":
            chain = chains[x.link]
            out.append(mb.ChordAngle(x.name, "rad", chain.point(0.0), chain.point(chain.length)))
        elif x.type == "spring_load":
            out.append(mb.SpringLoad(x.name, "N" if x.spring in translational else "N m", spring=x.spring))
        elif flexible[x.link]:
            add_deflection_sensors(chains[x.link], out, deflections)
    return out


def link_deflection_sensors(chain: LinkChain) -> list[mb.Sensor]:
    """A flexible link's mid-span deflection (from the chord between its ends) and tip deflection (from the
    tangent at its start, the first piece's chord: a clamped root's), transverse, zero in the build pose."""
    Lc = chain.length
    start, end = chain.point(0.0), chain.point(Lc)
    root = (chain.bodies[0], tuple(chain.centre_line(chain.breaks[1])))
    return [mb.ChordDeflection(f"{chain.name}_mid_deflection", "m", start, end, chain.point(0.5 * Lc)),
            mb.ChordDeflection(f"{chain.name}_tip_deflection", "m", start, root, end)]


def _held_still(t: float) -> tuple[float, float, float]:
    """A fixed joint's relative angle: 0 from the build pose, at rest."""
    return 0.0, 0.0, 0.0


def _carrier(chains: dict[str, LinkChain], name: str, at) -> str:
    """The body carrying point ``at``: the body itself, or the piece of link ``name`` nearest the point."""
    chain = chains.get(name)
    if chain is None or len(chain.bodies) == 1:
        return chain.bodies[0] if chain is not None else name
    lo, hi, at = chain.breaks[0], chain.breaks[-1], np.asarray(at, float)
    # a point within a quarter of the sample spacing of an end has that end's sample nearest: no search
    ends = np.hypot(*(chain.end_points - at).T)
    if ends.min() < 0.25 * (hi - lo) / (_NEAREST_SAMPLES - 1):
        return chain.bodies[0] if ends[0] <= ends[1] else chain.bodies[-1]  # body_at(lo), body_at(hi)
    s = np.linspace(lo, hi, _NEAREST_SAMPLES)
    k = int(np.argmin(np.linalg.norm(np.atleast_2d(chain.centre_line(s)) - at, axis=1)))
    return chain.body_at(float(s[k]))


def _initial_relative_angle(model: mb.Model, body_i: str, body_j: str) -> float:
    q0 = model.initial_coordinates()
    th = lambda b: 0.0 if b == mb.GROUND else q0[3 * model.body_index(b) + 2]
    return th(body_j) - th(body_i)



def torque_driven(built: BuiltModel, joint: str, reflected_inertia: float = 0.0) -> BuiltModel:
    """``built`` (``build_generic``) with the driver of ``joint`` replaced by a torque input across it, as a plant.

    The input (positive along the joint's coordinate, theta_j - theta_i) acts on the joint's moving side (one
    side must be ground: a motor on the frame); ``reflected_inertia`` [kg m^2] (the rotor's J N^2) is added to
    that body. The sensors gain ``motor_angle`` and ``motor_rate``, the joint's coordinate (0 in the build pose)
    and its rate, and lose the driver's load. The model is recompiled; ``built`` is not kept.
    """
    model = built.model
    jt = next(j for j in model.revolutes if j.name == joint)
    if mb.GROUND not in (jt.body_i, jt.body_j):
        raise ValueError(f"joint '{joint}' joins two moving bodies; a torque input needs the motor on the frame "
                         "(one side ground)")
    body, direction = (jt.body_j, 1.0) if jt.body_i == mb.GROUND else (jt.body_i, -1.0)
    drivers = [d for d in model.drivers if d.joint == joint]
    offset = _initial_relative_angle(model, jt.body_i, jt.body_j)
    for d in drivers:
        model.drivers.remove(d)
    model.bodies[model.body_index(body)].inertia += reflected_inertia
    model.add(mb.Torque("motor_torque", body, None, direction=direction))
    model.compile()
    gone = {d.name for d in drivers}
    sensors = [s for s in built.sensors if getattr(s, "driver", None) not in gone]
    sensors += [mb.JointAngle("motor_angle", "rad", joint=joint, offset=offset),
                mb.JointAngle("motor_rate", "rad/s", joint=joint, rate=True)]
    return BuiltModel(model, sensors, None, built.reference, built.links, built.pattern, built.moving_mass,
                      built.deflection_sensors)
