"""A generic planar linkage given directly in the study as bodies, joints, springs, torques and drivers."""

from __future__ import annotations

from typing import Sequence

from fbl_cli import multibody as mb
from fbl_cli.mechanism.lpm import BuiltModel
from fbl_cli.mechanism.motion import Reference
from fbl_cli.multibody.model import Motion
from fbl_cli.schema import Study


def build_generic(study: Study, reference: Reference | None = None,
                  held: Sequence[tuple[str, Motion]] = ()) -> BuiltModel:
    """A model given directly as bodies, joints, springs, torques and drivers in the study.

    ``held`` adds a driver per (joint, motion) after the study's own, named 'held <joint>' and
    with no sensor: it places a joint at a given coordinate and rate (initial conditions).
    """
    spec = study.mechanism
    reference = reference or Reference.from_schema(study.reference)
    model = mb.Model(gravity=tuple(study.gravity))
    for bd in spec.bodies:
        model.add(mb.Body(bd.name, bd.mass, bd.inertia, tuple(bd.position), bd.angle))
    for j in spec.joints:
        if j.type == "revolute":
            model.add(mb.Revolute(j.name, j.body_i, j.body_j, tuple(j.at)))
        else:
            model.add(mb.Prismatic(j.name, j.body_i, j.body_j, tuple(j.at), tuple(j.axis)))
    joints = {j.name: j for j in spec.joints}
    for s in spec.springs:
        if s.type == "rotational":
            jt = joints[s.joint]
            model.add(mb.RotationalSpring(s.name, jt.body_i, jt.body_j, s.stiffness, s.damping, s.rest))
        else:
            model.add(mb.TranslationalSpring(s.name, s.body_i, tuple(s.point_i), s.body_j, tuple(s.point_j),
                                             s.stiffness, s.damping, s.rest))
    for tq in spec.torques:
        model.add(mb.Torque(tq.name, tq.body, tq.value))
    sensors: list[mb.Sensor] = []
    driver = None
    kinds = {j.name: j.type for j in spec.joints}
    for d in spec.drivers:
        model.add(mb.Driver(d.name, d.joint, motion=lambda t: reference.evaluate(t)))
        driver = d.name
        sensors.append(mb.DriverLoad("driving_torque", "N m", driver=d.name) if kinds[d.joint] == "revolute"
                       else mb.DriverLoad("driving_force", "N", driver=d.name))
    for joint, motion in held:
        model.add(mb.Driver(f"held {joint}", joint, motion=motion))
    model.compile()
    for j in spec.joints:
        if j.type == "revolute":
            sensors.append(mb.JointAngle(f"{j.name}_angle", "rad", joint=j.name,
                                         offset=_initial_relative_angle(model, j.body_i, j.body_j)))
        else:
            sensors.append(mb.JointSlide(f"{j.name}_slide", "m", joint=j.name))
    for bd in spec.bodies:
        sensors.append(mb.PointCoordinate(f"{bd.name}_x", "m", body=bd.name, at=tuple(bd.position), axis=0))
        sensors.append(mb.PointCoordinate(f"{bd.name}_y", "m", body=bd.name, at=tuple(bd.position), axis=1))
    moving = sum(bd.mass for bd in model.bodies)
    return BuiltModel(model, sensors, driver, reference, {}, "", moving)


def _initial_relative_angle(model: mb.Model, body_i: str, body_j: str) -> float:
    q0 = model.initial_coordinates()
    th = lambda b: 0.0 if b == mb.GROUND else q0[3 * model.body_index(b) + 2]
    return th(body_j) - th(body_i)
