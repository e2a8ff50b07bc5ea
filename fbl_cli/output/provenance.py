"""Where a run folder came from: the command line, when it ran, how long it computed, and with which packages.

Every command records this in its folder's JSON (metrics.json, modes.json, control.json, manifest.json),
and ``fbl report`` shows it, so a result can be traced to the run that made it.
"""

from __future__ import annotations

import platform
import time
from importlib import metadata

from fbl_cli import __version__

PACKAGES = ("numpy", "scipy", "pandas", "pydantic", "matplotlib", "control", "numba", "distributed")


def versions() -> dict[str, str]:
    """Python, this process's fbl (the code that ran, installed or not) and the packages it computes with."""
    out = {"python": platform.python_version(), "fbl": __version__}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def iso(seconds: float) -> str:
    """A time.time() as local ISO 8601 with its offset, e.g. 2026-12-20T16:38:09+0000."""
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(seconds))


def provenance(command: str, started: float, finished: float, compute_seconds: float | None = None) -> dict:
    """The provenance block of a run folder's JSON.

    Parameters
    ----------
    command : str
        The command line that made the folder, as a shell would run it again.
    started, finished : float
        ``time.time()`` at the start and at the end of the run.
    compute_seconds : float, optional
        Wall time of the computation the results come from, when it differs from this run's
        (a resumed sweep: the configurations' own times, computed in this run or an earlier one).

    Examples
    --------
    >>> p = provenance("fbl simulate studies/thesis.yaml", 0.0, 2.5)
    >>> p["wall_time [s]"], sorted(p)[:3]
    (2.5, ['command', 'compute_time [s]', 'finished'])
    """
    return {"command": command, "started": iso(started), "finished": iso(finished),
            "wall_time [s]": round(finished - started, 3),
            "compute_time [s]": round(finished - started if compute_seconds is None else compute_seconds, 3),
            "versions": versions()}
