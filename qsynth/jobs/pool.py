"""Independent pieces of a job on worker processes.

A job whose pieces do not depend on each other (designs of one problem by different
synthesizers, the paper's LTI cases beside the robot's) runs them on a pool of worker processes,
one per core by default (``workers``; the environment variable ``QSYNTH_WORKERS`` overrides the
default). Each piece computes exactly what it would in the calling process: the workers start
fresh (``spawn``), with one BLAS/OpenMP thread each unless the environment already sets the
thread counts, so that two workers do not fight over two cores. ``workers=1`` runs everything in
the calling process, in order (what tests and profiles use).
"""

from __future__ import annotations

import contextlib
import copyreg
import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor
from types import MappingProxyType

from qsynth.core.errors import DataError

__all__ = ["Pool", "default_workers", "WORKERS_ENV"]

def _read_only(d: dict) -> MappingProxyType:
    return MappingProxyType(d)


# read-only mappings in results (e.g. a controller's blocks) travel back from workers as copies
copyreg.pickle(MappingProxyType, lambda m: (_read_only, (dict(m),)))

#: Environment variable that sets the default number of worker processes.
WORKERS_ENV = "QSYNTH_WORKERS"
#: Thread counts a worker sets for its libraries when the environment does not.
_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "QSYNTH_THREADS")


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


class _Done(Future):
    """A future that holds a result computed in the calling process."""

    def __init__(self, fn, args, kwargs):
        super().__init__()
        try:
            self.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # re-raised by result(), as a worker's would be
            self.set_exception(exc)


@contextlib.contextmanager
def _worker_threads():
    """The thread counts of the workers while the pool lives (inherited through the environment)."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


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
            # workers start as tasks arrive: the thread counts stay in the environment meanwhile
            self._env = _worker_threads()
            self._env.__enter__()
            self._ex = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self

    def submit(self, fn, *args, **kwargs) -> Future:
        if self._ex is None:
            return _Done(fn, args, kwargs)
        return self._ex.submit(fn, *args, **kwargs)

    def __exit__(self, *exc) -> None:
        if self._ex is not None:
            try:
                self._ex.shutdown(wait=exc[0] is None, cancel_futures=exc[0] is not None)
            finally:
                self._ex = None
                self._env.__exit__(None, None, None)
