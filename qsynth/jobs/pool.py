"""Independent pieces of a job on worker processes.

A job whose pieces do not depend on each other (designs of one problem by different
synthesizers, the paper's LTI cases beside the robot's) runs them on a pool of worker processes,
one per core by default (``workers``; the environment variable ``QSYNTH_WORKERS`` overrides the
default). Each piece computes exactly what it would in the calling process: the workers start
fresh (``spawn``), with one BLAS/OpenMP thread each, so that two workers do not fight over two
cores; a Ctrl-C reaches the calling process, which ends the workers. ``workers=1`` runs everything in
the calling process, in order (what tests and profiles use). A warning a piece raises on a worker
is raised again in the calling process when its result is read, as it would have been there.
"""

from __future__ import annotations

import copyreg
import multiprocessing
import os
import warnings
from concurrent.futures import Future, ProcessPoolExecutor
from types import MappingProxyType

from qsynth.core.errors import DataError
from qsynth.core.forked import WORKERS_ENV, default_workers, recorded
from qsynth.jobs.engines import pin_threads

__all__ = ["Pool", "default_workers", "WORKERS_ENV"]

def _read_only(d: dict) -> MappingProxyType:
    return MappingProxyType(d)


# read-only mappings in results (e.g. a controller's blocks) travel back from workers as copies
copyreg.pickle(MappingProxyType, lambda m: (_read_only, (dict(m),)))

class _Done(Future):
    """A future that holds a result computed in the calling process."""

    def __init__(self, fn, args, kwargs):
        super().__init__()
        try:
            self.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # re-raised by result(), as a worker's would be
            self.set_exception(exc)


class _Forwarded(Future):
    """The calling process's view of a worker's future: its result, and the worker's warnings
    raised again here, once, when the result is read."""

    def __init__(self, inner: Future):
        super().__init__()
        self._warnings = ()
        inner.add_done_callback(self._copy)

    def _copy(self, inner: Future) -> None:
        if inner.cancelled():
            self.cancel()
            return
        exc = inner.exception()
        if exc is not None:
            self.set_exception(exc)
            return
        result, self._warnings = inner.result()
        self.set_result(result)

    def result(self, timeout=None):
        value = super().result(timeout)
        pending, self._warnings = self._warnings, ()
        for category, text, filename, lineno in pending:
            warnings.warn_explicit(text, category, filename, lineno)
        return value


def _start_worker(parent: int) -> None:
    """Worker initializer: the campaign engine's (one BLAS/OpenMP thread, Ctrl-C left to the
    parent, SIGTERM when the parent ends), and one thread for the robot's compiled loop."""
    os.environ["QSYNTH_THREADS"] = "1"
    pin_threads(parent)


class Pool:
    """``with Pool(workers) as pool: fut = pool.submit(fn, *args)``; ``fut.result()`` returns or
    raises what ``fn`` did. ``fn`` and its arguments must pickle (module-level functions)."""

    def __init__(self, workers: int | None = None):
        n = default_workers() if workers is None else workers
        if not (isinstance(n, int) and n >= 1):
            raise DataError(f"workers = {workers!r} must be a positive integer")
        self.workers = n
        self._ex = None

    def __enter__(self) -> "Pool":
        if self.workers > 1:
            self._ex = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                           initializer=_start_worker, initargs=(os.getpid(),))
        return self

    def submit(self, fn, *args, **kwargs) -> Future:
        if self._ex is None:
            return _Done(fn, args, kwargs)
        return _Forwarded(self._ex.submit(recorded, fn, args, kwargs))

    def __exit__(self, exc_type, exc, tb) -> None:
        ex, self._ex = self._ex, None
        if ex is None:
            return
        if exc_type is None:
            ex.shutdown(wait=True)
            return
        # an error or an interrupt here: the workers' tasks are not wanted any more
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
