"""The fixed-order NLP's assembled derivatives and its one row per constraint frequency.

The gradient, the Jacobian and the Hessian of the Lagrangian that IPOPT gets are assembled from
per-frequency derivatives (qsynth.synth.fixed_order_structure); here they are checked against
CasADi's own differentiation of the NLP's f and g, and the constraint rows against the problem's
|RQ|/bound and |Q|/q_hf evaluated independently.
"""

import casadi as ca
import numpy as np
import pytest

import qsynth as qs

from qsynth.core.lti import freqresp
from qsynth.synth.fixed_order_nlp import SOLVE_TIGHTEN, FixedOrderNLP
from qsynth.synth.fixed_order_structure import NLPStructure


def _point(s, rng):
    return np.concatenate([rng.uniform(1, 3, s.n_log), rng.normal(size=s.nx - s.n_log)])


@pytest.mark.parametrize("order, rolloff, has_dc, has_settle", [(1, False, False, False), (4, False, True, False),
                                                                 (3, True, False, True), (4, False, True, True)])
def test_assembled_derivatives_are_casadis_own(order, rolloff, has_dc, has_settle):
    pairs = [0, 2, -1, 5, 6, -1]  # some objective points share a constraint frequency, some do not
    s = NLPStructure(order, rolloff, 6, 9, {}, has_dc, has_settle, pairs)
    x, p = ca.MX.sym("x", s.nx), ca.MX.sym("p", s.np)
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", s.ng)
    f, g = s.functions(x, p)
    ref = ca.Function("ref", [x, p, lf, lg], [ca.gradient(f, x), ca.jacobian(g, x),
                                              ca.triu(ca.hessian(lf * f + ca.dot(lg, g), x)[0])])
    rng = np.random.default_rng(order + 10 * has_dc + 100 * has_settle)
    for _ in range(3):
        xv, pv = _point(s, rng), rng.uniform(0.5, 2.0, s.np)
        for k, c in enumerate(pairs):  # a pair is one frequency (the constraint grid holds the objective's)
            if c >= 0:
                pv[5 * 6 + c] = pv[k]
        lfv, lgv = float(rng.uniform(0.5, 2)), rng.uniform(0, 1, s.ng)
        gf, jg, hl = (ca.DM(v).full() for v in ref(xv, pv, lfv, lgv))
        _, grad = s.derivatives["grad_f"](xv, pv)
        _, jac = s.derivatives["jac_g"](xv, pv)
        hess = s.derivatives["hess_lag"](xv, pv, lfv, lgv)
        for mine, theirs in ((grad, gf), (jac, jg), (hess, hl)):
            mine = ca.DM(mine).full()
            np.testing.assert_allclose(mine, theirs, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(theirs).max()))


@pytest.fixture(scope="module")
def problem(case1, perturbed):
    """Case 1 with R of the shared perturbed plant (Padé 3) on 200 frequencies."""
    _, _, f = case1
    return qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=3), omega=qs.log_grid(1e-2, 1e4, 200))


def test_one_row_per_frequency_is_the_tighter_bound(problem):
    """Every constraint row is max(|RQ|/bound, |Q|/q_hf)² at its frequency: below the noise corner
    |RQ|/bound alone, above it the tighter of the two (the feasible set of both rows), on the grid
    and in the refinement slots."""
    # a noise bound between the smallest and the largest |R|/bound above its corner: each row wins somewhere
    corner = 300.0
    r_over = np.abs(problem.R_response(problem.omega[problem.omega >= corner])) / problem.bound
    pb = qs.DesignProblem(problem.factors, problem.R, omega=problem.omega, q_hf_frequency=corner,
                          q_hf_bound=float(1 / np.median(r_over)))
    nlp = FixedOrderNLP(pb, 3, 16)
    extra = np.geomspace(pb.omega[0], pb.omega[-1], 7) * 1.013
    s = nlp.structure(nlp._extra(extra)[1])
    rng = np.random.default_rng(0)
    head = nlp.head_of_poles([-30.0, -200.0 + 300j, -200.0 - 300j])
    x = np.concatenate([head, rng.normal(size=nlp.nx - nlp.n_log) * 20])
    _, g = s.functions(x, nlp.parameters(extra))
    w = np.concatenate([nlp.wc, extra])
    rows = np.array(g).ravel()[: w.size]
    q = freqresp(nlp.q_of(x), w)
    want = np.abs(pb.R_response(w) * q) / pb.bound
    hf = pb.hf_mask(w)
    noise = np.abs(q) / pb.q_hf_bound
    want[hf] = np.maximum(want[hf], noise[hf])
    np.testing.assert_allclose(np.sqrt(rows) * (1 - SOLVE_TIGHTEN), want, rtol=1e-9, atol=1e-12)
    assert (noise[hf] > want[hf] * (1 - 1e-12)).any() and (noise[hf] < want[hf]).any(), \
        "the points must include some where each bound is the tighter one"
