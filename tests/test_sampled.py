"""The sampled-data foundation: the exact sampled plant, discrete factors, exact discrete R, the
controller running them, and R against the simulated robot."""

import functools
from fractions import Fraction

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import qsynth as qs
from qsynth.core.lti import DEFAULT_TS, freqresp, log_grid
from qsynth.core.sampled import sample_plant, split_delay

TS = DEFAULT_TS
#: solve_ivp (DOP853, rtol 1e-11, atol 1e-13 on states of size ~1) integrates each held
#: piece to ~1e-11; over 60 samples the relative gap to an exact discretization stays below
#: 1e-8, four decades above the integrator's error and far below any modelling error
#: (a 1 µs error in the delay shows as 4e-4 here, measured).
SIM_TOL = 1e-8


def held_delayed_response(P, u, Ts, delay):
    """Samples y(k Ts) of the continuous plant driven by the staircase u held over each
    period and delayed by ``delay``: an independent route (numerical ODE solution)."""
    G = ct.ss(P)
    A, B, C, D = G.A, G.B, G.C, G.D
    K = len(u)
    frac = delay - np.floor(delay / Ts + 1e-9) * Ts  # where the held input switches inside a period

    def held(t):  # u(t − delay), with u = 0 before 0
        j = int(np.floor((t - delay) / Ts + 1e-9))
        return u[j] if 0 <= j < K else 0.0

    x = np.zeros(A.shape[0])
    y = []
    for k in range(K):
        t0 = k * Ts
        y.append(float((C @ x)[0] + D[0, 0] * held(t0 + 1e-12 * Ts)))
        cuts = [t0, t0 + frac, t0 + Ts] if frac > 1e-9 * Ts else [t0, t0 + Ts]
        for a, b in zip(cuts[:-1], cuts[1:]):
            v = held(0.5 * (a + b))
            sol = solve_ivp(lambda t, s: A @ s + B[:, 0] * v, (a, b), x, method="DOP853", rtol=1e-11, atol=1e-13)
            x = sol.y[:, -1]
    return np.array(y)


def joint():
    return qs.presets.paper_plant()


@pytest.mark.parametrize("delay", [0.0, 0.3 * TS, 1.2e-3, 2.0e-3, 0.6e-3])
@pytest.mark.parametrize("c", [0, 1])
def test_sampled_plant_matches_a_time_simulation(delay, c):
    P = joint().tf * ct.tf([3000.0**2], [1.0, 2 * 0.05 * 3000.0, 3000.0**2])  # integrator + a mode
    rng = np.random.default_rng(1)
    u = rng.standard_normal(60)
    y_ref = held_delayed_response(P, np.r_[np.zeros(c), u][: len(u)], TS, delay)
    Pd = sample_plant(P, TS, delay, computation_delay=c)
    assert Pd.dt == TS
    y = np.ravel(ct.forced_response(Pd, T=np.arange(len(u)) * TS, U=u).outputs)
    assert np.max(np.abs(y - y_ref)) <= SIM_TOL * np.max(np.abs(y_ref))


def test_whole_sample_delay_matches_python_controls_zoh():
    P = joint().tf
    Pd = sample_plant(P, TS, delay=3 * TS, computation_delay=1)
    ref = ct.sample_system(ct.ss(P), TS, "zoh") * ct.tf([1.0], [1.0, 0, 0, 0, 0], TS)  # z^-4
    w = log_grid(1.0, Ts=TS, n=400)
    assert np.max(np.abs(freqresp(Pd, w) / freqresp(ct.ss(ref), w) - 1)) < 1e-10


def test_the_integrator_maps_to_z_equal_one():
    Pd = sample_plant(joint().tf, TS, delay=0.7e-3)
    p = np.linalg.eigvals(Pd.A)
    assert np.min(np.abs(p - 1.0)) < 1e-12
    assert np.sum(np.abs(p) > 1e-12) == 2  # 1 and e^{−B Ts/J}; the rest are delay states at 0


