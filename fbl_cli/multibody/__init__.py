"""Generic planar multibody core: bodies, joints, springs, drivers, sensors; simulate, trim, linearize.

It knows nothing of six-bars. Typical use::

    m = Model(gravity=(0, -9.81))
    m.add(Body("arm", mass=1.0, inertia=0.01, position=(0.5, 0.0)))
    m.add(Revolute("pivot", GROUND, "arm", at=(0.0, 0.0)))
    m.compile()
    result = simulate(m, t_end=1.0, step=1e-3)
"""

from fbl_cli.multibody.integrator import GeneralizedAlpha, SimulationError, State, consistent_state
from fbl_cli.multibody.linear import NEUTRAL_RATE, LinearModel, Modes, linearize, modes, stability
from fbl_cli.multibody.model import (GROUND, Beam, Body, Driver, Force, Model, Prismatic, Revolute, RotationalSpring,
                                     Torque, TranslationalSpring)
from fbl_cli.multibody.sensors import (ChordAngle, ChordDeflection, DriverLoad, JointAngle, JointSlide,
                                       PointCoordinate, Sensor, SpringLoad, UnknownSensorError, sensors_named)
from fbl_cli.multibody.options import SolverOptions
from fbl_cli.multibody.simulation import Controller, ControllerHook, EveryStep, SimulationResult, simulate
from fbl_cli.multibody.statics import (RANK_RTOL, AssemblyError, ConstraintRank, Equilibrium, load_path_equilibrium,
                                       RedundantConstraintError, assemble, check_redundancy, constraint_joints,
                                       constraint_labels, constraint_rank, equilibrium, static_tangent)

__all__ = [
    "GROUND", "Beam", "Body", "Driver", "Force", "Model", "Prismatic", "Revolute", "RotationalSpring", "Torque",
    "TranslationalSpring", "ChordAngle", "ChordDeflection", "DriverLoad", "JointAngle", "JointSlide", "PointCoordinate",
    "Sensor", "SpringLoad", "UnknownSensorError", "sensors_named", "GeneralizedAlpha", "SimulationError", "State", "consistent_state",
    "NEUTRAL_RATE", "LinearModel", "Modes", "linearize", "modes", "stability", "Controller", "ControllerHook", "EveryStep", "SimulationResult", "SolverOptions",
    "simulate",
    "AssemblyError", "Equilibrium", "assemble", "constraint_labels", "equilibrium", "static_tangent",
    "RANK_RTOL", "ConstraintRank", "RedundantConstraintError", "check_redundancy", "constraint_joints",
    "constraint_rank", "load_path_equilibrium",
]
