"""Worker processes: a job's independent pieces give the same results on workers as in-process,
errors come back as themselves, and what travels (systems, problems, designs) pickles exactly."""

import pickle
import warnings

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.errors import DataError, DesignError
from qsynth.jobs.pool import WORKERS_ENV, Pool, default_workers
from qsynth.synth import DesignProblem, synthesize


def _design(problem, order):
    d = synthesize(problem, "convex", order=order)
    return d.objective, d.rs_norm, np.asarray(d.Q.A), d.accepted


def _fails(order):
    return synthesize(None, "convex", order=order)


def _warns(value):
    import warnings

    warnings.warn(f"a worker's note {value}", RuntimeWarning)
    return value


@pytest.fixture(scope="module")
def problem(case1, perturbed):
    _, _, f = case1
    return DesignProblem(f, qs.deviation(f, perturbed, pade_order=3), objective="input-disturbance", dc="observer")


def test_state_space_pickles_exactly():
    G = ct.ss([[-1.0, 2.0], [0.0, -3.0]], [[1.0], [0.5]], [[1.0, 0.0]], [[0.25]], 4e-4)
    H = pickle.loads(pickle.dumps(G))
    for a, b in zip((G.A, G.B, G.C, G.D), (H.A, H.B, H.C, H.D)):
        assert np.array_equal(a, b)
    assert H.dt == G.dt


def test_problem_pickles_to_the_same_design(problem):
    again = pickle.loads(pickle.dumps(problem))
    assert _design(again, 3)[:2] == _design(problem, 3)[:2]


def test_workers_give_the_in_process_results_and_errors(problem):
    with Pool(1) as serial:
        here = [serial.submit(_design, problem, n).result() for n in (2, 4)]
    with Pool(2) as pool:
        futs = [pool.submit(_design, problem, n) for n in (2, 4)]
        bad = pool.submit(_fails, -1)
        noted = pool.submit(_warns, 7)
        there = [f.result() for f in futs]
        # a worker's error comes back as itself
        with pytest.raises(DesignError, match="must be a DesignProblem"):
            bad.result()
        # a worker's warning is raised here when its result is read, once
        with pytest.warns(RuntimeWarning, match="a worker's note 7"):
            assert noted.result() == 7
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert noted.result() == 7
    for a, b in zip(here, there):
        assert a[0] == b[0] and a[1] == b[1] and a[3] == b[3]
        assert np.array_equal(a[2], b[2])


def test_bad_worker_counts(monkeypatch):
    monkeypatch.setenv(WORKERS_ENV, "two")
    with pytest.raises(DataError, match=WORKERS_ENV):
        default_workers()
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert default_workers() == 3
    with pytest.raises(DataError, match="workers"):
        Pool(0)
