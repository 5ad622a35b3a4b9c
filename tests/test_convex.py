"""Convex synthesizer (eq. 11–12 as an SOCP) and its bases."""

from __future__ import annotations

import control as ct
import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sl

import qsynth as qs
from qsynth.core.lti import freqresp, hinf_norm, is_stable
from qsynth.synth.basis import laguerre_basis, make_basis, pole_basis
from qsynth.synth.convex import synthesize_convex
from qsynth.synth.status import Status

#: Tolerance of orthonormality / response identities (floating point, not a design tolerance).
NUM_TOL = 1e-9
#: Relative slack for "non-increasing with order": the solver stops at ~1e-8 relative accuracy.
MONOTONE_TOL = 1e-6


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3)
    return qs.DesignProblem(f, R)


@pytest.mark.parametrize("basis", [laguerre_basis(12, 300.0), pole_basis(12, (1.0, 1e3))])
def test_basis_is_orthonormal_and_realization_matches(basis):
    P = sl.solve_continuous_lyapunov(basis.A, -basis.B @ basis.B.T)
    assert np.max(np.abs(basis.C @ P @ basis.C.T - np.eye(basis.n))) < NUM_TOL
    w = np.logspace(-1, 4, 60)
    Phi = basis.evaluate(w)
    theta = np.linspace(-1, 1, basis.n)
    Q = basis.system(theta, 0.3)
    assert np.max(np.abs(freqresp(Q, w) - (0.3 + Phi @ theta))) < NUM_TOL


@pytest.mark.parametrize("kind", ["laguerre", "poles"])
def test_bases_are_nested(kind):
    w = np.logspace(-1, 4, 50)
    small = make_basis(kind, 8, 200.0, (1.0, 1e3)).evaluate(w)
    big = make_basis(kind, 16, 200.0, (1.0, 1e3)).evaluate(w)
    assert np.max(np.abs(big[:, :8] - small)) < NUM_TOL


@pytest.fixture(scope="module")
def ladder(case1):
    """order → the convex design of that order, for the orders 1 … 32."""
    return {n: synthesize_convex(case1, order=n) for n in (1, 2, 4, 8, 16, 32)}


def test_objective_non_increasing_and_verified(case1, ladder):
    prev = np.inf
    pw = case1.pointwise_bound()
    for n, d in ladder.items():
        assert d.status == Status.OPTIMAL and d.accepted, d.message
        assert d.rs_exact and d.rs_norm <= case1.bound
        assert hinf_norm(case1.R * d.Q).value <= case1.bound * (1 + 1e-9)
        assert is_stable(d.Q)
        assert d.objective_grid <= prev * (1 + MONOTONE_TOL)
        assert d.objective_grid >= pw  # the non-causal optimum is a lower bound
        prev = d.objective_grid


@pytest.mark.slow
def test_order_64_solves(case1, ladder):
    """The largest basis (the default suite's ladder above stops at 32)."""
    d = synthesize_convex(case1, order=64)
    d32 = ladder[32]
    assert d.status == Status.OPTIMAL, d.message
    assert d.rs_norm <= case1.bound
    assert d.objective_grid <= d32.objective_grid * (1 + MONOTONE_TOL)


def test_rolloff_gives_strictly_proper_q(case1):
    p = qs.DesignProblem(case1.factors, case1.R, rolloff=True)
    d = synthesize_convex(p, order=6)
    assert d.accepted and abs(d.Q.D[0, 0]) == 0


def test_hf_bound_holds_on_the_constraint_grid(case1):
    """The |Q| bound is a grid constraint (not verified between points, unlike ‖RQ‖∞): it holds
    on every constraint frequency of the design, guards included, and it costs objective."""
    p = qs.DesignProblem(case1.factors, case1.R, q_hf_bound=0.3, q_hf_frequency=1e3)
    d = synthesize_convex(p, order=8)
    free = synthesize_convex(qs.DesignProblem(case1.factors, case1.R, noise_factor=None), order=8)
    assert d.accepted
    w = p.with_extra_frequencies(d.steps.refinement.frequencies).constraint_omega
    w = w[p.hf_mask(w)]
    assert w.max() > 1e5
    assert np.max(np.abs(freqresp(d.Q, w))) <= 0.3
    assert d.objective_grid > free.objective_grid


def test_trivial_when_R_is_huge(case1):
    p = qs.DesignProblem(case1.factors, ct.ss([], [], [], [[1e7]]))
    d = synthesize_convex(p, order=4)
    assert d.status == Status.TRIVIAL and d.accepted
    assert d.order == 0 and abs(d.Q.D[0, 0]) == 0
    assert "only Q ≈ 0" in d.message


def test_infeasible_structure(case1):
    """A static gain must satisfy |R θ₀| ≤ bound where R is huge (high frequency), so it cannot
    help at low frequency where the non-causal optimum could."""
    R = ct.ss(ct.tf([1e4, 0, 0, 0], [1, 3e3, 3e6, 1e9]))  # 1e4 (s/(s+1e3))³: tiny mid-band, huge above
    p = qs.DesignProblem(case1.factors, R)
    d = synthesize_convex(p, order=0)
    assert d.status == Status.INFEASIBLE and not d.accepted
    assert "cannot improve" in d.message


def test_solver_error_is_a_status(case1, monkeypatch):
    def boom(self, *a, **k):
        raise cp.error.SolverError("forced failure")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    d = synthesize_convex(case1, order=4)
    assert d.status == Status.SOLVER_ERROR and not d.accepted


def test_inaccurate_is_a_status(case1, monkeypatch):
    orig = cp.Problem.solve

    def inaccurate(self, *a, **k):
        out = orig(self, *a, **k)
        self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    d = synthesize_convex(case1, order=4)
    assert d.status == Status.INACCURATE and not d.accepted


@pytest.mark.parametrize("kw", [{"order": -1}, {"order": 2.5}, {"basis": "chebyshev"}, {"max_refinements": -1}])
def test_bad_options_raise(case1, kw):
    with pytest.raises(qs.DesignError):
        synthesize_convex(case1, **kw)


def test_basis_at_complex_points_is_the_basis_on_the_axis_and_its_system_elsewhere():
    """``evaluate_s`` at s = jω is ``evaluate`` (bit for bit), and at a point off the axis it is the
    realized basis system C (sI − A)⁻¹ B + D (python-control's realization, evaluated by a solve)."""
    from qsynth.synth.basis import Section, gobf_basis

    B = gobf_basis([Section(3.0), Section(20.0, 400.0), Section(150.0)])
    w = np.geomspace(0.1, 1e3, 17)
    np.testing.assert_array_equal(B.evaluate(w), B.evaluate_s(1j * w))
    theta, d = np.array([0.3, -1.2, 0.7, 2.0]), 0.4
    S = B.system(theta, d)
    for s in (-4.0 + 0.7j, -0.5 + 30j, 2.0 + 0.0j):
        direct = complex((S.C @ np.linalg.solve(s * np.eye(S.nstates) - S.A, S.B) + S.D)[0, 0])
        assert complex(B.evaluate_s([s])[0] @ theta + d) == pytest.approx(direct, rel=1e-12)
