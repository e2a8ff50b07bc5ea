"""What the sweep's forkserver loads once for every worker it forks: the worker module, the compiled kernel's
machine code, the metrics' compiled low-pass (``dynamics.lowpass``) and the compiled CSV formatter
(``output.csv_format``).

numba loads each compiled function from its cache on the function's first call, in each process
(~0.3 s on an idle core for the integrator's); driven once here, on a two-body model with every kind of
element the kernel has, the functions are loaded in the forkserver and every worker inherits them.

The garbage collector is paused while this loads and the loaded heap is frozen after (``gc.freeze``): the
import of pandas, scipy, numba and pydantic otherwise runs some 400 collections here (0.1-0.2 s of the
server's start, which every worker waits for), and each worker's first full collection would walk the
~155,000 inherited objects again (0.06-0.12 s each); frozen, they are never walked and their pages stay
shared with the server. The collector runs as before for everything a worker makes.
Imported for that effect by ``sweep.executors``' forkserver (``PRELOAD``); nothing else imports it.
"""

from __future__ import annotations

import gc
import importlib

import numpy as np

from fbl_cli import multibody as mb

WORKER_MODULES = ("fbl_cli.dynamics.inverse", "fbl_cli.dynamics.trim", "fbl_cli.sweep.worker")
"""What ``sweep.worker`` imports when it runs a configuration."""


def warm_kernel() -> bool:
    """A static equilibrium and 300 integration steps (a few milliseconds) of a fast-driven crank with a
    rotational and a point spring: every compiled function of a sweep's integration called once (the
    refactorisation too). False (and nothing raised) if it could not run."""
    m = mb.Model(gravity=(0.0, -9.81))
    m.add(mb.Body("crank", 0.1, 1e-4, position=(0.05, 0.0)))
    m.add(mb.Body("arm", 0.1, 1e-4, position=(0.15, 0.0)))
    m.add(mb.Revolute("pivot", mb.GROUND, "crank", at=(0.0, 0.0)))
    m.add(mb.Revolute("elbow", "crank", "arm", at=(0.1, 0.0)))
    m.add(mb.RotationalSpring("flex", "crank", "arm", 10.0, 0.01))
    m.add(mb.TranslationalSpring("pull", mb.GROUND, (0.2, 0.1), "arm", (0.05, 0.0), 100.0, 0.1))
    m.add(mb.Driver("motor", "pivot", motion=lambda t: (20.0 * t * t, 40.0 * t, 40.0)))  # fast: it refactors
    try:
        m.compile()
        mb.equilibrium(m)
        return bool(mb.simulate(m, 0.3, step=1e-3).success)
    except Exception:  # noqa: BLE001 - a warm-up that fails costs the workers their first call, nothing else
        return False


def warm_csv() -> bool:
    """The time series' CSV formatter called once (its machine code loaded from numba's cache)."""
    from fbl_cli.output.csv_format import numbers_csv

    return numbers_csv(np.array([[0.0, -1.5e-7, 2.0]])) == b"0,-1.5e-07,2\n"


def warm_lowpass() -> bool:
    """The metrics' zero-phase low-pass run once (its section loop loaded from numba's cache): a constant
    comes out as itself."""
    from fbl_cli.dynamics.lowpass import butter_sos, filtfilt

    y = filtfilt(butter_sos(4, 0.2), np.ones((16, 1)))
    return bool(np.allclose(y, 1.0, rtol=0.0, atol=1e-9))


def load_for_workers() -> None:
    """Import the worker's modules and warm the compiled functions with the collector paused (restored as it
    was, whatever happens), then freeze the heap so far: what the workers inherit is never collected."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        for name in WORKER_MODULES:
            importlib.import_module(name)
        warm_kernel()
        warm_csv()
        warm_lowpass()
    finally:
        if enabled:
            gc.enable()
    gc.freeze()


load_for_workers()
