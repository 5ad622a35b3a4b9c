"""Second-order sections of a discrete Q: the cascade's frequency response is Q's."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.codegen.q_forms import discrete_coefficients, discrete_zpk, second_order_sections, sos_response
from qsynth.core.errors import DataError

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
    rows = np.array(sos.sections)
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
    # the direct form of the same Q is the one that loses digits: its poles at 1–5000 rad/s sit
    # within 4e-4 of z = 1, where the polynomial's coefficients decide the roots badly
    # (measured 8e-5 against 4e-11 for the sections: a margin of 2000 over this bound)
    c = discrete_coefficients(Q, TS)
    assert c.sos.sections == second_order_sections(Qd).sections
    assert c.sos_rel_error < 1e-9
    assert c.direct_form_rel_error > 1e3 * c.sos_rel_error


def test_sections_of_a_designed_convex_q_of_order_16():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3), pade_order=3)
    # without the default noise bound, which keeps |Q| small above 3000 rad/s: a Q of high order
    # with poles spread over the band
    d = qs.synthesize(qs.DesignProblem(f, R, noise_factor=None), "convex", order=16)
    assert d.order >= 8
    Qd = ct.sample_system(d.Q, TS, method="tustin")
    _check(Qd)
    c = discrete_coefficients(d.Q, TS)
    assert c.sos.sections == second_order_sections(Qd).sections
    assert c.sos_rel_error < 1e-9
    # how many digits this Q's direct form loses is rounding (9e-11 on one machine, 3.5e-11 on
    # another); the constructed Q above is the one whose loss is structural


def test_zpk_gain_of_a_biproper_and_a_strictly_proper_q():
    Qd = ct.ss(ct.tf([2.0, -1.0], [1.0, -0.2], TS))  # (2z − 1)/(z − 0.2): k = 2
    z, p, k = discrete_zpk(Qd)
    assert k == pytest.approx(2.0) and z == pytest.approx([0.5]) and p == pytest.approx([0.2])
    Qd = ct.ss(ct.tf([3.0], [1.0, -0.2, 0.01], TS))  # 3/(z² − 0.2 z + 0.01): k = 3, no zeros
    z, p, k = discrete_zpk(Qd)
    assert k == pytest.approx(3.0) and z.size == 0


def test_zero_and_static_q():
    zero = second_order_sections(ct.ss([], [], [], [[0.0]], TS))
    assert zero.gain == 0.0
    static = second_order_sections(ct.ss([], [], [], [[0.7]], TS))
    assert sos_response(static, np.array([1.0, 100.0])) == pytest.approx([0.7, 0.7])


def test_continuous_q_is_refused():
    with pytest.raises(DataError, match="discrete-time Q is needed"):
        second_order_sections(ct.ss(ct.tf([1.0], [1.0, 1.0])))


# --- every printed coefficient set is the designed Q --------------------------------------------

def _zpk_response(z, p, k, w, Ts):
    zz = np.exp(1j * w * Ts)
    num = np.prod(zz[:, None] - np.asarray(z)[None, :], axis=1) if len(z) else np.ones_like(zz)
    den = np.prod(zz[:, None] - np.asarray(p)[None, :], axis=1) if len(p) else np.ones_like(zz)
    return k * num / den


def _direct_response(c, w):
    zi = np.exp(-1j * w * c.Ts)
    return np.polyval(np.asarray(c.b)[::-1], zi) / np.polyval(np.asarray(c.a)[::-1], zi)


def _gain_of(zpk_text):
    return float(zpk_text.rsplit("gain", 1)[1])


def _every_form(Qd, sos_tol=1e-9, zpk_tol=1e-7, w=None, clustered=False):
    """Sections, direct form and zeros/poles/gain of Qd (as ``qsynth design`` prints and writes them)
    against Q's own state-space response; returns the coefficients."""
    w = _grid() if w is None else w
    ref = _response(Qd, w)
    c = discrete_coefficients(Qd, Qd.dt)
    scale = np.max(np.abs(ref))
    sos_err = np.max(np.abs(sos_response(c.sos, w) - ref)) / scale
    if not clustered:
        assert sos_err < sos_tol and c.sos_rel_error < 1e-6, (sos_err, c.sos_rel_error)
    else:  # poles clustered at z = 1: the sections are off, and say so
        assert c.sos_rel_error > 1e-6 and sos_err > 1e-7, (sos_err, c.sos_rel_error)
    z, p, k = discrete_zpk(Qd)
    zpk_err = np.max(np.abs(_zpk_response(z, p, k, w, Qd.dt) - ref)) / scale
    assert zpk_err < zpk_tol, zpk_err
    assert _gain_of(qs.lti.zpk_string(Qd)) == pytest.approx(k, rel=1e-3)
    direct_err = np.max(np.abs(_direct_response(c, w) - ref)) / scale
    # the direct form is Q where it claims to be, and says so where it is not
    if c.direct_form_rel_error <= 1e-6:
        assert direct_err < 1e-5, direct_err
    return c


