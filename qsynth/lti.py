"""Frequency grids, evaluation, exact and gridded norms, stability and properness checks.

Everything is SISO and continuous time unless a docstring says otherwise. Systems are
held as :class:`control.StateSpace`; long transfer-function coefficient vectors are
avoided on purpose (design.md §4).

Norm conventions
----------------
* H-infinity: ``‖G‖∞ = sup_ω |G(jω)|`` (paper eq. 10). Exact value by the Hamiltonian
  method (SLICOT ``ab13dd`` through :func:`control.linfnorm`), which also returns the
  peak frequency that grid refinement needs.
* H2: ``‖G‖₂² = (1/2π) ∫ |G(jω)|² dω = (1/π) ∫₀^∞ |G(jω)|² dω`` (paper eq. 13). Exact
  value from the controllability Gramian (:func:`control.norm`); the gridded value is
  the one-sided integral by the trapezoid rule on the grid, so it omits the two tails
  outside the grid's band.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .errors import DataError, ImproperError, UnstableError

__all__ = [
    "HinfNorm",
    "as_ss",
    "freqresp",
    "log_grid",
    "sampling_period",
    "quadrature_weights",
    "hinf_norm",
    "h2_norm",
    "grid_hinf",
    "grid_h2",
    "is_stable",
    "relative_degree",
    "require_stable",
    "require_proper",
    "ss_inverse",
    "minreal",
    "zpk_string",
    "STABILITY_TOL",
]

#: A pole with real part above ``-STABILITY_TOL`` (rad/s) counts as not stable.
STABILITY_TOL = 1e-9


@dataclass(frozen=True)
class HinfNorm:
    """Exact H-infinity norm and the frequency (rad/s) where it is attained."""

    value: float
    peak_frequency: float

    def __float__(self) -> float:
        return float(self.value)


def as_ss(sys) -> ct.StateSpace:
    """Return ``sys`` as a continuous-time SISO :class:`control.StateSpace`.

    Scalars become static gains. Improper transfer functions raise
    :class:`ImproperError` (a state space cannot hold them).
    """
    if isinstance(sys, ct.StateSpace):
        out = sys
    elif isinstance(sys, ct.TransferFunction):
        rd = relative_degree(sys)
        if rd < 0:
            raise ImproperError(
                f"transfer function has relative degree {rd} (improper) and has no state-space form"
            )
        out = ct.ss(sys)
    elif np.isscalar(sys):
        out = ct.ss([], [], [], [[float(sys)]])
    else:
        raise TypeError(f"expected a control.StateSpace, TransferFunction or scalar, got {type(sys).__name__}")
    if out.ninputs != 1 or out.noutputs != 1:
        raise DataError(f"qsynth handles SISO systems; got {out.noutputs} outputs and {out.ninputs} inputs")
    return out


def freqresp(sys, omega) -> np.ndarray:
    """Complex frequency response ``G(jω)`` on the grid ``omega`` (rad/s), shape ``(n,)``.

    Transfer functions (including improper ones such as ``Q_min = Y N⁻¹``) are evaluated
    from their polynomials; state-space systems through a single eigen-decomposition when
    ``A`` is diagonalizable and well conditioned, else by one linear solve per point.
    """
    w = np.asarray(omega, dtype=float).ravel()
    s = 1j * w
    if isinstance(sys, ct.TransferFunction):
        num = np.asarray(sys.num[0][0], dtype=float)
        den = np.asarray(sys.den[0][0], dtype=float)
        return np.polyval(num, s) / np.polyval(den, s)
    if np.isscalar(sys):
        return np.full(w.shape, complex(sys))
    G = as_ss(sys)
    A, B, C, D = G.A, G.B, G.C, G.D
    if A.shape[0] == 0:
        return np.full(w.shape, complex(D[0, 0]))
    # Modal evaluation, by hand because python-control evaluates point by point:
    # G(s) = D + Σ_i (C v_i)(w_i B)/(s − λ_i) — O(n) per point after one eig.
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        cv = (C @ V).ravel()
        wb = np.linalg.solve(V, B).ravel()
        resid = cv * wb
        return D[0, 0] + (resid[None, :] / (s[:, None] - lam[None, :])).sum(axis=1)
    # Ill-conditioned eigenvectors (repeated or clustered poles): one batched LU solve of
    # (s_k I − A) x_k = B for all points at once (numpy's stacked solve, no Python loop).
    n = A.shape[0]
    M = s[:, None, None] * np.eye(n)[None, :, :] - A[None, :, :]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (s.size, n, 1)))
    return D[0, 0] + (C[None, :, :] @ X)[:, 0, 0]


def sampling_period(Ts, error=DataError) -> float:
    """``Ts`` as a positive finite float [s], or ``error`` naming the value."""
    try:
        t = float(Ts)
    except (TypeError, ValueError) as exc:
        raise error(f"sampling period Ts = {Ts!r} must be a positive number of seconds") from exc
    if not (np.isfinite(t) and t > 0):
        raise error(f"sampling period Ts = {Ts!r} s must be positive and finite")
    return t


def log_grid(w_min: float = 1e-2, w_max: float | None = None, n: int = 400, *, Ts: float | None = None) -> np.ndarray:
    """Log-spaced frequency grid in rad/s from ``w_min`` to ``w_max``.

    With ``Ts`` (s) and no ``w_max`` the grid ends at the Nyquist frequency ``π/Ts``.
    Grids start above 0 because the plant has a pole at s = 0 (design.md §4).
    """
    if w_max is None:
        if Ts is None:
            raise DataError("log_grid needs w_max or a sampling period Ts")
        if not Ts > 0:
            raise DataError(f"sampling period Ts = {Ts!r} s must be positive")
        w_max = np.pi / Ts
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


def is_stable(sys, tol: float = STABILITY_TOL) -> bool:
    """True when every pole has real part below ``-tol`` (a static gain is stable)."""
    G = as_ss(sys)
    if G.nstates == 0:
        return True
    return bool(np.all(np.linalg.eigvals(G.A).real < -tol))


def relative_degree(sys) -> int:
    """Denominator degree minus numerator degree (negative for an improper system)."""
    if isinstance(sys, ct.StateSpace):
        if sys.nstates == 0 or abs(sys.D[0, 0]) > 0:
            return 0
        sys = ct.tf(sys)
    num = np.trim_zeros(np.asarray(sys.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(sys.den[0][0], dtype=float), "f")
    if num.size == 0:
        return np.inf  # the zero system: proper to any degree
    return int(den.size - num.size)


def require_stable(sys, name: str = "system", tol: float = STABILITY_TOL) -> ct.StateSpace:
    """Return ``sys`` as state space, or raise :class:`UnstableError` naming its worst pole."""
    G = as_ss(sys)
    if G.nstates and not is_stable(G, tol):
        p = np.linalg.eigvals(G.A)
        worst = p[np.argmax(p.real)]
        raise UnstableError(f"{name} is not stable: it has a pole at {worst:.6g} (real part must be < 0)")
    return G


def require_proper(sys, name: str = "system", strict: bool = False) -> None:
    """Raise :class:`ImproperError` when ``sys`` is improper (or not strictly proper)."""
    rd = relative_degree(sys)
    if rd < 0 or (strict and rd == 0):
        need = "strictly proper (relative degree ≥ 1)" if strict else "proper (relative degree ≥ 0)"
        raise ImproperError(f"{name} has relative degree {rd}; it must be {need}")


def hinf_norm(sys, tol: float = 1e-10) -> HinfNorm:
    """Exact ‖G‖∞ of a stable system by the Hamiltonian method (paper eq. 10).

    The Hamiltonian value (SLICOT ``ab13dd``) is cross-checked against the response on a
    log grid spanning the poles and a fine grid around the reported peak: a grid value can
    only be a lower bound of the true supremum, so a grid value above the Hamiltonian one
    exposes a badly conditioned realization (seen with lightly damped modes), and the larger
    value is returned. Returns ``HinfNorm(inf, nan)`` for a system that is not stable.
    """
    G = as_ss(sys)
    if G.nstates == 0:
        return HinfNorm(abs(float(G.D[0, 0])), 0.0)
    if not is_stable(G):
        return HinfNorm(np.inf, np.nan)
    value, fpeak = ct.linfnorm(G, tol=tol)
    value, fpeak = float(value), float(fpeak)
    mags = np.abs(np.linalg.eigvals(G.A))
    lo = max(min(mags.min(), 1.0) / 100, 1e-8)
    hi = max(mags.max(), 1.0) * 100
    w = np.logspace(np.log10(lo), np.log10(hi), 4000)
    if np.isfinite(fpeak) and fpeak > 0:
        w = np.concatenate([w, fpeak * np.logspace(-0.02, 0.02, 401)])
    g = np.abs(freqresp(G, w))
    k = int(np.argmax(g))
    if g[k] > value:
        return HinfNorm(float(g[k]), float(w[k]))
    return HinfNorm(value, fpeak)


def h2_norm(sys) -> float:
    """Exact ‖G‖₂ of a stable strictly proper system from its Gramian (paper eq. 13).

    ``inf`` when ``G`` has a direct feedthrough or is not stable.
    """
    G = as_ss(sys)
    if G.nstates == 0:
        return 0.0 if G.D[0, 0] == 0 else np.inf
    if abs(G.D[0, 0]) > 0 or not is_stable(G):
        return np.inf
    return float(ct.norm(G, p=2, print_warning=False))


def grid_hinf(values, omega) -> HinfNorm:
    """Largest ``|G(jω_k)|`` on a grid, and its frequency."""
    v = np.abs(np.asarray(values))
    k = int(np.argmax(v))
    return HinfNorm(float(v[k]), float(np.asarray(omega)[k]))


def grid_h2(values, omega) -> float:
    """``sqrt((1/π) ∫ |G|² dω)`` over the grid's band by the trapezoid rule."""
    q = quadrature_weights(omega)
    return float(np.sqrt(np.sum(q * np.abs(np.asarray(values)) ** 2) / np.pi))


