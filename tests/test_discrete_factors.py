"""Discrete PID-extended factors (issue 9): the identities of tests/test_factorization.py,
in z, for the plant the sampled controller sees and the PID it runs."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.factors.discrete import discrete_pid
from qsynth.core.lti import DEFAULT_TS, freqresp, is_stable, log_grid
from qsynth.core.sampled import sample_plant

TS = DEFAULT_TS
#: Check grid over (0, π/Ts]. It starts at 1e-2 rad/s: evaluating z − 1 at z = e^{jωTs}
#: costs eps/(ωTs) relative, 5.5e-11 at 1e-2 rad/s, well inside IDENTITY_TOL.
W = log_grid(1e-2, Ts=TS, n=2000)
#: Same tolerance as the continuous identities (tests/test_factorization.py).
IDENTITY_TOL = 1e-9
DELAYS = [0.0, 0.6e-3, 1.2e-3, 2.0e-3]


def maxdiff(a, b, w=W):
    return float(np.max(np.abs(freqresp(a, w) - freqresp(b, w))))


@pytest.fixture(scope="module", params=[("case1", d) for d in DELAYS] + [("baseline", 0.0), ("baseline", 0.6e-3)])
def disc(request):
    name, delay = request.param
    plant, gains = qs.presets.paper_pid_baseline() if name == "baseline" else qs.presets.paper_case1()
    f = qs.factorize(plant, gains, tau=2e-3, Ts=TS, delay=delay)
    Pd = sample_plant(plant.tf, TS, delay, computation_delay=1)
    return plant, gains, delay, Pd, f


def test_every_factor_is_discrete_and_stable(disc):
    *_, f = disc
    assert f.Ts == TS
    for name in ("N", "D", "X", "Y", "U", "Uinv"):
        G = getattr(f, name)
        assert G.dt == TS, name
        assert is_stable(G), name  # every pole strictly inside the unit circle
    assert maxdiff(f.U * f.Uinv, 1.0) < IDENTITY_TOL  # U unimodular


def test_d_vanishes_at_z_equal_one(disc):
    *_, f = disc
    D1 = f.D.C @ np.linalg.solve(np.eye(f.D.nstates) - f.D.A, f.D.B) + f.D.D
    assert abs(D1[0, 0]) < 1e-15


def test_bezout_and_closed_forms(disc):
    plant, gains, delay, Pd, f = disc
    assert f.bezout_residual(W) <= IDENTITY_TOL
    P, C = freqresp(Pd, W), freqresp(discrete_pid(gains, TS), W)
    # U = D (1 + P_d C_d) Y, independent of how U was assembled.
    U = freqresp(f.D, W) * (1 + P * C) * freqresp(f.Y, W)
    assert np.max(np.abs(U - freqresp(f.U, W))) < IDENTITY_TOL
    # The plant attribute is P_d with its delay structure (relative degree 2 + l) and response.
    assert qs.lti.relative_degree(f.plant) == 2 + f.info["delay_samples"][0]
    # Its polynomial form puts the roots 1 and e^{−B Ts/J} = 0.9983 off by ~eps/(their gap),
    # so near z = 1 it is good to 7.8e-9 (measured at 1e-2 rad/s), not to rounding; the
    # state-space P_d (sample_plant) is what every computation uses.
    assert np.max(np.abs(freqresp(f.plant, W) / P - 1)) < 1e-7
    # P_d = N D⁻¹ (relative: |P_d| spans ~1e3 … 1e-9 over the band).
    assert np.max(np.abs(freqresp(f.N, W) / freqresp(f.D, W) / P - 1)) < IDENTITY_TOL
    # S(Q = 0) = 1/(1 + P_d C_d).
    assert np.max(np.abs(freqresp(f.sensitivity(0.0), W) - 1 / (1 + P * C))) < IDENTITY_TOL


@pytest.mark.parametrize("Q", [0.0, 0.25, "filter"])
def test_sensitivity_plus_complementary_is_one(disc, Q):
    *_, f = disc
    if Q == "filter":
        Q = ct.sample_system(ct.tf([0.25], [0.01, 1.0]), TS, "zoh")
    assert maxdiff(f.sensitivity(Q) + f.complementary(Q), 1.0) < IDENTITY_TOL


def test_q_min_makes_sensitivity_vanish_and_says_how_causal_it_is(disc):
    plant, gains, delay, Pd, f = disc
    S = (freqresp(f.Y, W) - freqresp(f.N, W) * f.q_min_response(W)) * freqresp(f.Uinv, W) * freqresp(f.D, W)
    assert np.max(np.abs(S)) < IDENTITY_TOL
    l, m = f.info["delay_samples"]
    # N = z⁻¹ · z⁻ˡ · (ZOH part of relative degree 1) · D: Q_min leads by 2 + l samples.
    assert f.q_min_relative_degree == -(2 + l)
    # The same count from Q_min's own transfer function (polynomial degrees, another route).
    assert qs.lti.relative_degree(f.Y_over_N) == f.q_min_relative_degree
    assert f.Y_over_N.dt == TS


def test_pid_is_tustin_of_c_pid(disc):
    _, gains, *_, f = disc
    # Tustin: C_d(e^{jωTs}) = C_PID(s') with s' = (2/Ts)(z − 1)/(z + 1) = j (2/Ts) tan(ωTs/2).
    ref = freqresp(gains.tf, 2 / TS * np.tan(W * TS / 2))
    assert np.max(np.abs(freqresp(discrete_pid(gains, TS), W) / ref - 1)) < IDENTITY_TOL
    assert f.info["pid_discretization"] == "tustin"


def test_continuous_default_is_unchanged(case1):
    plant, gains, f = case1
    g = qs.factorize(plant, gains, tau=2e-3, tau_d=1e-3, Ts=None)
    assert g.Ts is None and g.N.dt == 0
    w = log_grid(1e-3, 1e5, 200)
    assert np.array_equal(freqresp(g.N, w), freqresp(f.N, w)) and np.array_equal(freqresp(g.U, w), freqresp(f.U, w))


# -- bad input ---------------------------------------------------------------------------

def test_gains_that_only_the_sampled_loop_rejects():
    plant = qs.presets.paper_plant()
    g = qs.PIDGains(Kp=1.0, Kv=100.0, tau_d=1e-4)
    qs.factorize(plant, g)  # stabilizes the continuous plant
    with pytest.raises(qs.GainsError, match=r"Kv = 100.*sampled plant.*pole at z = .*\|z\| = 1\.07"):
        qs.factorize(plant, g, Ts=TS)


def test_improper_pid_is_named():
    plant, _ = qs.presets.paper_case1()
    with pytest.raises(qs.FactorizationError, match=r"tau_d = 0.*tau_d must be > 0"):
        qs.factorize(plant, qs.PIDGains(Kp=0.632, Kv=0.144), tau_d=0.0, Ts=TS)


@pytest.mark.parametrize("Ts", [0.0, -4e-4, float("nan")])
def test_bad_sampling_period(Ts):
    plant, gains = qs.presets.paper_case1()
    with pytest.raises(qs.FactorizationError, match="Ts"):
        qs.factorize(plant, gains, Ts=Ts)


def test_delay_without_ts_is_named():
    plant, gains = qs.presets.paper_case1()
    with pytest.raises(qs.FactorizationError, match=r"delay = 0.001 s needs discrete factors"):
        qs.factorize(plant, gains, delay=1e-3)


def test_q_of_another_time_base_is_named():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, Ts=TS)
    with pytest.raises(qs.DesignError, match=r"continuous.*Ts = 0.0004"):
        f.sensitivity(ct.tf([1.0], [0.01, 1.0]))
    with pytest.raises(qs.DesignError, match=r"dt = 0.001.*Ts = 0.0004"):
        f.sensitivity(ct.tf([0.5], [1.0, -0.5], 1e-3))


def test_q_min_unstable_poles_are_zeros_of_n_outside_the_disc():
    plant, gains = qs.presets.paper_case1()
    whole = qs.factorize(plant, gains, Ts=TS, delay=2 * TS)
    frac = qs.factorize(plant, gains, Ts=TS, delay=1.5 * TS)
    assert whole.q_min_unstable_poles.size == 0  # ZOH sampling zero of a PD-damped joint: inside
    z0 = frac.q_min_unstable_poles
    assert z0.size == 1 and abs(z0[0]) > 1  # the fractional delay puts a zero outside (−5.8)
    N = frac.N
    n_at = (N.C @ np.linalg.solve(z0[0] * np.eye(N.nstates) - N.A, N.B))[0, 0]
    n_scale = np.max(np.abs(freqresp(N, W)))
    assert abs(n_at) < 1e-9 * n_scale
