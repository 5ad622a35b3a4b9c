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

Work the caller will need later can be queued ahead (:meth:`ForkedWorkers.ahead`): it runs on a
worker while the caller is busy elsewhere, at most ``workers - 1`` such tasks at a time and none
while a task of :meth:`ForkedWorkers.run` waits for a worker, so the caller's own tasks always
find one. A task of :meth:`~ForkedWorkers.run` that names the key of a task queued ahead
(``Task.ahead``) takes its result (waiting for it if it is still running; a task queued ahead
that has not started runs as the caller's own). A task queued ahead computes what the caller's
would, so the results are the same either way; an unclaimed one is ended with the workers.
"""

from __future__ import annotations

import bisect
import functools
import multiprocessing
import os
import pickle
import signal
import sys
import threading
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
    #: the key of a task queued with :meth:`ForkedWorkers.ahead` that computes the same, or None
    ahead: Any = None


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
        self._lock = threading.RLock()
        #: tasks queued ahead and not started: (priority, sequence, key, task, then), in order
        self._pending: list = []
        #: futures of the tasks queued ahead and started, by key, until a task of run() claims them
        self._started: dict = {}
        #: futures of the tasks queued ahead and of run()'s own tasks that may still be running
        self._ahead_futures: set = set()
        self._own_futures: set = set()
        self._sequence = 0
        self._waiting = False  # a task of run() waits for a worker: nothing more starts ahead
        self._closed = False
        self._hook_errors: list = []

    def __enter__(self) -> "ForkedWorkers":
        if self.workers > 1:
            from threadpoolctl import threadpool_limits

            # one BLAS thread here too while the workers run: a library's result can depend on
            # its thread count, and a task must compute the same here as on a worker
            self._limits = threadpool_limits(1)
            if self._board_size:  # before the workers are forked, so that they share it
                self.board = multiprocessing.get_context("fork").RawArray("d", [float("inf")] * self._board_size)
            self._ex = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"),
                                           initializer=_start_worker)
        return self

    def run(self, count: int, task_for: Callable[[int], Task],
            on_result: Callable[[int, Any], None] | None = None) -> list:
        """The values of tasks ``task_for(k)``, k = 0 … count − 1, at most ``self.workers`` at once.

        ``task_for(k)`` is called in this process when task k is next in line to start, after
        ``on_result`` of every task that has finished by then (with one worker: of every task
        before k), so a task can take what the finished ones found into account. A task that names a task queued
        ahead (``Task.ahead``) takes its result instead. ``on_result(k, value)`` is called in this
        process as each task finishes, in the order they finish."""
        results: list = [None] * count
        if self._ex is None:
            for k in range(count):
                results[k] = task_for(k).local()
                if on_result is not None:
                    on_result(k, results[k])
            return results
        running: dict = {}
        held, nxt = None, 0
        with self._lock:
            self._waiting = count > 0  # until its tasks have started, none queued ahead takes a worker
        try:
            while nxt < count or running or held is not None:
                while held is not None or nxt < count:
                    if held is None:
                        task = task_for(nxt)
                        fut = self._claim(task)
                        if fut is not None:  # queued ahead: its result, wherever it is
                            running[fut] = (nxt, task)
                            nxt += 1
                            continue
                        if count == 1:  # one task and nothing to overlap it with: here
                            results[0] = task.local()
                            if on_result is not None:
                                on_result(0, results[0])
                            return results
                        held, nxt = (nxt, task), nxt + 1
                    if not self._free():
                        break
                    k, task = held
                    held = None
                    running[self._submit(task, own=True)] = (k, task)
                with self._lock:
                    self._waiting = held is not None or nxt < count
                    others = {f for f in self._ahead_futures if not f.done()}
                wait(set(running) | others, return_when=FIRST_COMPLETED)
                for fut in [f for f in running if f.done()]:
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
        finally:
            with self._lock:
                self._waiting = False
            self._pump()
        return results

    def ahead(self, key, task: Task, then: Callable[[Any], None] | None = None, priority: float = 0.0) -> None:
        """Queue ``task`` to run on a worker before it is asked for, under ``key`` (module
        docstring); tasks of lower ``priority`` start first. ``then(value)``, if given, is called
        with its value when it has run on a worker (in a thread of this process; it may queue
        more). Without workers, nothing is queued."""
        if self._ex is None:
            return
        with self._lock:
            if self._closed or key in self._started or any(e[2] == key for e in self._pending):
                return
            self._sequence += 1
            bisect.insort(self._pending, (float(priority), self._sequence, key, task, then), key=lambda e: e[:2])
        self._pump()

    def _free(self) -> bool:
        """A worker is free for a task of run()."""
        with self._lock:
            busy = sum(not f.done() for f in self._ahead_futures) + sum(not f.done() for f in self._own_futures)
            return busy < self.workers

    def _pump(self) -> None:
        """Start tasks queued ahead while workers are free (one always kept for run())."""
        started = []
        with self._lock:
            self._ahead_futures = {f for f in self._ahead_futures if not f.done()}  # _started keeps the results
            while self._pending and not (self._closed or self._waiting):
                ahead = sum(not f.done() for f in self._ahead_futures)
                own = sum(not f.done() for f in self._own_futures)
                if ahead >= self.workers - 1 or ahead + own >= self.workers:
                    break
                _, _, key, task, then = self._pending.pop(0)
                fut = self._submit(task)
                self._started[key] = fut
                self._ahead_futures.add(fut)
                started.append((fut, then))
        # outside the lock: a task that has already finished calls back at once, in this thread
        for fut, then in started:
            fut.add_done_callback(functools.partial(self._ahead_done, then))

    def _ahead_done(self, then, fut: Future) -> None:
        if then is not None and not fut.cancelled() and fut.exception() is None and not self._closed:
            try:
                then(fut.result()[0])
            except Exception as exc:  # noqa: BLE001 - raised when the workers end (__exit__)
                self._hook_errors.append(exc)
        self._pump()

    def _claim(self, task: Task) -> Future | None:
        """The future of the task queued ahead under ``task.ahead`` if it has started (it is
        dropped from the queue if not: ``task`` then runs as any other), else None."""
        if task.ahead is None:
            return None
        with self._lock:
            if task.ahead in self._started:
                return self._started.pop(task.ahead)
            self._pending = [e for e in self._pending if e[2] != task.ahead]
        return None

    def _submit(self, task: Task, own: bool = False) -> Future:
        try:
            with warnings.catch_warnings():
                # Python ≥ 3.12 warns on fork() with threads running; the only ones here are the
                # BLAS library's, which it stops and restarts around a fork itself
                warnings.filterwarnings("ignore", message=".*fork.*", category=DeprecationWarning)
                fut = self._ex.submit(recorded, task.remote, task.args, {})
        except (BrokenProcessPool, RuntimeError):  # a worker died: the rest run here
            fut = Future()
            fut.set_exception(BrokenProcessPool("no workers"))
        if own:
            with self._lock:
                self._own_futures = {f for f in self._own_futures if not f.done()} | {fut}
            fut.add_done_callback(lambda _: self._pump())
        return fut

    def __exit__(self, exc_type, exc, tb) -> None:
        with self._lock:  # nothing starts ahead from here on (a finishing task's thread checks this)
            self._closed = True
            self._pending.clear()
            unclaimed = any(not f.done() for f in self._started.values())
            ex, self._ex = self._ex, None
        if ex is None:
            return
        limits, self._limits = self._limits, None
        limits.restore_original_limits()
        procs = list((getattr(ex, "_processes", None) or {}).values())
        abort = exc_type is not None or unclaimed
        ex.shutdown(wait=not abort, cancel_futures=True)
        if abort:  # an error or an interrupt here, or work queued ahead nobody took: not wanted
            for p in procs:
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(timeout=5)
        if self._hook_errors and exc_type is None:
            raise self._hook_errors[0]
