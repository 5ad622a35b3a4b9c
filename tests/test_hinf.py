"""The H∞ model-matching synthesizer: its building blocks against closed-form optima and against
python-control's hinfsyn, its generalized plant against the closed-loop maps, and its designs on the
paper's case 1 (continuous and sampled), a model set, and a deviation no Q can tolerate."""

import json

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.defaults import DEFAULT_TS
from qsynth.core.errors import DesignError, SolverFailure
from qsynth.core.lti import freqresp, hinf_norm
from qsynth.synth import synthesize
from qsynth.synth import hinf as hinf_module
from qsynth.synth.hinf import HinfSteps
from qsynth.synth.hinf_plant import (
    HinfBlocks,
    central_controller,
    closed_loop_rows,
    default_performance_weight,
    frequency_matrix,
    generalized_plant,
    hinf_blocks,
    lower_lft,
    noise_weight,
    optimal_controller,
    with_gain,
)
from qsynth.synth.loop_maps import dc_gain
from qsynth.synth.status import Status

#: Relative agreement asked of a γ and of a closed-loop norm with the closed-form optimum: the
#: γ-iteration of sb10ad stops at a relative distance of about √eps ≈ 1.5e-8 from it.
GAMMA_RTOL = 1e-6


def _tf(num, den):
    return ct.ss(ct.tf(num, den))


def _static(g):
    return ct.ss([], [], [], [[float(g)]])


# ----------------------------------------------------------------------------- building blocks
@pytest.mark.parametrize("k", [1.0, 3.0])
def test_one_block_model_matching_reaches_the_interpolation_bound(k):
    """min over stable Q of ‖k (Y − N Q)‖∞ with N = (s − 1)/(s + 2) is k |Y(1)| (every stable Q
    leaves Y − N Q = Y at the zero s = 1 of N, and the constant k Y(1) is reached): with
    Y = 1/(s + 1), γ = k/2."""
    blocks = HinfBlocks(performance=(_static(1.0),), Y=_tf([1], [1, 1]), N=_tf([1, -1], [1, 2]))
    P, stacked = generalized_plant(blocks)
    assert stacked == 2 and P.nstates == 2
    Pk = with_gain(P, 1, k)
    K, gamma = optimal_controller(Pk)  # python-control's hinfsyn
    assert gamma == pytest.approx(k / 2, rel=GAMMA_RTOL)
    assert hinf_norm(lower_lft(Pk, K)).value == pytest.approx(k / 2, rel=GAMMA_RTOL)
    # the central controller at a γ above the optimum reaches it; below the optimum there is none
    Kc = central_controller(Pk, 1.1 * k / 2)
    assert k / 2 * (1 - GAMMA_RTOL) <= hinf_norm(lower_lft(Pk, Kc)).value <= 1.1 * k / 2
    with pytest.raises(SolverFailure, match="no H∞ controller"):
        central_controller(Pk, 0.99 * k / 2)


def test_two_block_problem_with_a_model_row_reaches_its_dc_optimum():
    """z = [k (Y − N Q); r Q] with Y = a p/(s + p), N = b p/(s + p): pointwise the least
    |p/(jω + p)|²|ka − kbq|² + r²|q|² is largest at ω = 0, and the constant q of that minimum
    reaches it at every ω, so γ = k a r / √(k²b² + r²)."""
    a, b, r, p, k = 2.0, 1.0, 3.0, 5.0, 1.5
    blocks = HinfBlocks(performance=(_static(1.0),), Y=_tf([a * p], [1, p]), N=_tf([b * p], [1, p]),
                        models=(_static(r),))
    P, _ = generalized_plant(blocks)
    Pk = with_gain(P, 1, k)
    expected = k * a * r / np.hypot(k * b, r)
    K, gamma = optimal_controller(Pk)
    assert gamma == pytest.approx(expected, rel=GAMMA_RTOL)
    assert float(ct.linfnorm(lower_lft(Pk, K))[0]) == pytest.approx(expected, rel=GAMMA_RTOL)


