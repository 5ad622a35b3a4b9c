"""The actuator limit of the 2-DOF controller: the command saturated inside the step and the
observer driven by the applied command (β = D q − N ū), so that its integral action does not wind up.
"""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.controller.coefficients import coefficient_layout, coefficient_vector, parametric_step
from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import DesignError, ExportError
from qsynth.synth.paper import paper_filter_discrete, qmin_discrete


def observer_q(factors, cutoff: float = 30.0):
    """The disturbance observer with integral action: Q = Y N⁻¹ · F, F a unit-DC-gain low pass of
    the order that makes Q strictly proper, so Q(1) = Y(1)/N(1)."""
    qmin = qmin_discrete(factors)
    rd = len(qmin.den[0][0]) - len(np.trim_zeros(np.asarray(qmin.num[0][0], float), "f"))
    F = paper_filter_discrete(cutoff, [10.0 * cutoff * (k + 1) for k in range(-rd)], factors.Ts)
    return ct.minreal(qmin * F, tol=1e-7, verbose=False)


@pytest.fixture(scope="module")
def sampled(case1):
    plant, gains, _ = case1
    f = qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=qs.lti.DEFAULT_TS)
    Q = observer_q(f)
    assert abs(ct.evalfr(Q, 1.0) - ct.evalfr(f.Y, 1.0) / ct.evalfr(f.N, 1.0)) < 1e-6  # integral action
    return f, TwoDOFController.from_factors(f, Q)


def _signals(n: int = 3000):
    k = np.arange(n)
    return 0.02 * np.sin(k / 150.0), 0.018 * np.sin(k / 150.0 - 0.2)


def _run(ctrl, r, q):
    x = ctrl.initial_state()
    out = []
    for rk, qk in zip(r, q):
        x, u, xi, beta = ctrl.step(x, rk, qk)
        out.append((x.copy(), u, xi, beta))
    return out


def test_no_limit_is_the_linear_controller(sampled):
    _, ctrl = sampled
    assert ctrl.u_max is None and ctrl.with_limit(None) is ctrl
    assert sorted(coefficient_layout(ctrl)) == ["F", "G", "H", "J"]


def test_an_inactive_limit_changes_no_bit(sampled):
    """While |u| stays below the limit, the saturated step is the linear one bit for bit."""
    _, ctrl = sampled
    r, q = _signals()
    lin = _run(ctrl, r, q)
    peak = max(abs(s[1]) for s in lin)
    for lim in (ctrl.with_limit(2.0 * peak), TwoDOFController.from_factors(ctrl.factors, ctrl.Q, u_max=2.0 * peak)):
        sat = _run(lim, r, q)
        assert all(np.array_equal(a[0], b[0]) and a[1:] == b[1:] for a, b in zip(lin, sat))


def test_the_command_is_saturated_and_the_limit_can_be_removed(sampled):
    _, ctrl = sampled
    r, q = _signals()
    peak = max(abs(s[1]) for s in _run(ctrl, r, q))
    lim = ctrl.with_limit(0.3 * peak)
    us = np.array([s[1] for s in _run(lim, r, q)])
    assert np.max(np.abs(us)) == pytest.approx(0.3 * peak, rel=0, abs=0)
    assert np.mean(np.abs(us) == 0.3 * peak) > 0.1
    back = lim.with_limit(None)
    assert back.u_max is None
    assert all(np.array_equal(a[0], b[0]) and a[1:] == b[1:] for a, b in zip(_run(ctrl, r, q), _run(back, r, q)))
    np.testing.assert_array_equal(lim.as_statespace().A, ctrl.as_statespace().A)


def test_casadi_function_saturates_like_step(sampled):
    _, ctrl = sampled
    lim = ctrl.with_limit(0.05)
    f = lim.casadi_function()
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, r, q = rng.standard_normal(lim.nx), rng.standard_normal(), rng.standard_normal()
        a = lim.step(x, r, q)
        b = [np.ravel(np.asarray(v)) for v in f(x, r, q)]
        np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
        assert abs(a[1]) <= 0.05
        np.testing.assert_allclose(a[1:], np.concatenate(b[1:]), rtol=1e-12, atol=1e-12)


def _nominal_loop(ctrl, u_max, n=4000, step=0.5):
    """The controller on its own nominal sampled plant, whose input is saturated to ±u_max."""
    P = ct.ss(ctrl.factors.plant)
    A, B, C = (np.asarray(m, float) for m in (P.A, P.B, P.C))
    xp, xc = np.zeros(A.shape[0]), ctrl.initial_state()
    beta, u_applied = np.empty(n), np.empty(n)
    for k in range(n):
        qk = float((C @ xp)[0])
        xc, u, _, beta[k] = ctrl.step(xc, step, qk)
        u_applied[k] = min(max(u, -u_max), u_max)
        xp = A @ xp + B[:, 0] * u_applied[k]
    return beta, u_applied


def test_the_observer_sees_the_applied_command(sampled):
    """On the nominal plant β = D q − N ū stays zero while the actuator is at its limit (nothing to
    estimate); without the conditioning the observer reads the lost command as a disturbance."""
    _, ctrl = sampled
    u_max = 0.1
    beta_c, u_c = _nominal_loop(ctrl.with_limit(u_max), u_max)
    beta_p, u_p = _nominal_loop(ctrl, u_max)
    assert np.mean(np.abs(u_c) == u_max) > 0.05  # saturated for a while
    assert np.max(np.abs(beta_c)) < 1e-9
    assert np.max(np.abs(beta_p)) > 1e-2


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "a", True])
def test_a_bad_limit_is_refused_with_its_value(sampled, bad):
    _, ctrl = sampled
    with pytest.raises(DesignError, match="u_max"):
        ctrl.with_limit(bad)
    with pytest.raises(DesignError, match="u_max"):
        TwoDOFController.from_factors(ctrl.factors, ctrl.Q, u_max=bad)


def test_the_coefficient_vector_carries_the_limit(sampled):
    _, ctrl = sampled
    lim = ctrl.with_limit(0.25)
    layout = coefficient_layout(lim)
    n = lim.nx
    assert list(layout) == ["F", "G", "H", "J", "K", "u_max"]
    assert layout["K"][1:] == (n, 1) and layout["u_max"][1:] == (1, 1)
    p = coefficient_vector(lim)
    assert p[layout["u_max"][0]] == 0.25
    np.testing.assert_array_equal(p[:coefficient_vector(ctrl).size], coefficient_vector(ctrl))
    with pytest.raises(ExportError, match="u_max"):
        coefficient_vector(lim, like=ctrl)
    f = parametric_step(lim)
    rng = np.random.default_rng(2)
    x, r, q = rng.standard_normal(n), 3.0, -2.0
    dx, u, xi, beta = (np.ravel(np.asarray(v)) for v in f(x, r, q, p))
    a = lim.step(x, r, q)
    np.testing.assert_allclose(x + dx, a[0], rtol=1e-12, atol=1e-12)
    assert float(u[0]) == pytest.approx(a[1], abs=1e-12)