def test_split_delay():
    assert split_delay(3 * TS, TS) == (3, 0.0)
    l, m = split_delay(1.2e-3 + 0.1e-3, TS)
    assert l == 3 and m == pytest.approx(0.1e-3, abs=1e-15)
    with pytest.raises(qs.DataError, match="delay = -1"):
        split_delay(-1.0, TS)
    with pytest.raises(qs.DataError, match="computation_delay = 0.5"):
        sample_plant(joint().tf, TS, computation_delay=0.5)


# -- exact discrete R -------------------------------------------------------------------

#: R against the formula (D P̃_d − N)/(Y + X P̃_d) evaluated block by block, relative to the
#: formula's own scale (|D P̃_d| + |N|)/|Y + X P̃_d| (the size of the terms that cancel in it).
#: Measured ≤ 2.4e-10 on (1 rad/s, π/Ts] (the 3000 rad/s mode; ≤ 6e-11 without it); a
#: tolerance-based minimal realization of the loop was measured at 1.2e-6.
R_TOL = 1e-9
HELD_OUT = [
    dict(inertia=0.55, damping=2.0, delay=1.2e-3),
    dict(inertia=1.6, damping=1.2, delay=0.6e-3),
    dict(inertia=0.5, damping=1.0, delay=2.0e-3, resonance=(3000.0, 0.02)),
]


@pytest.fixture(scope="module")
def case1_discrete():
    plant, gains = qs.presets.paper_case1()
    return plant, qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=TS)


@pytest.mark.parametrize("case", HELD_OUT, ids=lambda c: f"J{c['inertia']}-B{c['damping']}-d{c['delay']}")
def test_discrete_r_is_exact_and_stable(case1_discrete, case):
    plant, f = case1_discrete
    pp = qs.perturbed_plant(plant, **case)
    R = qs.deviation(f, pp)  # no Padé order: the delay is exact in z
    assert isinstance(R, ct.StateSpace) and R.dt == TS and qs.lti.is_stable(R)
    assert qs.lti.minreal(R, 1e-8).nstates == R.nstates  # minimal: nothing left to remove
    w = log_grid(1.0, Ts=TS, n=2000)
    P = freqresp(sample_plant(pp.tf, TS, pp.delay, computation_delay=1), w)
    N, D, X, Y = (freqresp(g, w) for g in (f.N, f.D, f.X, f.Y))
    ref = (D * P - N) / (Y + X * P)
    scale = (np.abs(D * P) + np.abs(N)) / np.abs(Y + X * P)
    assert np.max(np.abs(freqresp(R, w) - ref) / scale) < R_TOL


def _solve_exact(M: list) -> list:
    """The solution of the square system ``M`` (rows of Fractions, the right-hand side last) by
    Gaussian elimination in exact rational arithmetic."""
    n = len(M)
    M = [row[:] for row in M]
    for k in range(n):
        p = next(i for i in range(k, n) if M[i][k] != 0)
        M[k], M[p] = M[p], M[k]
        for i in range(k + 1, n):
            if M[i][k] != 0:
                f = M[i][k] / M[k][k]
                M[i] = [a - f * b for a, b in zip(M[i], M[k])]
    x = [Fraction(0)] * n
    for k in range(n - 1, -1, -1):
        x[k] = (M[k][n] - sum(M[k][j] * x[j] for j in range(k + 1, n))) / M[k][k]
    return x


