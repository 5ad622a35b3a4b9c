"""The lumped realization of the 2-DOF controller that its per-sample step runs.

The blocks (:mod:`qsynth.controller.blocks`) define the controller; the step runs their lumped
realization from [r, q] to [u, ξ, β] (:func:`lumped_delta`) in delta form ``z⁺ = z + (F z + G w)``,
``F = A − I``, ``w = [r; q]``, in these coordinates:

* the pole nearest z = 1 (the observer's integral action; a PID integrator) is its own last state.
  With Q(0) = Y(0)/N(0) the observer's integral action is a pole at z = 1 that is no block's state
  (the loop β → Q → ξ → Y⁻¹ → u → N → β has DC gain 1); spread over the blocks' states, every
  rounding in that loop is integrated, and rounding A's entries near 1 moves the slow poles. As
  one state (:func:`ordered_schur`, one Sylvester equation), refined in long double
  (:func:`refine_integrator_row`), its row of F is exactly ``[0 … 0, λ − 1]``;
* the other states are in Gramian-balanced coordinates, which keep the float32 roundoff of those
  states small on u, ξ and β alike (:func:`_balanced_rows`).

It is the same input-output map as the blocks': u, ξ, β are the same signals, the state
coordinates differ.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sl

from qsynth.controller.blocks import block_matrices, block_step_expr

__all__ = ["INTEGRATOR_TOL", "GRAMIAN_REG", "lumped_blocks", "ordered_schur", "refine_integrator_row", "command_column",
           "lumped_delta"]

#: Eigenvalues of the lumped controller within this distance of z = 1 are the observer's integral
#: action (Q(0) = Y(0)/N(0)) and a PID integrator (Ki > 0): they go last in the real Schur form, the
#: nearest its own last state. The slowest other poles (N's, 1.7e-3 from 1 at 400 µs) are far from it.
INTEGRATOR_TOL = 1e-6


def _solve_ld(M, b):
    """``M⁻¹ b`` by Gaussian elimination with partial pivoting in ``M``'s precision (long double)."""
    M = M.copy()
    b = b.copy()
    n = M.shape[0]
    for k in range(n):
        p = k + int(np.argmax(np.abs(M[k:, k])))
        M[[k, p]], b[[k, p]] = M[[p, k]], b[[p, k]]
        f = M[k + 1:, k] / M[k, k]
        M[k + 1:, k:] -= np.outer(f, M[k, k:])
        b[k + 1:] -= f * b[k]
    x = np.zeros_like(b)
    for k in range(n - 1, -1, -1):
        x[k] = (b[k] - M[k, k + 1:] @ x[k + 1:]) / M[k, k]
    return x


#: Inverse iterations (long double) that refine the left eigenvector of the pole nearest z = 1, and
#: the shift from that pole's double estimate (a pole at exactly 1 would make the shifted matrix singular).
_REFINE_ITERATIONS = 10
_REFINE_SHIFT = 1e-9


def lumped_blocks(blocks: dict, nx: int, dtype=float) -> tuple:
    """Lumped ``A, B, C, D`` of [r, q] → [u, ξ, β], read off :func:`~qsynth.controller.blocks.block_step_expr`
    column by column."""
    M = {k: np.asarray(v, dtype) for k, v in block_matrices(blocks, nx).items()}
    A, C = np.zeros((nx, nx), dtype), np.zeros((3, nx), dtype)
    B, D = np.zeros((nx, 2), dtype), np.zeros((3, 2), dtype)
    z1 = np.zeros((1, 1), dtype)
    for i in range(nx):
        e = np.zeros((nx, 1), dtype)
        e[i] = 1
        xn, u, xi, beta = block_step_expr(e, z1, z1, M)
        A[:, i] = np.ravel(xn)
        C[:, i] = [u[0, 0], xi[0, 0], beta[0, 0]]
    for j in range(2):
        w = [z1, z1]
        w[j] = np.ones((1, 1), dtype)
        xn, u, xi, beta = block_step_expr(np.zeros((nx, 1), dtype), w[0], w[1], M)
        B[:, j] = np.ravel(xn)
        D[:, j] = [u[0, 0], xi[0, 0], beta[0, 0]]
    return A, B, C, D


