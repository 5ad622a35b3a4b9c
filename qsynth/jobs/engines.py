"""Where a campaign's tasks run: in this process, a local process pool, or a dask cluster.

This module imports only the standard library at the top: the process pool's worker
initializer (:func:`pin_threads`) lives here so that a spawned worker sets the BLAS/OpenMP
thread counts before anything imports numpy (the task functions are unpickled, and numpy
imported, only after the initializer ran). dask workers started by a nanny get the same
variables through ``LocalCluster(env=...)``; a running cluster's workers are checked (their
variables are reported back with the results) but set by whoever started them.

Every engine's :meth:`run_tasks` calls one function on each of a list of tasks and hands each
result to ``on_result(index, result)`` in the calling process as the task finishes; the caller
orders the results, so the engine never changes what is computed.

Signals. While an engine waits for its workers (and while ``on_result`` runs), SIGINT,
SIGTERM and SIGALRM are *held* (:class:`HeldSignals`): their handler only records them, the
wait polls the record every 0.1 s, and on a held signal the engine ends its workers first and
then delivers the signal to the handler that was in force (the command line's, which raises
KeyboardInterrupt; Python's default for SIGTERM, which ends the process). So a signal never
lands inside the pool's own locks and queues, and a result handed to ``on_result`` is handled
completely or not at all. The pool's workers are started with SIGINT ignored (a Ctrl-C at the
terminal reaches the whole process group; the parent ends the workers), and on Linux they
receive SIGTERM when the parent dies (``PR_SET_PDEATHSIG``), so even a SIGKILL of the parent
leaves no worker behind.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable

from qsynth.core.errors import EngineError, WorkerLost
from qsynth.core.forked import THREAD_ENV, WORKERS_ENV

__all__ = ["THREAD_ENV", "EngineError", "WorkerLost", "WorkerLoss", "HeldSignals", "pin_threads", "thread_env",
           "SerialEngine", "ProcessEngine", "DaskEngine", "make_engine", "DASK_INSTALL", "POLL"]

#: How long a broken pool's dead worker is looked for [s] (:meth:`ProcessEngine._dead`).
DEAD_WAIT = 2.0

#: How to install the optional dask engine.
DASK_INSTALL = "uv sync --extra dask (or pip install 'qsynth[dask]')"

#: Seconds between two looks at the held signals while the workers compute.
POLL = 0.1

#: Signals whose Python handler may raise (Ctrl-C, ``kill``, the command line's re-raise timer).
_HELD = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGALRM") if hasattr(signal, name))




@dataclass(frozen=True)
class WorkerLoss:
    """A process pool that broke because a worker ended abruptly, and the tasks run again.

    ``workers``: ``(pid, exit code)`` of the workers found dead (a negative code is the signal
    that ended it); ``tasks``: the indices of the unfinished tasks, submitted again to a new
    pool; ``retry`` of ``retries``: how many times this call has rebuilt its pool.
    """

    workers: tuple[tuple[int, int | None], ...]
    tasks: tuple[int, ...]
    retry: int
    retries: int

    def describe(self) -> str:
        def how(code):
            if code is None:
                return "exit code unknown"
            if code < 0:
                try:
                    return signal.Signals(-code).name
                except ValueError:
                    return f"signal {-code}"
            return f"exit code {code}"

        who = ", ".join(f"{pid} ({how(code)})" for pid, code in self.workers)
        return (f"worker process{'es' if len(self.workers) > 1 else ''} {who or '(unknown)'} ended abruptly; "
                f"{len(self.tasks)} unfinished task(s) run again on a new pool (retry {self.retry} of {self.retries})")


class HeldSignals:
    """Hold SIGINT, SIGTERM and SIGALRM: a handler that only records them, until the context ends.

    A context manager for the main thread (elsewhere, and for a signal that is ignored, it holds
    nothing). ``pending`` lists the held signals in arrival order. Leaving the context puts the
    previous handlers back and raises each held signal again (:func:`signal.raise_signal`), so
    it reaches the handler that was in force as if it arrived then (an exception that handler
    raises replaces the one in flight, if any). :meth:`ignoring_sigint` ignores SIGINT for a
    moment (while worker processes are spawned: an ignored signal stays ignored in the new
    program).
    """

    def __init__(self):
        self.pending: list[int] = []
        self._old: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in _HELD:
                old = signal.getsignal(sig)
                if old is signal.SIG_IGN or old is None:
                    continue
                self._old[sig] = signal.signal(sig, self._record)
        return self

    def _record(self, signum, frame):
        if signum not in self.pending:
            self.pending.append(signum)

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
        pending, self.pending = self.pending, []
        for sig in pending:
            signal.raise_signal(sig)
        return False

    @contextmanager
    def ignoring_sigint(self):
        """SIGINT ignored inside (a Ctrl-C in these few milliseconds is lost), then held again."""
        if signal.SIGINT not in self._old:
            yield
            return
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, self._record)


def _die_with_parent(parent: int | None) -> None:
    """Linux: SIGTERM to this process when ``parent`` ends (and end now if it already has)."""
    if parent is None or not os.path.exists("/proc/self"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - no libc prctl
        return
    if os.getppid() != parent:
        os._exit(1)


def pin_threads(parent: int | None = None) -> None:
    """Worker initializer: one BLAS/OpenMP thread (before numpy is imported in the worker), no
    forked children of its own (``QSYNTH_WORKERS`` = 1, :mod:`qsynth.core.forked`: the pool
    already uses the cores), Ctrl-C left to the parent, which ends the pool (a worker would print
    a traceback), and, on Linux, SIGTERM when the ``parent`` process ends."""
    os.environ.update(THREAD_ENV)
    os.environ[WORKERS_ENV] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)


def thread_env() -> dict:
    """This process's values of :data:`THREAD_ENV`'s variables (reported by each task)."""
    return {k: os.environ.get(k) for k in THREAD_ENV}


class SerialEngine:
    """Every task in this process, in order (the reference the other engines are tested against)."""

    name = "serial"
    workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def run_tasks(self, fn, tasks, on_result: Callable, on_loss: Callable | None = None) -> None:
        """``fn(task)`` for each task here, in order; ``on_result`` runs with the signals held."""
        for i, t in enumerate(tasks):
            r = fn(t)
            with HeldSignals():
                on_result(i, r)


class ProcessEngine:
    """A local :class:`~concurrent.futures.ProcessPoolExecutor` of spawned workers, one thread each.

    A worker that ends abruptly (killed, out of memory, a crash in native code) breaks the
    pool; the unfinished tasks then run on a new pool, at most ``retries`` times per
    :meth:`run_tasks` call (each time reported to ``on_loss`` as a :class:`WorkerLoss`), after
    that :class:`WorkerLost` is raised. The pool is started at the first task, and ended (its
    workers terminated and joined) on a held signal, on an error, and when the context closes.
    """

    name = "process pool"

    def __init__(self, workers: int = 2, retries: int = 2):
        if int(workers) != workers or workers < 1:
            raise EngineError(f"workers = {workers!r} must be a positive integer")
        if isinstance(retries, bool) or int(retries) != retries or retries < 0:
            raise EngineError(f"retries = {retries!r} must be a non-negative integer")
        self.workers, self.retries = int(workers), int(retries)
        self._pool = None
        self._procs: list = []

    def __enter__(self):
        return self

    def _start(self, held: HeldSignals):
        import multiprocessing

        parent = os.getpid() if threading.current_thread() is threading.main_thread() else None
        with held.ignoring_sigint():  # the resource tracker starts here
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=pin_threads, initargs=(parent,))
        self._procs = []
        return self._pool

    def _note_processes(self) -> None:
        for p in (getattr(self._pool, "_processes", None) or {}).values():
            if p not in self._procs:
                self._procs.append(p)

    def _dead(self, wait: float = 0.0) -> tuple[tuple[int, int | None], ...]:
        """(pid, exit code) of the noted workers that ended abruptly. ``wait`` [s]: a broken pool
        has at least one; the pool's own thread may be reaping it at this moment, and then its
        exit code shows only once that thread has stored it, so look again for up to that long."""
        deadline = time.monotonic() + wait
        while True:
            dead = tuple((p.pid, p.exitcode) for p in self._procs if p.exitcode not in (None, 0))
            if dead or time.monotonic() >= deadline:
                return dead
            time.sleep(0.02)

    def _stop(self, wait_for_workers: bool = False) -> None:
        """End the pool: let idle workers exit (``wait_for_workers``) or terminate them; join all."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        self._note_processes()
        if wait_for_workers:
            pool.shutdown(wait=True)
        else:
            pool.shutdown(wait=False, cancel_futures=True)
            for p in self._procs:
                if p.is_alive():
                    p.terminate()
        for p in self._procs:
            p.join(timeout=5)
            if p.is_alive():  # pragma: no cover - a worker that does not end on SIGTERM
                p.kill()
                p.join(timeout=5)
        thread = getattr(pool, "_executor_manager_thread", None)
        if thread is not None:
            thread.join(timeout=5)
        self._procs = []

    def __exit__(self, exc_type, exc, tb):
        with HeldSignals():
            self._stop(wait_for_workers=exc_type is None)
        return False

    def run_tasks(self, fn, tasks, on_result: Callable, on_loss: Callable | None = None) -> None:
        """``fn(task)`` for each task on the pool; ``on_result(index, result)`` here as each finishes."""
        remaining = dict(enumerate(tasks))
        retry = 0
        with HeldSignals() as held:
            try:
                while remaining and not held.pending:
                    pool = self._pool or self._start(held)
                    futures = {}
                    with held.ignoring_sigint():  # submit() spawns the workers
                        try:
                            for i, t in remaining.items():
                                futures[pool.submit(fn, t)] = i
                        except BrokenProcessPool:
                            pass
                    self._note_processes()
                    dead = None if len(futures) == len(remaining) else self._dead()
                    pending = set(futures)
                    while pending and not held.pending:
                        done, pending = wait(pending, timeout=POLL, return_when=FIRST_COMPLETED)
                        for f in sorted(done, key=futures.get):
                            if held.pending:
                                break
                            try:
                                result = f.result()
                            except BrokenProcessPool:
                                dead = self._dead(DEAD_WAIT) if dead is None else dead  # before the pool ends the others
                                continue
                            i = futures[f]
                            del remaining[i]
                            on_result(i, result)
                    if held.pending or dead is None or not remaining:
                        continue
                    self._stop()
                    retry += 1
                    if retry > self.retries:
                        who = ", ".join(f"{pid} exit code {code}" for pid, code in dead) or "unknown workers"
                        raise WorkerLost(f"worker processes ended abruptly {retry} times with {len(remaining)} task(s) "
                                         f"unfinished (last: {who})")
                    if on_loss is not None:
                        on_loss(WorkerLoss(dead, tuple(sorted(remaining)), retry, self.retries))
            except BaseException:
                self._stop()
                raise
            if held.pending:
                self._stop()


