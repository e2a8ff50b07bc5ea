"""The local pool's forkserver: started as early as the sweep knows it has something to compute.

Light on purpose (multiprocessing and signal only): `fbl sweep` imports it before the model's modules, so
the server loads what every worker shares (``PRELOAD``) on another core while this process prepares.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import threading
from collections.abc import Iterator

PRELOAD = ["fbl_cli.sweep.preload"]  # imported once in the forkserver, inherited by every worker: the worker
# module, scipy.signal and the compiled kernel loaded (``sweep.preload``)


def context() -> multiprocessing.context.BaseContext:
    """Forkserver with fbl preloaded (workers start in milliseconds, no inherited threads); else spawn.

    The forkserver is started with Ctrl-C ignored, which every process it forks inherits from
    its first instant: a terminal's Ctrl-C reaches only the sweep, which stops the workers.
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        from multiprocessing import forkserver

        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        with sigint_ignored():  # a few milliseconds: the server is spawned, not waited for
            forkserver.ensure_running()
        return ctx
    return multiprocessing.get_context("spawn")


def start_workers_early(executor: str) -> None:
    """Start the local pool's forkserver now, so that it loads what the workers share (``PRELOAD``) on
    another core while this process prepares the sweep; the pool, opened later, forks from it."""
    if executor == "local":
        context()


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore Ctrl-C while inside (main thread only); a process started inside keeps ignoring it (SIG_IGN survives exec)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:  # None: the handler was not Python's; Python's own then, never a lasting SIG_IGN
        signal.signal(signal.SIGINT, old if old is not None else signal.default_int_handler)