#: Relative regularization of the Gramians in :func:`lumped_delta`: a mode that (nearly) cancels
#: between the blocks (uncontrollable or unobservable from [r, q] to [u, ξ, β]) leaves a (nearly)
#: singular Gramian, so each gets this fraction of its mean diagonal added before its Cholesky factor.
GRAMIAN_REG = 1e-10
#: Largest relative residual ‖A W Aᵀ − W + B Bᵀ‖ / ‖B Bᵀ‖ of a Gramian that :func:`_balanced_rows`
#: uses; a larger one keeps the Schur coordinates.
GRAMIAN_RESIDUAL_TOL = 1e-8


def ordered_schur(A):
    """Real Schur form ``A = Z T Zᵀ`` with the poles in decreasing distance from z = 1 (the pole
    nearest 1 last)."""
    n = A.shape[0]
    T, Z = sl.schur(A, output="real")
    j = 0
    for d in sorted(set(np.round(np.abs(np.linalg.eigvals(A) - 1.0), 12)), reverse=True):
        if j >= n:
            break
        T2, Z2, k = sl.schur(T[j:, j:], output="real",
                             sort=lambda re, im, d=d: abs(complex(re, im) - 1.0) >= d * (1 - 1e-9))
        if k == 0:
            continue
        T, Z = T.copy(), Z.copy()
        T[:j, j:] = T[:j, j:] @ Z2
        T[j:, j:] = T2
        Z[:, j:] = Z[:, j:] @ Z2
        j += k
    return T, Z


def refine_integrator_row(AL, row, lam):
    """The left eigenvector of the pole at z ≈ 1 refined in long double (inverse iteration on
    ``AL``ᵀ shifted next to ``lam``, sign kept as ``row``'s) and λ − 1 from its Rayleigh quotient,
    kept small in long double: (the row in long double, λ − 1 in long double)."""
    L = AL.dtype.type
    nx = AL.shape[0]
    y0 = np.asarray(row, L)
    y = y0 / np.sqrt(y0 @ y0)
    shifted = AL.T - (L(lam) + L(_REFINE_SHIFT)) * np.eye(nx, dtype=L)
    for _ in range(_REFINE_ITERATIONS):
        y = _solve_ld(shifted, y)
        y = y / np.sqrt(y @ y)
    y = y if y @ y0 > 0 else -y
    dlam = (y @ ((AL - np.eye(nx, dtype=L)) @ y)) / (y @ y)
    return y, dlam


def _integrator_last(A: np.ndarray):
    """Coordinates ``P`` (rows of ``z = P x``) with the poles within :data:`INTEGRATOR_TOL` of z = 1
    last and decoupled from the others, the nearest the last state.

    A is balanced by a diagonal similarity (LAPACK's gebal; the blocks' states can differ in scale by
    orders of magnitude, and unbalanced, the Schur form placed that pole 1e-5 off 1 on the reproduce
    design), put in real Schur form T with the pole nearest 1 last (:func:`ordered_schur`), and one
    Sylvester equation removes the coupling of the poles near 1 to the others. Returns ``(P, T, m,
    integrator)``: m poles away from 1 come first, and ``integrator`` says that the last state is a
    real pole within the tolerance of 1, decoupled from the rest.
    """
    nx = A.shape[0]
    Ab, (sbal, _) = sl.matrix_balance(A, permute=False, separate=True)
    T, Z = ordered_schur(Ab)
    integrator = abs(T[-1, -1] - 1.0) <= INTEGRATOR_TOL and (nx == 1 or T[-1, -2] == 0.0)
    m = int(np.sum(np.abs(np.diag(T) - 1.0) > INTEGRATOR_TOL))  # poles away from 1: the first m
    V = np.eye(nx)
    if m < nx and m:  # T V = V diag(T₁₁, T₂₂): P's last row stays Zᵀ's (over the balancing)
        V[:m, m:] = sl.solve_sylvester(T[:m, :m], -T[m:, m:], -T[:m, m:])
    P = np.linalg.solve(V, Z.T) / sbal[None, :]
    return P, T, m, integrator