def test_noise_weight_bounds_q_on_the_whole_band_above_its_corner():
    q_hf, corner = 2e-3, 2500.0
    for order in (1, 2, 3):
        Wn = noise_weight(q_hf, corner, order)
        assert np.all(np.linalg.eigvals(Wn.A).real < 0)
        w = corner * np.logspace(0, 6, 3000)
        # python-control's per-point evaluation: the weight's double and triple poles make its
        # eigenvectors ill-conditioned (cond ≈ 1e8 at order 2), where a modal sum loses ~1e-9
        # and which side of freqresp's threshold it falls on depends on the machine's LAPACK.
        mag = np.abs(Wn.horner(1j * w)).ravel()
        assert mag[0] == pytest.approx(1 / q_hf, rel=1e-12)  # equality at the corner
        assert np.all(mag >= (1 / q_hf) * (1 - 1e-12)) and np.all(np.diff(mag) >= 0)
    with pytest.raises(DesignError, match="noise bound"):
        noise_weight(0.0, corner)


# ----------------------------------------------------------------------------- case 1
@pytest.fixture(scope="module")
def continuous_problem(case1, perturbed):
    plant, gains, f = case1
    R = qs.deviation(f, perturbed, pade_order=3)
    return qs.DesignProblem(f, R, objective="input-disturbance", dc="observer")


@pytest.fixture(scope="module")
def sampled_factors(case1):
    plant, gains, _ = case1
    return qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=DEFAULT_TS)


@pytest.fixture(scope="module")
def sampled_problem(sampled_factors, perturbed):
    R = qs.deviation(sampled_factors, perturbed)
    return qs.DesignProblem(sampled_factors, R, objective="input-disturbance", dc="observer")


@pytest.fixture(scope="module")
def continuous_design(continuous_problem):
    return synthesize(continuous_problem, "hinf")


@pytest.fixture(scope="module")
def sampled_design(sampled_problem):
    return synthesize(sampled_problem, "hinf")


def test_generalized_plant_is_the_closed_loop_maps_on_the_unit_circle(sampled_problem):
    """F_l(P(k), Q′) at ω′ = warp(ω) equals, row by row, k W_p(jω′) P S, R Q / bound, W_n(jω′) Q and
    ε Q computed with the discrete factors at z = e^{jωTs}: the prototype is an exact change of variable."""
    p = sampled_problem
    blocks = hinf_blocks(p, eps=1e-3)
    P, stacked = generalized_plant(blocks)
    assert P.nstates <= stacked == blocks.order
    Q = ct.ss(ct.tf([0.3, 0.1], [1.0, -0.5], DEFAULT_TS))  # a stable discrete Q
    k = 7.0
    w = np.logspace(-1, np.log10(0.999 * np.pi / DEFAULT_TS), 50)
    wp = p.axis.warp(w)
    Qp = p.axis.to_prototype(Q)
    T = frequency_matrix(lower_lft(with_gain(P, blocks.performance_rows, k), Qp), 1j * wp)[:, :, 0].T
    f = p.factors
    q = freqresp(Q, w)
    PS = freqresp(f.N, w) * freqresp(f.Uinv, w) * (freqresp(f.Y, w) - freqresp(f.N, w) * q)
    expected = np.vstack([k * freqresp(default_performance_weight(), wp) * PS, freqresp(p.models[0].model, w) * q / p.bound,
                          freqresp(blocks.noise, wp) * q, 1e-3 * q])
    assert T.shape == expected.shape
    np.testing.assert_allclose(T, expected, rtol=1e-6, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(closed_loop_rows(blocks, k, Qp, wp), expected, rtol=1e-6,
                               atol=1e-12 * np.abs(expected).max())


def _check_design(problem, design):
    """Accepted, ‖R_j Q‖∞ ≤ bound exactly for every model, Q(0) = q₀, |Q| ≤ q_hf_bound above the
    corner on a grid 20× denser than the certificate's, and a record that reads as JSON."""
    assert design.accepted, design.message
    assert design.status == Status.FEASIBLE
    for m in problem.models:
        assert hinf_norm(m.model * design.Q).value <= problem.bound * (1 + 1e-9)
    assert dc_gain(design.Q) == pytest.approx(problem.dc_target, rel=1e-9)
    top = np.pi / problem.Ts if problem.Ts is not None else 1e3 * problem.omega[-1]
    w = np.geomspace(problem.q_hf_frequency, top, 40000)
    assert np.max(np.abs(freqresp(design.Q, w))) <= problem.q_hf_bound
    steps = design.steps
    assert isinstance(steps, HinfSteps)
    assert steps.k is not None and steps.k_bracket[0] == steps.k < steps.k_bracket[1]
    assert steps.q_order == design.order and steps.plant_order <= steps.block_order
    assert any(t.k == steps.k and t.accepted for t in steps.trials)
    assert f"k = {steps.k:.4g}" in design.message and f"order {design.order}" in design.message
    json.dumps(steps.as_dict())


def test_continuous_case1_design_is_accepted(continuous_problem, continuous_design):
    _check_design(continuous_problem, continuous_design)


def test_sampled_case1_design_is_accepted(sampled_problem, sampled_design):
    _check_design(sampled_problem, sampled_design)


def test_no_larger_gain_in_the_bracket_has_a_controller(sampled_problem, sampled_design):
    """The failing end of the bracket has no controller at γ = 1 (or no accepted certificate)."""
    steps = sampled_design.steps
    above = [t for t in steps.trials if t.k == steps.k_bracket[1]]
    assert above and not above[0].accepted
    assert steps.k_bracket[1] / steps.k_bracket[0] <= 1 + hinf_module.DEFAULT_K_TOL


def test_model_set_is_respected_for_every_model(sampled_factors, case1):
    plant, _, _ = case1
    f = sampled_factors
    R1 = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3))
    R2 = qs.deviation(f, qs.perturbed_plant(plant, inertia=0.45, damping=2.0))
    problem = qs.DesignProblem(f, [R1, R2], objective="input-disturbance", dc="observer")
    design = synthesize(problem, "hinf")
    _check_design(problem, design)
    assert len(design.certificate.models) == 2


