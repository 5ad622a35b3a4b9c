"""Exact norms against closed forms and against their gridded versions."""

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import freqresp, grid_h2, grid_hinf, h2_norm, hinf_norm, log_grid

WN, ZETA = 30.0, 0.2
G2 = ct.tf([WN**2], [1.0, 2 * ZETA * WN, WN**2])
#: Closed forms for ω_n²/(s² + 2ζω_n s + ω_n²): peak 1/(2ζ√(1−ζ²)) at ω_n√(1−2ζ²); ‖G‖₂² = ω_n/(4ζ).
HINF_CLOSED = 1 / (2 * ZETA * np.sqrt(1 - ZETA**2))
WPEAK_CLOSED = WN * np.sqrt(1 - 2 * ZETA**2)
H2_CLOSED = np.sqrt(WN / (4 * ZETA))
EXACT_TOL = 1e-8
#: A 20 000-point log grid over 1e-3 … 1e6 rad/s: the trapezoid H2 misses the tail above
#: 1e6 (∝ 1/ω³) and its discretization error is O(Δ²); both far below 1e-4 here.
DENSE_GRID_TOL = 1e-4


def test_hinf_exact_matches_closed_form():
    h = hinf_norm(G2)
    assert abs(h.value - HINF_CLOSED) / HINF_CLOSED < EXACT_TOL
    assert abs(h.peak_frequency - WPEAK_CLOSED) / WPEAK_CLOSED < 1e-6


def test_h2_exact_matches_closed_form():
    assert abs(h2_norm(G2) - H2_CLOSED) / H2_CLOSED < EXACT_TOL


def test_gridded_norms_match_exact_on_a_dense_grid():
    w = log_grid(1e-3, 1e6, 20000)
    v = freqresp(G2, w)
    assert abs(grid_h2(v, w) - H2_CLOSED) / H2_CLOSED < DENSE_GRID_TOL
    assert abs(grid_hinf(v, w).value - HINF_CLOSED) / HINF_CLOSED < DENSE_GRID_TOL


def test_weighted_sensitivity_norm_exact_vs_grid(case1, perturbed):
    _, _, f = case1
    problem = qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=3), omega=log_grid(1e-3, 1e5, 8000))
    Q = ct.tf([0.25], [0.01, 1.0])
    exact, grid = problem.objective_exact(Q), problem.objective_grid(Q)
    # The tail above 1e5 rad/s of |W S|² ≈ (ω_w/ω)² adds ω_w²/1e5/π to J²: 3e-4 relative here.
    assert abs(exact - grid) / exact < 1e-3


def test_freqresp_modal_matches_python_control():
    G = ct.ss(ct.tf([1.0, 3.0, 2.0], [1.0, 5.0, 30.0, 40.0]))
    w = log_grid(1e-2, 1e3, 100)
    ref = np.array([G(1j * x) for x in w]).ravel()
    assert np.max(np.abs(freqresp(G, w) - ref)) < 1e-12


def test_freqresp_with_nearly_repeated_continuous_poles():
    """A fixed-order Q (reference problem delay-1.2ms, order 3) with a double real pole at its
    ceiling split by 7e-8 relative: poles −4860.47, −9990.00011, −9990.00077, eigenvector
    condition 2.2e7. The modal sum was 1.6e-6 off there (enough to move the design's objective
    by 5e-8); against a per-point solve with one step of iterative refinement."""
    A = np.array([[-4114.383588417905, -10991.309805805915, 6551.472295053583],
                  [362.0971001935289, -7835.105337997678, -1721.1138785486937],
                  [0.0, 3866.7630498854382, -12890.985969901516]])
    B = np.array([[-49.35223571473884], [-54.86261060334431], [68.22353543860554]])
    C = np.array([[0.0, 0.0, -12197.123400262215]])
    D = np.array([[38.69860063760417]])
    w = log_grid(1e-1, 1e5, 300)

    def solved(s):
        M = s * np.eye(3) - A
        x = np.linalg.solve(M, B)
        x = x + np.linalg.solve(M, B - M @ x)
        return complex((C @ x)[0, 0] + D[0, 0])

    assert np.linalg.cond(np.linalg.eig(A)[1]) > 1e7
    ref = np.array([solved(1j * x) for x in w])
    assert np.max(np.abs(freqresp(ct.ss(A, B, C, D), w) - ref) / np.abs(ref)) < 1e-11


