"""The paper's simple algorithm (section 4) against the paper's own numbers."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import freqresp, hinf_norm, is_stable, log_grid, relative_degree
from r_bounds import r_bound

W_PAPER = log_grid(1e-2, 1e2, 2000)  # the band of the comparisons, 0.01–100 rad/s
Q_CASE1_PAPER = ct.tf([2.500e-1], [1.000e-2, 1.000])
Q3_PAPER = ct.tf([3.575e-2, 1.508e-1], [1.693e-2, 3.531e-1, 3.016e-1])


@pytest.fixture(scope="module")
def problem1(case1, perturbed):
    _, _, f = case1
    return qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=3), noise_factor=None)  # the paper's problem


def test_case1_qmin_low_frequency_is_paper_value(case1):
    _, _, f = case1
    q = abs(f.q_min_response([0.01])[0])
    assert abs(q - 0.2500) / 0.2500 < 0.005
    # … and within 7 % of that up to 100 rad/s (Kv/Kp ≈ J/B): "nearly a constant"
    assert np.max(np.abs(np.abs(f.q_min_response(W_PAPER)) / q - 1)) < 0.07


def test_case1_with_paper_corner_is_near_paper_q(problem1):
    d = qs.synthesize(problem1, "paper", cutoff=100.0)
    dist = np.max(np.abs(freqresp(d.Q, W_PAPER) - freqresp(Q_CASE1_PAPER, W_PAPER))) / 0.25
    # Not equal: Y N⁻¹ is only nearly constant (zero at B/J = 4.21, pole at Kp/(Kv + Kp τ_d) = 4.37).
    assert 0.01 < dist < 0.10
    assert d.steps.gain == 1.0 and d.steps.step_2b_ok


def test_case2_matches_published_q3(case2, perturbed):
    _, _, f = case2
    problem = qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=3))
    d = qs.synthesize(problem, "paper", cutoff=20.0, gain=0.954)
    err = np.max(np.abs(freqresp(d.Q, W_PAPER) - freqresp(Q3_PAPER, W_PAPER))) / np.max(np.abs(freqresp(Q3_PAPER, W_PAPER)))
    assert err < 0.01
    assert d.order == 2  # the filter's extra poles at 1/τ, 1/τ_d cancel Q_min's fast zeros
    assert d.steps.extra_poles == pytest.approx((500.0, 1000.0))


def test_design_is_stable_strictly_proper_and_verified(problem1):
    for kw in ({}, {"cutoff": 100.0}):
        d = qs.synthesize(problem1, "paper", **kw)
        assert is_stable(d.Q) and relative_degree(d.Q) >= 1
        assert d.rs_exact and d.accepted
        assert d.rs_norm == pytest.approx(hinf_norm(problem1.R * d.Q).value, rel=1e-9)
        assert d.rs_norm <= d.bound


def test_default_cutoff_is_the_highest_feasible(case1):
    """A 10 ms delay: the corner is limited by ‖RQ‖∞, not by the search band."""
    plant, _, f = case1
    R = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.0, damping=1.0, delay=10e-3), pade_order=6)
    problem = qs.DesignProblem(f, R, noise_factor=None)  # the paper's problem: the corner limited by ‖RQ‖∞ alone
    d = qs.synthesize(problem, "paper")
    wc = d.steps.cutoff
    assert d.steps.gain == 1.0 and d.accepted
    assert d.rs_norm == pytest.approx(problem.bound, rel=1e-6)
    above = qs.synthesize(problem, "paper", cutoff=1.01 * wc, gain=1.0)
    assert above.rs_norm > problem.bound and above.status == qs.Status.VIOLATED
    # the search resolves the corner far below 1e-6: just above it the margin it keeps (1e-7) is gone
    just_above = qs.synthesize(problem, "paper", cutoff=(1 + 1e-6) * wc, gain=1.0)
    assert just_above.rs_norm > (1 - 1e-7) * problem.bound


def test_step_2c_finds_the_gain_exactly(case2):
    """Case-2 gains on a joint 0.3× as heavy with 1 ms delay: at a 50 rad/s corner 2b fails, 2c lowers the gain."""
    plant, _, f = case2
    R = qs.deviation(f, qs.perturbed_plant(plant, inertia=0.3, damping=1.0, delay=1.0e-3), pade_order=4)
    problem = qs.DesignProblem(f, R)
    unscaled = qs.synthesize(problem, "paper", cutoff=50.0, gain=1.0)
    assert unscaled.status == qs.Status.VIOLATED and not unscaled.accepted
    d = qs.synthesize(problem, "paper", cutoff=50.0)
    assert not d.steps.step_2b_ok and d.steps.gain < 1.0
    assert d.accepted
    assert d.rs_norm == pytest.approx(problem.bound, rel=1e-6)  # exact, not a fixed step
    assert d.steps.gain == pytest.approx(problem.bound / unscaled.rs_norm, rel=1e-6)


def test_only_q_near_zero_fits_is_trivial(case1):
    plant, _, f = case1
    R = 1e4 * qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2))
    d = qs.synthesize(qs.DesignProblem(f, R), "paper", cutoff=50.0)
    assert d.status == qs.Status.TRIVIAL and "only Q ≈ 0" in d.message and d.accepted


# -- bad input -------------------------------------------------------------------------------

def test_unstable_q_is_rejected(problem1):
    with pytest.raises(qs.UnstableError, match=r"pole at 2\b"):
        qs.verify(problem1, ct.tf([1.0], [1.0, -2.0]))


def test_improper_q_is_rejected(problem1):
    with pytest.raises(qs.ImproperError, match="relative degree -1"):
        qs.verify(problem1, ct.tf([1.0, 1.0], [1.0]))


@pytest.mark.parametrize("margin", [-0.1, 1.0, float("nan")])
def test_bad_margin(case1, perturbed, margin):
    _, _, f = case1
    with pytest.raises(qs.DesignError, match="margin = "):
        qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=2), margin=margin)


def test_bad_cutoff_and_method(problem1):
    with pytest.raises(qs.DesignError, match=r"cutoff = -5"):
        qs.synthesize(problem1, "paper", cutoff=-5.0)
    with pytest.raises(qs.DesignError, match="unknown synthesis method 'h2'"):
        qs.synthesize(problem1, "h2")


def test_frequency_data_r(case1, perturbed):
    """R with the delay kept exact: verified on the dense grid, same Q as the Padé route."""
    _, _, f = case1
    Rfd = qs.deviation(f, perturbed, omega=log_grid(1e-2, 1e4, 1000))
    # above the data (10⁴ rad/s) R was not computed: without a bound there nothing is accepted
    assert not qs.synthesize(qs.DesignProblem(f, Rfd), "paper", cutoff=100.0).accepted
    r_above = r_bound(f, perturbed, 1e4, 1e8)
    d = qs.synthesize(qs.DesignProblem(f, Rfd, r_outside=r_above), "paper", cutoff=100.0)
    assert not d.rs_exact and d.accepted
    d_pade = qs.synthesize(qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=5)), "paper", cutoff=100.0)
    assert d.rs_norm == pytest.approx(d_pade.rs_norm, rel=1e-3)


def test_pid_baseline_tracks_like_case1(case1):
    """The printed baseline gains, read as Kp = 0.76, Kv = 0.18, Ki = 0.1, the PID tracks within 0.08."""
    plant, _, f = case1
    _, gb = qs.presets.paper_pid_baseline()
    t = np.linspace(0, 3, 3001)
    y2dof = ct.step_response(f.tracking(), t).outputs
    ypid = ct.step_response(ct.feedback(plant.tf * gb.tf, 1), t).outputs
    assert np.max(np.abs(y2dof - ypid)) < 0.08
    swapped = qs.PIDGains(Kp=gb.Kv, Ki=gb.Ki, Kv=gb.Kp)
    yprinted = ct.step_response(ct.feedback(plant.tf * swapped.tf, 1), t).outputs
    assert np.max(np.abs(y2dof - yprinted)) > 0.3


def test_a_given_noise_bound_without_its_corner_starts_at_the_grids_top_decade(case1):
    """``q_hf_bound`` alone: the documented corner (the grid's top / 10) is used, and every method
    that checks the bound gets it (the paper's default corner and its certificate failed on None)."""
    plant, _, f = case1
    R = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3), pade_order=3)
    problem = qs.DesignProblem(f, R, q_hf_bound=0.5)
    assert problem.q_hf_frequency == pytest.approx(problem.omega[-1] / 10)
    d = qs.synthesize(problem, "paper")
    assert d.accepted and d.q_hf_frequency == problem.q_hf_frequency
