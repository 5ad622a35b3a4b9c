"""Frequency grids, quadrature weights and the frequency response of SISO systems.

A system with ``dt = 0`` (or ``None``) is continuous time and is evaluated at ``s = jω``; a
system with a sampling period ``dt = Ts > 0`` is discrete time and is evaluated on the unit
circle at ``z = e^{jωTs}``, ω in (0, π/Ts]: a discrete response is periodic in ω with period
2π/Ts and conjugate-symmetric, so that band holds all of it.
"""

from __future__ import annotations

import control as ct
import numpy as np

from qsynth.core.errors import DataError
from qsynth.core.limits import sampling_period
from qsynth.core.systems import as_ss, is_discrete, timebase

__all__ = ["freqresp", "response_function", "log_grid", "quadrature_weights"]


def _evaluation_points(sys, w) -> np.ndarray:
    """``s = jω`` for a continuous system, ``z = e^{jωTs}`` for a discrete one."""
    Ts = timebase(sys)
    if is_discrete(sys) and Ts is None:
        raise DataError("a discrete system with an unspecified sampling period (dt = True) cannot be evaluated in rad/s")
    return 1j * w if Ts is None else np.exp(1j * w * Ts)


#: Largest eigenvector condition number for which a system is evaluated by its modal sum
#: (eps·1e4 ≈ 2e-12 relative); above it, a batched linear solve.
_MODAL_COND = 1e4
#: Largest stacked system of the per-point solve in :func:`freqresp` [bytes].
_SOLVE_CHUNK_BYTES = 64 * 2**20


def freqresp(sys, omega) -> np.ndarray:
    """Complex frequency response on the grid ``omega`` (rad/s), shape ``(n,)``.

    ``G(jω)`` for a continuous system, ``G(e^{jωTs})`` for a discrete one (dt = Ts).
    Transfer functions (including improper ones such as ``Q_min = Y N⁻¹``) are evaluated
    from their polynomials; state-space systems through a single eigen-decomposition when
    ``A`` is diagonalizable and well conditioned, else by one linear solve per point.
    """
    return response_function(sys)(omega)