def test_unstable_has_infinite_norms():
    G = ct.tf([1.0], [1.0, -1.0])
    assert hinf_norm(G).value == np.inf
    assert h2_norm(G) == np.inf


@pytest.mark.parametrize("kw", [dict(w_min=0.0, w_max=10.0), dict(w_min=1.0, w_max=0.5), dict(w_min=1.0, w_max=10.0, n=1)])
def test_bad_grids(kw):
    with pytest.raises(qs.DataError):
        log_grid(**kw)


def test_nyquist_grid_ends_at_pi_over_ts():
    w = log_grid(1e-2, Ts=400e-6)
    assert w[-1] == pytest.approx(np.pi / 400e-6)


def _hard_systems(rng):
    """Systems where one exact method alone can come out low: lightly damped discrete pairs
    near |z| = 1 behind a delay chain, nearly cancelled discrete pairs beside a broad peak, and
    continuous chains of repeated real poles (a defective A)."""
    Ts = 4e-4
    for k in range(12):
        kind = k % 3
        if kind == 0:
            th, r = rng.uniform(0.01, 3.1), 1 - 10 ** rng.uniform(-5, -2)
            m = int(rng.integers(0, 5))
            A = np.zeros((2 + m, 2 + m))
            A[:2, :2] = [[2 * r * np.cos(th), -r * r], [1, 0]]
            for i in range(m):
                A[2 + i, 1 + i] = 1.0
            yield ct.ss(A, np.eye(2 + m)[:, :1], rng.normal(size=(1, 2 + m)), [[rng.normal()]], Ts)
        elif kind == 1:
            pole = (1 - 10 ** rng.uniform(-3.5, -2)) * np.exp(1j * rng.uniform(0.02, 0.2))
            zero = pole + 10 ** rng.uniform(-5, -3) * np.exp(1j * rng.uniform(0, 2 * np.pi))
            broad = 0.5 * np.exp(1j * rng.uniform(0.8, 2.5))
            yield ct.ss(ct.zpk([zero, zero.conjugate(), 0.7], [pole, pole.conjugate(), broad, broad.conjugate()],
                               rng.uniform(0.2, 2), Ts))
        else:
            p = 10 ** rng.uniform(0, 3)
            yield ct.ss(ct.tf([1], [1 / p, 1]) ** int(rng.integers(2, 8)) * ct.tf([1, rng.uniform(0, 50)], [1, rng.uniform(0.1, 50)]))


def test_hinf_is_never_below_a_dense_grid_on_hard_systems():
    """Each exact method can only miss a peak, so the norm must reach the largest value on any
    grid: here 100 001 points over the whole band (discrete: to π/Ts), and 20 001 around the peak
    it reports."""
    rng = np.random.default_rng(11)
    for G in _hard_systems(rng):
        h = hinf_norm(G)
        if G.dt:
            w = np.linspace(np.pi / G.dt * 1e-6, np.pi / G.dt, 100_001)
        else:
            m = np.abs(np.linalg.eigvals(G.A))
            w = np.geomspace(m.min() / 100, m.max() * 100, 100_001)
        w = np.concatenate([w, h.peak_frequency * np.linspace(1 - 1e-3, 1 + 1e-3, 20_001)])
        if G.dt:
            w = w[w <= np.pi / G.dt]
        dense = np.abs(freqresp(G, w)).max()
        assert h.value >= dense * (1 - 1e-11), (G, h, dense)
        assert h.value <= dense * (1 + 1e-6), (G, h, dense)  # and it is a value |G| takes
