"""A child process that ends with the process that started it, however that one ends (kill -9 included).

A child blocked on a pipe from its parent does not always see the parent go: a sibling forked later holds a
copy of the pipe's other end (fork copies every descriptor), and a forkserver worker is not the command's
child at all. So each child watches the command's process by its id, in a daemon thread, and leaves at once
(``os._exit``: it holds nothing to save) when that process has ended. Used by the sweep's and the control
pool's workers (``sweep.executors``) and the figure processes (``output.figure_pool``,
``output.figure_process``). Light on purpose: os, select, threading and time only.
"""

from __future__ import annotations

import os
import select
import threading
import time

PARENT_POLL = 0.2  # s: how often a child checks its parent where the OS cannot tell it


def parent_alive(parent: int) -> bool:
    """Whether process ``parent`` still runs (a number taken by another user's process: it does not)."""
    try:
        os.kill(parent, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a process of another user took the number: ours is gone
        return False
    return True


def exit_with_parent(parent: int) -> None:
    """Block until process ``parent`` has ended, then end this process at once."""
    try:
        fd = os.pidfd_open(parent)  # Linux: readable when the process ends, no polling
    except ProcessLookupError:
        os._exit(1)
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        select.select([fd], [], [])
    else:
        while parent_alive(parent):
            time.sleep(PARENT_POLL)
    os._exit(1)


def end_with(parent: int) -> None:
    """Watch process ``parent`` from this one (a daemon thread) and end this one as soon as it has ended.

    Examples
    --------
    >>> import os
    >>> end_with(os.getppid())  # in a child: it now ends when its parent does
    """
    threading.Thread(target=exit_with_parent, args=(parent,), name="fbl-parent-watch", daemon=True).start()
