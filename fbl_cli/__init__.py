"""fbl: dynamic modelling and control studies of flexible-link planar mechanisms."""

import os

# The matrices here are small (hundreds of rows): BLAS threads only add overhead, and on
# small machines OpenBLAS threading made a 130x130 solve ~100x slower. Users may override.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
