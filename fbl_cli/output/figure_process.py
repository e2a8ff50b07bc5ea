"""Figures drawn by a process forked before the computing: it loads matplotlib (0.3-0.5 s) on another core while
this one computes, then draws the figures it is sent, in processes forked from it (``figure_pool``), while
this one writes its tables.

A figure is sent as a ``Figure``: the module and name of a function that returns a matplotlib figure, its
arguments (pickled: data, not closures) and where to write it. Where fork is not available the figures are
drawn here, after the tables: the same files either way.
"""

from __future__ import annotations

import atexit
import importlib
import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from fbl_cli.lifetime import end_with


@dataclass(frozen=True)
class Figure:
    """``module.function(*args)`` is the figure, written to ``stem``.png (and .svg with ``svg``)."""

    module: str
    function: str
    args: tuple
    stem: Path
    svg: bool = False

    def draw(self) -> list[Path]:
        from fbl_cli.output.files import save_figure

        return save_figure(getattr(importlib.import_module(self.module), self.function)(*self.args), self.stem,
                           self.svg)


def _draw_all(figures: Sequence[Figure]) -> list[list[Path]]:
    from fbl_cli.output.figure_pool import draw_in_processes

    return draw_in_processes([figure.draw for figure in figures], len(figures))


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _serve(connection, modules: tuple[str, ...], parent: int) -> None:
    """The forked process: load ``modules``, then draw the figures sent (one batch) and send back their paths."""
    end_with(parent)  # a sibling forked later holds this pipe's other end too: its end of file is not enough
    failed = None
    try:
        for name in modules:
            importlib.import_module(name)
    except Exception as exc:  # noqa: BLE001 - a module that cannot load: said when the figures come
        failed = exc
    try:
        figures = connection.recv()
    except (EOFError, KeyboardInterrupt):  # the command ended (or failed) before it had figures to draw
        return
    try:
        if failed is not None:
            raise RuntimeError(f"drawing the figures: {_one_line(failed)}")
        connection.send(("paths", _draw_all(figures)))
    except Exception as exc:  # noqa: BLE001 - raised again in the parent, as the drawing here would have
        try:
            connection.send(("error", exc))  # e.g. an OSError (a full disk), which the command reports as such
        except Exception:  # noqa: BLE001 - an exception that does not pickle: its type and message
            connection.send(("error", RuntimeError(f"drawing the figures: {_one_line(exc)}")))


class FigureProcess:
    """A process that loads ``modules`` now and later draws the figures ``draw`` sends it.

    ``draw`` is called once; a process never sent figures ends when this one does (or at ``close``). It is
    not a daemon, so that it can fork the drawing processes; this one closes its end of the pipe at exit
    (before multiprocessing joins its children), which ends a process still waiting.
    """

    def __init__(self, modules: tuple[str, ...]):
        self._connection, self._process, self._here = None, None, None
        if "fork" in mp.get_all_start_methods():
            context = mp.get_context("fork")
            here, there = context.Pipe()
            self._process = context.Process(target=_serve, args=(there, modules, os.getpid()))
            self._process.start()
            there.close()
            self._connection = here
            atexit.register(self.close)

    def draw(self, figures: Sequence[Figure], meanwhile: Callable[[], None] | None = None) -> list[list[Path]]:
        """Each figure's files, in the order given, drawn in the process while ``meanwhile`` runs here (a failure
        of either is raised once the drawing is over: nothing is left writing; a figure's own exception as it is,
        e.g. an OSError of a full disk). ``send`` then ``collect``."""
        self.send(figures)
        return self.collect(meanwhile)

    def send(self, figures: Sequence[Figure]) -> None:
        """Start drawing ``figures`` (once): in the process, or, where there is none (no fork, or it is gone), here
        at ``collect``."""
        if self._connection is not None:
            try:
                self._connection.send(list(figures))
                return
            except (BrokenPipeError, EOFError):  # the process is gone (killed): draw here instead
                self.close()
        self._here = list(figures)

    def collect(self, meanwhile: Callable[[], None] | None = None) -> list[list[Path]]:
        """The files of the figures ``send`` started, in their order, once drawn, ``meanwhile`` run here first."""
        if self._connection is None:
            if meanwhile is not None:
                meanwhile()
            figures, self._here = self._here or [], None
            return _draw_all(figures)
        try:
            if meanwhile is not None:
                meanwhile()
        finally:
            try:
                kind, value = self._connection.recv()
            except EOFError:  # the process died
                kind, value = "error", RuntimeError("drawing the figures: the figure process ended without an answer")
            self.close()
        if kind == "error":
            raise value
        return value

    def close(self) -> None:
        """End the process (it was sent nothing, or it has answered); again: nothing."""
        atexit.unregister(self.close)
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        if self._process is not None:
            self._process.join(timeout=5)
            if self._process.is_alive():
                self._process.terminate()
            self._process = None
