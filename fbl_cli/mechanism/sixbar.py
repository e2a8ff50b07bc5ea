"""The thesis six-bar (a four-bar a-b-c with the middle links r and r1, one motor) for any rigid/flexible pattern."""

from __future__ import annotations

import numpy as np

from fbl_cli import multibody as mb
from fbl_cli.mechanism.fe import add_deflection_sensors, joined_chain
from fbl_cli.mechanism.fe import add_modelled_link as add_link
from fbl_cli.mechanism.lpm import BuiltModel
from fbl_cli.mechanism.motion import Reference
from fbl_cli.schema import Study, flexible_links


def build_sixbar(study: Study, pattern: str | None = None, with_driver: bool = True,
                 motor_input: bool = False, reference: Reference | None = None,
                 reflected_inertia: float = 0.0, payloads=()) -> BuiltModel:
    """The thesis six-bar for a pattern (default: the study's), home pose q = 0 as the build pose.

    With ``with_driver`` the motor angle follows the reference (inverse dynamics);
    with ``motor_input`` a torque input acts at the motor (positive along q).
    ``reflected_inertia`` [kg m^2] (the rotor's J N^2) is added to the body of r at the motor.
    ``payloads``: (link, fraction of its centre-line length, mass [kg]) point masses carried as the pins'
    masses are (on the centre line, in the body of the piece that holds that point).
    """
    pattern = pattern or study.pattern
    ref = reference or Reference.from_schema(study.reference)
    flex = flexible_links(pattern)
    L, pins = study.links.as_built(flex), study.pins  # a rigid link takes its rigid build's section and mass
    alpha = study.lpm_damping
    model = mb.Model(gravity=tuple(study.gravity))
    half = study.base.length / 2
    O_a, O_c, O_r = np.array([-half, 0.0]), np.array([half, 0.0]), np.zeros(2)
    R = O_r + [0.0, L.r.length]
    M = R + [0.0, L.r1.length]
    A, C = M - [L.b.length / 2, 0.0], M + [L.b.length / 2, 0.0]

    extra = {n: [] for n in ("a", "b", "c", "r", "r1")}
    for link, at, mass in payloads:
        extra[link].append((at * getattr(L, link).centre_line_length(), mass))
    r = add_link(model, "r", L.r, O_r, R - O_r, flex["r"], alpha,
                 point_masses=[(L.r.centre_line_length(), pins.R)] + extra["r"])
    model.bodies[model.body_index(r.bodies[0])].inertia += reflected_inertia  # spins with r about O_r
    Lb = L.b.centre_line_length()
    b = add_link(model, "b", L.b, A, C - A, flex["b"], alpha,
                 point_masses=[(0.0, pins.A), (Lb / 2, pins.M), (Lb, pins.C)] + extra["b"])
    a = add_link(model, "a", L.a, O_a, A - O_a, flex["a"], alpha, point_masses=extra["a"])
    c = add_link(model, "c", L.c, O_c, C - O_c, flex["c"], alpha, point_masses=extra["c"])
    # r1 is two halves joined by a prismatic joint along its axis with the axial spring-damper
    L1 = L.r1.centre_line_length()
    n1 = max(1, (L.r1.elements if L.r1.model == "fe" else L.r1.lpm_units) // 2)
    r1a = add_link(model, "r1a", L.r1, R, M - R, flex["r1"], alpha, units=n1, span=(0.0, L1 / 2),
                   point_masses=[(s, m) for s, m in extra["r1"] if s < L1 / 2])
    r1b = add_link(model, "r1b", L.r1, R, M - R, flex["r1"], alpha, units=n1, span=(L1 / 2, L1),
                   point_masses=[(s, m) for s, m in extra["r1"] if s >= L1 / 2])
    mid = tuple(r1a.centre_line(L1 / 2))
    axis = tuple(r1a.centre_line(L1) - r1a.centre_line(0.0))
    model.add(mb.Prismatic("r1.slide", r1a.bodies[-1], r1b.bodies[0], mid, axis))
    model.add(mb.TranslationalSpring("r1.spring", r1a.bodies[-1], tuple(R), r1b.bodies[0], tuple(M),
                                     study.r1_spring.stiffness, study.r1_spring.damping))

    model.add(mb.Revolute("O_r", r.bodies[0], mb.GROUND, tuple(O_r)))
    model.add(mb.Revolute("O_a", a.bodies[0], mb.GROUND, tuple(O_a)))
    model.add(mb.Revolute("O_c", c.bodies[0], mb.GROUND, tuple(O_c)))
    model.add(mb.Revolute("A", a.bodies[-1], b.bodies[0], tuple(a.centre_line(L.a.centre_line_length())), tuple(A)))
    model.add(mb.Revolute("C", c.bodies[-1], b.bodies[-1], tuple(c.centre_line(L.c.centre_line_length())), tuple(C)))
    model.add(mb.Revolute("R", r.bodies[-1], r1a.bodies[0], tuple(r.centre_line(L.r.centre_line_length())), tuple(R)))
    model.add(mb.Revolute("M", r1b.bodies[-1], b.body_at(Lb / 2), tuple(r1b.centre_line(L1)), tuple(b.centre_line(Lb / 2))))
    if with_driver:
        # joint O_r measures theta_ground - theta_r; its offset makes the coordinate the motor angle q
        model.add(mb.Driver("motor", "O_r", motion=lambda t: ref.evaluate(t), offset=-np.pi / 2))
    if motor_input:
        model.add(mb.Torque("motor_torque", r.bodies[0], None, direction=-1.0))
    model.compile()

    sensors: list[mb.Sensor] = [
        mb.JointAngle("motor_angle", "rad", joint="O_r", offset=-np.pi / 2),
        mb.JointAngle("motor_rate", "rad/s", joint="O_r", rate=True),
        mb.ChordAngle("coupler_angle", "rad", b.point(0.0), b.point(Lb)),
        mb.ChordAngle("crank_angle", "rad", a.point(0.0), a.point(L.a.centre_line_length())),
        mb.ChordAngle("rocker_angle", "rad", c.point(0.0), c.point(L.c.centre_line_length())),
        mb.SpringLoad("r1_spring_tension", "N", spring="r1.spring"),
    ]
    if with_driver:
        sensors.insert(2, mb.DriverLoad("driving_torque", "N m", driver="motor"))
    deflections: dict[str, list[str]] = {}
    # r1's halves read as one link from R to M (the slide point counts as a node)
    r1 = joined_chain("r1", r1a, r1b, L1)
    for name, chain in (("a", a), ("b", b), ("c", c), ("r", r), ("r1", r1)):
        if flex[name]:
            add_deflection_sensors(chain, sensors, deflections)
    moving = sum(bd.mass for bd in model.bodies)
    chains = {"a": a, "b": b, "c": c, "r": r, "r1a": r1a, "r1b": r1b}
    return BuiltModel(model, sensors, "motor" if with_driver else None, ref, chains, pattern, moving, deflections)


def r1_extension(built: BuiltModel, q: np.ndarray) -> float:
    """Stretch of the r1 axial spring from its rest length at pose q [m]."""
    from fbl_cli.multibody.equations import Kinematics

    m = built.model
    k = [s.name for s in m.translational_springs].index("r1.spring")
    kin = Kinematics(m, q)
    a, b = m.ts_pa[k], m.ts_pb[k]
    return float(np.hypot(kin.px[b] - kin.px[a], kin.py[b] - kin.py[a]) - m.ts_rest[k])


def closure_error(built: BuiltModel, q: np.ndarray, tolerance: float = 1e-4) -> str | None:
    """Why the six-bar's lengths do not close at the home pose, or None.

    The r1 slide lets any geometry assemble by stretching the r1 spring, so a stretch of more
    than ``tolerance`` times r1's length means the link lengths themselves are inconsistent.
    """
    if "r1.spring" not in [s.name for s in built.model.translational_springs]:
        return None
    stretch = r1_extension(built, q)
    rest = built.links["r1a"].length
    if abs(stretch) > tolerance * rest:
        return (f"links a, b, c, r, r1 and base.length do not close: at the home pose the r1 spring "
                f"would be {'stretched' if stretch > 0 else 'compressed'} by {abs(stretch):.4g} m "
                f"({abs(stretch) / rest:.2%} of r1); check the lengths")
    return None