def _balanced_rows(P: np.ndarray, A, B, C, m: int) -> None:
    """Put the first ``m`` states of ``z = P x`` (in place) in Gramian-balanced coordinates.

    The controllability and observability Gramians of those states from [r, q] to [u, ξ, β] become
    equal and diagonal (square-root balancing), the realization whose roundoff noise is near the
    least (Mullis–Roberts): in float32, a modal form decouples the slow poles but forms u as a small
    sum of modal terms ~500× larger on the convex design (u 1.4e-4 of its range), an orthogonal Schur
    form couples the slow poles to the fast ones (ξ, β ~1e-3); ``benchmarks/float32_designs.py``,
    ``benchmarks/modal_realization.py``. A mode that (nearly) cancels between the blocks leaves a
    (nearly) singular Gramian, so each is regularized by :data:`GRAMIAN_REG`; if a pole of these
    states is not inside the unit circle or a regularized Gramian is not positive definite, they keep
    the Schur coordinates; so they do when a Gramian's Lyapunov residual exceeds
    :data:`GRAMIAN_RESIDUAL_TOL`.
    """
    Pinv = np.linalg.inv(P)
    A1, B1, C1 = P[:m] @ A @ Pinv[:, :m], P[:m] @ B, C @ Pinv[:, :m]
    # Near-cancelling modes make a Gramian itself ill-conditioned (measured on an observer Q of case
    # 1: eigenvalues 7e-4 … 1.4e13), and scipy's direct solve warns about its Kronecker system; the
    # solution is accurate all the same (residual 1e-14, as by the bilinear method), so the residual
    # decides here instead of the warning.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sl.LinAlgWarning)
        Wc = sl.solve_discrete_lyapunov(A1, B1 @ B1.T)
        Wo = sl.solve_discrete_lyapunov(A1.T, C1.T @ C1)
    for W, M, Q in ((Wc, A1, B1 @ B1.T), (Wo, A1.T, C1.T @ C1)):
        if not np.linalg.norm(M @ W @ M.T - W + Q) <= GRAMIAN_RESIDUAL_TOL * np.linalg.norm(Q):
            return  # an inaccurate Gramian: keep the Schur coordinates
    try:
        Lc = np.linalg.cholesky((Wc + Wc.T) / 2 + GRAMIAN_REG * np.trace(Wc) / m * np.eye(m))
        Lo = np.linalg.cholesky((Wo + Wo.T) / 2 + GRAMIAN_REG * np.trace(Wo) / m * np.eye(m))
        U, hsv, _ = np.linalg.svd(Lo.T @ Lc)
        P[:m] = ((U.T @ Lo.T) / np.sqrt(hsv)[:, None]) @ P[:m]  # z = Σ^(-1/2) Uᵀ Loᵀ x
    except np.linalg.LinAlgError:  # not positive definite even regularized: keep the Schur coordinates
        pass


def _equalize_integrator_row(P: np.ndarray, B, C) -> None:
    """Scale P's last row (in place) by the power of 2 that makes that state's rows of G = P B and
    column of H = C P⁻¹ equal in norm (exact in binary)."""
    g, h = np.linalg.norm(P[-1] @ B), np.linalg.norm(C @ np.linalg.inv(P)[:, -1])
    if g > 0 and h > 0:
        P[-1] *= 2.0 ** np.round(np.log2(np.sqrt(h / g)))  # exact in binary


def command_column(blocks: dict, nx: int, dtype=float) -> np.ndarray:
    """The column (nx×1) of the blocks' state update per unit of N's input: ``E_N B_N``.

    N is the one block driven by the command u (:func:`~qsynth.controller.blocks.block_step_expr`), so
    when the command applied differs from the one computed by δu, the blocks' next state differs by
    this column times δu."""
    M = block_matrices(blocks, nx)
    return np.asarray(M["E_N"], dtype) @ np.asarray(M["B_N"], dtype)


