"""The ``fbl`` command line: a thin click layer (parse, call one function, print, write), a module per command."""

import os

# Set before numpy and matplotlib load, and inherited by the sweep's worker processes. The
# matrices here are small (hundreds of rows): BLAS threads only add overhead, and on small
# machines OpenBLAS threading made a 130x130 solve ~100x slower. Users may override either.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MPLBACKEND", "Agg")  # files only: no window, also without a display

from fbl_cli.cli.main import main  # noqa: E402

__all__ = ["main"]
