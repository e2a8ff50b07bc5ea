"""Figures drawn and written in processes forked from this one, while this one goes on (e.g. writing CSVs).

A drawing is a function of nothing that draws one figure, writes its files and returns their paths.
The children inherit the drawings (and the data and matplotlib already loaded) by fork: nothing is
imported again or pickled but the paths that come back. Where fork is not available, or with one
process, the drawings run here one after the other: the same files either way.
"""

from __future__ import annotations

import gc
import os
from collections.abc import Callable, Sequence
from pathlib import Path

Drawing = Callable[[], list[Path]]
_DRAWINGS: list[Drawing] = []  # inherited by the forked children, never pickled


def _draw(k: int) -> list[Path]:
    gc.disable()  # a child that draws and ends: its figures' reference cycles go with it, never walked (~4 % of a draw)
    return _DRAWINGS[k]()


def _draw_here(drawings: Sequence[Drawing]) -> list[list[Path]]:
    """The drawings one after the other in this process, the collector paused meanwhile (restored as it was)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return [draw() for draw in drawings]
    finally:
        if enabled:
            gc.enable()


def draw_in_processes(drawings: Sequence[Drawing], processes: int,
                      meanwhile: Callable[[], None] | None = None) -> list[list[Path]]:
    """Each drawing's files, in the order given; the drawings run in up to ``processes`` forked processes (the
    first given started first: put the longest first) while ``meanwhile`` runs here (before them, with one)."""
    import multiprocessing as mp

    processes = min(processes, len(drawings), os.cpu_count() or 1)
    if processes < 2 or "fork" not in mp.get_all_start_methods():
        if meanwhile is not None:
            meanwhile()
        return _draw_here(drawings)
    from concurrent.futures import ProcessPoolExecutor

    _DRAWINGS[:] = drawings
    gc.freeze()  # the children's collector leaves the inherited objects alone: their pages stay shared, uncopied
    try:
        from fbl_cli.lifetime import end_with

        # each child ends with this process (kill -9 included): a child waiting for work would otherwise outlive it,
        # holding copies of this process's pipes (a sweep's forkserver and resource tracker with it)
        with ProcessPoolExecutor(processes, mp_context=mp.get_context("fork"), initializer=end_with,
                                 initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(_draw, k) for k in range(len(drawings))]
            if meanwhile is not None:
                meanwhile()
            return [f.result() for f in futures]
    finally:
        gc.unfreeze()
        _DRAWINGS.clear()