def test_a_deviation_no_q_tolerates_gives_no_accepted_design(sampled_problem):
    """R = 1000 (R₀ + 0.1) with Q(0) = q₀ forced: |R(1) q₀| alone breaks the bound, so no k is
    accepted; the synthesizer says so in a Design, it does not raise."""
    p = sampled_problem
    R = (p.models[0].model + 0.1) * 1000.0
    problem = qs.DesignProblem(p.factors, R, objective="input-disturbance", dc="observer")
    assert abs(dc_gain(R) * problem.dc_target) > problem.bound
    design = synthesize(problem, "hinf")
    assert not design.accepted
    assert design.status in (Status.INFEASIBLE, Status.SOLVER_ERROR)
    assert design.message.startswith("no gain k gives")
    assert design.steps.k is None


def test_backend_failures_become_a_solver_error_design(sampled_problem, monkeypatch):
    def fails(P, gamma):
        raise SolverFailure("sb10ad finds no H∞ controller at γ = 1: a numerical failure")

    monkeypatch.setattr(hinf_module, "central_controller", fails)
    design = synthesize(sampled_problem, "hinf")
    assert design.status == Status.SOLVER_ERROR and not design.accepted
    assert "a numerical failure" in design.message
    assert all(not t.synthesized and t.reason for t in design.steps.trials)


@pytest.mark.parametrize("options, word", [
    (dict(eps=0.0), "eps"), (dict(eps=float("nan")), "eps"), (dict(k_tol=0.0), "k_tol"),
    (dict(reduce_to=0), "reduce_to"), (dict(reduce_to=2.5), "reduce_to"), (dict(noise_order=0), "noise_order"),
    (dict(performance_weight=_tf([1], [1, -1])), "stable"),
    (dict(performance_weight=ct.ss(ct.tf([1], [1, 0.5], DEFAULT_TS))), "continuous"),
])
def test_bad_options_are_named(continuous_problem, options, word):
    with pytest.raises(DesignError, match=word):
        synthesize(continuous_problem, "hinf", **options)


@pytest.mark.slow
def test_reduced_design_keeps_its_certificate(sampled_problem):
    design = synthesize(sampled_problem, "hinf", reduce_to=6)
    assert design.order <= 6
    _check_design(sampled_problem, design)
