"""Fixed-order synthesizer (CasADi + IPOPT)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qsynth as qs
from qsynth.lti import freqresp, is_stable
from qsynth.synth.convex import synthesize_convex
from qsynth.synth.fixed_order import FixedOrderNLP, synthesize_fixed_order
from qsynth.synth.refine import guard_frequencies

#: Agreement of the CasADi (Re, Im) evaluation with the state-space Q (floating point).
NUM_TOL = 1e-8


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3)
    return qs.DesignProblem(f, R, omega=qs.log_grid(1e-2, 1e4, 200))


@pytest.fixture(scope="module")
def nlp3(case1):
    return FixedOrderNLP(case1, 3, n_slots=2)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3), st.lists(st.floats(-5, 5), min_size=4, max_size=4),
       st.floats(0.0, 1.0))
def test_every_decision_vector_is_a_stable_q(nlp3, logs, num, frac):
    """Poles e^θ and quadratic factors s² + e^α s + e^β: any x is stable; the CasADi (Re, Im)
    arithmetic equals the state-space realization."""
    lo, hi = nlp3.lbx[:3], nlp3.ubx[:3]
    head = lo + (hi - lo) * (np.array(logs) + 3) / 6
    x = np.concatenate([head, num])
    Q = nlp3.q_of(x)
    assert Q.nstates == 3 and is_stable(Q)
    w = np.logspace(-2, 5, 40)
    qr, qi = nlp3._q_expr(ca.DM(x), ca.DM(w))
    ref = freqresp(Q, w)
    got = np.array(qr).ravel() + 1j * np.array(qi).ravel()
    assert np.max(np.abs(got - ref)) <= NUM_TOL * max(1.0, np.max(np.abs(ref)))


def test_no_worse_than_convex_of_same_order(case1):
    dc = synthesize_convex(case1, order=3)
    df = synthesize_fixed_order(case1, order=3, starts=[dc.Q], n_random=1)
    assert df.accepted and df.rs_exact and df.rs_norm <= case1.bound
    assert df.order <= 3 and is_stable(df.Q)
    assert df.objective_grid <= dc.objective_grid


def test_rolloff_structure(case1):
    p = qs.DesignProblem(case1.factors, case1.R, omega=case1.omega, rolloff=True)
    d = synthesize_fixed_order(p, order=2, n_random=1)
    assert d.accepted and abs(d.Q.D[0, 0]) == 0


def test_order_2_reaches_convex_order_16():
    """The aim of issue 3 on the paper-case-1 problem (default grid): order ≤ 4 at least as good
    as convex order 16. Order 2 already is (measured 0.0851 vs 0.0859 on the grid)."""
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3)
    prob = qs.DesignProblem(f, R)
    d16 = synthesize_convex(prob, order=16)
    d2 = synthesize_fixed_order(prob, order=2)
    assert d2.accepted and d16.accepted
    assert d2.objective_grid <= d16.objective_grid


@pytest.mark.parametrize("kw", [{"order": 0}, {"order": 1.5}, {"n_random": -1}])
def test_bad_options_raise(case1, kw):
    with pytest.raises(qs.DesignError):
        synthesize_fixed_order(case1, **kw)


def test_guard_frequencies_only_for_rational_R(case1):
    g = guard_frequencies(case1)
    assert g.size > 0 and g.max() > case1.omega[-1] and g.min() < case1.omega[0]
