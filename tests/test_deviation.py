"""Plant deviation R (paper eq. 5–6) and frequency data."""

import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import freqresp, is_stable, log_grid

W = log_grid(1e-2, 1e4, 400)


def test_rational_r_matches_formula(case1):
    plant, _, f = case1
    pp = qs.perturbed_plant(plant, inertia=1.6, damping=1.2)
    R = qs.deviation(f, pp)
    assert is_stable(R)
    ref = qs.deviation_response(f, freqresp(pp.tf, W), W)
    assert np.max(np.abs(freqresp(R, W) - ref)) / np.max(np.abs(ref)) < 1e-8


def test_r_reconstructs_the_perturbed_plant(case1):
    """P̃ = (N + R Y)(D − R X)⁻¹ (eq. 5)."""
    plant, _, f = case1
    pp = qs.perturbed_plant(plant, inertia=0.7, damping=1.5, resonance=(300.0, 0.05))
    R = freqresp(qs.deviation(f, pp), W)
    N, D, X, Y = (freqresp(g, W) for g in (f.N, f.D, f.X, f.Y))
    Pt = (N + R * Y) / (D - R * X)
    ref = freqresp(pp.tf, W)
    assert np.max(np.abs(Pt - ref) / np.abs(ref)) < 1e-7


def test_r_times_qmin_is_multiplicative_error_through_pid_sensitivity(case1):
    """With X = 1: R Y N⁻¹ = (P̃/P − 1)/(1 + P̃ C_PID), eq. 6 divided by N/Y with N = P D, X = 1."""
    plant, gains, f = case1
    pp = qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3)
    R = qs.deviation(f, pp, omega=W)
    Pt, P, C = pp.response(W), freqresp(plant.tf, W), freqresp(gains.tf, W)
    ref = (Pt / P - 1) / (1 + Pt * C)
    assert np.max(np.abs(R.values * f.q_min_response(W) - ref)) < 1e-9


def test_delay_kept_exact_is_frequency_data_and_pade_converges(case1, perturbed):
    _, _, f = case1
    Rfd = qs.deviation(f, perturbed, omega=W)
    assert isinstance(Rfd, qs.FrequencyData)
    band = W < 2000
    errs = [np.max(np.abs(freqresp(qs.deviation(f, perturbed, pade_order=n), W[band]) - Rfd.values[band]))
            for n in (1, 3, 5)]
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 1e-3


def test_destabilized_perturbed_plant_raises(case1):
    plant, _, f = case1
    with pytest.raises(qs.GainsError, match="does not stabilize the perturbed plant"):
        qs.deviation(f, qs.perturbed_plant(plant, inertia=1.0, delay=0.5), pade_order=3)


def test_linear_loop_is_the_interconnection_of_the_blocks(case1):
    """qs.closed_loop assembles the blocks into a qs.LinearLoop: its r → β channel is R (eq. 6),
    its poles say whether C0 stabilizes the plant (a 0.5 s delay, Padé 3, it does not)."""
    plant, _, f = case1
    pp = qs.perturbed_plant(plant, inertia=1.6, damping=1.2)
    loop = qs.closed_loop(f, 0.0, pp.tf)
    assert isinstance(loop, qs.LinearLoop) and not loop.discrete and loop.stable
    ref = qs.deviation_response(f, freqresp(pp.tf, W), W)
    assert np.max(np.abs(freqresp(loop.channel("r", "beta"), W) - ref)) / np.max(np.abs(ref)) < 1e-8
    bad = qs.closed_loop(f, 0.0, qs.perturbed_plant(plant, delay=0.5).rational(3))
    assert not bad.stable and bad.worst_pole.real > 0 and bad.max_real_pole == bad.worst_pole.real


def test_frequency_data_rejects_nan():
    with pytest.raises(qs.DataError, match=r"non-finite value .* at ω = 2 rad/s \(index 1\)"):
        qs.FrequencyData([1.0, 2.0, 3.0], [1.0, np.nan, 1.0])


@pytest.mark.parametrize(
    "omega,values,match",
    [([1.0, 2.0], [1.0], "2 frequencies but 1 values"), ([2.0, 1.0], [1, 1], "increase strictly"),
     ([0.0, 1.0], [1, 1], "start above 0")],
)
def test_frequency_data_shape_errors(omega, values, match):
    with pytest.raises(qs.DataError, match=match):
        qs.FrequencyData(omega, values)


def test_frequency_data_interpolation_and_densify():
    w = log_grid(1.0, 100.0, 30)
    import control as ct

    G = ct.tf([10.0], [1.0, 10.0])
    fd = qs.FrequencyData.from_system(G, w)
    dense = fd.densified(10)
    assert len(dense) == 10 * (len(fd) - 1) + 1
    assert np.max(np.abs(dense.values - freqresp(G, dense.omega))) < 2e-3
    with pytest.raises(qs.DataError, match="outside its band"):
        fd.at([1000.0])


def test_negligible_delay_is_dropped_from_rational_models(case1):
    """A 1e-12 s delay would put Padé poles near 1e12 rad/s and wreck the H∞ computation."""
    plant, _, f = case1
    pert = qs.perturbed_plant(plant, resonance=(500.0, 0.03), delay=1e-12)
    R = qs.deviation(f, pert, pade_order=2)
    assert np.max(np.abs(np.linalg.eigvals(R.A))) < 1e4
    assert isinstance(qs.deviation(f, pert), type(R))  # rational even without a Padé order
