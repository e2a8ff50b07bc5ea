"""Running a sweep's configurations in parallel: a local process pool or a Dask cluster, and Ctrl-C.

Nothing here touches the disk: results come back to the caller's ``on_result`` callback in
the calling process, which stores them (see ``fbl_cli.output.sweep_store``). Each configuration runs
in a worker process, so a crash or a kill costs that configuration only.

The runners take any task with a ``key`` (text) and a worker function of it: by default a sweep's
configuration (``run_configuration``, failures ``failed_result``); ``fbl control`` runs its controllers
and uncertainty cases on the same pool with its own pair (``fbl_cli.control.uncertainty``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterator, Sequence

from fbl_cli.lifetime import end_with
from fbl_cli.sweep.forkserver import PRELOAD, start_workers_early  # noqa: F401  (this module's names too)
from fbl_cli.sweep.forkserver import context as _context, sigint_ignored as _sigint_ignored
from fbl_cli.sweep.grid import SweepError, SweepTask
from fbl_cli.sweep.worker import ConfigurationResult, failed_result, run_configuration


Worker = Callable[[SweepTask], ConfigurationResult]  # any task -> its result, never raising
Failed = Callable[[SweepTask, str], ConfigurationResult]  # a task -> its failed result, saying why
OnResult = Callable[[ConfigurationResult], None]
Runner = Callable[[Sequence[SweepTask], OnResult], None]
DIED = "worker process died abruptly (killed, crashed or out of memory), twice"
DASK_POLL = 0.2  # s: how often a Dask sweep looks for Ctrl-C while no result comes
def _worker_init(parent: int) -> None:
    """Pool worker start: leave Ctrl-C to the sweep (it stops the workers) and end when the sweep's process ends.

    A forkserver worker is the forkserver's child, not the sweep's, so it watches the sweep's
    process by its id; the forkserver and the resource tracker end by themselves once no worker
    holds their pipes.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    end_with(parent)


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """End the pool's worker processes now (a running configuration is lost; it is run again on resume)."""
    kill = getattr(pool, "kill_workers", None)  # Python >= 3.14
    if kill is not None:
        kill()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            proc.kill()


def _pool_pass(queue: deque, jobs: int, worker: Worker, on_result: OnResult,
               failed: Failed = failed_result) -> list[SweepTask]:
    """Run the queue on a fresh process pool, at most ``jobs`` in flight; return the tasks in flight if it broke."""
    broken: list[SweepTask] = []
    with ProcessPoolExecutor(jobs, mp_context=_context(), initializer=_worker_init,
                             initargs=(os.getpid(),)) as pool:
        inflight = {}
        try:
            while queue or inflight:
                while queue and len(inflight) < jobs:
                    task = queue.popleft()
                    try:
                        inflight[pool.submit(worker, task)] = task
                    except BrokenProcessPool:  # a worker died while tasks were handed out: this one never ran
                        queue.appendleft(task)
                        return list(inflight.values())
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = inflight.pop(fut)
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken.append(task)
                        continue
                    except Exception as exc:  # e.g. a result that cannot be pickled
                        result = failed(task, f"worker error: {type(exc).__name__}: {exc}")
                    on_result(result)
                if broken:
                    return broken + list(inflight.values())
        except BaseException:  # Ctrl-C, or on_result failing: stop the workers, do not wait for them
            _kill_workers(pool)
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return broken


def run_local(tasks: Sequence[SweepTask], jobs: int, on_result: OnResult,
              worker: Worker = run_configuration, failed: Failed = failed_result) -> None:
    """Run tasks on ``jobs`` local worker processes, calling ``on_result`` here as each finishes.

    If a worker dies, the tasks that were in flight are retried one at a time in a fresh
    process; one that kills its worker again is reported failed, the others carry on. The
    workers end with this process, however it ends (Ctrl-C, kill -9, a closed terminal).
    """
    queue = deque(tasks)
    while queue:
        suspects = _pool_pass(queue, max(1, jobs), worker, on_result, failed)
        for task in suspects:
            if _pool_pass(deque([task]), 1, worker, on_result, failed):
                on_result(failed(task, DIED))


