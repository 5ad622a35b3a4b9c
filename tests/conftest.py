"""Shared fixtures: the paper's two reference problems live here, beside the tests."""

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


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: item.path.name not in FIRST)  # stable: the rest keep their order
