"""The generalized plant of the H∞ model-matching design of Q, and its H∞ controllers.

With exogenous input w, control u, measurement y and u = Q y, the plant is

    z₁ = k W_p G (Y w − N u)    G = N U⁻¹ (objective "input-disturbance": z₁ = k W_p P S w),
                                G = U⁻¹ D ("output": z₁ = k W_p S w); a sum has both rows,
                                scaled by √w_S and √w_d
    z₂ = R_j u / bound          one row per model R_j of the problem's set
    z₃ = W_n u                  the noise bound (no row when the problem has none)
    z₄ = ε u                    regularization
    y  = w

so that the closed loop is T_zw = [k W_p G (Y − N Q); R_j Q / bound; W_n Q; ε Q], affine in Q.
P₂₂ = 0 and every block is stable, so the loop is internally stable exactly when Q is, and
‖T_zw‖∞ ≤ 1 gives ‖R_j Q‖∞ ≤ bound for every model and ‖W_n Q‖∞ ≤ 1.

Prototype axis. SLICOT's ``sb10ad`` (behind :func:`control.hinfsyn`) is continuous-time only. On
a discrete problem every block is mapped to its prototype by
:meth:`~qsynth.core.axis.Axis.to_prototype`, the exact bilinear change of variable, which maps
the unit circle onto the imaginary axis and so preserves every H∞ norm; the weights W_p and W_n
are defined in the prototype variable s′, and the controller K(s′) goes back by
:meth:`~qsynth.core.axis.Axis.realize`. On a continuous problem both maps are the identity.

Assumptions of the standard problem (sb10ad's (A1)–(A4)), and how the plant meets them:

* (A1) (A, B₂) stabilizable and (C₂, A) detectable: every block is stable, so A is, and C₂ = 0.
* (A2) D₁₂ has full column rank because of the ε row (D₁₂ ≠ 0 whatever the other rows are);
  D₂₁ = 1 (y = w) has full row rank, so the measurement needs no regularizing noise channel.
* (A3) [A − jωI, B₂; C₁, D₁₂] has full column rank: A − jωI is invertible (A stable), so the
  rank is n + rank P₁₂(jω), and P₁₂(jω) ≠ 0 because of its ε row.
* (A4) [A − jωI, B₁; C₂, D₂₁] has full row rank: A − jωI is invertible and D₂₁ = 1.

The ε row costs ε|Q| in the stacked norm. Where no other row bounds Q (no noise bound and
R(jω) → 0 at high frequency) it is what keeps |Q| ≤ γ/ε there.

Noise weight (:func:`noise_weight`): W_n(s′) = c (s′/(s′ + a))^m / q_hf_bound with
a = ω_n′/:data:`NOISE_WEIGHT_RATIO` and c = (1 + (a/ω_n′)²)^{m/2}, ω_n′ the prototype frequency
of the noise corner. |W_n(jω′)| = c (ω′²/(ω′² + a²))^{m/2}/q_hf_bound increases with ω′ and
equals 1/q_hf_bound at ω′ = ω_n′, so |W_n| ≥ 1/q_hf_bound on [ω_n′, ∞), which is the image of
the whole band the noise bound covers (ω ≥ ω_n, up to π/Ts on the unit circle). Hence
‖W_n Q‖∞ ≤ 1 implies |Q(jω)| ≤ q_hf_bound for every ω ≥ ω_n. The price: far above the corner it
asks |Q| ≤ q_hf_bound/c (c = 1.0625 for m = 2), and below the corner it still asks
|Q| ≤ q_hf_bound/|W_n|, which is large (2^{m/2} q_hf_bound/c at ω′ = a) and grows as ω′ falls.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.defaults import DEFAULT_WEIGHT_CORNER, GRID_LOW
from qsynth.core.errors import DesignError, SolverFailure
from qsynth.core.lti import as_ss, freqresp, is_discrete, is_stable, require_finite

__all__ = ["HinfBlocks", "hinf_blocks", "default_performance_weight", "noise_weight", "generalized_plant",
           "with_gain", "frequency_matrix", "central_controller", "optimal_controller", "lower_lft", "closed_loop_rows", "NOISE_WEIGHT_RATIO",
           "MINREAL_CHECK_TOL"]

#: The noise weight's pole a = ω_n′ / NOISE_WEIGHT_RATIO (a corner a little below the noise corner).
NOISE_WEIGHT_RATIO = 4.0
#: Largest relative difference of the minimal generalized plant from the stacked blocks (on a
#: frequency grid) for which the minimal realization is used.
MINREAL_CHECK_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class HinfBlocks:
    """The blocks of the generalized plant on the prototype axis (continuous state space, SISO).

    Attributes
    ----------
    performance : tuple of StateSpace
        W_p G of each performance row, without the gain k (one or two rows).
    Y, N : StateSpace
        The factors: every performance row acts on Y w − N u.
    models : tuple of StateSpace
        R_j / bound, one per model.
    noise : StateSpace or None
        W_n (None: the problem has no noise bound).
    eps : float
        Gain of the regularizing row ε u (0: no such row).
    noise_corner : float or None
        Prototype frequency ω_n′ of the noise corner [rad/s] (None without a noise row).
    """

    performance: tuple
    Y: ct.StateSpace
    N: ct.StateSpace
    models: tuple = ()
    noise: ct.StateSpace | None = None
    eps: float = 0.0
    noise_corner: float | None = None

    @property
    def order(self) -> int:
        """States of the blocks stacked as they are (before the minimal realization)."""
        parts = [*self.performance, self.Y, self.N, *self.models] + ([self.noise] if self.noise is not None else [])
        return int(sum(p.nstates for p in parts))

    @property
    def performance_rows(self) -> int:
        return len(self.performance)


def default_performance_weight() -> ct.StateSpace:
    """W_p / k = (s′ + ω_w)/(s′ + ω_low): ω_w = DEFAULT_WEIGHT_CORNER (10 rad/s), ω_low = GRID_LOW
    (0.01 rad/s, the bottom of a design grid): flat above ω_w, ω_w/ω_low = 1000 times heavier
    below ω_low, like an integrator over the design band."""
    return ct.ss(ct.tf([1.0, DEFAULT_WEIGHT_CORNER], [1.0, GRID_LOW]))


def _prototype_weight(W, name: str) -> ct.StateSpace:
    """A weight given on the prototype axis: continuous, stable, proper, finite."""
    if is_discrete(W):
        raise DesignError(f"{name} must be continuous (it acts on the prototype axis s′), got dt = {W.dt}")
    G = require_finite(W, name)
    if G.nstates and not is_stable(G):
        raise DesignError(f"{name} has a pole at {np.linalg.eigvals(G.A).real.max():.4g} rad/s; it must be stable")
    return G


def noise_weight(q_hf_bound: float, corner: float, order: int = 2, ratio: float = NOISE_WEIGHT_RATIO) -> ct.StateSpace:
    """W_n(s′) = c (s′/(s′ + a))^m / q_hf_bound with a = corner/ratio, c = (1 + ratio⁻²)^{m/2}:
    |W_n(jω′)| ≥ 1/q_hf_bound for every ω′ ≥ ``corner`` (module docstring), so ‖W_n Q‖∞ ≤ 1
    implies |Q| ≤ q_hf_bound above the corner. ``corner`` is in prototype rad/s."""
    if not (np.isfinite(q_hf_bound) and q_hf_bound > 0):
        raise DesignError(f"the noise bound q_hf_bound = {q_hf_bound!r} must be positive")
    if not (np.isfinite(corner) and corner > 0):
        raise DesignError(f"the noise corner = {corner!r} rad/s must be positive")
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise DesignError(f"the noise weight's order = {order!r} must be a positive integer")
    a = corner / ratio
    c = (1.0 + 1.0 / ratio**2) ** (order / 2.0)
    num, den = np.array([1.0]), np.array([1.0])
    for _ in range(int(order)):
        num, den = np.polymul(num, [1.0, 0.0]), np.polymul(den, [1.0, a])
    return ct.ss(ct.tf(c / q_hf_bound * num, den))


def _paths(problem, axis) -> tuple:
    """G of each performance row on the prototype axis, with √w of the objective's weights."""
    f = problem.factors
    ws, wd = problem.objective_weights
    proto = axis.to_prototype
    rows = []
    if ws > 0:
        rows.append(np.sqrt(ws) * proto(f.Uinv) * proto(f.D))
    if wd > 0:
        rows.append(np.sqrt(wd) * proto(f.N) * proto(f.Uinv))
    return tuple(rows)