def exact_response(G: ct.StateSpace, omega: float) -> complex:
    """``C (zI − A)⁻¹ B + D`` of the realization's floating-point entries, evaluated exactly (rational
    arithmetic) at the point ``z = ((1 − t²) + 2jt)/(1 + t²)`` of the unit circle, t = tan(ω Ts/2)
    rounded to a double (z = e^{jωTs} to rounding; z = 1 exactly at ω = 0)."""
    A, B, C, D = (np.asarray(M, float) for M in (G.A, G.B, G.C, G.D))
    n = A.shape[0]
    t = Fraction(float(np.tan(omega * G.dt / 2)))
    a, b = (1 - t * t) / (1 + t * t), 2 * t / (1 + t * t)
    F = [[Fraction(float(v)) for v in row] for row in A]
    eye = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    # (zI − A) x = B with x = x_r + j x_i, as the real system of twice the size
    M = [[a * eye[i][j] - F[i][j] for j in range(n)] + [-b * eye[i][j] for j in range(n)] + [Fraction(float(B[i, 0]))]
         for i in range(n)]
    M += [[b * eye[i][j] for j in range(n)] + [a * eye[i][j] - F[i][j] for j in range(n)] + [Fraction(0)] for i in range(n)]
    x = _solve_exact(M)
    c = [Fraction(float(v)) for v in C[0]]
    re = sum(ci * xi for ci, xi in zip(c, x[:n])) + Fraction(float(D[0, 0]))
    im = sum(ci * xi for ci, xi in zip(c, x[n:]))
    return complex(float(re), float(im))


def rounding_condition(G: ct.StateSpace, omega: float) -> float:
    """κ(z) = |ℓ|ᵀ|A||x| + |ℓ|ᵀ|B| + |C||x| + |D| at z = e^{jωTs}, x = (zI − A)⁻¹B, ℓᵀ = C (zI − A)⁻¹:
    to first order, relative errors of at most δ in every entry of A, B, C, D move
    R(z) = C (zI − A)⁻¹ B + D by at most δ·κ(z)."""
    A, B, C, D = (np.asarray(M, float) for M in (G.A, G.B, G.C, G.D))
    zI_A = np.exp(1j * omega * G.dt) * np.eye(A.shape[0]) - A
    x = np.abs(np.linalg.solve(zI_A, B))
    l = np.abs(np.linalg.solve(zI_A.T, C.T))
    return float((l.T @ np.abs(A) @ x + l.T @ np.abs(B) + np.abs(C) @ x)[0, 0] + abs(D[0, 0]))


def test_nominal_plant_gives_zero_r(case1_discrete):
    """D P_d − N = 0 exactly for the nominal plant, so R is zero to the rounding of its realization.

    The realization's entries come from a few floating-point operations each (sampling, the
    integrator feedback, the β row, the interconnection), so each carries a relative error of a
    few eps; to first order that moves R(z) by eps·κ(z) per eps of relative error in every entry
    (:func:`rounding_condition`). The claim is therefore |R(z)| ≤ n·eps·κ(z) (n = 7 states), with R
    evaluated exactly (:func:`exact_response`) so that the evaluation adds nothing. κ peaks at
    z = 1 (9e5: closed-loop poles 1.6e-3 from 1, and D(1) = 0 realized as the cancellation k − k,
    k = 453, on the plant's integrator state); measured |R| ≤ 1.7 eps·κ on the circle and
    0.05 eps·κ at z = 1, where R = 1.1e-11. ``qs.hinf_norm`` of this zero realization returns the
    rounding of SLICOT's evaluation at z = 1, which depends on the BLAS kernels (2.2e-9 and 2.7e-10
    measured on two machines): its orthogonal reductions are normwise backward stable, and normwise
    the realization's condition at z = 1 is ‖C (I − A)⁻¹‖ ‖A‖ ‖(I − A)⁻¹ B‖ ≈ 2e13, which bounds
    nothing useful.
    """
    plant, f = case1_discrete
    R = qs.deviation(f, plant)
    eps = np.finfo(float).eps
    for w in np.r_[0.0, log_grid(1e-2, Ts=TS, n=40)]:
        assert abs(exact_response(R, w)) <= R.nstates * eps * rounding_condition(R, w), f"ω = {w:.4g} rad/s"


