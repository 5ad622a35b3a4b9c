"""Independent tasks of one computation on forked worker processes.

The fixed-order synthesizer's starts of one order are independent of each other (the screening
of each start, the polish of each of the best few), and each one's work is a few IPOPT solves.
:class:`ForkedWorkers` forks its workers from the calling process when the first task is
submitted, so they start with its state as it is (the problem, the modules, the compiled
functions) and nothing large is pickled: a task is a module-level function and small arguments,
and its result comes back pickled. The workers live as long as the ``with`` block, so what a
worker builds for one task (an NLP structure, an IPOPT instance) serves its next ones. A task
computes in a worker exactly what it computes in the calling process, and :meth:`ForkedWorkers.run`
hands the results back by task index, so the caller gets the same numbers with any number of
workers.

While the workers run, every BLAS/OpenMP library runs one thread, on the workers and in the
calling process (a library's numbers can depend on its thread count; and two workers whose BLAS
ran two threads each on two cores took three times as long per task): with workers, a
computation gives what it gives in one process with one BLAS thread (``QSYNTH_WORKERS=1
OPENBLAS_NUM_THREADS=1``). The number of workers is ``workers`` (default:
:func:`default_workers`, the ``QSYNTH_WORKERS`` environment variable or the cores this process
may run on). Every task runs in the calling process, in order, with one worker, where fork is
not used (it is used on Linux only), in a daemonic process, and in a worker of qsynth's own
process pools (which set ``QSYNTH_WORKERS`` = 1: the pool already uses the cores). A task that
fails on a worker (an exception, a result that does not pickle, a worker that dies) runs again
in the calling process, so its error is raised there as it would have been. A warning a task
raises on a worker is raised again in the calling process when its result arrives.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
import warnings
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Callable

from qsynth.core.errors import DataError

__all__ = ["ForkedWorkers", "Task", "default_workers", "forking", "recorded", "THREAD_ENV", "WORKERS_ENV"]

#: Environment variable that sets the default number of worker processes.
WORKERS_ENV = "QSYNTH_WORKERS"
#: One thread per worker for every BLAS/OpenMP runtime numpy, SciPy, SLICOT or CasADi may use.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "BLIS_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}


def default_workers() -> int:
    """``QSYNTH_WORKERS`` when set, else the cores this process may run on."""
    env = os.environ.get(WORKERS_ENV)
    if env is not None:
        try:
            n = int(env)
        except ValueError:
            raise DataError(f"{WORKERS_ENV} = {env!r} must be a positive integer") from None
        if n < 1:
            raise DataError(f"{WORKERS_ENV} = {env!r} must be a positive integer")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def forking(workers: int | None = None) -> int:
    """The worker processes :class:`ForkedWorkers` would fork (1: everything in this process)."""
    n = default_workers() if workers is None else workers
    if not (isinstance(n, int) and n >= 1):
        raise DataError(f"workers = {workers!r} must be a positive integer")
    if n == 1 or not sys.platform.startswith("linux") or multiprocessing.current_process().daemon:
        return 1
    return n


def recorded(fn, args, kwargs):
    """On a worker: ``fn(*args, **kwargs)`` and the warnings it raised under the filters in force,
    as (category, text, filename, lineno); a category that would not pickle travels as RuntimeWarning."""
    with warnings.catch_warnings(record=True) as caught:
        result = fn(*args, **kwargs)
    out = []
    for w in caught:
        cat = w.category
        try:
            pickle.dumps(cat)
        except Exception:
            cat = RuntimeWarning
        out.append((cat, str(w.message), w.filename, w.lineno))
    return result, tuple(out)


@dataclass(frozen=True)
class Task:
    """One task: ``local()`` in the calling process, or ``remote(*args)`` on a worker (a
    module-level function and arguments that pickle), which must compute the same."""

    local: Callable[[], Any]
    remote: Callable[..., Any]
    args: tuple = ()


def _start_worker() -> None:
    """Worker initializer: one BLAS/OpenMP thread (``threadpoolctl`` for the libraries already
    loaded, :data:`THREAD_ENV` for those loaded later), no workers of its own, and Ctrl-C left to
    the calling process, which ends the workers."""
    from threadpoolctl import threadpool_limits

    os.environ.update(THREAD_ENV)
    os.environ[WORKERS_ENV] = "1"
    threadpool_limits(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class ForkedWorkers:
    """``with ForkedWorkers() as workers: results = workers.run(count, task_for, on_result)``
    (module docstring). ``board``: the size of :attr:`board`, a few numbers the calling process
    can pass to tasks while they run (a bound that tightens as other tasks finish)."""

    def __init__(self, workers: int | None = None, board: int = 0):
        self.workers = forking(workers)
        self._ex = self._limits = None
        #: ``board`` doubles in memory shared with the workers (None without workers): the calling
        #: process writes them, a running task reads them (an aligned double is read whole)
        self.board = None
        self._board_size = int(board)

    def __enter__(self) -> "ForkedWorkers":
        if self.workers > 1:
            from threadpoolctl import threadpool_limits

            # one BLAS thread here too while the workers run: a library's result can depend on
            # its thread count, and a task must compute the same here as on a worker
            self._limits = threadpool_limits(1)
            if self._board_size:  # before the workers are forked, so that they share it
                self.board = multiprocessing.get_context("fork").RawArray("d", self._board_size)
            self._ex = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"),
                                           initializer=_start_worker)
        return self

    def run(self, count: int, task_for: Callable[[int], Task],
            on_result: Callable[[int, Any], None] | None = None) -> list:
        """The values of tasks ``task_for(k)``, k = 0 … count − 1, at most ``self.workers`` at once.

        ``task_for(k)`` is called in this process just before task k starts, after ``on_result``
        of every task that has finished by then (with one worker: of every task before k), so a
        task can take what the finished ones found into account. ``on_result(k, value)`` is
        called in this process as each task finishes, in the order they finish."""
        results: list = [None] * count
        if self._ex is None or count <= 1:
            for k in range(count):
                results[k] = task_for(k).local()
                if on_result is not None:
                    on_result(k, results[k])
            return results
        running, nxt = {}, 0
        while nxt < count or running:
            while nxt < count and len(running) < self.workers:
                task = task_for(nxt)
                running[self._submit(task)] = (nxt, task)
                nxt += 1
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in done:
                k, task = running.pop(fut)
                try:
                    value, caught = fut.result()
                except Exception:  # again here, where its error is raised as it would have been
                    value, caught = task.local(), ()
                for category, text, filename, lineno in caught:
                    warnings.warn_explicit(text, category, filename, lineno)
                results[k] = value
                if on_result is not None:
                    on_result(k, value)
        return results

    def _submit(self, task: Task) -> Future:
        try:
            with warnings.catch_warnings():
                # Python ≥ 3.12 warns on fork() with threads running; the only ones here are the
                # BLAS library's, which it stops and restarts around a fork itself
                warnings.filterwarnings("ignore", message=".*fork.*", category=DeprecationWarning)
                return self._ex.submit(recorded, task.remote, task.args, {})
        except (BrokenProcessPool, RuntimeError):  # a worker died: the rest run here
            fut = Future()
            fut.set_exception(BrokenProcessPool("no workers"))
            return fut

    def __exit__(self, exc_type, exc, tb) -> None:
        ex, self._ex = self._ex, None
        if ex is None:
            return
        limits, self._limits = self._limits, None
        limits.restore_original_limits()
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=exc_type is None, cancel_futures=True)
        if exc_type is not None:  # an error or an interrupt here: the workers' tasks are not wanted
            for p in procs:
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(timeout=5)