def hinf_blocks(problem, performance_weight=None, eps: float = 0.0, noise_order: int = 2) -> HinfBlocks:
    """The prototype blocks of ``problem`` (a DesignProblem or its compiled problem), module docstring.

    ``performance_weight`` is W_p / k on the prototype axis (default
    :func:`default_performance_weight`). The noise row is present when the problem has a
    noise bound; its corner is the prototype frequency of ``q_hf_frequency`` (or of the grid's
    top / 10 when the bound was given without a corner, as :meth:`hf_mask` reads it).
    """
    axis = problem.axis
    Wp = default_performance_weight() if performance_weight is None else _prototype_weight(
        as_ss(performance_weight), "the performance weight W_p")
    perf = tuple(Wp * G for G in _paths(problem, axis))
    models = tuple(axis.to_prototype(m.model) * (1.0 / problem.bound) for m in problem.models)
    noise, corner = None, None
    if problem.q_hf_bound is not None:
        w0 = problem.q_hf_frequency if problem.q_hf_frequency is not None else problem.omega[-1] / 10
        corner = float(axis.warp(w0))
        noise = noise_weight(problem.q_hf_bound, corner, noise_order)
    f = problem.factors
    return HinfBlocks(performance=perf, Y=axis.to_prototype(f.Y), N=axis.to_prototype(f.N), models=models,
                      noise=noise, eps=float(eps), noise_corner=corner)