def test_destabilized_sampled_loop_is_named(case1_discrete):
    plant, f = case1_discrete
    pp = qs.perturbed_plant(plant, inertia=0.02, damping=0.02, delay=10e-3)
    with pytest.raises(qs.GainsError, match=r"J×0.02.*delay 10 ms.*pole at z = .*\|z\| = 1\.00"):
        qs.deviation(f, pp)


def test_discrete_perturbed_plant_must_share_ts(case1_discrete):
    plant, f = case1_discrete
    with pytest.raises(qs.DataError, match=r"dt = 0.001.*Ts = 0.0004"):
        qs.deviation(f, ct.sample_system(plant.tf, 1e-3, "zoh"))


# -- the controller runs the discrete factors exactly -------------------------------------

def discrete_lowpass(wc, gain=1.0, Ts=TS):
    """gain·(1 − a)/(z − a), a = e^{−wc Ts}: a stable discrete Q for the tests."""
    a = np.exp(-wc * Ts)
    return ct.tf([gain * (1 - a)], [1.0, -a], Ts)


def close_sampled(controller, Pd):
    """Controller [r, q] → [u, ξ, β] closed around the discrete plant u → q (own interconnection)."""
    C = controller.as_statespace()
    Cs = ct.ss(C.A, C.B, C.C, C.D, TS, inputs=["r", "q"], outputs=["u", "xi", "beta"], name="C")
    Gs = ct.ss(Pd.A, Pd.B, Pd.C, Pd.D, TS, inputs="u", outputs="q", name="G")
    return ct.interconnect([Cs, Gs], inplist=["r"], outlist=["q", "u", "xi", "beta"], check_unused=False)


def test_controller_blocks_are_the_designed_ones(case1_discrete):
    _, f = case1_discrete
    Q = discrete_lowpass(100.0, 0.25)
    c = qs.TwoDOFController.from_factors(f, Q)
    assert c.Ts == TS and c.method == "exact"
    for name, G in (("N", f.N), ("D", f.D), ("Yinv", qs.lti.ss_inverse(f.Y))):
        blk = c.blocks[name]
        assert blk.method == "exact"
        assert np.array_equal(blk.A, G.A) and np.array_equal(blk.B, G.B) and np.array_equal(blk.C, G.C)
    w = log_grid(1.0, Ts=TS, n=400)
    z = np.exp(1j * w * TS)
    for name, co in c.coefficients().items():
        H = np.polyval(co.b[::-1], 1 / z) / np.polyval(co.a[::-1], 1 / z)
        G = freqresp(c.blocks[name].statespace(TS), w)
        # Relative to the block's peak on the band: N's sampling zero near z = −1 makes |N|
        # 3e-10 at Nyquist, where a relative error says nothing about the coefficients. tf
        # conversion measured 2.7e-12 of the peak here (1.2e-10 with a 1.5-sample delay); 1e-9 catches any
        # wrong coefficient.
        assert np.max(np.abs(H - G)) < 1e-9 * np.max(np.abs(G)), name
    assert np.array_equal(c.coefficients()["Q"].a, [1.0, -np.exp(-100.0 * TS)])


def test_beta_vanishes_on_the_nominal_sampled_plant(case1_discrete):
    plant, f = case1_discrete
    c = qs.TwoDOFController.from_factors(f, discrete_lowpass(200.0, 0.25))
    loop = close_sampled(c, sample_plant(plant.tf, TS, 0.0, computation_delay=1))
    w = log_grid(1.0, Ts=TS, n=400)
    beta = freqresp(ct.ss(loop.A, loop.B, loop.C[[3]], loop.D[[3]], TS), w)
    q = freqresp(ct.ss(loop.A, loop.B, loop.C[[0]], loop.D[[0]], TS), w)
    # β = D q − N u is an exact identity of the sampled loop: only rounding is left
    # (|D q| and |N u| are ≤ ~1 on this band).
    assert np.max(np.abs(beta)) < 1e-10
    # r → q is the PID's own sampled tracking N U⁻¹ (the feedforward K = U⁻¹).
    assert np.max(np.abs(q - freqresp(f.N * f.Uinv, w))) < 1e-9


