"""The reference suite's frequency-data problems state a bound on |R| outside their data, and the
bound holds for the true R they were made from."""

import numpy as np
import pytest

from qsynth.core import presets
from qsynth.jobs.suite import reference_problem
from qsynth.models.plant_deviation import deviation, perturbed_plant

TRUE = {"frequency-data": dict(inertia=1.6, damping=1.2, delay=0.6e-3),
        "frequency-data-resonance": dict(inertia=1.2, damping=1.0, delay=0.4e-3, resonance=(150.0, 0.05))}


@pytest.mark.parametrize("name", sorted(TRUE))
def test_the_stated_bound_outside_the_data_holds_for_the_true_r(name):
    prob = reference_problem(name)
    (model,) = prob.compiled.models
    plant, _ = presets.paper_case1()
    f = prob.factors
    data = deviation(f, perturbed_plant(plant, **TRUE[name]))
    below = np.geomspace(1e-5, data.omega[0], 2000)
    above = np.geomspace(data.omega[-1], 1e7, 20000)
    true = np.abs(deviation(f, perturbed_plant(plant, **TRUE[name]), omega=np.concatenate([below, above])).values)
    assert model.r_outside >= true.max()
    assert model.r_below >= np.abs(deviation(f, perturbed_plant(plant, **TRUE[name]), omega=below).values).max()