def _static(M) -> ct.StateSpace:
    return ct.ss(np.zeros((0, 0)), np.zeros((0, np.shape(M)[1])), np.zeros((np.shape(M)[0], 0)), np.asarray(M, float))


def _stacked(blocks: HinfBlocks) -> ct.StateSpace:
    """The generalized plant (k = 1) as the blocks stacked, inputs [w, u], outputs [z…, y]."""
    v = _static([[1.0, 1.0]]) * ct.append(blocks.Y, -blocks.N)  # Y w − N u
    on_u = _static([[0.0, 1.0]])
    rows = [G * v for G in blocks.performance] + [R * on_u for R in blocks.models]
    if blocks.noise is not None:
        rows.append(blocks.noise * on_u)
    if blocks.eps > 0:
        rows.append(_static([[0.0, blocks.eps]]))
    rows.append(_static([[1.0, 0.0]]))  # y = w
    fan_out = _static(np.vstack([np.eye(2)] * len(rows)))
    return ct.append(*rows) * fan_out


def frequency_matrix(P: ct.StateSpace, s: np.ndarray) -> np.ndarray:
    """P(s_i) for each point of ``s``, shape (points, outputs, inputs), by one batched solve."""
    A, B, C, D = (np.asarray(M, float) for M in (P.A, P.B, P.C, P.D))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D, (s.size, *D.shape)).astype(complex)
    X = np.linalg.solve(s[:, None, None] * np.eye(n)[None] - A[None], np.broadcast_to(B, (s.size, *B.shape)))
    return D[None] + C[None] @ X


def _balanced(P: ct.StateSpace) -> ct.StateSpace:
    """``P`` with its states scaled by a diagonal similarity (SLICOT ``tb01id``, powers of the
    machine base, so exact) that balances the rows and columns of [A B; C 0]. The blocks' prototypes
    multiply into entries of 10⁹ next to 10⁻³ on a discrete problem; unbalanced, sb10ad's rank
    tests of (A2)–(A3) fail on them."""
    from slycot import tb01id

    _, A, B, C, _ = tb01id(P.nstates, P.ninputs, P.noutputs, 0.0, np.array(P.A, float), np.array(P.B, float),
                           np.array(P.C, float), job="A")
    return ct.ss(A, B, C, P.D)


def generalized_plant(blocks: HinfBlocks) -> tuple[ct.StateSpace, int]:
    """The generalized plant at k = 1 as one minimal, balanced state space, and the order of the
    stacked blocks.

    Inputs [w, u], outputs [performance rows, model rows, noise row, ε row, y]. The minimal
    realization (SLICOT ``tb01pd``) is kept when it matches the stacked blocks to
    :data:`MINREAL_CHECK_TOL` on a log grid spanning their poles (otherwise the stacked plant is
    used as it is); the states are then scaled by :func:`_balanced`.
    """
    P = _stacked(blocks)
    if P.nstates == 0:
        return P, 0
    Pm = ct.minreal(P, verbose=False)
    mags = np.abs(np.linalg.eigvals(P.A))
    s = 1j * np.logspace(np.log10(max(mags.min(), 1e-6) / 10), np.log10(max(mags.max(), 1.0) * 10), 60)
    full, mini = frequency_matrix(P, s), frequency_matrix(Pm, s)
    scale = np.maximum(np.abs(full).max(axis=0), 1e-300)
    keep = Pm if np.all(np.abs(full - mini).max(axis=0) <= MINREAL_CHECK_TOL * scale) else P
    return (_balanced(keep) if keep.nstates else keep), P.nstates