def test_controller_rejects_a_mismatched_q_or_ts(case1_discrete):
    _, f = case1_discrete
    with pytest.raises(qs.DesignError, match=r"continuous.*Ts = 0.0004"):
        qs.TwoDOFController.from_factors(f, ct.tf([0.25], [0.01, 1.0]))
    with pytest.raises(qs.DesignError, match=r"dt = 0.001.*Ts = 0.0004"):
        qs.TwoDOFController.from_factors(f, discrete_lowpass(100.0, Ts=1e-3))
    with pytest.raises(qs.DesignError, match=r"Ts = 0.001 s differs.*Ts = 0.0004"):
        qs.TwoDOFController.from_factors(f, None, Ts=1e-3)
    with pytest.raises(qs.UnstableError, match=r"z = 1\.1"):
        qs.TwoDOFController.from_factors(f, ct.tf([1.0], [1.0, -1.1], TS))


# -- the sampled closed loop by an independent route ----------------------------------------

def lifted_sampled_plant(P, Ts, delay, K):
    """z⁻¹ · ZOH{P e^{−s·delay}} by another route: python-control's ZOH at the fine period
    h = Ts/K (delay = j·h exactly, as j fine shift states), lifted to Ts by holding the input
    over K fine steps (A_L = A_h^K, B_L = Σ_i A_h^i B_h), then one sample of computation
    delay. No modified z-transform involved."""
    h = Ts / K
    j = int(round(delay / h))
    assert abs(j * h - delay) < 1e-15  # test set-up, not user input
    G = ct.ss(ct.sample_system(ct.ss(P), h, "zoh"))
    if j:
        G = ct.ss(G * ct.tf([1.0], [1.0] + [0.0] * j, h))
    AL = np.linalg.matrix_power(G.A, K)
    BL = sum(np.linalg.matrix_power(G.A, i) @ G.B for i in range(K))
    return ct.ss(ct.ss(AL, BL, G.C, G.D, Ts) * ct.tf([1.0], [1.0, 0.0], Ts))


#: (perturbed plant, fine-grid factor K with delay a multiple of Ts/K)
LOOP_CASES = [
    (dict(inertia=0.55, damping=2.0, delay=1.2e-3), 1),
    (dict(inertia=1.6, damping=1.2, delay=0.6e-3), 2),
    (dict(inertia=0.5, damping=1.0, delay=2.0e-3, resonance=(3000.0, 0.02)), 1),
    (dict(inertia=0.5, damping=1.0, delay=0.5e-3), 4),
]


def loop_poles(f, Q, Pd):
    L = close_sampled(qs.TwoDOFController.from_factors(f, Q), Pd)
    return np.linalg.eigvals(L.A)


@pytest.mark.parametrize("case,K", LOOP_CASES, ids=lambda c: str(c))
@pytest.mark.parametrize("wc", [100.0, 1000.0])
def test_small_gain_certificate_implies_a_stable_sampled_loop(case1_discrete, case, K, wc):
    plant, f = case1_discrete
    pp = qs.perturbed_plant(plant, **case)
    Pl = lifted_sampled_plant(pp.tf, TS, pp.delay, K)
    w = log_grid(1.0, Ts=TS, n=400)
    # The two sampled plants agree (relative; both carry the pole z = 1 exactly).
    assert np.max(np.abs(freqresp(Pl, w) / freqresp(sample_plant(pp.tf, TS, pp.delay), w) - 1)) < 1e-8
    R = qs.deviation(f, pp)
    # Q: a low-pass whose gain puts ‖RQ‖∞ at 0.9, certified (exact discrete H∞).
    g = 0.9 / qs.hinf_norm(R * ct.ss(discrete_lowpass(wc))).value
    Q = discrete_lowpass(wc, g)
    assert qs.hinf_norm(R * ct.ss(Q)).value == pytest.approx(0.9, rel=1e-9)
    p = loop_poles(f, Q, Pl)
    assert np.max(np.abs(p)) < 1.0, f"certified loop has a pole at |z| = {np.max(np.abs(p)):.6f}"


