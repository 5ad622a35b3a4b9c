"""Sampled-data design (issue 9): every synthesizer designs Q in z at the controller's period,
certifies ‖RQ‖∞ exactly on the unit circle against the exact discrete R (true delay, no Padé),
and the true sampled loop — closed by an independent route (a lifted fine-grid ZOH of the
perturbed plant and our own interconnection, not through R) — has every pole inside the circle.
"""

from __future__ import annotations

import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import DEFAULT_TS, freqresp, is_discrete, is_stable, timebase
from qsynth.synth import synthesize
from test_sampled import lifted_sampled_plant, loop_poles

TS = DEFAULT_TS

#: held-out perturbations with exact delays (fine-grid factor K: delay a multiple of Ts/K)
CASES = [
    pytest.param(dict(inertia=1.6, damping=1.2, delay=0.6e-3), 2, id="J1.6-B1.2-0.6ms"),
    # the default suite's fast form is the first case; test_fixed_order_keeps_its_poles_below_the_discrete_ceiling
    # designs this one's problem too
    pytest.param(dict(inertia=0.55, damping=2.0, delay=1.2e-3), 1, id="J0.55-B2-1.2ms", marks=pytest.mark.slow),
    pytest.param(dict(inertia=0.5, damping=1.0, delay=2.0e-3), 1, id="J0.5-2.0ms", marks=pytest.mark.slow),
    pytest.param(dict(inertia=1.3, damping=1.0, delay=1.2e-3, resonance=(300.0, 0.02)), 1,
                 id="J1.3-mode300-1.2ms", marks=pytest.mark.slow),
]
METHODS = [("paper", {}), ("convex", {"order": 8}), ("fixed-order", {"order": 2})]


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    return plant, qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=TS)


@pytest.mark.parametrize("case,K", CASES)
def test_every_synthesizer_certifies_the_sampled_loop(case1, case, K):
    plant, f = case1
    pp = qs.perturbed_plant(plant, **case)
    R = qs.deviation(f, pp)
    prob = qs.DesignProblem(f, R)
    assert prob.Ts == TS and prob.omega[-1] == pytest.approx(np.pi / TS)
    Pl = lifted_sampled_plant(pp.tf, TS, pp.delay, K)
    for method, kw in METHODS:
        d = synthesize(prob, method, **kw)
        assert d.accepted, (method, d.status, d.message)
        assert is_discrete(d.Q) and timebase(d.Q) == TS
        assert d.rs_exact and d.rs_norm <= prob.bound
        # an independent exact norm of the product (SLICOT's discrete H∞ through lti.hinf_norm)
        assert qs.hinf_norm(R * d.Q).value <= prob.bound * (1 + 1e-9)
        if d.Q.nstates:
            assert is_stable(d.Q) and np.max(np.abs(np.linalg.eigvals(d.Q.A))) < 1
        p = loop_poles(f, d.Q, Pl)
        assert np.max(np.abs(p)) < 1.0, f"{method}: sampled loop pole at |z| = {np.max(np.abs(p)):.6f}"


@pytest.mark.parametrize("order", [2, pytest.param(4, marks=pytest.mark.slow)])
def test_fixed_order_keeps_its_poles_below_the_discrete_ceiling(case1, order):
    """On the unit circle the prototype's ceiling is the image of DISCRETE_CEILING·π/Ts: no
    z-pole of Q at an angle above that fraction of Nyquist, and no pole on the negative axis
    beyond the ceiling's image (order 4, whose ladder holds orders 1-3, takes half a minute)."""
    from qsynth.synth.fixed_order import DISCRETE_CEILING

    plant, f = case1
    prob = qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, 0.55, 2.0, 1.2e-3)))
    d = synthesize(prob, "fixed-order", order=order)
    assert d.accepted
    z = np.linalg.eigvals(d.Q.A)
    s = prob.axis.prototype_poles(d.Q)
    assert np.all(np.abs(s) <= prob.axis.warp(DISCRETE_CEILING * np.pi / TS) * (1 + 1e-6)), s
    assert np.all(np.abs(z) < 1)


