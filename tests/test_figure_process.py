"""Figures drawn by a process forked before the computing (output.figure_process): the same files as drawn here,
a failure named in one line, and a process that is sent nothing ends with the command."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from fbl_cli.output.figure_process import Figure, FigureProcess


def line_figure(values, title):
    """A small figure of ``values`` (module level: the forked process finds it by name)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot(values)
    ax.set_title(title)
    return fig


def broken_figure(reason):
    raise ValueError(reason)


def test_figures_from_the_process_are_the_figures_drawn_here(tmp_path):
    """Two figures drawn in the process (and its forked drawers) while ``meanwhile`` runs here: byte for byte the
    PNGs drawn in this process, in the order given, and ``meanwhile`` ran."""
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir(), there.mkdir()
    specs = [([0, 1, 4, 9], "squares"), ([3, 1, 2], "three")]
    for values, title in specs:
        Figure(__name__, "line_figure", (values, title), here / title).draw()
    ran = []
    painter = FigureProcess(("matplotlib.pyplot",))
    paths = painter.draw([Figure(__name__, "line_figure", (v, t), there / t) for v, t in specs],
                         lambda: ran.append(os.getpid()))
    assert ran == [os.getpid()]
    assert paths == [[there / "squares.png"], [there / "three.png"]]
    for _, title in specs:
        assert (there / f"{title}.png").read_bytes() == (here / f"{title}.png").read_bytes()


def test_a_failing_figure_raises_its_own_exception_and_meanwhile_still_ran(tmp_path):
    """The figure's exception comes back as it was raised (an OSError of a full disk stays one, which the
    command reports as a write failure, exit 2), once ``meanwhile`` has run."""
    ran = []
    painter = FigureProcess(())
    with pytest.raises(ValueError, match=r"^no data\nfor the axes$"):
        painter.draw([Figure(__name__, "broken_figure", ("no data\nfor the axes",), tmp_path / "x")],
                     lambda: ran.append(True))
    assert ran == [True] and not list(tmp_path.iterdir())


def test_meanwhile_failing_waits_for_the_drawing_then_raises(tmp_path):
    """An error of the tables is raised once the figures are written: nothing is left writing into the folder."""
    painter = FigureProcess(("matplotlib.pyplot",))

    def tables():
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        painter.draw([Figure(__name__, "line_figure", ([1, 2], "t"), tmp_path / "t")], tables)
    assert (tmp_path / "t.png").is_file()


def test_a_process_sent_nothing_ends_with_the_command():
    """A command that fails before its figures (e.g. the simulation diverged) exits at once: its figure process,
    waiting for figures, ends when this one closes its end of the pipe at exit."""
    code = ("from fbl_cli.output.figure_process import FigureProcess\n"
            "painter = FigureProcess(('matplotlib.pyplot',))\nimport sys\nsys.exit(3)")
    run = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=60)
    assert run.returncode == 3 and run.stderr == ""


def test_a_module_that_cannot_load_is_named_when_the_figures_come(tmp_path):
    painter = FigureProcess(("fbl_cli.no_such_module",))
    with pytest.raises(RuntimeError, match=r"^drawing the figures: ModuleNotFoundError: No module named "):
        painter.draw([Figure(__name__, "line_figure", ([1, 2], "t"), tmp_path / "t")])


def test_a_killed_process_leaves_the_figures_to_this_one(tmp_path):
    """The figure process gone before it was sent anything (killed from outside): the figures are drawn here."""
    painter = FigureProcess(())
    painter._process.kill()
    painter._process.join()
    paths = painter.draw([Figure(__name__, "line_figure", ([1, 2], "t"), tmp_path / "t")])
    assert paths == [[tmp_path / "t.png"]] and (tmp_path / "t.png").is_file()


def test_figures_sent_early_are_drawn_while_this_one_goes_on(tmp_path):
    """``send`` starts the drawing, ``collect`` runs ``meanwhile`` and returns the files: the process has drawn the
    figure before it is collected (it starts at ``send``, not at ``collect``), the same PNG as drawn here; without
    a process (killed) ``send`` keeps the figures and ``collect`` draws them here, after ``meanwhile``."""
    import time

    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir(), there.mkdir()
    Figure(__name__, "line_figure", ([0, 1, 4], "early"), here / "early").draw()
    painter = FigureProcess(("matplotlib.pyplot",))
    painter.send([Figure(__name__, "line_figure", ([0, 1, 4], "early"), there / "early")])
    deadline = time.monotonic() + 60
    while not (there / "early.png").is_file() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert (there / "early.png").is_file()  # drawn before collect was called
    ran = []
    assert painter.collect(lambda: ran.append(1)) == [[there / "early.png"]] and ran == [1]
    assert (there / "early.png").read_bytes() == (here / "early.png").read_bytes()
    gone = FigureProcess(())
    gone._process.kill()
    gone._process.join()
    gone.send([Figure(__name__, "line_figure", ([1, 2], "late"), tmp_path / "late")])
    order = []
    assert gone.collect(lambda: order.append((tmp_path / "late.png").is_file())) == [[tmp_path / "late.png"]]
    assert order == [False] and (tmp_path / "late.png").is_file()