@pytest.mark.parametrize("num,den", [
    ([0.00255996, 0.00236304], [1.0, -1.7030563, 0.72274828]),   # the paper's Q in z at Ts = 0.05 s, r = 1
    ([3.0], [1.0, -0.2, 0.01]),                                    # r = 2, no zeros
    ([0.5], [1.0, -2.4, 1.91, -0.504]),                            # r = 3, odd order
    ([1.0, 0.3], [1.0, -1.2, 0.5, -0.1, 0.02]),                    # r = 3, complex poles
])
def test_strictly_proper_q_sections_are_q_not_z_times_q(num, den):
    Qd = ct.ss(ct.tf(num, den, TS))
    c = _every_form(Qd)
    r = len(den) - len(num)
    leading = [row[0] for row in c.sos.sections]
    # the cascade carries the relative degree: b0 = 0 in as many places as z⁻¹ factors are needed
    assert sum(1 for row in c.sos.sections for x in row[:3] if x == 0.0) >= r
    assert 0.0 in leading
    assert c.b[:r] == (0.0,) * r


def test_biproper_q_every_form():
    Qd = ct.ss(ct.tf([2.0, -1.0, 0.3], [1.0, -0.5, 0.06], TS))
    c = _every_form(Qd)
    assert c.b[0] != 0.0


def test_pole_at_z_equal_one():
    """An integrating Q (a pole on the unit circle) has no finite peak gain: its section is normalized
    by its numerator's peak, and every form is still Q (away from the pole itself)."""
    Qd = ct.ss(ct.tf([0.01, 0.005], [1.0, -1.3, 0.3], TS))  # poles 1 and 0.3
    assert np.min(np.abs(np.linalg.eigvals(Qd.A) - 1.0)) < 1e-12
    _every_form(Qd, w=np.logspace(0, np.log10(0.9 * np.pi / TS), 400))


def test_poles_within_1e_5_of_z_equal_one():
    """``design --margin 0.999 --method convex``: eight poles within 1e-5 of z = 1. Its zeros, poles
    and gain are Q; its sections (coefficients rounded to double) are 1e-5 off and say so."""
    plant, gains = qs.presets.paper_case1()
    fd = qs.factorize(plant, gains, Ts=TS)
    R = qs.deviation(fd, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3))
    d = qs.synthesize(qs.DesignProblem(fd, R, margin=0.999), "convex")
    assert np.max(np.abs(np.linalg.eigvals(d.Q.A))) > 1 - 1e-5
    c = _every_form(d.Q, zpk_tol=1e-8, clustered=True)
    assert c.direct_form_rel_error > 1e-6


def test_paper_design_in_z_at_a_slow_period():
    """The default method designs in z: at Ts = 0.05 s its Q is strictly proper, and the sections
    written by ``qsynth design`` are that Q (they were z·Q, off by e^{jωTs})."""
    plant, gains = qs.presets.paper_case1()
    fd = qs.factorize(plant, gains, Ts=0.05)
    d = qs.synthesize(qs.DesignProblem(fd, qs.deviation(fd, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3))), "paper")
    assert abs(float(d.Q.D[0, 0])) == 0.0 and d.order >= 1
    w = np.logspace(-2, np.log10(0.9 * np.pi / 0.05), 400)
    _every_form(d.Q, w=w)


@pytest.fixture(scope="module")
def convex32():
    plant, gains = qs.presets.paper_case1()
    fd = qs.factorize(plant, gains, Ts=TS)
    R = qs.deviation(fd, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3))
    return qs.synthesize(qs.DesignProblem(fd, R), "convex", order=32)


def test_high_order_convex_q(convex32):
    d = convex32
    assert d.order >= 24 and d.Q.dt == TS
    c = _every_form(d.Q, sos_tol=1e-7, zpk_tol=1e-5)
    assert len(c.sos.sections) == (d.order + 1) // 2


def test_high_order_strictly_proper_q(convex32):
    """The same order-32 Q delayed by two samples: the sections hold the two z⁻¹ factors."""
    Qd = ct.ss(convex32.Q * ct.ss(ct.tf([1.0], [1.0, 0.0, 0.0], TS)))
    _every_form(Qd, sos_tol=1e-7, zpk_tol=1e-5)
