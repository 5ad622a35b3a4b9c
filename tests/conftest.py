"""Shared fixtures: the paper's two reference problems live here, beside the tests."""

import os

import matplotlib

matplotlib.use("Agg")

import pytest

import qsynth as qs


@pytest.fixture(scope="session")
def case1():
    plant, gains = qs.presets.paper_case1()
    return plant, gains, qs.factorize(plant, gains, tau=qs.presets.TAU, tau_d=qs.presets.TAU_D)


@pytest.fixture(scope="session")
def case2():
    plant, gains = qs.presets.paper_case2()
    return plant, gains, qs.factorize(plant, gains, tau=qs.presets.TAU, tau_d=qs.presets.TAU_D)


@pytest.fixture(scope="session")
def perturbed(case1):
    """The first perturbed plant of issue 3: inertia ×1.6, damping ×1.2, 0.6 ms delay."""
    plant, _, _ = case1
    return qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3)


#: Test modules whose shared fixture runs longest (the reproduce job): collected first, so that
#: with pytest-xdist (``-n 2 --dist loadscope``) one worker starts on them while the other
#: runs the rest; in a single process the order changes nothing.
FIRST = ("test_reproduce.py",)


#: BLAS/OpenMP thread variables that a parallel run sets to one thread per test worker, unless
#: they are set already (CI runs the synthesizer tests at 1 and at 2 threads on purpose).
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def pytest_configure(config):
    """With pytest-xdist workers, one BLAS thread per worker: the workers start after this hook and
    inherit the variables, so two workers do not run four BLAS threads on two cores (small least
    squares then took 70 ms instead of 1 ms, as the threads waited for each other)."""
    workers = getattr(config.option, "numprocesses", None)
    if workers and not hasattr(config, "workerinput"):
        for var in THREAD_VARS:
            os.environ.setdefault(var, "1")
        # and no forked workers of the fixed-order synthesizer in them (tests/test_forked.py and
        # the fixed-order tests that compare workers with one process ask for workers themselves)
        os.environ.setdefault("QSYNTH_WORKERS", "1")


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: item.path.name not in FIRST)  # stable: the rest keep their order
