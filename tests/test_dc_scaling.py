"""The DC-preserving scaling of a Q that breaks a bound: the largest g on the line impose_dc(g·Q)
that meets both bounds, found in a few verifications, is feasible and cannot be raised."""

import pytest

import qsynth as qs
from qsynth.synth import DesignProblem, synthesize
from qsynth.synth.loop_maps import dc_gain
from qsynth.synth.refine import SCALE_SAFETY, _dc_scale_to_bound, _ratio, scale_q


@pytest.fixture(scope="module")
def observer_case(case1, perturbed):
    """Case 1 (PD, no integrator) with the observer's DC condition and the noise bound."""
    plant, gains, f = case1
    R = qs.deviation(f, perturbed, pade_order=3)
    problem = DesignProblem(f, R, objective="input-disturbance", dc="observer")
    d = synthesize(problem, "convex", order=6)
    assert d.accepted
    return problem, d.Q


@pytest.mark.parametrize("blow_up", [1.02, 1.5, 4.0])
def test_scaling_is_feasible_and_maximal(observer_case, blow_up):
    problem, Q = observer_case
    # a Q that breaks a bound: the design's Q moved away from its DC part
    bad = problem.impose_dc(scale_q(Q, blow_up))
    assert _ratio(problem, bad) > 1.0
    Qs, g = _dc_scale_to_bound(problem, bad)
    assert 0.0 < g < 1.0
    assert _ratio(problem, Qs) <= 1.0 - SCALE_SAFETY
    # maximal: a g 1e-4 larger (relative) breaks the bound, so at most that much gain is lost
    raised = problem.impose_dc(scale_q(bad, g * (1 + 1e-4)))
    assert _ratio(problem, raised) > 1.0 - SCALE_SAFETY
    # the scaled Q keeps the DC condition
    assert abs(dc_gain(Qs) - problem.dc_target) <= 1e-9 * max(1.0, abs(problem.dc_target))
