"""The five blocks of the 2-DOF controller, discretized, and one sample of their interconnection.

The blocks are N, D, Q, X and Y⁻¹ (:data:`BLOCK_ORDER`), each a SISO
``x⁺ = A x + B v``, ``y = C x + D v`` (:class:`DiscreteBlock`): discretized from a continuous block
(:func:`discretize_block`) or taken as designed in z (:func:`exact_block`). One sample of their
interconnection (:func:`block_step_expr`) defines the controller; its lumped realization
(:mod:`qsynth.controller.realization`) is read off it. Each block's difference equation in z⁻¹
(:func:`block_coefficients`) is what a DSP implementation of the blocks runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from qsynth.core.lti import as_ss, relative_degree

__all__ = ["BLOCK_ORDER", "BlockCoefficients", "DiscreteBlock", "discretize_block", "exact_block",
           "block_matrices", "block_step_expr", "block_coefficients"]

#: Order of the blocks in the controller state vector.
BLOCK_ORDER = ("N", "D", "Q", "X", "Yinv")


@dataclass(frozen=True)
class BlockCoefficients:
    """Difference-equation coefficients of one block, in powers of z⁻¹::

        a[0] y_k + a[1] y_{k−1} + … = b[0] v_k + b[1] v_{k−1} + …     (a[0] = 1)
    """

    name: str
    b: np.ndarray
    a: np.ndarray
    method: str


@dataclass(frozen=True)
class DiscreteBlock:
    """One discretized block ``x⁺ = A x + B v``, ``y = C x + D v`` (SISO) and how it was made."""

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    method: str
    continuous: ct.StateSpace = field(compare=False, repr=False)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def statespace(self, Ts: float) -> ct.StateSpace:
        return ct.ss(self.A, self.B, self.C, self.D, Ts)


def discretize_block(name: str, sys: ct.StateSpace, Ts: float, method: str, prewarp) -> DiscreteBlock:
    """``sys`` discretized at ``Ts`` by ``method`` (``control.sample_system``; Tustin prewarped at
    ``prewarp`` rad/s when given); a static gain stays one."""
    sys = as_ss(sys)
    if sys.nstates == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        D = np.array(sys.D, dtype=float).reshape(1, 1)
    else:
        kw = {"prewarp_frequency": prewarp} if (prewarp is not None and method in ("tustin", "bilinear")) else {}
        sd = ct.sample_system(ct.ss(sys.A, sys.B, sys.C, sys.D), Ts, method=method, **kw)
        A, B, C, D = (np.array(m, dtype=float) for m in (sd.A, sd.B, sd.C, sd.D))
    return DiscreteBlock(name, A, B.reshape(-1, 1), C.reshape(1, -1), D.reshape(1, 1), method, sys)


def exact_block(name: str, sys: ct.StateSpace) -> DiscreteBlock:
    """A block that is already discrete, used as it is (no discretization)."""
    sys = as_ss(sys)
    if sys.nstates == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    else:
        A, B, C = (np.array(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    D = np.array(sys.D, dtype=float).reshape(1, 1)
    return DiscreteBlock(name, A, B.reshape(-1, 1), C.reshape(1, -1), D, "exact", sys)


def block_matrices(blocks: dict, nx: int) -> dict:
    """Selection/embedding matrices and block matrices for :func:`block_step_expr`."""
    M = {}
    offset = 0
    for name in BLOCK_ORDER:
        blk = blocks[name]
        S = np.zeros((blk.n, nx))
        S[np.arange(blk.n), offset + np.arange(blk.n)] = 1.0
        offset += blk.n
        M["S_" + name] = S
        M["E_" + name] = S.T.copy()
        M["A_" + name], M["B_" + name], M["C_" + name], M["D_" + name] = blk.A, blk.B, blk.C, blk.D
    for v in M.values():
        v.setflags(write=False)
    return M


def block_step_expr(x, r, q, M):
    """The block structure of one sample (numpy), from which the lumped realization is read off.

    ``x`` is a column of size nx, ``r`` and ``q`` are 1×1, ``M`` from :func:`block_matrices`. Block i
    has state ``S_i x`` and writes back through ``E_i = S_iᵀ``::

        β_k  = C_D x_D + D_D q_k − C_N x_N             (eq. 7; D_N = 0, ZOH of strictly proper N)
        ξ_k  = r_k − (C_Q x_Q + D_Q β_k)               (ξ = r − Q β)
        e_k  = ξ_k − (C_X x_X + D_X q_k)
        u_k  = C_Y x_Y + D_Y e_k                        (u = Y⁻¹ (ξ − X q), eq. 8)
        x⁺   = Σ_i E_i (A_i S_i x + B_i v_i),  v = (u, q, β, q, e) for (N, D, Q, X, Y⁻¹)
    """
    xs = {b: M["S_" + b] @ x for b in BLOCK_ORDER}
    beta = M["C_D"] @ xs["D"] + M["D_D"] @ q - M["C_N"] @ xs["N"]
    xi = r - (M["C_Q"] @ xs["Q"] + M["D_Q"] @ beta)
    e = xi - (M["C_X"] @ xs["X"] + M["D_X"] @ q)
    u = M["C_Yinv"] @ xs["Yinv"] + M["D_Yinv"] @ e
    inputs = {"N": u, "D": q, "Q": beta, "X": q, "Yinv": e}
    x_next = np.zeros((x.shape[0], 1))
    for b in BLOCK_ORDER:
        x_next = x_next + M["E_" + b] @ (M["A_" + b] @ xs[b] + M["B_" + b] @ inputs[b])
    return x_next, u, xi, beta


def block_coefficients(blk: DiscreteBlock, Ts: float) -> BlockCoefficients:
    """The difference equation of ``blk`` in z⁻¹, normalized to ``a[0] = 1``::

        y_k = Σ_i b[i] v_{k−i} − Σ_{i≥1} a[i] y_{k−i}
    """
    if blk.n == 0:
        b, a = np.array([blk.D[0, 0]]), np.array([1.0])
    else:
        tf = ct.tf(blk.statespace(Ts))
        num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
        # Polynomials in z (descending) → in z⁻¹: pad the numerator to the denominator's length.
        num = np.concatenate([np.zeros(den.size - num.size), num])
        b, a = num / den[0], den / den[0]
        if blk.method == "exact":
            # The tf conversion leaves ~1e-16 where the block's delay puts exact zeros
            # (b[i] for i below its relative degree): write them as the zeros they are.
            rd = relative_degree(blk.statespace(Ts))
            b[: b.size if not np.isfinite(rd) else min(int(rd), b.size)] = 0.0
    b.setflags(write=False)
    a.setflags(write=False)
    return BlockCoefficients(blk.name, b, a, blk.method)