def test_a_clearly_unstable_sampled_loop_is_not_certified(case1_discrete):
    plant, f = case1_discrete
    pp = qs.perturbed_plant(plant, inertia=0.55, damping=2.0, delay=1.2e-3)
    R = qs.deviation(f, pp)
    Q = discrete_lowpass(1000.0, 10 / qs.hinf_norm(R * ct.ss(discrete_lowpass(1000.0))).value)
    p = loop_poles(f, Q, lifted_sampled_plant(pp.tf, TS, pp.delay, 1))
    assert np.max(np.abs(p)) > 1.1  # measured 1.19: far outside, not a rounding question
    assert qs.hinf_norm(R * ct.ss(Q)).value > 1.0  # and the small-gain test refuses it


# -- R of the design against β/ξ on the simulated robot --------------------------------------

#: R of the design within 2 % in magnitude and 2° in phase of β/ξ measured on the
#: simulated robot (a linear joint), from 10 rad/s to 0.9 × Nyquist.
ROBOT_MAG_TOL, ROBOT_PHASE_TOL_DEG = 0.02, 2.0
#: Multisine period [samples]: 2.5 s, lines every 2.513 rad/s, the 4th at 10.05 rad/s. The
#: first period is discarded: the slowest closed-loop pole (|z| = 0.9984, 625 samples) has
#: decayed by e⁻¹⁰ after it.
ID_PERIOD = 6250


@functools.lru_cache(maxsize=1)
def robot_identified_r():
    """Identify β/ξ on the linear robot (gravity and Coulomb friction off, joint 3 alone, a
    3 kg payload the drive was not commissioned with, no quantization or saturation) with a
    periodic multisine on every line from 10 rad/s to 0.9·π/Ts.

    Returns the line frequencies, the estimate there, the discrete factors, and the true
    continuous joint-3 plant."""
    from dataclasses import replace

    from qsynth.models.deviation_estimate import estimate_deviation
    from qsynth.models.excitation import multisine_lines
    from qsynth.jobs.experiments import OffsetController, RobotSetup
    from qsynth.robot.model import nominal_joint_plant
    from qsynth.robot.params import paper_robot
    from qsynth.robot.sampled_loop import ClosedLoop

    p0 = paper_robot(payload_mass=3.0)
    params = replace(p0, gravity=0.0, joints=tuple(replace(j, coulomb=0.0) for j in p0.joints))
    setup = RobotSetup(params=params)
    f = qs.factorize(setup.plant(3), setup.joint_gains(3), tau=setup.tau, Ts=setup.Ts)
    true = qs.JointPlant(*nominal_joint_plant(params, 3, setup.config))
    w0 = 2 * np.pi / (ID_PERIOD * setup.Ts)
    h = np.arange(int(np.ceil(10.0 / w0)), int(0.9 * np.pi / setup.Ts / w0) + 1)
    reps = 3
    r3 = setup.config[2] + np.tile(multisine_lines(ID_PERIOD, h, amplitude=0.02, seed=0), reps)
    ctrl = OffsetController(qs.TwoDOFController.from_factors(f, None), setup.config[2])
    run = ClosedLoop(params, {3: ctrl}, n_samples=ID_PERIOD * reps, quantize=False, saturate=False).run(
        r={3: r3}, x0=setup.x0())
    assert run.stable
    fd = estimate_deviation(run.xi[ID_PERIOD:, 2], run.beta[ID_PERIOD:, 2], setup.Ts, nperseg=ID_PERIOD,
                            window="boxcar", noverlap=0, detrend=False)
    k = np.searchsorted(fd.omega, h * w0 * (1 - 1e-9))
    return fd.omega[k], fd.values[k], f, true