def ss_inverse(sys, name: str = "system") -> ct.StateSpace:
    """Inverse of a biproper SISO system: ``(A − B D⁻¹C, B D⁻¹, −D⁻¹C, D⁻¹)``."""
    G = as_ss(sys)
    d = float(G.D[0, 0])
    if abs(d) < 1e-14:
        raise ImproperError(f"{name} is strictly proper (D = {d:g}); its inverse is improper")
    if G.nstates == 0:
        return ct.ss([], [], [], [[1.0 / d]])
    return ct.ss(G.A - G.B @ G.C / d, G.B / d, -G.C / d, [[1.0 / d]])


def minreal(sys, tol: float = 1e-8) -> ct.StateSpace:
    """Minimal realization (SLICOT), silently."""
    G = as_ss(sys)
    if G.nstates == 0:
        return G
    return ct.minreal(G, tol=tol, verbose=False)


def zpk_string(sys, digits: int = 4) -> str:
    """Zeros, poles and gain of ``sys`` as one readable line."""
    tf = ct.tf(as_ss(sys)) if not isinstance(sys, ct.TransferFunction) else sys
    z = np.sort_complex(tf.zeros())
    p = np.sort_complex(tf.poles())
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], float), "f")
    k = num[0] / den[0] if num.size else 0.0

    def fmt(xs):
        return "[" + ", ".join(f"{x.real:.{digits}g}" if abs(x.imag) < 1e-12 else f"{x:.{digits}g}" for x in xs) + "]"

    return f"zeros {fmt(z)}, poles {fmt(p)}, gain {k:.{digits}g}"
