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


def _sleeps(seconds):
    import time

    time.sleep(seconds)
    return seconds, os.getpid()


@linux
def test_a_task_queued_ahead_gives_its_result_to_the_task_that_names_it():
    """Queued ahead, a task runs on a worker before it is asked for; the task of run() that names
    it takes that result (no second run), its ``then`` sees the value, and one queued ahead that
    has not started when asked for runs as the caller's own."""
    import threading

    seen, ready = [], threading.Event()

    def then(value):
        seen.append(value)
        ready.set()

    with ForkedWorkers(2) as workers:
        workers.ahead("a", Task(lambda: _square(3), _square, (3,)), then=then)
        assert ready.wait(30)
        ahead_pid = seen[0][1]
        workers.ahead("b", Task(lambda: _sleeps(0.5), _sleeps, (0.5,)))  # takes the one ahead place
        workers.ahead("c", Task(lambda: _square(5), _square, (5,)))  # waits behind it
        tasks = [Task(lambda: (-1, 0), _square, (3,), ahead="a"), Task(lambda: (-1, 0), _square, (5,), ahead="c"),
                 Task(lambda: (-1, 0), _sleeps, (0.5,), ahead="b")]
        out = workers.run(3, lambda k: tasks[k])
    assert seen == [(9, ahead_pid)] and ahead_pid != os.getpid()
    assert out[0] == (9, ahead_pid)  # the result queued ahead, not a second run
    assert out[1][0] == 25 and out[2][0] == 0.5


@linux
def test_work_queued_ahead_that_nobody_takes_ends_with_the_workers():
    import time

    t0 = time.perf_counter()
    with ForkedWorkers(2) as workers:
        workers.ahead("slow", Task(lambda: _sleeps(60), _sleeps, (60,)))
        time.sleep(0.5)  # it has started
    assert time.perf_counter() - t0 < 20


@linux
def test_an_error_in_a_then_hook_is_raised_when_the_workers_end():
    def then(value):
        raise RuntimeError(f"hook saw {value[0]}")

    with pytest.raises(RuntimeError, match="hook saw 4"):
        with ForkedWorkers(2) as workers:
            workers.ahead("a", Task(lambda: _square(2), _square, (2,)), then=then)
            workers.run(2, lambda k: Task(lambda k=k: _sleeps(0.3), _sleeps, (0.3,)))


def test_without_workers_nothing_is_queued_ahead():
    with ForkedWorkers(1) as workers:
        workers.ahead("a", Task(lambda: _fails(0), _fails, (0,)))
        out = workers.run(1, lambda k: Task(lambda: _square(2), _square, (2,), ahead="a"))
    assert out[0][0] == 4
