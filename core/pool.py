"""Independent runs side by side: the one process pool of the sweeps (``reproduce``, ``chart``,
``stability-map``)."""
from __future__ import annotations

import os
import signal
import threading
from typing import Callable, Sequence


FORWARDED = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))
"""Signals the parent passes on to its workers: a scheduler's or ``kill``'s SIGTERM reaches the parent alone
(Ctrl-C at a terminal reaches the whole process group, so SIGINT is not passed on: it would be a second one)."""


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _call(fn: Callable, task, threads: int, verbosity: int):
    """In a worker: its share of the cores (before numba starts its threads) and the caller's -q/-v. A forwarded
    signal outside a run (while a case builds or compiles) stops the task as Ctrl-C would; inside one, the
    run's own handler stops it at the end of the step and writes a checkpoint (core.runner)."""
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    for sig in FORWARDED:
        signal.signal(sig, _interrupt)
    from core import console
    console.set_verbosity(verbosity)
    return fn(task)


def run_tasks(fn: Callable, tasks: Sequence, jobs: int = 1, on_result: Callable = lambda r: None,
              stop: Callable = lambda r: False) -> list:
    """``fn(task)`` for every task, the results in the order of ``tasks``. With ``jobs`` > 1 in that many spawned
    worker processes, each with ``cpu_count // jobs`` numba threads; else here, one after the other.
    ``on_result(r)`` is called as each result arrives; a result with ``stop(r)`` (a case interrupted by Ctrl-C)
    cancels what has not started and raises KeyboardInterrupt. ``fn`` must be a module-level function."""
    results: list = [None] * len(tasks)
    if jobs <= 1:
        for i, t in enumerate(tasks):
            results[i] = fn(t)
            on_result(results[i])
            if stop(results[i]):
                raise KeyboardInterrupt
        return results
    import concurrent.futures as cf
    import multiprocessing as mp

    from core import console
    threads = max(1, (os.cpu_count() or 1) // jobs)
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))

    def forward(signum, frame):     # SIGTERM to the sweep stops its cases too, instead of orphaning them
        procs = getattr(pool, "_processes", None) or {}        # the executor's {pid: process}
        for pid in list(procs):
            try:
                os.kill(pid, signum)
            except ProcessLookupError:
                pass
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, forward) for sig in FORWARDED}
    try:
        futures = {pool.submit(_call, fn, t, threads, console.verbosity()): i for i, t in enumerate(tasks)}
        for fut in cf.as_completed(futures):
            r = results[futures[fut]] = fut.result()
            on_result(r)
            if stop(r):
                raise KeyboardInterrupt
    except cf.process.BrokenProcessPool:
        pool.shutdown(wait=True, cancel_futures=True)
        from core.errors import WorkerLostError
        done = sum(r is not None for r in results)
        raise WorkerLostError(
            f"a worker process stopped abruptly while it ran a task (killed by a signal, or by the system for lack "
            f"of memory: `dmesg` tells which), and the others were stopped; {done} of {len(tasks)} tasks had "
            "reported. Where the command keeps finished runs (reproduce and chart: DIR/cases) the same command "
            "goes on from there; use fewer --jobs if memory ran short") from None
    except BaseException:                 # Ctrl-C here, a stop, a failed task: queued tasks do not start
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    pool.shutdown(wait=True)
    return results