def test_controller_runs_the_designed_q(case1):
    """No Tustin step between design and controller: the Q block is the designed Q."""
    plant, f = case1
    prob = qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3)))
    d = synthesize(prob, "convex", order=4)
    ctrl = qs.TwoDOFController.from_factors(f, d.Q)
    blk = ctrl.blocks["Q"]
    w = np.logspace(0, np.log10(0.99 * np.pi / TS), 200)
    got = freqresp(blk.statespace(TS), w)
    assert np.max(np.abs(got - freqresp(d.Q, w))) <= 1e-12 * np.max(np.abs(freqresp(d.Q, w)))


def test_time_base_mismatch_is_named(case1):
    plant, f = case1
    fc = qs.factorize(plant, qs.presets.paper_case1()[1])
    Rc = qs.deviation(fc, qs.perturbed_plant(plant, 1.6, 1.2), pade_order=None)
    with pytest.raises(qs.DesignError, match="continuous"):
        qs.DesignProblem(f, Rc)
    Rd = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2))
    with pytest.raises(qs.DesignError, match="discrete"):
        qs.DesignProblem(fc, Rd)
    f2 = qs.factorize(plant, qs.presets.paper_case1()[1], Ts=2 * TS)
    with pytest.raises(qs.DesignError, match="0.0004"):
        qs.DesignProblem(f2, Rd)


def test_discrete_objective_agrees_with_its_grid(case1):
    """The exact discrete ‖WS‖₂ (per-sample Gramian / √Ts) equals the gridded one on (0, π/Ts]
    to the trapezoid rule's accuracy on a 4000-point grid."""
    plant, f = case1
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3))
    prob = qs.DesignProblem(f, R, omega=qs.log_grid(1e-3, np.pi / TS, 4000))
    d = synthesize(prob, "paper")
    assert d.objective_grid == pytest.approx(d.objective, rel=1e-3)


def test_continuous_and_discrete_designs_side_by_side():
    """The paper's case 1 at 400 µs: the continuous design's Tustin image, checked on the
    discrete problem, against the discrete design. The discrete one is certified on the circle;
    both are reported (the benchmark prints them)."""
    plant, gains = qs.presets.paper_case1()
    fc = qs.factorize(plant, gains)
    fd = qs.factorize(plant, gains, Ts=TS)
    pp = qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3)
    # without the default noise bound: verify() checks ‖RQ‖∞ only, so both programs must have
    # the same feasible set for the comparison below to mean anything
    pc = qs.DesignProblem(fc, qs.deviation(fc, pp, pade_order=3), noise_factor=None)
    pd = qs.DesignProblem(fd, qs.deviation(fd, pp), noise_factor=None)
    dc = synthesize(pc, "convex", order=8)
    dd = synthesize(pd, "convex", order=8)
    tustin = qs.synth.verify(pd, pd.axis.realize(dc.Q), "continuous design, Tustin")
    assert dd.accepted and dd.rs_norm <= pd.bound
    # the discrete optimum is at least as good on its own problem as the sampled continuous Q
    # when that one is feasible there
    if tustin.accepted:
        assert dd.objective_grid <= tustin.objective_grid * (1 + 1e-6)


@pytest.mark.parametrize("delay", [0.0, 0.6e-3])
def test_paper_algorithm_in_z_with_a_plant_delay_in_the_factors(delay):
    """Factors that carry a plant delay (delay states at z = 0): the paper's algorithm must still
    find a useful corner. The delay states once came back from the polynomial step as 1e-13
    coefficients, the filter missed them, and the corner collapsed to 0.05 rad/s (Q ≈ 0)."""
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, Ts=TS, delay=delay)
    # the paper's problem (no noise bound, which would lower the corner for its own reason)
    prob = qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3)), noise_factor=None)
    d = synthesize(prob, "paper")
    assert d.accepted and d.rs_norm <= prob.bound
    assert d.steps.cutoff > 10.0
    assert d.objective < 0.5 * prob.objective_exact(0.0)
