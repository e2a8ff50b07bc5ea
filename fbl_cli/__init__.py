"""fbl: dynamic modelling and control studies of flexible-link planar mechanisms."""

__version__ = "0.1.0"
