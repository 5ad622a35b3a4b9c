"""Constraint satisfaction as properties over a family of perturbed plants (issue 3).

Every Design of every synthesizer has exact ‖RQ‖∞ ≤ bound and is stable and proper; each
accepted Design gives a stable closed loop with the perturbed plant, by its poles
(qsynth.factors.loop.closed_loop), independently of the small-gain argument.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import qsynth as qs
from qsynth.core.lti import hinf_norm, is_stable, relative_degree
from qsynth.synth.convex import synthesize_convex
from qsynth.synth.status import DESIGN_STATUSES
from qsynth.synth.fixed_order import synthesize_fixed_order
from qsynth.synth.paper import synthesize_paper
from r_bounds import r_bound

#: Relative slack of the verified norm over the bound (the Hamiltonian method's own tolerance).
HINF_TOL = 1e-9
PADE = 2
GRID = qs.log_grid(1e-2, 1e4, 200)

plants = st.fixed_dictionaries({
    "inertia": st.floats(0.5, 2.0),
    "damping": st.floats(0.5, 2.0),
    "delay": st.floats(0.0, 1e-3),
    "resonance": st.none() | st.tuples(st.floats(500.0, 5000.0), st.floats(0.005, 0.05)),
})


def _setup(spec):
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    pert = qs.perturbed_plant(plant, spec["inertia"], spec["damping"], spec["delay"], spec["resonance"])
    try:
        R = qs.deviation(f, pert, pade_order=PADE)
    except qs.GainsError:
        assume(False)  # the PID itself does not stabilize this plant: outside the paper's assumption
    return f, pert.rational(PADE), qs.DesignProblem(f, R, omega=GRID)


def _designs(prob):
    paper = synthesize_paper(prob)
    return [paper,
            synthesize_convex(prob, order=8),
            synthesize_fixed_order(prob, order=2, starts=[paper.Q], n_random=1, max_refinements=4)]


def _check(f, P, prob, d):
    assert d.rs_exact
    assert is_stable(d.Q)
    assert relative_degree(d.Q) >= 0
    if d.accepted:
        # independent exact norm and independent closed-loop poles
        assert hinf_norm(prob.R * d.Q).value <= prob.bound * (1 + HINF_TOL), d.summary()
        loop = qs.closed_loop(f, d.Q, P)
        assert loop.stable, f"{d.method}: closed-loop pole with real part {loop.max_real_pole:.3g}"
    else:
        assert d.status not in DESIGN_STATUSES or d.rs_norm > prob.bound


def _property(spec):
    f, P, prob = _setup(spec)
    ds = _designs(prob)
    for d in ds:
        _check(f, P, prob, d)
        # the optimizers return a verified design on every plant of the family
        if d.method != "paper":
            assert d.accepted, f"{d.method}: {d.status} {d.message}"


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(plants)
def test_every_design_meets_the_constraint(spec):
    _property(spec)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(plants)
def test_every_design_meets_the_constraint_sweep(spec):
    _property(spec)


def _resonance_problem():
    w = qs.log_grid(1e-2, 1e4, 150)
    wr = float(np.sqrt(w[120] * w[121]))
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    pert = qs.perturbed_plant(plant, resonance=(wr, 0.005))
    return f, pert, wr, qs.DesignProblem(f, qs.deviation(f, pert), omega=w)


def test_refinement_catches_resonance_between_grid_points():
    """A mode at the log-midpoint of two grid points with ζ = 0.005: the convex program's first
    solve holds on the grid but not exactly; refinement adds the peak and the final design is
    verified. (The convex program has one path, so its record can be read step by step.)"""
    f, pert, wr, prob = _resonance_problem()
    d = synthesize_convex(prob, order=8)
    ref = d.steps.refinement
    assert ref.first_rs_grid <= prob.bound * (1 + 1e-6)
    assert ref.first_rs_verified > 1.05 * prob.bound
    assert ref.refinements >= 1 and ref.converged
    assert any(abs(np.log(x / wr)) < 0.01 for x in ref.frequencies)
    assert d.accepted and d.rs_exact and d.rs_norm <= prob.bound
    assert qs.closed_loop(f, d.Q, pert.rational()).stable


def test_fixed_order_is_verified_despite_the_resonance():
    """The same problem for the fixed-order synthesizer. Which start wins, and whether a
    refinement was needed, may differ from machine to machine; what holds everywhere is
    asserted: an accepted design, verified exactly, stable with the true plant, and a
    record whose fields are all present and consistent."""
    f, pert, wr, prob = _resonance_problem()
    d = synthesize_fixed_order(prob, order=2, n_random=0, max_refinements=6)
    s = d.steps
    assert d.accepted and d.rs_exact and d.rs_norm <= prob.bound
    assert qs.closed_loop(f, d.Q, pert.rational()).stable
    assert s.order == 2 and len(s.starts) >= 1 and s.best_start in {r.label for r in s.starts}
    ref = s.refinement
    assert len(ref.history) == (0 if s.best_is_start_as_given else ref.refinements + 1)
    if ref.refinements:  # a refinement was needed: the resonance is among the added points
        assert any(abs(np.log(x / wr)) < 0.01 for x in ref.frequencies)


def test_near_bound_points_split_every_interval_where_rq_comes_near_the_bound():
    """The points a densifying refinement adds: the third-points of exactly the constraint-grid
    intervals where |RQ| on the 10× denser grid reaches (1 − DENSE_LEVEL)·bound (the highest
    DENSE_MAX of them), each strictly inside its interval; our own dense evaluation decides which."""
    from qsynth.core.lti import freqresp
    from qsynth.synth.refine import DENSE_LEVEL, DENSE_MAX, _near_bound_points

    from qsynth.synth.refine import scale_q

    _, _, _, prob = _resonance_problem()
    Q = synthesize_convex(prob, order=8).Q
    w = prob.constraint_omega
    sub = np.geomspace(w[:-1], w[1:], 11, axis=1)  # 11 points per interval, ends included
    peak = np.abs(prob.R_response(sub.ravel()) * freqresp(Q, sub.ravel())).reshape(sub.shape).max(axis=1)
    Q = scale_q(Q, prob.bound / peak.max())  # on the bound at its peak: some intervals come near it
    peak *= prob.bound / peak.max()
    near = set(np.nonzero(peak >= (1 - DENSE_LEVEL) * prob.bound)[0])
    assert near  # the design is on its bound somewhere
    pts = np.array(_near_bound_points(prob, Q, prob.bound))
    k = np.searchsorted(w, pts) - 1
    assert np.all(w[k] < pts) and np.all(pts < w[k + 1])
    t = np.log(pts / w[k]) / np.log(w[k + 1] / w[k])
    np.testing.assert_allclose(np.sort(t.reshape(-1, 2), axis=1), np.tile([1 / 3, 2 / 3], (t.size // 2, 1)), atol=1e-9)
    got = set(k[::2])
    assert len(got) == min(len(near), DENSE_MAX) and got <= near
    if len(near) > DENSE_MAX:  # the highest intervals are the ones split
        assert min(peak[list(got)]) >= max(peak[list(near - got)])


def test_frequency_data_R_is_verified_on_dense_grid():
    """Delay kept exact (R as frequency data): verification on the 10× denser data grid."""
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    pert = qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3)
    R = qs.deviation(f, pert)
    # R is known to 10⁴ rad/s only: above it a true bound on |R| is stated
    prob = qs.DesignProblem(f, R, omega=GRID, r_outside=r_bound(f, pert, R.omega[-1], 1e8))
    d = synthesize_convex(prob, order=8)
    assert d.accepted and not d.rs_exact and d.rs_norm <= prob.bound
    dense = R.densified(10)
    v = np.abs(dense.values * qs.lti.freqresp(d.Q, dense.omega))
    keep = (dense.omega >= GRID[0]) & (dense.omega <= GRID[-1])
    assert v[keep].max() <= prob.bound * (1 + 1e-9)
