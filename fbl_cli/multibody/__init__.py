"""Generic planar multibody core: bodies, joints, springs, drivers, sensors; simulate, trim, linearize.

It knows nothing of six-bars. Typical use::

    m = Model(gravity=(0, -9.81))
    m.add(Body("arm", mass=1.0, inertia=0.01, position=(0.5, 0.0)))
    m.add(Revolute("pivot", GROUND, "arm", at=(0.0, 0.0)))
    m.compile()
    result = simulate(m, t_end=1.0, step=1e-3)

Each name loads its module when first asked for (PEP 562): a trim or a linearisation does not
import the integrator and its compiled (numba) step, which only a simulation needs.
"""

import importlib

_MODULES = {
    "integrator": ("GeneralizedAlpha", "SimulationError", "State", "consistent_state"),
    "linear": ("NEUTRAL_RATE", "LinearModel", "Modes", "linearize", "modes", "stability"),
    "model": ("GROUND", "Beam", "Body", "Driver", "Force", "Model", "Prismatic", "Revolute", "RotationalSpring",
              "Torque", "TranslationalSpring"),
    "sensors": ("ChordAngle", "ChordDeflection", "DriverLoad", "JointAngle", "JointSlide", "PointCoordinate", "Sensor",
                "SpringLoad", "TrajectoryPoints", "UnknownSensorError", "evaluate_sensors", "sensors_named"),
    "options": ("SolverOptions",),
    "simulation": ("Controller", "ControllerHook", "EveryStep", "SimulationResult", "simulate"),
    "statics": ("RANK_RTOL", "AssemblyError", "ConstraintRank", "Equilibrium", "load_path_equilibrium",
                "RedundantConstraintError", "assemble", "check_redundancy", "constraint_joints", "constraint_labels",
                "constraint_rank", "equilibrium", "static_tangent"),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = [
    "GROUND", "Beam", "Body", "Driver", "Force", "Model", "Prismatic", "Revolute", "RotationalSpring", "Torque",
    "TranslationalSpring", "ChordAngle", "ChordDeflection", "DriverLoad", "JointAngle", "JointSlide", "PointCoordinate",
    "Sensor", "SpringLoad", "TrajectoryPoints", "UnknownSensorError", "evaluate_sensors", "sensors_named", "GeneralizedAlpha", "SimulationError", "State", "consistent_state",
    "NEUTRAL_RATE", "LinearModel", "Modes", "linearize", "modes", "stability", "Controller", "ControllerHook", "EveryStep", "SimulationResult", "SolverOptions",
    "simulate",
    "AssemblyError", "Equilibrium", "assemble", "constraint_labels", "equilibrium", "static_tangent",
    "RANK_RTOL", "ConstraintRank", "RedundantConstraintError", "check_redundancy", "constraint_joints",
    "constraint_rank", "load_path_equilibrium",
]


def __getattr__(name: str):
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'fbl_cli.multibody' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"fbl_cli.multibody.{module}"), name)
    globals()[name] = value  # once: later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(__all__) | set(_MODULES))