def _delta_matrices(P, AL, BL, CL, D, dlam, kL) -> dict:
    """``F = P A P⁻¹ − I``, ``G = P B``, ``H = C P⁻¹``, ``J = D``, ``K = P k`` evaluated in long double
    from A, B, C, k built in long double (P⁻¹ refined by one Newton step); with an integrator
    (``dlam`` = its λ − 1, else None) its row of F is ``[0 … 0, λ − 1]`` and its G row ``yᵀB`` in
    long double."""
    L = AL.dtype.type
    nx = P.shape[0]
    PL = np.asarray(P, L)
    PinvL = np.asarray(np.linalg.inv(P), L)
    PinvL = PinvL + PinvL @ (np.eye(nx, dtype=L) - PL @ PinvL)  # one Newton step: P⁻¹ in long double
    F = np.asarray(PL @ AL @ PinvL - np.eye(nx, dtype=L), float)
    G, H = np.asarray(PL @ BL, float), np.asarray(CL @ PinvL, float)
    K = np.asarray(PL @ kL, float)
    if dlam is not None:
        F[-1] = 0.0
        F[-1, -1] = float(dlam)
        G[-1] = np.asarray(PL[-1] @ BL, float)
    return {"F": F, "G": G, "H": H, "J": D, "K": K}


def lumped_delta(blocks: dict, nx: int) -> dict:
    """``F, G, H, J`` of the lumped controller [r, q] → [u, ξ, β] in balanced coordinates, delta form,
    and ``K``, the state update per unit of a change of the command N sees (read-only arrays).

    The lumped ``A, B, C, D`` are read off the blocks (:func:`lumped_blocks`). Coordinates ``z = P x``:
    the poles within :data:`INTEGRATOR_TOL` of z = 1 last and decoupled from the others
    (:func:`_integrator_last`; a PID integrator besides the observer's stays in Schur coordinates
    next to it), the other, stable, states Gramian-balanced (:func:`_balanced_rows`). Then
    :func:`_delta_matrices`, so that the controller's step runs ``z⁺ = z + (F z + G w)``,
    ``[u; ξ; β] = H z + J w``, ``w = [r; q]``. ``K = P E_N B_N`` (:func:`command_column`) is what the
    step adds, times ``u_applied − u``, when the command applied is not the one computed (saturation).

    The pole at z = 1: an error δ in its pole or in what it integrates is summed over every sample,
    so it must match the blocks' own pole to far below a double's resolution of 1 (δ ~ 1e-14 from
    the Schur algorithm already moves β by ~1e-9 over 1e5 samples, more on badly scaled discrete
    factors). That row is therefore made exact: P's last row is (a power of 2 times,
    :func:`_equalize_integrator_row`) the left eigenvector y of A (yᵀA = λ yᵀ), refined by inverse
    iteration in long double on A built in long double (:func:`refine_integrator_row`), so that row
    of F is exactly ``[0 … 0, λ − 1]`` and ``G_n = yᵀB``, both evaluated in long double.
    """
    A, B, C, D = lumped_blocks(blocks, nx)
    if nx == 0:
        out = {"F": A, "G": B, "H": C, "J": D, "K": np.zeros((0, 1))}
    else:
        AL, BL, CL, _ = lumped_blocks(blocks, nx, np.longdouble)
        P, T, m, integrator = _integrator_last(A)
        dlam = None
        if integrator:
            y, dlam = refine_integrator_row(AL, P[-1], T[-1, -1])
            P[-1] = np.asarray(y, float)
        if m and np.all(np.abs(np.linalg.eigvals(T[:m, :m])) < 1.0):  # the stable states: square-root balancing
            _balanced_rows(P, A, B, C, m)
        if integrator:
            _equalize_integrator_row(P, B, C)
        out = _delta_matrices(P, AL, BL, CL, D, dlam, command_column(blocks, nx, np.longdouble))
    for v in out.values():
        v.setflags(write=False)
    return out
