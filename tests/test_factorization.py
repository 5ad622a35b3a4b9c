"""Coprime factorization (paper eq. 1–3, 15): identities that must hold exactly."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import freqresp, is_stable, log_grid

W_CHECK = log_grid(1e-3, 1e5, 2000)
#: Tolerance for identities between systems evaluated on the check grid.
IDENTITY_TOL = 1e-9


def maxdiff(a, b, w=W_CHECK):
    return float(np.max(np.abs(freqresp(a, w) - freqresp(b, w))))


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_bezout_residual(case, request):
    _, _, f = request.getfixturevalue(case)
    assert f.bezout_residual(W_CHECK) <= 1e-9


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_factors_stable_and_u_unimodular(case, request):
    _, _, f = request.getfixturevalue(case)
    for name in ("N", "D", "X", "Y", "U", "Uinv"):
        assert is_stable(getattr(f, name)), name
    assert maxdiff(f.U * f.Uinv, 1.0) < IDENTITY_TOL


def test_plant_is_n_over_d(case1):
    plant, _, f = case1
    w = W_CHECK
    P = freqresp(f.N, w) / freqresp(f.D, w)
    assert np.max(np.abs(P - freqresp(plant.tf, w)) / np.abs(freqresp(plant.tf, w))) < IDENTITY_TOL


def test_u_equals_d_times_one_plus_pc_times_y(case1):
    plant, gains, f = case1
    w = W_CHECK
    U = freqresp(f.D, w) * (1 + freqresp(plant.tf, w) * freqresp(gains.tf, w)) * freqresp(f.Y, w)
    assert np.max(np.abs(U - freqresp(f.U, w))) < IDENTITY_TOL


@pytest.mark.parametrize("Q", [0.0, 0.25, ct.tf([0.25], [0.01, 1.0])])
def test_sensitivity_plus_complementary_is_one(case1, Q):
    _, _, f = case1
    assert maxdiff(f.sensitivity(Q) + f.complementary(Q), 1.0) < IDENTITY_TOL


def test_sensitivity_at_q0_is_pid_sensitivity(case1):
    plant, gains, f = case1
    assert maxdiff(f.sensitivity(0.0), ct.feedback(1, plant.tf * gains.tf)) < IDENTITY_TOL


def test_feedforward_gives_pid_tracking(case1):
    plant, gains, f = case1
    assert maxdiff(f.tracking(), ct.feedback(plant.tf * gains.tf, 1)) < IDENTITY_TOL


def test_q_min_makes_sensitivity_vanish(case1):
    _, _, f = case1
    w = W_CHECK
    S = (freqresp(f.Y, w) - freqresp(f.N, w) * f.q_min_response(w)) * freqresp(f.Uinv, w) * freqresp(f.D, w)
    assert np.max(np.abs(S)) < 1e-9


def test_internal_signal_maps(case1):
    _, _, f = case1
    w = log_grid(1e-2, 1e4, 50)
    q, u = np.exp(1j * w), np.cos(w) + 0.5j  # arbitrary signal spectra
    B = freqresp(f.beta_map[0, 0], w) * q + freqresp(f.beta_map[0, 1], w) * u
    X = freqresp(f.xi_map[0, 0], w) * q + freqresp(f.xi_map[0, 1], w) * u
    assert np.allclose(B, freqresp(f.D, w) * q - freqresp(f.N, w) * u, atol=1e-12)
    assert np.allclose(X, freqresp(f.X, w) * q + freqresp(f.Y, w) * u, atol=1e-12)


def test_general_factorization_matches_pid_one(case1):
    plant, gains, f = case1
    g = qs.factorize_general(plant.tf, gains.tf)
    assert g.bezout_residual(W_CHECK) <= 1e-9
    assert maxdiff(g.sensitivity(0.0), f.sensitivity(0.0)) < IDENTITY_TOL
    assert maxdiff(g.complementary(0.0), ct.feedback(plant.tf * gains.tf, 1)) < IDENTITY_TOL


def test_general_factorization_of_a_users_axis():
    """A stage with a lightly damped mode and a lead controller."""
    P = ct.tf([4.0e4], [1.0, 4.0, 4.0e4, 0.0]) * ct.tf([100.0], [1.0, 10.0])
    C = ct.tf([0.02, 0.2], [0.005, 1.0])
    assert np.all(ct.feedback(P * C, 1).poles().real < 0)
    f = qs.factorize_general(P, C)
    assert f.bezout_residual(W_CHECK) <= 1e-9
    assert maxdiff(f.sensitivity(0.0), ct.feedback(1, P * C)) < 1e-8


def test_pid_with_integral_action(case1):
    plant, _, _ = case1
    f = qs.factorize(plant, qs.PIDGains(Kp=0.76, Ki=0.1, Kv=0.18))
    assert f.bezout_residual(W_CHECK) <= 1e-9
    assert maxdiff(f.sensitivity(0.0), ct.feedback(1, plant.tf * qs.PIDGains(0.76, 0.1, 0.18).tf)) < IDENTITY_TOL


# -- bad input -------------------------------------------------------------------------------

def test_gains_that_do_not_stabilize(case1):
    plant, _, _ = case1
    with pytest.raises(qs.GainsError, match=r"Ki = 10.*do not stabilize.*pole at"):
        qs.factorize(plant, qs.PIDGains(Kp=0.632, Ki=10.0, Kv=0.144))


def test_tau_d_zero_with_ki_zero_is_not_unimodular(case1):
    plant, _, _ = case1
    with pytest.raises(qs.FactorizationError, match=r"relative degree -?1.*tau_d must be > 0"):
        qs.factorize(plant, qs.PIDGains(Kp=0.632, Ki=0.0, Kv=0.144), tau_d=0.0)


@pytest.mark.parametrize("field,value", [("Kp", -1.0), ("Kv", float("nan")), ("tau_d", -1e-3)])
def test_bad_gain_values(field, value):
    kw = {"Kp": 0.632, "Kv": 0.144}
    kw[field] = value
    with pytest.raises(qs.GainsError, match=repr(value) if value == value else "nan"):
        qs.PIDGains(**kw)


def test_bad_plant_values():
    with pytest.raises(qs.GainsError, match="inertia J = 0"):
        qs.JointPlant(1.0, 0, 0.1)


def test_general_factorization_rejects_destabilizing_controller():
    P = ct.tf([1.0], [1.0, -1.0])  # unstable plant
    with pytest.raises(qs.GainsError, match="does not stabilize"):
        qs.factorize_general(P, ct.tf([0.5], [1.0]))
