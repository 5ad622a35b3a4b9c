"""Where a campaign's tasks run: in this process, a local process pool, or a dask cluster.

This module imports only the standard library at the top: the process pool's worker
initializer (:func:`pin_threads`) lives here so that a spawned worker sets the BLAS/OpenMP
thread counts before anything imports numpy (the task functions are unpickled, and numpy
imported, only after the initializer ran). dask workers started by a nanny get the same
variables through ``LocalCluster(env=...)``; a running cluster's workers are checked (their
variables are reported back with the results) but set by whoever started them.

Every engine maps one function over a list of tasks and yields ``(index, result)`` as tasks
finish; the caller orders the results, so the engine never changes what is computed.
"""

from __future__ import annotations

import os
import signal
from concurrent.futures import ProcessPoolExecutor, as_completed

from .errors import QsynthError

__all__ = ["THREAD_ENV", "EngineError", "pin_threads", "thread_env", "SerialEngine", "ProcessEngine", "DaskEngine",
           "make_engine", "DASK_INSTALL"]

#: One thread per worker for every BLAS/OpenMP runtime numpy, SciPy, SLICOT or CasADi may use.
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "BLIS_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}

#: How to install the optional dask engine.
DASK_INSTALL = "uv sync --extra dask (or pip install 'qsynth[dask]')"


class EngineError(QsynthError, RuntimeError):
    """An engine cannot be used (dask not installed, scheduler unreachable, bad worker count)."""


def pin_threads() -> None:
    """Worker initializer: one BLAS/OpenMP thread (before numpy is imported in the worker), and
    Ctrl-C left to the parent, which shuts the pool down (a worker would print a traceback)."""
    os.environ.update(THREAD_ENV)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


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

    def map(self, fn, tasks):
        for i, t in enumerate(tasks):
            yield i, fn(t)


class ProcessEngine:
    """A local :class:`~concurrent.futures.ProcessPoolExecutor` of spawned workers, one thread each."""

    name = "process pool"

    def __init__(self, workers: int = 2):
        if int(workers) != workers or workers < 1:
            raise EngineError(f"workers = {workers!r} must be a positive integer")
        self.workers = int(workers)
        self._pool = None

    def __enter__(self):
        import multiprocessing

        self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=pin_threads)
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self._pool.shutdown(wait=True)
            return False
        # An interrupt or an error: end the workers now. A worker in the middle of a task would
        # otherwise keep the interpreter's exit waiting on the pool's manager thread. The
        # command line re-raises Ctrl-C every 50 ms until it is handled (qsynth.cli), so the
        # cleanup is retried until it has run through once.
        while True:
            try:
                procs = list((getattr(self._pool, "_processes", None) or {}).values())
                self._pool.shutdown(wait=False, cancel_futures=True)
                for p in procs:
                    p.terminate()
                for p in procs:
                    p.join(timeout=5)
                return False
            except KeyboardInterrupt:
                continue

    def map(self, fn, tasks):
        futures = {self._pool.submit(fn, t): i for i, t in enumerate(tasks)}
        for f in as_completed(futures):
            yield futures[f], f.result()


class DaskEngine:
    """A dask.distributed cluster: a new :class:`LocalCluster` (``address=None``) of ``workers``
    single-threaded worker processes, or the running cluster whose scheduler is at ``address``."""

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

        try:
            if self.address is None:
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                             env=dict(THREAD_ENV), dashboard_address=None, silence_logs=50)  # CRITICAL: workers that lose the closing scheduler log ERRORs
                self._client = Client(self._cluster, timeout=self.timeout)
            else:
                self._client = Client(self.address, timeout=self.timeout)
                self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        except (OSError, TimeoutError) as exc:
            self.__exit__(None, None, None)
            raise EngineError(f"cannot reach the dask scheduler at {self.address!r}: {exc}") from exc
        return self

    def __exit__(self, *exc):
        for x in (self._client, self._cluster):
            while x is not None:
                try:
                    x.close()
                    break
                except KeyboardInterrupt:  # re-raised by the command line until handled: retry
                    continue
                except Exception:  # closing after an interrupt or an error: nothing left to save
                    break
        self._client = self._cluster = None
        return False

    def map(self, fn, tasks):
        from distributed import as_completed as dask_completed

        futures = self._client.map(fn, list(tasks), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for f in dask_completed(futures):
            yield index[f.key], f.result()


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