def run_dask(tasks: Sequence[SweepTask], client, on_result: OnResult, worker: Worker = run_configuration,
             failed: Failed = failed_result) -> None:
    """Run tasks on a Dask distributed client; a task whose workers keep dying is reported failed."""
    from distributed import wait as dask_wait

    futures = {client.submit(worker, t, key=f"fbl-sweep-{t.key}-{time.time_ns()}", pure=False): t for t in tasks}
    try:
        with _sigint_recorded() as caught:  # Ctrl-C is seen here, between results, every DASK_POLL at most
            pending = list(futures)
            while pending:
                try:
                    done, not_done = dask_wait(pending, timeout=DASK_POLL, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done, not_done = set(), pending
                for fut in [f for f in pending if f in done]:
                    if caught:
                        break
                    task = futures[fut]
                    try:
                        result = fut.result()
                    except Exception as exc:  # KilledWorker, CancelledError, ...
                        result = failed(task, f"dask: {type(exc).__name__}: {' '.join(str(exc).split())}")
                    on_result(result)
                    fut.release()
                if caught:
                    raise KeyboardInterrupt
                pending = [f for f in pending if f in not_done]
    except BaseException:  # Ctrl-C: what has not run is not wanted any more
        with contextlib.suppress(Exception):
            client.cancel(list(futures), force=True)
        raise


@contextlib.contextmanager
def _quiet(loggers: Sequence[str] = ("distributed", "tornado", "asyncio")) -> Iterator[None]:
    """Silence these loggers and Ctrl-C (main thread only) while a cluster is torn down."""
    levels = {name: logging.getLogger(name).level for name in loggers}
    for name in loggers:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    try:
        with _sigint_ignored():
            yield
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)


@contextlib.contextmanager
def _sigint_recorded() -> Iterator[list[int]]:
    """Ctrl-C recorded in the list yielded, for the block to act on, not raised (main thread only): raised, it
    can land inside a garbage-collector callback (distributed installs one), which swallows it and prints its
    traceback. Outside the main thread the list stays empty."""
    caught: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield caught
    finally:
        signal.signal(signal.SIGINT, old if old is not None else signal.default_int_handler)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold a Ctrl-C back until the block is done, then raise it (main thread only): no half-built cluster."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old if old is not None else signal.default_int_handler)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def dask_client(scheduler: str | None, jobs: int) -> Iterator[object]:
    """A distributed.Client on ``scheduler``, or on a LocalCluster of ``jobs`` single-threaded worker processes.

    The LocalCluster's workers ignore Ctrl-C (the sweep here handles it) and the cluster is
    closed on the way out, however the sweep ends. Its logs are silenced (workers and scheduler
    included: a closing cluster logs broken heartbeats as errors); a configuration's failure,
    a worker's death included, comes back as that configuration's failed result.
    """
    try:
        import distributed
    except ImportError:
        raise SweepError("--executor dask needs the 'distributed' package: pip install 'fbl[dask]'") from None
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            yield client
        finally:
            with _quiet():
                client.close()
        return
    import dask

    method = _context().get_start_method()  # the workers are forked by our forkserver: they ignore Ctrl-C
    cluster = client = None
    stopped = True  # until the sweep ends normally: Ctrl-C or an error
    with dask.config.set({"distributed.worker.multiprocessing-method": method}):
        try:
            with _sigint_deferred():
                cluster = distributed.LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                                   dashboard_address=None, silence_logs=logging.CRITICAL)
                client = distributed.Client(cluster)
            yield client
            stopped = False
        finally:
            with _quiet():
                if client is not None:
                    client.close()
                if cluster is not None:
                    if stopped:
                        _terminate_workers(cluster)
                    cluster.close()


def _terminate_workers(cluster) -> None:
    """SIGTERM the cluster's worker processes: a closing worker would otherwise finish its task first (~4 s)."""
    for nanny in list(cluster.workers.values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGTERM)


@contextlib.contextmanager
def open_runner(executor: str, jobs: int, scheduler: str | None = None, worker: Worker = run_configuration,
                failed: Failed = failed_result) -> Iterator[Runner]:
    """A runner ``(tasks, on_result) -> None`` on ``executor`` ('local' or 'dask'), open while inside;
    ``worker`` and ``failed``: what a task runs and its failed result (default: a sweep configuration).
    A Dask worker may run on another machine: give it a worker whose result comes back whole (not one
    that writes into a local folder, such as ``output.sweep_store.SeriesWriter``)."""
    if executor == "local":
        yield lambda tasks, on_result: run_local(tasks, jobs, on_result, worker, failed)
    elif executor == "dask":
        with dask_client(scheduler, jobs) as client:
            yield lambda tasks, on_result: run_dask(tasks, client, on_result, worker, failed)
    else:
        raise SweepError(f"executor must be 'local' or 'dask'; got {executor!r}")