def response_function(sys):
    """``freqresp(sys, ·)`` as a function of the grid alone: the decomposition of ``sys`` is done
    once, so that a search calling it point by point (a peak's polish) does not repeat it. The
    values are those of :func:`freqresp`, bit for bit."""
    if np.isscalar(sys):
        c = complex(sys)
        return lambda omega: np.full(np.asarray(omega, dtype=float).ravel().shape, c)
    _evaluation_points(sys, np.zeros(0))  # a discrete system without a period is refused here
    if isinstance(sys, ct.TransferFunction):
        num = np.asarray(sys.num[0][0], dtype=float)
        den = np.asarray(sys.den[0][0], dtype=float)
        return lambda omega: _points(sys, omega, lambda s: np.polyval(num, s) / np.polyval(den, s))
    G = as_ss(sys)
    A, B, C, D = G.A, G.B, G.C, G.D
    d0 = D[0, 0]
    if A.shape[0] == 0:
        return lambda omega: np.full(np.asarray(omega, dtype=float).ravel().shape, complex(d0))
    # Modal evaluation, by hand, rather than python-control's ``G(1j*w)`` /
    # ``ct.frequency_response``, on measurement: on a 17-state
    # random system and on a 16-state R (case 1, J×0.55, B×2, 1.2 ms delay as Padé 8, a
    # 3000 rad/s mode), 400 points, python-control 0.10.2 takes 2.8 ms against 0.17 ms here,
    # and on that R it is 2.0e-4 off (relative, at 0.01 rad/s) against the block formula
    # (D P̃ − N)/(Y + X P̃), where this path is 9e-7 off and a per-point LU solve 6e-7.
    # G(s) = D + Σ_i (C v_i)(w_i B)/(s − λ_i) — O(n) per point after one eig; the same sum
    # holds with z for a discrete system. Defective A (e.g. a delay chain of poles at z = 0)
    # fails the conditioning test and takes the per-point solve.
    lam, V = np.linalg.eig(A)
    # The modal sum loses about eps·cond(V) (measured: 2.4e-7 at Nyquist on a 14-state discrete
    # R with cond(V) = 6e7, against 2.4e-10 by the solve; python-control's G(z) is 1.1e-5 off
    # there and takes 14 ms for 2000 points against 10.5 ms for the batched solve; on a
    # continuous fixed-order Q with a double pole split by 7e-8 relative, cond(V) = 2.2e7, it
    # was 1.6e-6 off, enough to move the Q's objective by 5e-8). Both take the modal sum only
    # below cond(V) = 1e4.
    if np.linalg.cond(V) < _MODAL_COND:
        cv = (C @ V).ravel()
        wb = np.linalg.solve(V, B).ravel()
        resid = cv * wb
        return lambda omega: _points(G, omega, lambda s: d0 + (resid[None, :] / (s[:, None] - lam[None, :])).sum(axis=1))
    # Ill-conditioned eigenvectors (repeated or clustered poles, a delay chain): a batched LU
    # solve of (s_k I − A) x_k = B (numpy's stacked solve, no Python loop over points), in
    # chunks of points so that the stacked matrices stay within _SOLVE_CHUNK_BYTES (one chunk
    # for 400 points of a 600-state R would be 2.2 GiB). The LU of the original matrices is
    # kept over an orthogonal (Schur, Hessenberg) reduction: on a discrete R at Ts = 10 µs (a
    # 0.1 ms delay, 17 states) the balanced Schur route was 8e-5 off at 0.01 rad/s against
    # 1e-7 for the LU (both against iteratively refined solves).
    n = A.shape[0]
    Bc = B.astype(complex)
    chunk = max(1, int(_SOLVE_CHUNK_BYTES // (16 * n * n)))
    eye = np.eye(n)

    def solved(s):
        out = np.empty(s.size, complex)
        for lo in range(0, s.size, chunk):
            sk = s[lo:lo + chunk]
            M = sk[:, None, None] * eye[None, :, :] - A[None, :, :]
            X = np.linalg.solve(M, np.broadcast_to(Bc, (sk.size, n, 1)))
            out[lo:lo + sk.size] = (C[None, :, :] @ X)[:, 0, 0]
        return d0 + out

    return lambda omega: _points(G, omega, solved)


def _points(sys, omega, evaluate) -> np.ndarray:
    return evaluate(_evaluation_points(sys, np.asarray(omega, dtype=float).ravel()))


def log_grid(w_min: float = 1e-2, w_max: float | None = None, n: int = 400, *, Ts: float | None = None) -> np.ndarray:
    """Log-spaced frequency grid in rad/s from ``w_min`` to ``w_max``.

    With ``Ts`` (s) and no ``w_max`` the grid ends at the Nyquist frequency ``π/Ts``.
    Grids start above 0: the joint plant has a pole at s = 0, where its response is infinite.
    """
    if w_max is None:
        if Ts is None:
            raise DataError("log_grid needs w_max or a sampling period Ts")
        w_max = np.pi / sampling_period(Ts)
    if not (np.isfinite(w_min) and w_min > 0):
        raise DataError(f"grid start w_min = {w_min!r} rad/s must be positive and finite")
    if not (np.isfinite(w_max) and w_max > w_min):
        raise DataError(f"grid end w_max = {w_max!r} rad/s must exceed w_min = {w_min!r}")
    if int(n) < 2:
        raise DataError(f"a grid needs at least 2 points, got n = {n!r}")
    return np.logspace(np.log10(w_min), np.log10(w_max), int(n))


def quadrature_weights(omega) -> np.ndarray:
    """Trapezoid weights ``q`` with ``Σ q_k f(ω_k) ≈ ∫ f dω`` over the grid's band."""
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1 or w.size < 2 or np.any(np.diff(w) <= 0):
        raise DataError("quadrature needs a 1-D strictly increasing frequency grid with at least 2 points")
    dw = np.diff(w)
    q = np.zeros_like(w)
    q[:-1] += dw / 2
    q[1:] += dw / 2
    return q