def robot_r_check(computation_delay=1):
    """β/ξ on the robot against the design's R (or R with another timing model, to show what
    the check discriminates): frequencies, relative magnitude error, phase error [°]."""
    from qsynth.models.plant_deviation import deviation_response

    w, est, f, true = robot_identified_r()
    if computation_delay == 1:
        truth = freqresp(qs.deviation(f, true), w)
    else:
        truth = deviation_response(f, freqresp(sample_plant(true.tf, TS, 0.0, computation_delay), w), w)
    mag = np.abs(np.abs(est) / np.abs(truth) - 1)
    phase = np.degrees(np.abs(np.angle(est / truth)))
    return w, mag, phase


def test_design_r_matches_beta_over_xi_on_the_robot():
    w, mag, phase = robot_r_check()
    assert w[0] >= 10.0 and w[-1] >= 0.9 * np.pi / TS * (1 - 1e-3) and w.size > 1000
    assert mag.max() < ROBOT_MAG_TOL and phase.max() < ROBOT_PHASE_TOL_DEG


def test_robot_check_sees_the_computation_delay():
    """The simulator applies u_k from t_{k+1}: a model without the z⁻¹ fails the same check."""
    _, mag, phase = robot_r_check(computation_delay=0)
    assert mag.max() > ROBOT_MAG_TOL and phase.max() > ROBOT_PHASE_TOL_DEG


# -- a z-domain rational fit of the identified R ---------------------------------------------

def test_z_fit_recovers_a_discrete_system_up_to_nyquist():
    from qsynth.core.frequency_data import FrequencyData

    G = ct.ss(ct.sample_system(ct.tf([2.0e7], [1.0, 60.0, 9.0e6]) * ct.tf([200.0, 1e4], [1.0, 200.0]), TS, "zoh"))
    w = log_grid(1.0, Ts=TS, n=400)
    fit = qs.fit_rational(FrequencyData(w, freqresp(G, w), None, "G"), 3, Ts=TS)
    assert fit.model.dt == TS and qs.lti.is_stable(fit.model)
    # Exact data of an order-3 system: vector fitting converges to it (measured 4e-14).
    assert fit.rel_error < 1e-10
    with pytest.raises(qs.DataError, match=r"above the Nyquist frequency"):
        qs.fit_rational(FrequencyData(np.r_[w, 1e4], np.r_[freqresp(G, w), 1.0], None, ""), 3, Ts=TS)


def test_z_fit_of_the_robot_r_holds_to_nyquist():
    from qsynth.core.frequency_data import FrequencyData

    w, est, f, true = robot_identified_r()
    R = freqresp(qs.deviation(f, true), w)
    fz = qs.fit_rational(FrequencyData(w, est, None, "R robot"), 5, Ts=TS)
    fs = qs.fit_rational(FrequencyData(w, est, None, "R robot"), 5)
    assert fz.model.dt == TS and qs.lti.is_stable(fz.model)
    # Same 2 % as the identification check; measured 0.10 % against R for the z model and
    # 8.7 % for the continuous model of the same order on the same band.
    err_z = np.max(np.abs(freqresp(fz.model, w) / R - 1))
    err_s = np.max(np.abs(freqresp(fs.model, w) / R - 1))
    assert err_z < ROBOT_MAG_TOL < err_s


def test_robot_setup_runs_a_discrete_q_on_the_sampled_factors():
    from qsynth.jobs.experiments import RobotSetup, step_disturbance

    setup = RobotSetup()
    f = setup.sampled_factors(3)
    assert f.Ts == setup.Ts
    Q = discrete_lowpass(100.0, 1.0) * ct.tf([f.q_min_response([1.0])[0].real], [1.0], TS)  # ≈ Q_min(0) low-passed
    c = setup.controller(3, Q)
    assert c.inner.method == "exact" and c.inner.factors is f
    out = step_disturbance(setup, {"pid": (None, None), "dob": (Q, None)}, n_samples=1500)
    pid, dob = out["pid"][1], out["dob"][1]
    # The disturbance observer with Q(1) ≈ Q_min(1) is the DOB's integral action:
    # it must beat the plain PID on the step disturbance by a wide margin.
    assert pid.stable and dob.stable and dob.iae < 0.5 * pid.iae


