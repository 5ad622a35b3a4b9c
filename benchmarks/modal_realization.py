"""A candidate realization of the controller's step for the float32 export, measured and not adopted:
modal delta form (issue 13).

Not the library's step: ``benchmarks/float32_designs.py --realization modal`` runs the export with
these coefficients in place of :func:`qsynth.controller.realization.lumped_delta`'s (same F, G, H, J layout,
same input-output map, other state coordinates), to measure it against issue 13's float32 spec.

The lumped A is balanced (gebal), put in real Schur form with the poles in decreasing distance
from z = 1 (the pole nearest 1 last, INTEGRATOR_TOL widened to 1e-4 here: on the reproduce design
the double Schur form of the unbalanced A put that pole 1e-5 off 1), block-diagonalized by
Sylvester equations (a block that needs a coupling above MODAL_COUPLING_MAX takes in the next),
complex pairs in normal form [[σ, ω], [−ω, σ]], and every mode's states scaled by a power of 2
that balances its rows of G against its columns of H. F, G, H are evaluated in long double.

Measured (``--realization modal``, four designs, three seeds): ξ ≤ 1.2e-5 and β ≤ 1.6e-5 of their
range, but u 1.43e-4 on the convex design (seeds 1, 2), over the spec: there u is a small sum of
modal terms up to ~500× larger than u. The library's step uses Gramian-balanced coordinates instead.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":  # a module of float32_designs.py; as a script it only answers --help
    import argparse

    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    print("run: uv run python benchmarks/float32_designs.py --realization modal")
    sys.exit(0)

import numpy as np
import scipy.linalg as sl

from qsynth.controller.realization import lumped_blocks, refine_integrator_row

#: Wider than qsynth.controller.realization.INTEGRATOR_TOL (1e-6).
INTEGRATOR_TOL = 1e-4


#: Largest entry of a Sylvester solution accepted when one diagonal block of the Schur form is
#: decoupled from the rest (bdschur's test); above it the block takes in the next one (a cluster
#: of close poles stays one coupled block, upper triangular in Schur form).
MODAL_COUPLING_MAX = 1e2
#: Poles farther than this from z = 1 are fast: their rounding errors are not integrated over many
#: samples, so they stay one cluster in orthogonal (Schur) coordinates, where the command u is not
#: formed as a small sum of large modal terms; the slower poles are decoupled from them and each other.
MODAL_FAST = float("inf")  # none forced: 0.1 measured u 1.7e-4 on the convex design, seed 1
#: Largest condition number (columns normalized) accepted for the whole transform from real Schur
#: to block-diagonal coordinates; above it the step keeps the Schur coordinates.
MODAL_COND_MAX = 1e6


def _schur_blocks(T) -> list:
    """``[(start, size), …]`` of the 1×1 and 2×2 diagonal blocks of a real quasi-triangular ``T``."""
    n, out, i = T.shape[0], [], 0
    while i < n:
        k = 2 if i + 1 < n and T[i + 1, i] != 0.0 else 1
        out.append((i, k))
        i += k
    return out


def _ordered_schur(A):
    """Real Schur form ``A = Z T Zᵀ`` with the poles in decreasing distance from z = 1 (the pole
    nearest 1 last, so in the triangular T a slow state is driven by slower states only); returns
    ``(T, Z, number of fast poles)``, those with ``|λ − 1| >`` :data:`MODAL_FAST`."""
    n = A.shape[0]
    T, Z = sl.schur(A, output="real")
    dist = np.abs(np.linalg.eigvals(A) - 1.0)
    j = 0
    for d in sorted(set(np.round(dist, 12)), reverse=True):
        if j >= n:
            break
        T2, Z2, k = sl.schur(T[j:, j:], output="real", sort=lambda re, im, d=d: abs(complex(re, im) - 1.0) >= d * (1 - 1e-9))
        if k == 0:
            continue
        T = T.copy()
        T[:j, j:] = T[:j, j:] @ Z2
        T[j:, j:] = T2
        Z = Z.copy()
        Z[:, j:] = Z[:, j:] @ Z2
        j += k
    nfast = int(np.sum(np.abs(np.diag(T) - 1.0) > MODAL_FAST))
    return T, Z, nfast


def _modal_transform(T, nfast=0):
    """``(V, parts)`` with ``V⁻¹ T V`` block diagonal, ``parts`` its diagonal blocks ``(start, size, kind)``.

    Block-diagonalizes the quasi-triangular ``T`` by Sylvester equations, one block against all
    the blocks after it (Bavely–Stewart, as MATLAB's ``bdschur``); a block whose decoupling needs a
    Sylvester solution with an entry above :data:`MODAL_COUPLING_MAX` takes in the next block
    instead (a cluster: kind ``"cluster"``). A complex pair alone (kind ``"pair"``) is brought to
    its normal real form ``[[σ, ω], [−ω, σ]]``; a real pole alone has kind ``"real"``. ``V`` is
    None when its condition number (columns normalized) exceeds :data:`MODAL_COND_MAX`.
    """
    n = T.shape[0]
    schur = _schur_blocks(T)
    V = np.eye(n)
    Tw = T.copy()
    parts = []
    i, b = 0, 0
    while nfast and b < len(schur) and schur[b][0] < nfast:  # the fast poles: one cluster to start with
        b += 1
    if b:
        schur = [(0, nfast)] + schur[b:]
        b = 0
    while b < len(schur):
        j = schur[b][0] + schur[b][1]
        b += 1
        while j < n:
            X = sl.solve_sylvester(Tw[i:j, i:j], -Tw[j:, j:], -Tw[i:j, j:])
            if np.all(np.isfinite(X)) and np.max(np.abs(X)) <= MODAL_COUPLING_MAX:
                W, Winv = np.eye(n), np.eye(n)
                W[i:j, j:], Winv[i:j, j:] = X, -X
                Tw = Winv @ Tw @ W
                V = V @ W
                break
            j += schur[b][1]
            b += 1
        k = j - i
        kind = "real" if k == 1 else ("pair" if k == 2 and Tw[i + 1, i] != 0.0 else "cluster")
        parts.append((i, k, kind))
        i = j
    for i, k, kind in parts:
        if kind == "pair":
            lam, vec = np.linalg.eig(Tw[i:i + 2, i:i + 2])
            v = vec[:, int(np.argmax(lam.imag))]
            W = np.eye(n)
            W[i:i + 2, i:i + 2] = np.column_stack([v.real, v.imag])
            V = V @ W
    Vn = V / np.linalg.norm(V, axis=0)
    if not np.isfinite(Vn).all() or np.linalg.cond(Vn) > MODAL_COND_MAX:
        return None, parts
    return V, parts


def modal_delta(blocks: dict, nx: int) -> dict:
    """``F, G, H, J`` of the lumped controller [r, q] → [u, ξ, β] in modal coordinates, delta form.

    The lumped ``A, B, C, D`` are read off :func:`qsynth.controller.blocks.block_step_expr` and balanced by a diagonal
    similarity ``A_b = S⁻¹ A S`` (powers of 2, LAPACK's gebal: the blocks' states can differ in
    scale by orders of magnitude, and the lumped A is then so far from normal that its Schur form
    misplaces the pole at z = 1). The real Schur form ``A_b = Z T Zᵀ`` (upper quasi-triangular T,
    poles near z = 1 last) is block-diagonalized, ``T = V Λ V⁻¹`` (:func:`_modal_transform`: a
    real pole, a complex pair as ``[[σ, ω], [−ω, σ]]``, or a cluster of close poles kept coupled),
    and the states are scaled so that each part's rows of G and columns of H are equal in norm
    (each state of a cluster on its own, a pair as a whole): every mode's input and output gains
    balanced, its states of the signals' size. With ``P = Σ V⁻¹ Zᵀ S⁻¹`` (Σ the scaling) the
    coordinates are ``z = P x`` and ``F = P A P⁻¹ − I``, ``G = P B``, ``H = C P⁻¹``, ``J = D``,
    evaluated in long double from A, B, C in long double; :func:`_step_expr` runs
    ``z⁺ = z + (F z + G w)``, ``[u; ξ; β] = H z + J w``, ``w = [r; q]``. F is block diagonal to
    rounding: the modes do not couple, so a rounded coefficient of one mode moves that mode only.
    If the block-diagonalizing transform is ill-conditioned (above :data:`MODAL_COND_MAX`) the
    coordinates stay the Schur ones (``V = I``), still scaled per state.

    The last state is the pole nearest z = 1 (the observer's integral action): an error δ in its
    pole or in what it integrates is summed over every sample, so it must match the blocks' own
    pole to far below a double's resolution of 1 (δ ~ 1e-14 from the Schur algorithm already moves β
    by ~1e-9 over 1e5 samples, more on badly scaled discrete factors). That row is therefore made
    exact: P's last row is (a multiple of) the left eigenvector y of A (yᵀA = λ yᵀ), refined by
    inverse iteration in long double on A built in long double, so that row of F is exactly
    ``[0 … 0, λ − 1]`` and ``G_n = yᵀB``, both evaluated in long double.
    """
    if nx == 0:
        A, B, C, D = lumped_blocks(blocks, nx)
        out = {"F": A, "G": B, "H": C, "J": D}
    else:
        A, B, C, D = lumped_blocks(blocks, nx)
        L = np.longdouble
        AL, BL, CL, _ = lumped_blocks(blocks, nx, L)
        Ab, (sbal, _) = sl.matrix_balance(A, permute=False, separate=True)
        T, Z, nfast = _ordered_schur(Ab)
        V, parts = _modal_transform(T, nfast)
        if V is None:
            V, parts = np.eye(nx), [(i, k, "cluster") for i, k in _schur_blocks(T)]
        # V is upper block triangular with a unit last diagonal entry: P's last row is Zᵀ's (over S).
        P = np.linalg.solve(V, Z.T) / sbal[None, :]
        integrator = abs(T[-1, -1] - 1.0) <= INTEGRATOR_TOL and (nx == 1 or T[-1, -2] == 0.0)
        if integrator:
            y, dlam = refine_integrator_row(AL, P[-1], T[-1, -1])
            P[-1] = np.asarray(y, float)
        # Balance each mode: scale its rows of P so that its rows of G and columns of H match in norm.
        G, H = P @ B, C @ np.linalg.inv(P)
        scale = np.ones(nx)
        for i, k, kind in parts:
            for a, m in ([(i, k)] if kind == "pair" else [(i + t, 1) for t in range(k)]):
                g, h = np.linalg.norm(G[a:a + m]), np.linalg.norm(H[:, a:a + m])
                if g > 0 and h > 0 and np.isfinite(np.sqrt(h / g)):
                    scale[a:a + m] = 2.0 ** np.round(np.log2(np.sqrt(h / g)))  # exact in binary
        PL = np.asarray(scale[:, None] * P, L)  # the scaling by powers of 2 is exact
        PinvL = np.asarray(np.linalg.inv(scale[:, None] * P), L)
        PinvL = PinvL + PinvL @ (np.eye(nx, dtype=L) - PL @ PinvL)  # one Newton step: P⁻¹ in long double
        F = np.asarray(PL @ AL @ PinvL - np.eye(nx, dtype=L), float)
        G, H = np.asarray(PL @ BL, float), np.asarray(CL @ PinvL, float)
        if integrator:
            F[-1] = 0.0
            F[-1, -1] = float(dlam)
            G[-1] = np.asarray(L(scale[-1]) * (y @ BL), float)
        out = {"F": F, "G": G, "H": H, "J": D}
    for v in out.values():
        v.setflags(write=False)
    return out
