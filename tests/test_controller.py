"""The discrete 2-DOF controller (paper Fig. 2/4, eq. 7–8) at Ts = 400 µs."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from qsynth.controller.twodof import BLOCK_ORDER, TwoDOFController
from qsynth.core.errors import DesignError, ImproperError, UnstableError
from qsynth.factors.continuous import factorize
from qsynth.core.lti import freqresp, log_grid
from qsynth.core.presets import TS, paper_case1, paper_case2, paper_pid_baseline

#: Largest |β| on the ZOH-driven nominal plant, relative to the peak of D q, for a 1 rad step
#: in r with Q = 0 (measured 1.2e-3: β_max = 4.6e-3 against max |D q| = 3.73).
NOMINAL_BETA_TOL = 2e-3
#: Discrete against continuous structure below Nyquist/10 (785 rad/s), relative to the
#: larger of |G| and 1 % of the entry's peak on the band. "With hold": the ZOH's half-sample
#: delay e^{−jωTs/2} is put on N in the continuous reference, leaving the O((ωTs)²) error of
#: Tustin; "without": the plain continuous structure, where that delay (ωTs/2 = 0.157 rad at
#: 785 rad/s) dominates the β entries.
FREQ_TOL_WITH_HOLD = 0.02
FREQ_TOL_WITHOUT_HOLD = 0.20
#: The step runs the lumped (balanced) delta realization, not the block formula it is read off:
#: the same input-output map, so on a record the two differ only by rounding, accumulated
#: through the observer's integrator (measured ~5e-12 on 1e5 samples; a wrong realization is
#: off by the signals' own size).
REALIZATION_ABS_TOL = 1e-9
#: The paper's case-1 Q (§5.3).
PAPER_Q1 = ct.ss(ct.tf([0.25], [0.01, 1.0]))


@pytest.fixture(scope="module")
def case1():
    plant, gains = paper_case1()
    return plant, factorize(plant, gains, tau=2e-3, tau_d=1e-3)


def _loop(ctrl, plant_d, r, d=None):
    """Python-stepped sampled loop: q_k = C x_p, controller step, plant ZOH update with u_k + d_k."""
    n = len(r)
    x = ctrl.initial_state()
    xp = np.zeros(plant_d.nstates)
    out = np.zeros((n, 4))
    for k in range(n):
        q = float((plant_d.C @ xp)[0])
        x, u, xi, beta = ctrl.step(x, r[k], q)
        xp = plant_d.A @ xp + plant_d.B[:, 0] * (u + (0.0 if d is None else d[k]))
        out[k] = (q, u, xi, beta)
    return out


def _continuous_structure(f, Q, w, hold_delay_Ts=0.0):
    """[r, q] → [u, ξ, β] of the continuous structure β = Dq − Nu, ξ = r − Qβ, u = Y⁻¹(ξ − Xq)."""
    N = freqresp(f.N, w) * np.exp(-0.5j * w * hold_delay_Ts)
    D, X, Y = freqresp(f.D, w), freqresp(f.X, w), freqresp(f.Y, w)
    Qw = freqresp(Q, w)
    Yinv = 1.0 / Y
    g = Yinv / (1.0 - Yinv * Qw * N)  # u = g (r − (Q D + X) q)
    u_r, u_q = g, -g * (Qw * D + X)
    b_r, b_q = -N * u_r, D - N * u_q
    x_r, x_q = 1.0 - Qw * b_r, -Qw * b_q
    return np.array([[u_r, u_q], [x_r, x_q], [b_r, b_q]])


def _discrete_response(ss, w, Ts):
    z = np.exp(1j * w * Ts)
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    I = np.eye(A.shape[0])
    return np.stack([C @ np.linalg.solve(zk * I - A, B) + D for zk in z], axis=-1)


def test_contract_shapes_and_types(case1):
    _, f = case1
    c = TwoDOFController.from_factors(f, PAPER_Q1)
    assert c.Ts == TS and isinstance(c.nx, int)
    x0 = c.initial_state()
    assert x0.shape == (c.nx,) and not x0.any()
    xn, u, xi, beta = c.step(x0, 1.0, 0.0)
    assert xn.shape == (c.nx,) and all(isinstance(v, float) for v in (u, xi, beta))
    F = c.casadi_function()
    assert F.name() == "ctrl" and F.n_in() == 3 and F.n_out() == 4
    assert F.size1_in(0) == c.nx and F.size1_out(0) == c.nx
    with pytest.raises(Exception):
        c.Ts = 1.0  # frozen


def test_step_and_casadi_agree_sample_for_sample(case1):
    _, f = case1
    c = TwoDOFController.from_factors(f, PAPER_Q1)
    F = c.casadi_function()
    rng = np.random.default_rng(1)
    n = 4000
    r, q = rng.normal(size=n), rng.normal(size=n)
    x, xs = c.initial_state(), c.initial_state()
    worst = 0.0
    for k in range(n):
        xn, u, xi, beta = c.step(x, r[k], q[k])
        yn, v, eta, gam = (np.asarray(a, dtype=float).ravel() for a in F(xs, r[k], q[k]))
        worst = max(worst, np.max(np.abs(xn - yn)), abs(u - v[0]), abs(xi - eta[0]), abs(beta - gam[0]))
        x, xs = xn, yn
    assert worst <= 1e-9 * max(1.0, np.max(np.abs(x)))


def test_q0_is_the_discretized_pid(case1):
    _, f = case1
    c = TwoDOFController.from_factors(f, None)
    Cd = ct.sample_system(ct.ss(f.controller), TS, method="tustin")
    rng = np.random.default_rng(2)
    n = 3000
    r, q = rng.normal(size=n), rng.normal(size=n)
    x = c.initial_state()
    u = np.empty(n)
    xi = np.empty(n)
    for k in range(n):
        x, u[k], xi[k], _ = c.step(x, r[k], q[k])
    u_ref = ct.forced_response(Cd, U=r - q).outputs
    assert np.max(np.abs(u - u_ref)) <= 1e-9 * np.max(np.abs(u_ref))
    assert np.array_equal(xi, r)  # ξ = r when Q = 0


@pytest.mark.parametrize("Q", [None, PAPER_Q1], ids=["Q=0", "Q=paper"])
def test_frequency_response_matches_continuous_structure(case1, Q):
    _, f = case1
    c = TwoDOFController.from_factors(f, Q)
    w = log_grid(0.1, 0.1 * np.pi / TS, 200)
    Gd = _discrete_response(c.as_statespace(), w, TS)
    Qc = 0.0 if Q is None else Q
    for delay, tol in ((TS, FREQ_TOL_WITH_HOLD), (0.0, FREQ_TOL_WITHOUT_HOLD)):
        Gc = _continuous_structure(f, Qc, w, delay)
        for i in range(3):
            for j in range(2):
                peak = np.max(np.abs(Gc[i, j]))
                if peak == 0:
                    assert np.max(np.abs(Gd[i, j])) < 1e-12
                    continue
                scale = np.maximum(np.abs(Gc[i, j]), 0.01 * peak)
                err = np.max(np.abs(Gd[i, j] - Gc[i, j]) / scale)
                assert err <= tol, (i, j, delay, err)


def test_nominal_beta_is_small(case1):
    plant, f = case1
    c = TwoDOFController.from_factors(f, None)
    Pd = ct.sample_system(ct.ss(plant.tf), TS, "zoh")
    out = _loop(c, Pd, np.ones(5000))
    q, beta = out[:, 0], out[:, 3]
    Dq = ct.forced_response(c.blocks["D"].statespace(TS), U=q).outputs
    assert np.max(np.abs(beta)) <= NOMINAL_BETA_TOL * np.max(np.abs(Dq))
    assert abs(q[-1] - 1.0) < 1e-3  # the PID tracks the step
    # ... and it is small against the β a real deviation produces (inertia ×1.6, damping ×1.2).
    Pt = ct.sample_system(ct.ss(plant.scaled(1.6, 1.2).tf), TS, "zoh")
    beta_t = _loop(c, Pt, np.ones(5000))[:, 3]
    assert np.max(np.abs(beta)) <= 0.01 * np.max(np.abs(beta_t))


def test_disturbance_rejected_faster_with_paper_q(case1):
    plant, f = case1
    Pd = ct.sample_system(ct.ss(plant.tf), TS, "zoh")
    n = 5000  # 2 s
    r = np.zeros(n)
    d = np.where(np.arange(n) >= 250, 0.1, 0.0)  # step input disturbance of 0.1 at t = 0.1 s
    q0 = _loop(TwoDOFController.from_factors(f, None), Pd, r, d)[:, 0]
    q1 = _loop(TwoDOFController.from_factors(f, PAPER_Q1), Pd, r, d)[:, 0]
    iae0, iae1 = np.sum(np.abs(q0)) * TS, np.sum(np.abs(q1)) * TS
    assert iae1 < 0.5 * iae0
    assert np.max(np.abs(q1)) < np.max(np.abs(q0))
    # PID alone (Ki = 0) keeps the offset d/Kp; the observer (Q(0) ≈ Q_min(0)) removes almost all of it.
    assert abs(q0[-1] - 0.1 / 0.632) < 1e-3
    assert abs(q1[-1]) < 0.05 * abs(q0[-1])


def test_coefficients_reproduce_the_step(case1):
    """A DSP-style direct-form implementation from :meth:`coefficients` gives the same u, ξ, β."""
    _, f = case1
    c = TwoDOFController.from_factors(f, PAPER_Q1)
    co = c.coefficients()
    assert set(co) == set(BLOCK_ORDER) and all(v.a[0] == 1.0 for v in co.values())
    assert co["N"].b[0] == 0.0  # strictly proper: no algebraic loop

    class DF:
        def __init__(self, b, a):
            self.b, self.a = b, a
            self.v = np.zeros(b.size)
            self.y = np.zeros(a.size)

        def out(self, vk):
            self.v = np.roll(self.v, 1)
            self.v[0] = vk
            yk = self.b @ self.v - self.a[1:] @ self.y[:-1]
            self.y = np.roll(self.y, 1)
            self.y[0] = yk
            return yk

        def peek(self):  # output before the current input is known (valid when b[0] = 0)
            return self.b[1:] @ self.v[:-1] - self.a[1:] @ self.y[:-1]

    blk = {k: DF(v.b, v.a) for k, v in co.items()}
    rng = np.random.default_rng(3)
    x = c.initial_state()
    worst = 0.0
    for _ in range(2000):
        r, q = rng.normal(size=2)
        x, u, xi, beta = c.step(x, r, q)
        b_hat = blk["D"].out(q) - blk["N"].peek()
        xi_hat = r - blk["Q"].out(b_hat)
        u_hat = blk["Yinv"].out(xi_hat - blk["X"].out(q))
        blk["N"].out(u_hat)
        worst = max(worst, abs(u - u_hat), abs(xi - xi_hat), abs(beta - b_hat))
    assert worst < 1e-7


def test_general_factors_case2_runs(case1):
    plant, gains = paper_case2()
    f = factorize(plant, gains)
    c = TwoDOFController.from_factors(f, PAPER_Q1, method="tustin", prewarp_frequency=100.0)
    ss = c.as_statespace()
    assert ss.dt == TS and ss.nstates == c.nx


@pytest.mark.parametrize(
    "Q, err, word",
    [
        (ct.ss(ct.tf([1.0], [1.0, -1.0])), UnstableError, "pole at 1"),
        (ct.tf([1.0, 1.0], [1.0]), ImproperError, "relative degree -1"),
        (ct.tf([1.0, 0.0, 1.0], [1.0, 1.0]), ImproperError, "relative degree -1"),
    ],
)
def test_bad_q_raises_named_error(case1, Q, err, word):
    _, f = case1
    with pytest.raises(err, match=word):
        TwoDOFController.from_factors(f, Q)


@pytest.mark.parametrize("Ts", [0.0, -4e-4, float("nan"), float("inf"), "fast"])
def test_bad_sampling_period(case1, Ts):
    _, f = case1
    with pytest.raises(DesignError, match="Ts"):
        TwoDOFController.from_factors(f, None, Ts=Ts)


def test_bad_method_and_discrete_q(case1):
    _, f = case1
    with pytest.raises(DesignError, match="magic"):
        TwoDOFController.from_factors(f, None, method="magic")
    with pytest.raises(DesignError, match="dt"):
        TwoDOFController.from_factors(f, ct.ss([], [], [], [[0.1]], TS))


def _block_formula(ctrl, r, q, dtype=float):
    """The block structure run as written (paper eq. 7-8), every block its own state space:
    the reference the lumped realization in :meth:`TwoDOFController.step` must reproduce
    (``dtype=np.longdouble``: the same arithmetic in long double, returned as float)."""
    b = {k: ctrl.blocks[k] for k in BLOCK_ORDER}
    A = {k: np.asarray(v.A, dtype) for k, v in b.items()}
    B = {k: np.asarray(v.B, dtype)[:, 0] for k, v in b.items()}
    C = {k: np.asarray(v.C, dtype)[0] for k, v in b.items()}
    D = {k: dtype(v.D[0, 0]) for k, v in b.items()}
    x = {k: np.zeros(v.n, dtype) for k, v in b.items()}
    r, q = np.asarray(r, dtype), np.asarray(q, dtype)
    y = np.empty((len(r), 3), dtype)
    for k in range(len(r)):
        beta = C["D"] @ x["D"] + D["D"] * q[k] - C["N"] @ x["N"]
        xi = r[k] - (C["Q"] @ x["Q"] + D["Q"] * beta)
        e = xi - (C["X"] @ x["X"] + D["X"] * q[k])
        u = C["Yinv"] @ x["Yinv"] + D["Yinv"] * e
        v = {"N": u, "D": q[k], "Q": beta, "X": q[k], "Yinv": e}
        x = {n: A[n] @ x[n] + B[n] * v[n] for n in BLOCK_ORDER}
        y[k] = (u, xi, beta)
    return y.astype(float)


@pytest.mark.parametrize("which", ["paper Q1", "PID with Ki, Q = 0", "discrete factors"])
def test_step_is_the_block_formula(case1, which):
    """Over 1e5 samples of a closed-loop record the step and the block formula give the same u, ξ, β."""
    from qsynth.codegen.vectors import make_test_vectors

    plant, f = case1
    if which == "paper Q1":
        c = TwoDOFController.from_factors(f, PAPER_Q1)
    elif which == "PID with Ki, Q = 0":  # Ki > 0: Y⁻¹ has its own pole at z = 1
        _, g = paper_pid_baseline()
        c = TwoDOFController.from_factors(factorize(plant, g, tau=2e-3), 0.0)
    else:
        fd = factorize(plant, paper_case1()[1], tau=2e-3, tau_d=1e-3, Ts=TS)
        a = np.exp(-100.0 * TS)
        c = TwoDOFController.from_factors(fd, ct.tf([0.25 * (1 - a)], [1.0, -a], TS))
    vec = make_test_vectors(c, 100_000, seed=0)
    y = np.column_stack([vec["u"], vec["xi"], vec["beta"]])
    ref = _block_formula(c, vec["r"], vec["q"])
    err = np.max(np.abs(y - ref), axis=0)
    assert np.all(err <= REALIZATION_ABS_TOL), dict(zip(("u", "xi", "beta"), err))
    assert np.all(np.max(np.abs(ref), axis=0) > 1e3 * REALIZATION_ABS_TOL)  # the signals are not trivially small


@pytest.fixture(scope="module")
def observer_case():
    """The disturbance observer with integral action on sampled case 1 (Q = Y N⁻¹ F, F a 30 rad/s
    low pass): its near-cancelling modes make the balancing's Gramians ill-conditioned (eigenvalues
    7e-4 … 1.4e13) and the block formula in double drifts (8.7e-8 on β over 20 000 samples), so
    the reference here is the block formula in long double."""
    from qsynth.codegen.vectors import make_test_vectors
    from qsynth.synth.paper import paper_filter_discrete, qmin_discrete

    plant, gains = paper_case1()
    fd = factorize(plant, gains, tau=2e-3, tau_d=1e-3, Ts=TS)
    qmin = qmin_discrete(fd)
    rd = len(qmin.den[0][0]) - len(np.trim_zeros(np.asarray(qmin.num[0][0], float), "f"))
    F = paper_filter_discrete(30.0, [300.0 * (k + 1) for k in range(-rd)], fd.Ts)
    Q = ct.minreal(qmin * F, tol=1e-7, verbose=False)

    def error(ctrl):
        vec = make_test_vectors(ctrl, 20_000, seed=1)
        y = np.column_stack([vec["u"], vec["xi"], vec["beta"]])
        ref = _block_formula(ctrl, vec["r"], vec["q"], np.longdouble)
        return np.max(np.abs(y - ref), axis=0), np.max(np.abs(ref), axis=0)

    return fd, Q, error


def test_balancing_an_ill_conditioned_gramian_warns_nothing_and_is_exact(observer_case):
    """scipy's direct Lyapunov solve warns on these Gramians although its solution is accurate; the
    realization checks the residual instead, so a user building the controller sees no warning, and
    the step is the block formula (in long double) to 1e-9 (measured 3.9e-10 on β)."""
    import warnings

    fd, Q, error = observer_case
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ctrl = TwoDOFController.from_factors(fd, Q)
    err, size = error(ctrl)
    assert np.all(err <= REALIZATION_ABS_TOL), err
    assert np.all(size > 1e3 * REALIZATION_ABS_TOL)


def test_an_inaccurate_gramian_keeps_the_schur_coordinates(observer_case, monkeypatch):
    """With every Gramian taken as inaccurate the stable states stay in Schur coordinates: another
    realization of the same controller, less accurate (the Schur form couples the slow poles to the
    fast ones: measured 6.1e-7 on u, 4.5e-8 of its size, against 1e-10 balanced), not wrong (a wrong
    realization is off by the signals' own size)."""
    import qsynth.controller.realization as realization

    fd, Q, error = observer_case
    balanced = TwoDOFController.from_factors(fd, Q)
    monkeypatch.setattr(realization, "GRAMIAN_RESIDUAL_TOL", -1.0)
    schur = TwoDOFController.from_factors(fd, Q)
    assert not np.allclose(schur.as_statespace().A, balanced.as_statespace().A)
    err, size = error(schur)
    assert np.all(err <= 1e-6 * size), err / size