def test_closed_loop_samples_a_delayed_plant_exactly(case1_discrete):
    """qs.closed_loop on discrete factors and a PerturbedPlant: the sampled loop with the exact
    delay; its poles against the independent lifted route, stable and unstable."""
    plant, f = case1_discrete
    pp = qs.perturbed_plant(plant, inertia=0.55, damping=2.0, delay=1.2e-3)
    R = qs.deviation(f, pp)
    n1 = qs.hinf_norm(R * ct.ss(discrete_lowpass(1000.0))).value
    for target, stable in ((0.9, True), (10.0, False)):
        Q = discrete_lowpass(1000.0, target / n1)
        loop = qs.closed_loop(f, Q, pp)
        ref = loop_poles(f, Q, lifted_sampled_plant(pp.tf, TS, pp.delay, 1))
        assert loop.discrete and loop.stable is stable
        # Same largest pole modulus by both routes (their realizations differ by stable,
        # cancelled modes only); 1e-9 is rounding on |z| ≈ 1.
        assert np.max(np.abs(loop.poles)) == pytest.approx(np.max(np.abs(ref)), abs=1e-9)


def test_deviation_reads_frequency_data_as_the_sampled_plant(case1_discrete):
    from qsynth.core.frequency_data import FrequencyData

    plant, f = case1_discrete
    pp = qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3)
    w = log_grid(1.0, Ts=TS, n=300)
    Pd = freqresp(sample_plant(pp.tf, TS, pp.delay), w)
    fd = qs.deviation(f, FrequencyData(w, Pd, None, "P̃_d"))
    # Formula on data against the rational R: measured 4e-10 relative for this case (R_TOL's
    # figures); 1e-8 catches a wrong reading of the data (e.g. without the z⁻¹: O(1)).
    assert np.max(np.abs(fd.values / freqresp(qs.deviation(f, pp), w) - 1)) < 1e-8


def test_sampled_identification_gives_the_discrete_r_and_a_z_fit():
    """identify(..., sampled=True) on the linear joint (gravity and Coulomb friction off, quantization on,
    plus a 3 kg payload: without one the sampled factors match the linear joint exactly, R = 0
    and β is quantization noise): β/ξ is the discrete R of the sampled factors, fit in z."""
    from dataclasses import replace

    from qsynth.jobs.experiments import RobotSetup, identify
    from qsynth.robot.model import nominal_joint_plant
    from qsynth.robot.params import paper_robot

    p0 = paper_robot(payload_mass=3.0)
    setup = RobotSetup(params=replace(p0, gravity=0.0, joints=tuple(replace(j, coulomb=0.0) for j in p0.joints)))
    ident = identify(setup, joints=(3,), sampled=True)
    fd = ident.data[3]
    coherent = fd.coherence > 0.9
    assert coherent.sum() >= 10
    true = qs.JointPlant(*nominal_joint_plant(setup.params, 3, setup.config))
    truth = freqresp(qs.deviation(setup.sampled_factors(3), true), fd.omega[coherent])
    est = fd.values[coherent]
    # The identification tolerances of tests/test_identification.py (5 %, 5°) where coherence > 0.9,
    # against the discrete R of the factors the controller runs.
    assert np.max(np.abs(np.abs(est) / np.abs(truth) - 1)) < 0.05
    assert np.max(np.degrees(np.abs(np.angle(est / truth)))) < 5.0
    assert ident.fits[3].model.dt == setup.Ts and qs.lti.is_stable(ident.fits[3].model)
