"""lti helpers on discrete-time systems (dt = Ts): evaluation at z = e^{jωTs}, unit-circle
stability, exact discrete H∞ and H2 (issue 9)."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import DEFAULT_TS, as_ss, freqresp, grid_h2, h2_norm, hinf_norm, is_stable, log_grid, require_stable, ss_inverse

TS = DEFAULT_TS
#: Evaluations of the same rational function by two routes agree to rounding (well-conditioned
#: low-order systems, |z| = 1): 1e-10 relative leaves four decades above double precision.
EVAL_TOL = 1e-10


def lightly_damped(Ts=TS):
    """A 4th-order discrete system with a mode at 3000 rad/s, ζ = 0.01 (a sharp peak)."""
    G = ct.tf([2.0e7], [1.0, 60.0, 9.0e6]) * ct.tf([200.0], [1.0, 200.0])
    return ct.ss(ct.sample_system(G, Ts, "zoh"))


def test_freqresp_evaluates_on_the_unit_circle():
    G = lightly_damped()
    w = log_grid(1.0, Ts=TS, n=300)
    ref = np.asarray(G(np.exp(1j * w * TS))).ravel()  # python-control's own evaluation
    assert np.max(np.abs(freqresp(G, w) / ref - 1)) < EVAL_TOL
    tf = ct.tf(G)
    assert np.max(np.abs(freqresp(tf, w) / ref - 1)) < 1e-8  # polynomial route, order 4


def test_freqresp_of_a_delay_chain_takes_the_solve_path():
    z = ct.tf([1.0], [1.0, 0.0, 0.0, 0.0], TS)  # z^-3: defective A (Jordan block at 0)
    w = log_grid(1.0, Ts=TS, n=50)
    assert np.max(np.abs(freqresp(ct.ss(z), w) - np.exp(-3j * w * TS))) < EVAL_TOL


def test_as_ss_and_inverse_keep_the_sampling_period():
    G = ct.tf([1.0, -0.5], [1.0, -0.2], TS)
    assert as_ss(G).dt == TS and ss_inverse(G).dt == TS
    assert as_ss(2.0, dt=TS).dt == TS
    assert as_ss(ct.tf([1.0], [1.0, 1.0])).dt == 0  # continuous stays continuous


def test_unit_circle_stability():
    assert is_stable(ct.tf([1.0], [1.0, -0.999], TS))
    assert not is_stable(ct.tf([1.0], [1.0, -1.0], TS))  # the integrator z = 1
    assert not is_stable(ct.tf([1.0], [1.0, 1.2], TS))  # a pole at −1.2, left half-plane in s terms
    with pytest.raises(qs.UnstableError, match=r"z = -1\.2.*\|z\| = 1\.2"):
        require_stable(ct.tf([1.0], [1.0, 1.2], TS), "G")


def test_discrete_hinf_matches_a_dense_unit_circle_grid():
    G = lightly_damped()
    h = hinf_norm(G)
    w = np.linspace(1.0, np.pi / TS, 400_001)
    g = np.abs(freqresp(G, w))
    # The dense grid is a lower bound; 1e-6 relative is what a 400 001-point linear grid
    # (spacing 0.02 rad/s) misses at a peak of half-width ζω = 30 rad/s.
    assert g.max() <= h.value * (1 + 1e-9)
    assert g.max() >= h.value * (1 - 1e-6)
    assert h.peak_frequency == pytest.approx(w[np.argmax(g)], rel=1e-4)
    assert 0 < h.peak_frequency <= np.pi / TS
    assert hinf_norm(ct.tf([1.0], [1.0, -1.0], TS)).value == np.inf


def test_discrete_h2_is_the_grid_integral_and_the_impulse_energy():
    G = ct.ss(ct.tf([0.3, 0.1], [1.0, -0.6, 0.25], TS))  # with feedthrough 0.3
    h = h2_norm(G)
    # Markov parameters g_0 = D, g_k = C A^{k−1} B; |poles| = 0.5, so 200 terms leave 2^-400.
    g = [G.D[0, 0]] + [(G.C @ np.linalg.matrix_power(G.A, k - 1) @ G.B)[0, 0] for k in range(1, 200)]
    assert h == pytest.approx(np.sqrt(np.sum(np.square(g)) / TS), rel=1e-10)
    w = np.linspace(1e-9, np.pi / TS, 200_001)
    # The trapezoid rule on a smooth periodic integrand is spectrally accurate; 1e-8 covers
    # the missing end interval (0, 1e-9].
    assert grid_h2(freqresp(G, w), w) == pytest.approx(h, rel=1e-8)
    assert h2_norm(ct.tf([1.0], [1.0, -1.0], TS)) == np.inf


def test_log_grid_validates_the_sampling_period_once():
    assert log_grid(1.0, Ts=TS)[-1] == pytest.approx(np.pi / TS)
    with pytest.raises(qs.DataError, match="Ts = -1"):
        log_grid(1.0, Ts=-1.0)


def test_one_sampling_period_and_one_validator():
    import importlib

    from qsynth.controller import twodof as controller
    from qsynth.core import presets

    # qsynth.robot re-exports a function named simulate, which shadows the module.
    model = importlib.import_module("qsynth.robot.model")
    simulate = importlib.import_module("qsynth.robot.sampled_loop")

    assert controller.DEFAULT_TS is DEFAULT_TS and presets.TS is DEFAULT_TS and simulate.TS is DEFAULT_TS
    for call, err in ((lambda: simulate.DiscretePID(1.0, Ts=0.0), simulate.SimulationError),
                      (lambda: model.robot_model(qs.robot.paper_robot()).step(-1.0), model.ModelError),
                      (lambda: qs.TwoDOFController.from_factors(qs.factorize(*qs.presets.paper_case1()), Ts=0.0),
                       qs.DesignError),
                      (lambda: qs.factorize(*qs.presets.paper_case1(), Ts=0.0), qs.FactorizationError)):
        with pytest.raises(err, match=r"sampling period Ts = .* must be positive"):
            call()


def test_zpk_tf_keeps_a_delay_chain_structure():
    from qsynth.core.lti import relative_degree, zpk_tf
    from qsynth.core.sampled import sample_plant

    Pd = sample_plant(qs.presets.paper_plant().tf, TS, delay=3 * TS)  # z^-1 · z^-3 · ZOH{P}
    tf = zpk_tf(Pd)
    assert tf.dt == TS and relative_degree(tf) == 5
    w = log_grid(1.0, Ts=TS, n=300)
    # Polynomial form with roots 1 and 0.9983: ~eps/gap near z = 1 (see test_discrete_factors).
    assert np.max(np.abs(freqresp(tf, w) / freqresp(Pd, w) - 1)) < 1e-7
