"""The loop analysis of ``fbl control`` done as the runs come back (issue 15 item 4): while the worker pool runs the
controllers, a thread of this process trims the plant at the poses along the move and analyses each controller whose
run has ended (``control.loop_analysis.analyse_loops``, one controller at a time into one cache); the analysis of
them all is then that cache read back, the same numbers as one call after every run.

Without a pool (``background`` False: ``fbl control -j 1``) nothing runs alongside: the whole analysis is done when
asked for, after the runs, in this thread.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import replace

_DONE = object()  # the queue's last item


class LoopQueue:
    """Each controller's loop analysis, started as its run is added (``add``); ``result`` waits for it and returns
    the ``control.loop_analysis.LoopAnalysis`` of every run that could be run.

    Parameters
    ----------
    setup : control.run.NominalSetup
        The nominal study, pattern and plant the controllers were built from.
    built : dict
        Controller name -> the controller built on the nominal study, never run (None: its design raised).
    plant : control.plant.Plant
        The plant the runs ran on (``setup.plant_for``): each run's rest is linearised on it.
    real : Study
        The plant's study (``control.plant`` applied), trimmed at the poses.
    background : bool
        Analyse in a thread of this process as runs are added (True), or all at once in ``result``.
    """

    def __init__(self, setup, built: dict, plant, real, background: bool):
        self.setup, self.built, self.plant, self.real = setup, built, plant, real
        self._cache: dict = {}
        self._spent = 0.0  # [s] of analysis in the thread
        self.failure = ""  # what raised in the thread (done again in ``result``), or empty
        self._outputs = tuple(dict.fromkeys(n for c in built.values() if c is not None for n in c.measures))
        self._queue: queue.Queue | None = None
        self._thread = None
        if background and self._outputs:
            self._queue = queue.Queue()
            self._queue.put(None)  # first the poses' trims, shared by every controller
            self._thread = threading.Thread(target=self._work, name="fbl-loop-analysis", daemon=True)
            self._thread.start()

    def add(self, run) -> None:
        """Analyse ``run``'s controller (a ``control.run.ControllerRun``) alongside what runs next."""
        if self._queue is not None and run.status != "error" and self.built.get(run.name) is not None:
            self._queue.put(run)

    def _analyse(self, controllers: dict, rests: dict, outputs=None):
        from fbl_cli.control.loop_analysis import analyse_loops

        return analyse_loops(self.setup.study, self.setup.pattern, controllers, self.real.motor.reflected_inertia(),
                             rests=rests, plant_study=self.real, outputs=outputs, cache=self._cache)

    def _work(self) -> None:
        while (run := self._queue.get()) is not _DONE:
            wall = time.perf_counter()
            try:
                if run is None:
                    self._analyse({}, {}, self._outputs)
                else:
                    self._analyse({run.name: self._controller(run)}, self._rests([run]), self._outputs)
            except Exception as exc:  # noqa: BLE001  done again in ``result``, where it raises
                self.failure = f"{type(exc).__name__}: {exc}"
            self._spent += time.perf_counter() - wall

    def _controller(self, run):
        """The controller as ``run`` ran it: the built one, with the loop-gain estimate its run froze (the designed
        controller's ``gain_window``: ``loop_gain_estimate [-]`` in its metrics) as a fixed gain."""
        from fbl_cli.control.gain_estimate import as_ran

        return as_ran(self.built[run.name], run.metrics)

    def _rests(self, runs) -> dict:
        from fbl_cli.control.loop_analysis import Rest

        return {r.name: Rest(self.plant.built, r.rest[0], r.rest[1]) for r in runs if r.rest is not None}

    def result(self, runs: list):
        """The analysis of every run's controller that could be designed (its run not ``error``), each with its
        run's end as that loop's return pose; None when there is none."""
        if self._thread is not None:
            self._queue.put(_DONE)
            self._thread.join()
            self._thread = None
        ran = [r for r in runs if r.status != "error" and self.built.get(r.name) is not None]
        if not ran:
            return None
        analysis = self._analyse({r.name: self._controller(r) for r in ran}, self._rests(ran))
        return replace(analysis, wall_time=analysis.wall_time + self._spent)
