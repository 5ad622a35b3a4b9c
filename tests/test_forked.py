"""Forked workers: tasks give what they give in the calling process, in task order; a failed task
raises its own error here; workers run one BLAS thread and fork no workers of their own."""

import os
import sys
import warnings

import pytest

from qsynth.core.errors import DataError
from qsynth.core.forked import WORKERS_ENV, ForkedWorkers, Task, forking

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers are forked on Linux only")


def _square(k):
    return k * k, os.getpid()


def _fails(k):
    raise ValueError(f"task {k} fails")


def _warns(k):
    warnings.warn(f"note from task {k}", RuntimeWarning)
    return k


def _threads():
    from threadpoolctl import threadpool_info

    return {i["filepath"]: i["num_threads"] for i in threadpool_info()}, os.environ.get(WORKERS_ENV), forking()


@linux
def test_workers_give_the_results_by_task_index():
    with ForkedWorkers(2) as workers:
        out = workers.run(6, lambda k: Task(lambda k=k: _square(k), _square, (k,)))
    assert [v for v, _ in out] == [k * k for k in range(6)]
    assert {pid for _, pid in out} != {os.getpid()}  # they ran on the workers


def test_one_worker_runs_in_order_here_after_each_result():
    seen = []

    def task_for(k):
        seen.append(("start", k))
        return Task(lambda: _square(k), _square, (k,))

    with ForkedWorkers(1) as workers:
        out = workers.run(3, task_for, lambda k, v: seen.append(("done", k)))
    assert [v for v, _ in out] == [0, 1, 4] and {pid for _, pid in out} == {os.getpid()}
    assert seen == [("start", 0), ("done", 0), ("start", 1), ("done", 1), ("start", 2), ("done", 2)]


@linux
def test_a_failed_task_raises_its_own_error_here():
    with ForkedWorkers(2) as workers:
        with pytest.raises(ValueError, match=r"task \d fails"):
            workers.run(2, lambda k: Task(lambda k=k: _fails(k), _fails, (k,)))


@linux
def test_a_worker_warning_is_raised_here():
    with ForkedWorkers(2) as workers:
        with pytest.warns(RuntimeWarning, match=r"note from task \d"):
            out = workers.run(2, lambda k: Task(lambda k=k: k, _warns, (k,)))
    assert out == [0, 1]


@linux
def test_workers_and_caller_run_one_blas_thread_and_workers_fork_none():
    with ForkedWorkers(2) as workers:
        here = _threads()[0]
        (there, env, nested), _ = workers.run(2, lambda k: Task(_threads, _threads))
    assert set(here.values()) == {1} and set(there.values()) == {1}
    assert env == "1" and nested == 1


def test_no_workers_in_a_daemonic_process_or_when_told(monkeypatch):
    monkeypatch.setenv(WORKERS_ENV, "1")
    assert forking() == 1
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert forking() == (3 if sys.platform.startswith("linux") else 1)
    import multiprocessing

    monkeypatch.setattr(multiprocessing.current_process(), "_config", {"daemon": True})
    assert forking() == 1
    with pytest.raises(DataError, match="workers"):
        ForkedWorkers(0)


def _quick(k):
    return k


def _waits_for_board(slot, timeout=20.0):
    import time

    board = _BOARD["workers"].board
    t0 = time.perf_counter()
    while board[slot] != 1.0:
        if time.perf_counter() - t0 > timeout:
            return False
        time.sleep(0.005)
    return True


_BOARD: dict = {}


@linux
def test_the_board_reaches_a_running_task():
    """A number the calling process writes while a task runs reaches the task."""
    with ForkedWorkers(2, board=2) as workers:
        _BOARD["workers"] = workers  # the workers are forked at the first task: they see this
        workers.board[0] = 0.0

        def take(k, value):
            if k == 0:
                workers.board[0] = 1.0

        out = workers.run(2, lambda k: Task(lambda: True, _quick if k == 0 else _waits_for_board, (0,)), take)
    _BOARD.clear()
    assert out == [0, True]