class DaskEngine:
    """A dask.distributed cluster: a new :class:`LocalCluster` (``address=None``) of ``workers``
    single-threaded worker processes, or the running cluster whose scheduler is at ``address``.

    A worker lost by the cluster is the scheduler's business (its tasks run again elsewhere; a
    task that has killed too many workers raises dask's ``KilledWorker``, re-raised as
    :class:`WorkerLost`). Signals are held while the cluster starts and while it computes; on a
    held signal the client and the LocalCluster are closed before the signal is delivered.
    """

    def __init__(self, address: str | None = None, workers: int = 2, timeout: float = 20.0):
        try:
            import distributed  # noqa: F401
        except ImportError:
            what = "--scheduler" if address else "--cluster local"
            raise EngineError(f"{what} needs dask.distributed, which is not installed; install the optional "
                              f"extra: {DASK_INSTALL}") from None
        if int(workers) != workers or workers < 1:
            raise EngineError(f"workers = {workers!r} must be a positive integer")
        self.address, self.workers, self.timeout = address, int(workers), float(timeout)
        self.name = f"dask scheduler {address}" if address else "dask LocalCluster"
        self._cluster = self._client = None

    def __enter__(self):
        from distributed import Client, LocalCluster

        with HeldSignals() as held:
            try:
                if self.address is None:
                    # silence_logs=50 (CRITICAL): workers that lose the closing scheduler log ERRORs
                    self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                                 env=dict(THREAD_ENV), dashboard_address=None, silence_logs=50,
                                                 preload=["qsynth.jobs.dask_preload"])
                    self._client = Client(self._cluster, timeout=self.timeout)
                else:
                    self._client = Client(self.address, timeout=self.timeout)
                    self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
            except (OSError, TimeoutError) as exc:
                self._close()
                raise EngineError(f"cannot reach the dask scheduler at {self.address!r}: {exc}") from exc
            except BaseException:
                self._close()
                raise
            if held.pending:
                self._close()
        return self

    def _close(self) -> None:
        for x in (self._client, self._cluster):
            if x is not None:
                try:
                    x.close()
                except Exception:  # closing after an interrupt or an error: nothing left to save
                    pass
        self._client = self._cluster = None

    def __exit__(self, *exc):
        with HeldSignals():
            self._close()
        return False

    def run_tasks(self, fn, tasks, on_result: Callable, on_loss: Callable | None = None) -> None:
        """``fn(task)`` for each task on the cluster; ``on_result(index, result)`` here as each finishes."""
        from distributed import KilledWorker, as_completed

        with HeldSignals() as held:
            try:
                futures = self._client.map(fn, list(tasks), pure=False)
                index = {f.key: i for i, f in enumerate(futures)}
                ac = as_completed(futures)
                while not held.pending and not ac.is_empty():
                    batch = ac.next_batch(block=False)
                    if not batch:
                        time.sleep(POLL)
                        continue
                    for f in sorted(batch, key=lambda f: index[f.key]):
                        if held.pending:
                            break
                        try:
                            result = f.result()
                        except KilledWorker as exc:
                            raise WorkerLost(f"dask lost the worker of task {index[f.key]} too often: {exc}") from exc
                        on_result(index[f.key], result)
            except BaseException:
                self._close()
                raise
            if held.pending:
                self._close()


def make_engine(cluster: str | None = None, scheduler: str | None = None, workers: int = 2):
    """The engine of the command line's options: ``cluster="local"``, ``scheduler=ADDRESS``,
    ``"serial"`` for this process, else the process pool."""
    if cluster is not None and scheduler is not None:
        raise EngineError("give --cluster local or --scheduler ADDRESS, not both")
    if scheduler is not None:
        return DaskEngine(scheduler, workers)
    if cluster == "local":
        return DaskEngine(None, workers)
    if cluster == "serial":
        return SerialEngine()
    if cluster is not None:
        raise EngineError(f"cluster = {cluster!r} must be 'local' (a dask LocalCluster) or 'serial'")
    return ProcessEngine(workers)