def with_gain(P: ct.StateSpace, rows: int, k: float) -> ct.StateSpace:
    """``P`` with its first ``rows`` outputs (the performance rows) multiplied by ``k``."""
    scale = np.ones(P.noutputs)
    scale[:rows] = k
    return ct.ss(P.A, P.B, scale[:, None] * np.asarray(P.C), scale[:, None] * np.asarray(P.D))


def central_controller(P: ct.StateSpace, gamma: float) -> ct.StateSpace:
    """The central H∞ controller K with ‖F_l(P, K)‖∞ < γ (SLICOT ``sb10ad`` through slycot, the
    routine :func:`control.hinfsyn` calls, asked for the suboptimal controller at γ instead of
    its γ-iteration from 10¹⁰⁰). One measurement and one control, the last input and output.

    Raises :class:`SolverFailure` when no controller reaches γ (the Riccati conditions fail) or
    the routine fails numerically; the message carries SLICOT's.
    """
    from slycot import sb10ad

    n, m, p = P.nstates, P.ninputs, P.noutputs
    try:
        out = sb10ad(n, m, p, 1, 1, float(gamma), P.A, P.B, P.C, P.D, job=4)
    except (ArithmeticError, ValueError) as exc:  # slycot's SlycotArithmeticError / SlycotParameterError
        text = " ".join(str(exc).split())
        raise SolverFailure(f"sb10ad finds no H∞ controller at γ = {gamma:g}: {text}") from exc
    return ct.ss(out[1], out[2], out[3], out[4])


def optimal_controller(P: ct.StateSpace) -> tuple[ct.StateSpace, float]:
    """python-control's :func:`control.hinfsyn` (one measurement, one control): the controller at
    the smallest γ its γ-iteration finds, and that γ. Raises :class:`SolverFailure` on a failure."""
    try:
        K, _, gam, _ = ct.hinfsyn(P, 1, 1)
    except (ArithmeticError, ValueError) as exc:
        text = " ".join(str(exc).split())
        raise SolverFailure(f"hinfsyn fails on the generalized plant of order {P.nstates}: {text}") from exc
    return K, float(gam)


def lower_lft(P: ct.StateSpace, K) -> ct.StateSpace:
    """F_l(P, K) for a plant with P₂₂ = 0 (the last input is u, the last output y): with
    y = C₂x + D₂₁w and u = C_K x_K + D_K y, the states [x, x_K] and

        A_cl = [A + B₂D_K C₂, B₂C_K; B_K C₂, A_K],  B_cl = [B₁ + B₂D_K D₂₁; B_K D₂₁],
        C_cl = [C₁ + D₁₂D_K C₂, D₁₂C_K],            D_cl = D₁₁ + D₁₂D_K D₂₁."""
    A, B, C, D = (np.asarray(M, float) for M in (P.A, P.B, P.C, P.D))
    Kss = ct.ss(K)
    Ak, Bk, Ck, Dk = (np.asarray(M, float) for M in (Kss.A, Kss.B, Kss.C, Kss.D))
    B1, B2, C1, C2 = B[:, :-1], B[:, -1:], C[:-1], C[-1:]
    D11, D12, D21 = D[:-1, :-1], D[:-1, -1:], D[-1:, :-1]
    Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
    Bcl = np.vstack([B1 + B2 @ Dk @ D21, Bk @ D21])
    Ccl = np.hstack([C1 + D12 @ Dk @ C2, D12 @ Ck])
    return ct.ss(Acl, Bcl, Ccl, D11 + D12 @ Dk @ D21)


def closed_loop_rows(blocks: HinfBlocks, k: float, Qp, omega) -> np.ndarray:
    """The rows of T_zw = [k W_p G (Y − N Q′); R_j Q′/bound; W_n Q′; ε Q′] at s′ = jω′ for each
    ω′ in ``omega`` (prototype rad/s), shape (rows, points), from the SISO blocks."""
    w = np.asarray(omega, float)
    q = freqresp(Qp, w)
    gap = freqresp(blocks.Y, w) - freqresp(blocks.N, w) * q
    rows = [k * freqresp(G, w) * gap for G in blocks.performance] + [freqresp(R, w) * q for R in blocks.models]
    if blocks.noise is not None:
        rows.append(freqresp(blocks.noise, w) * q)
    if blocks.eps > 0:
        rows.append(blocks.eps * q)
    return np.vstack(rows)
