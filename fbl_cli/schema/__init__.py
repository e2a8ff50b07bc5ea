"""Study file schema: frozen pydantic models, data only (no numerics beyond scalar maths).

Units are SI throughout; each field's description states its unit once.
"""

from fbl_cli.schema.base import ALL_PATTERNS, GROUND, LINK_NAMES, flexible_links, parse_pattern, validation_message
from fbl_cli.schema.control import Control, Payload, PlantPerturbation, DesignedController, PDController, PDLQRController, Step
from fbl_cli.schema.generic import (BodyInitial, BodySpec, DriverSpec, GenericMechanism, InitialConditions,
                                    JointInitial, JointSpec, SpringSpec, StaticForce, Statics,
                                    TorqueSpec, parse_generic_pattern)
from fbl_cli.schema.generic_link import LinkMass, LinkSpec, PointSpec
from fbl_cli.schema.sixbar import (AxialSpring, Base, Integrator, Link, Links, Motor, PinMasses, ReferenceMotion,
                                   RigidVariant, Segment)
from fbl_cli.schema.study import Study
from fbl_cli.schema.sweep import RankingWeights, Sweep, SweepRange

__all__ = ["ALL_PATTERNS", "GROUND", "LINK_NAMES", "flexible_links", "parse_pattern", "validation_message",
           "BodyInitial", "BodySpec", "DriverSpec", "GenericMechanism", "InitialConditions", "JointInitial",
           "JointSpec", "LinkMass", "LinkSpec", "PointSpec", "StaticForce", "Statics", "parse_generic_pattern", "SpringSpec", "TorqueSpec", "AxialSpring", "Base", "Integrator", "Link", "Links", "Motor",
           "PinMasses", "ReferenceMotion", "RigidVariant", "Segment", "Study", "RankingWeights", "Sweep", "SweepRange", "Control", "Payload", "PlantPerturbation", "DesignedController", "PDController", "PDLQRController", "Step"]
