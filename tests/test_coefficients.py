"""Second-order sections of a discrete Q: the cascade's frequency response is Q's."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.commands import discrete_coefficients, discrete_zpk, second_order_sections, sos_response
from qsynth.errors import DataError

TS = 400e-6


def _response(Qd, w):
    """Q(e^{jωTs}) from the state-space matrices, independently of the zpk path."""
    z = np.exp(1j * w * Qd.dt)
    A, B, C, D = Qd.A, Qd.B, Qd.C, Qd.D
    return np.array([(C @ np.linalg.solve(zk * np.eye(A.shape[0]) - A, B))[0, 0] + D[0, 0] for zk in z])


def _grid():
    return np.logspace(-2, np.log10(0.9 * np.pi / TS), 600)


def _check(Qd, tol=1e-9):
    sos = second_order_sections(Qd)
    w = _grid()
    ref = _response(Qd, w)
    got = sos_response(sos, w)
    rel = np.max(np.abs(got - ref) / np.abs(ref))
    assert rel < tol, rel
    rows = np.array(sos["sos"])
    assert rows.shape == (int(np.ceil(Qd.nstates / 2)), 6)
    assert np.all(rows[:, 3] == 1.0)
    # each section normalized: its peak gain on the unit circle is 1
    zi = np.exp(-1j * np.linspace(0, np.pi, 20001))
    for b0, b1, b2, a0, a1, a2 in rows:
        peak = np.max(np.abs((b0 + b1 * zi + b2 * zi**2) / (a0 + a1 * zi + a2 * zi**2)))
        assert peak == pytest.approx(1.0, rel=1e-3)
    return sos


def test_sections_of_a_constructed_order_10_q():
    """Real and lightly damped complex poles and zeros over 1–5000 rad/s."""
    poles = [-1.0, -30.0, -800.0, -5000.0, complex(-20, 150), complex(-5, 700), complex(-200, 2500)]
    zeros = [-3.0, -60.0, complex(-10, 400), complex(-300, 1500), -4000.0]

    def full(r):
        return [r] if np.isreal(r) else [r, np.conj(r)]

    p = np.concatenate([full(x) for x in poles])
    z = np.concatenate([full(x) for x in zeros])
    assert p.size == 10 and z.size == 7
    Q = ct.ss(ct.zpk(z, p, 3e4))
    Qd = ct.sample_system(Q, TS, method="tustin")
    _check(Qd)


def test_sections_of_a_designed_convex_q_of_order_16():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3), pade_order=3)
    # without the default noise bound: the test needs a Q whose direct form loses digits, and
    # the bound |Q| ≤ 2e-3 above 3000 rad/s keeps this one tame (direct-form error 3.5e-11)
    d = qs.synthesize(qs.DesignProblem(f, R, noise_factor=None), "convex", order=16)
    assert d.order >= 8
    Qd = ct.sample_system(d.Q, TS, method="tustin")
    _check(Qd)
    c = discrete_coefficients(d.Q, TS)
    assert c["sos"]["sos"] == second_order_sections(Qd)["sos"]
    # the direct form of the same Q is the one that loses digits
    assert c["direct_form_rel_error"] > 1e3 * np.max(
        np.abs(sos_response(c["sos"], _grid()) - _response(Qd, _grid()))) / np.max(np.abs(_response(Qd, _grid())))


def test_zpk_gain_of_a_biproper_and_a_strictly_proper_q():
    Qd = ct.ss(ct.tf([2.0, -1.0], [1.0, -0.2], TS))  # (2z − 1)/(z − 0.2): k = 2
    z, p, k = discrete_zpk(Qd)
    assert k == pytest.approx(2.0) and z == pytest.approx([0.5]) and p == pytest.approx([0.2])
    Qd = ct.ss(ct.tf([3.0], [1.0, -0.2, 0.01], TS))  # 3/(z² − 0.2 z + 0.01): k = 3, no zeros
    z, p, k = discrete_zpk(Qd)
    assert k == pytest.approx(3.0) and z.size == 0


def test_zero_and_static_q():
    zero = second_order_sections(ct.ss([], [], [], [[0.0]], TS))
    assert zero["gain"] == 0.0
    static = second_order_sections(ct.ss([], [], [], [[0.7]], TS))
    assert sos_response(static, np.array([1.0, 100.0])) == pytest.approx([0.7, 0.7])


def test_continuous_q_is_refused():
    with pytest.raises(DataError, match="discrete-time Q is needed"):
        second_order_sections(ct.ss(ct.tf([1.0], [1.0, 1.0])))
