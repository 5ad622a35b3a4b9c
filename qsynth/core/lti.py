"""Frequency grids, evaluation, exact and gridded norms, stability and properness checks.

Everything is SISO. A system with ``dt = 0`` (or ``None``) is continuous time and is
evaluated at ``s = jω``; a system with a sampling period ``dt = Ts > 0`` is discrete time and
is evaluated on the unit circle at ``z = e^{jωTs}``, ω in (0, π/Ts] (design.md §6). Systems are
held as :class:`control.StateSpace`; long transfer-function coefficient vectors are
avoided on purpose (design.md §4).

The sampling period of the paper's controller is defined once here (:data:`DEFAULT_TS`)
and every period a user passes is checked by :func:`sampling_period`.

Norm conventions
----------------
* H-infinity: ``‖G‖∞ = sup_ω |G(jω)|`` (paper eq. 10). Exact value by the Hamiltonian
  method (SLICOT ``ab13dd`` through :func:`control.linfnorm`), which also returns the
  peak frequency that grid refinement needs.
* H2: ``‖G‖₂² = (1/2π) ∫ |G(jω)|² dω = (1/π) ∫₀^∞ |G(jω)|² dω`` (paper eq. 13). Exact
  value from the controllability Gramian (:func:`control.norm`); the gridded value is
  the one-sided integral by the trapezoid rule on the grid, so it omits the two tails
  outside the grid's band.
* Discrete time (dt = Ts): ``‖G‖∞ = max over ω ∈ (0, π/Ts] of |G(e^{jωTs})|`` (SLICOT's
  discrete ``ab13dd``), and the H2 norm in the same frequency units as the grid,
  ``‖G‖₂² = (1/π) ∫₀^{π/Ts} |G(e^{jωTs})|² dω = (1/Ts) Σ_k g_k²`` (g_k the impulse
  response), so that :func:`grid_h2` on a grid over (0, π/Ts] converges to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.errors import DataError, ImproperError, UnstableError
from qsynth.core.limits import DEFAULT_TS, sampling_period

__all__ = [
    "HinfNorm",
    "DEFAULT_TS",
    "as_ss",
    "is_discrete",
    "timebase",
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
    "zpk_discrete",
    "zpk_tf",
    "STABILITY_TOL",
    "require_finite",
]

#: A pole with real part above ``-STABILITY_TOL`` (rad/s) counts as not stable; in discrete
#: time, a pole with modulus above ``1 - STABILITY_TOL``.
STABILITY_TOL = 1e-9

# The sampling period and its one validator live in the light module qsynth.core.limits (the
# command line reads them before any numerical import); ``controller.DEFAULT_TS``,
# ``presets.TS`` and ``robot.simulate.TS`` are this same object.


@dataclass(frozen=True)
class HinfNorm:
    """Exact H-infinity norm and the frequency (rad/s) where it is attained."""

    value: float
    peak_frequency: float

    def __float__(self) -> float:
        return float(self.value)


def is_discrete(sys) -> bool:
    """True when ``sys`` is a discrete-time LTI object (``dt`` a positive number or True)."""
    dt = getattr(sys, "dt", None)
    return dt is not None and dt is not False and not (dt is not True and float(dt) == 0.0)


def timebase(sys) -> float | None:
    """The sampling period of ``sys`` [s], or None for continuous time and for scalars."""
    return float(sys.dt) if is_discrete(sys) and sys.dt is not True else None


def as_ss(sys, dt=None) -> ct.StateSpace:
    """Return ``sys`` as a SISO :class:`control.StateSpace`, keeping its time base.

    Scalars become static gains, continuous unless ``dt`` gives them a sampling period
    (so that they combine with discrete systems). Improper transfer functions raise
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
    elif np.isscalar(sys) and not isinstance(sys, (str, bytes)):
        try:
            gain = float(sys)
        except (TypeError, ValueError):
            raise DataError(f"a static gain must be a real number, got {sys!r}") from None
        out = ct.ss([], [], [], [[gain]]) if dt is None else ct.ss([], [], [], [[gain]], dt)
    elif isinstance(sys, (str, bytes)):
        raise DataError(f"expected a control.StateSpace, TransferFunction or number, got the string {sys!r}")
    else:
        raise DataError(f"expected a control.StateSpace, TransferFunction or scalar, got {type(sys).__name__}")
    if out.ninputs != 1 or out.noutputs != 1:
        raise DataError(f"qsynth handles SISO systems; got {out.noutputs} outputs and {out.ninputs} inputs")
    return out


def require_finite(sys, name: str = "the system") -> ct.StateSpace:
    """``sys`` as a SISO state space (:func:`as_ss`) when every entry of A, B, C, D is finite,
    else :class:`DataError` naming the matrix and the entry (NaN or inf make the linear algebra
    of every later step fail or, inside SLICOT, never return)."""
    if isinstance(sys, ct.TransferFunction):
        for part, coeffs in (("numerator", sys.num[0][0]), ("denominator", sys.den[0][0])):
            c = np.asarray(coeffs, dtype=float)
            if not np.all(np.isfinite(c)):
                raise DataError(f"{name} has a {part} coefficient {float(c[~np.isfinite(c)][0])}; every "
                                "coefficient must be finite")
    elif np.isscalar(sys) and not isinstance(sys, (str, bytes)):
        try:
            gain = float(sys)
        except (TypeError, ValueError):
            raise DataError(f"{name} must be a real number, got {sys!r}") from None
        if not np.isfinite(gain):
            raise DataError(f"{name} is the static gain {gain}; it must be finite")
    G = as_ss(sys)
    for key in "ABCD":
        M = np.asarray(getattr(G, key), dtype=float)
        bad = ~np.isfinite(M)
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            raise DataError(f"{name} has {key}[{i}, {j}] = {float(M[i, j])}; every coefficient must be finite")
    return G


def _evaluation_points(sys, w) -> np.ndarray:
    """``s = jω`` for a continuous system, ``z = e^{jωTs}`` for a discrete one."""
    Ts = timebase(sys)
    if is_discrete(sys) and Ts is None:
        raise DataError("a discrete system with an unspecified sampling period (dt = True) cannot be evaluated in rad/s")
    return 1j * w if Ts is None else np.exp(1j * w * Ts)


#: Largest eigenvector condition number for which a discrete system is evaluated by its modal
#: sum (eps·1e4 ≈ 2e-12 relative); above it, a batched linear solve.
_MODAL_COND_DISCRETE = 1e4
#: Largest stacked system of the per-point solve in :func:`freqresp` [bytes].
_SOLVE_CHUNK_BYTES = 64 * 2**20


def freqresp(sys, omega) -> np.ndarray:
    """Complex frequency response on the grid ``omega`` (rad/s), shape ``(n,)``.

    ``G(jω)`` for a continuous system, ``G(e^{jωTs})`` for a discrete one (dt = Ts).
    Transfer functions (including improper ones such as ``Q_min = Y N⁻¹``) are evaluated
    from their polynomials; state-space systems through a single eigen-decomposition when
    ``A`` is diagonalizable and well conditioned, else by one linear solve per point.
    """
    w = np.asarray(omega, dtype=float).ravel()
    if np.isscalar(sys):
        return np.full(w.shape, complex(sys))
    s = _evaluation_points(sys, w)
    if isinstance(sys, ct.TransferFunction):
        num = np.asarray(sys.num[0][0], dtype=float)
        den = np.asarray(sys.den[0][0], dtype=float)
        return np.polyval(num, s) / np.polyval(den, s)
    G = as_ss(sys)
    A, B, C, D = G.A, G.B, G.C, G.D
    if A.shape[0] == 0:
        return np.full(w.shape, complex(D[0, 0]))
    # Modal evaluation, by hand, kept on measurement rather than python-control's
    # ``G(1j*w)`` / ``ct.frequency_response`` (issue 9 asked for the comparison): on a 17-state
    # random system and on a 16-state R (case 1, J×0.55, B×2, 1.2 ms delay as Padé 8, a
    # 3000 rad/s mode), 400 points, python-control 0.10.2 takes 2.8 ms against 0.17 ms here,
    # and on that R it is 2.0e-4 off (relative, at 0.01 rad/s) against the block formula
    # (D P̃ − N)/(Y + X P̃), where this path is 9e-7 off and a per-point LU solve 6e-7.
    # G(s) = D + Σ_i (C v_i)(w_i B)/(s − λ_i) — O(n) per point after one eig; the same sum
    # holds with z for a discrete system. Defective A (e.g. a delay chain of poles at z = 0)
    # fails the conditioning test and takes the per-point solve.
    lam, V = np.linalg.eig(A)
    discrete = is_discrete(G)
    # The modal sum loses about eps·cond(V) (measured: 2.4e-7 at Nyquist on a 14-state discrete
    # R with cond(V) = 6e7, against 2.4e-10 by the solve; python-control's G(z) is 1.1e-5 off
    # there and takes 14 ms for 2000 points against 10.5 ms for the batched solve). Discrete
    # systems, new with issue 9, take the stricter bound and a batched solve; the continuous
    # bound is kept as it was.
    if np.linalg.cond(V) < (_MODAL_COND_DISCRETE if discrete else 1e8):
        cv = (C @ V).ravel()
        wb = np.linalg.solve(V, B).ravel()
        resid = cv * wb
        return D[0, 0] + (resid[None, :] / (s[:, None] - lam[None, :])).sum(axis=1)
    # Ill-conditioned eigenvectors (repeated or clustered poles, a delay chain): a batched LU
    # solve of (s_k I − A) x_k = B (numpy's stacked solve, no Python loop over points), in
    # chunks of points so that the stacked matrices stay within _SOLVE_CHUNK_BYTES (one chunk
    # for 400 points of a 600-state R would be 2.2 GiB). The LU of the original matrices is
    # kept over an orthogonal (Schur, Hessenberg) reduction: on a discrete R at Ts = 10 µs (a
    # 0.1 ms delay, 17 states) the balanced Schur route was 8e-5 off at 0.01 rad/s against
    # 1e-7 for the LU (both against iteratively refined solves).
    n = A.shape[0]
    B = B.astype(complex)
    chunk = max(1, int(_SOLVE_CHUNK_BYTES // (16 * n * n)))
    out = np.empty(s.size, complex)
    eye = np.eye(n)
    for lo in range(0, s.size, chunk):
        sk = s[lo:lo + chunk]
        M = sk[:, None, None] * eye[None, :, :] - A[None, :, :]
        X = np.linalg.solve(M, np.broadcast_to(B, (sk.size, n, 1)))
        out[lo:lo + sk.size] = (C[None, :, :] @ X)[:, 0, 0]
    return D[0, 0] + out


def log_grid(w_min: float = 1e-2, w_max: float | None = None, n: int = 400, *, Ts: float | None = None) -> np.ndarray:
    """Log-spaced frequency grid in rad/s from ``w_min`` to ``w_max``.

    With ``Ts`` (s) and no ``w_max`` the grid ends at the Nyquist frequency ``π/Ts``.
    Grids start above 0 because the plant has a pole at s = 0 (design.md §4).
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


def _poles(G: ct.StateSpace) -> np.ndarray:
    return np.linalg.eigvals(G.A) if G.nstates else np.array([], dtype=complex)


def is_stable(sys, tol: float = STABILITY_TOL) -> bool:
    """True when every pole has real part below ``-tol`` (continuous) or modulus below
    ``1 - tol`` (discrete); a static gain is stable."""
    G = as_ss(sys)
    if G.nstates == 0:
        return True
    p = _poles(G)
    if is_discrete(G):
        return bool(np.all(np.abs(p) < 1.0 - tol))
    return bool(np.all(p.real < -tol))


def relative_degree(sys) -> int:
    """Denominator degree minus numerator degree (negative for an improper system)."""
    if isinstance(sys, ct.StateSpace):
        if sys.nstates == 0 or abs(sys.D[0, 0]) > 0:
            return 0
        if is_discrete(sys):
            return _markov_relative_degree(sys)
        sys = ct.tf(sys)
    num = np.trim_zeros(np.asarray(sys.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(sys.den[0][0], dtype=float), "f")
    if num.size == 0:
        return np.inf  # the zero system: proper to any degree
    return int(den.size - num.size)


def _markov_relative_degree(G: ct.StateSpace, rtol: float = 1e-9) -> int:
    """Relative degree of a discrete system as the index of its first nonzero Markov
    parameter ``h_k = C A^{k−1} B`` (the impulse response), relative to the largest of
    ``h_1 … h_{n+1}``. The tf route leaves ~1e-20 leading numerator coefficients for a
    delay chain closed by feedback, and reads them as nonzero."""
    h, v = [], G.B
    for _ in range(G.nstates + 1):
        h.append(float((G.C @ v)[0, 0]))
        v = G.A @ v
    h = np.abs(np.array(h))
    if h.max() == 0:
        return np.inf
    return int(np.argmax(h > rtol * h.max()) + 1)


def require_stable(sys, name: str = "system", tol: float = STABILITY_TOL) -> ct.StateSpace:
    """Return ``sys`` as state space, or raise :class:`UnstableError` naming its worst pole."""
    G = as_ss(sys)
    if G.nstates and not is_stable(G, tol):
        p = _poles(G)
        if is_discrete(G):
            worst = p[np.argmax(np.abs(p))]
            raise UnstableError(
                f"{name} is not stable: it has a pole at z = {worst:.6g} (|z| = {abs(worst):.6g} must be < 1)"
            )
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

    The Hamiltonian value (SLICOT ``ab13dd``; its symplectic-pencil form for a discrete
    system, sup over the unit circle) is cross-checked against the response on a grid —
    a log grid spanning the poles (continuous) or a log and a linear grid over (0, π/Ts]
    (discrete) — and a fine grid around the reported peak: a grid value can only be a lower
    bound of the true supremum, so a grid value above the Hamiltonian one exposes a badly
    conditioned realization (seen with lightly damped modes), and the larger value is
    returned. The peak frequency is in rad/s in both cases. Returns ``HinfNorm(inf, nan)``
    for a system that is not stable.
    """
    G = as_ss(sys)
    if G.nstates == 0:
        return HinfNorm(abs(float(G.D[0, 0])), 0.0)
    if not is_stable(G):
        return HinfNorm(np.inf, np.nan)
    value, fpeak = ct.linfnorm(G, tol=tol)  # python-control converts a discrete peak to rad/s
    value, fpeak = float(value), float(fpeak)
    Ts = timebase(G)
    if Ts is None:
        mags = np.abs(np.linalg.eigvals(G.A))
        lo = max(min(mags.min(), 1.0) / 100, 1e-8)
        hi = max(mags.max(), 1.0) * 100
        w = np.logspace(np.log10(lo), np.log10(hi), 4000)
    else:
        wn = np.pi / Ts
        # Pole angles mark where lightly damped discrete modes peak.
        ang = np.abs(np.angle(np.linalg.eigvals(G.A))) / Ts
        w = np.concatenate([np.logspace(np.log10(wn) - 8, np.log10(wn), 4000), np.linspace(wn / 4000, wn, 4000),
                            ang[(ang > 0) & (ang <= wn)]])
    if np.isfinite(fpeak) and fpeak > 0:
        w = np.concatenate([w, fpeak * np.logspace(-0.02, 0.02, 401)])
    if Ts is not None:
        w = w[(w > 0) & (w <= np.pi / Ts)]
    g = np.abs(freqresp(G, w))
    k = int(np.argmax(g))
    if g[k] > value:
        return HinfNorm(float(g[k]), float(w[k]))
    return HinfNorm(value, fpeak)


def h2_norm(sys) -> float:
    """Exact ‖G‖₂ of a stable system from its Gramian (paper eq. 13).

    Continuous time: ``‖G‖₂² = (1/π) ∫₀^∞ |G(jω)|² dω``, ``inf`` when ``G`` has a direct
    feedthrough or is not stable. Discrete time (dt = Ts): in the same frequency units as
    the grid, ``‖G‖₂² = (1/π) ∫₀^{π/Ts} |G(e^{jωTs})|² dω = (1/Ts) Σ_k g_k²``, i.e. the
    per-sample H2 norm divided by √Ts (a feedthrough is allowed); ``inf`` when not stable
    (:func:`is_stable`). The discrete value comes from the controllability Gramian P of
    A P Aᵀ − P + B Bᵀ = 0 (SLICOT ``sb03md`` through :func:`control.dlyap`), ‖G‖₂² =
    (C P Cᵀ + D²)/Ts: :func:`control.norm` returns inf for every pole with |z| within 1e-5 of
    the unit circle (``numpy.isclose``), which at Ts = 2 µs is already the pole of the 10 rad/s
    weight and in a design a Q with slow poles, although the norm is finite. ``nan`` when the
    Gramian comes out indefinite (a failed solve).
    """
    G = as_ss(sys)
    Ts = timebase(G)
    if Ts is not None:
        if not is_stable(G):
            return np.inf
        d2 = float(G.D[0, 0]) ** 2
        if G.nstates == 0:
            return np.sqrt(d2 / Ts)
        A, B, C = (np.asarray(M, float) for M in (G.A, G.B, G.C))
        P = ct.dlyap(A, B @ B.T)
        value = float((C @ P @ C.T)[0, 0]) + d2
        scale = float((np.abs(C) @ np.abs(P) @ np.abs(C).T)[0, 0]) + d2
        if not (np.isfinite(value) and value >= -1e-12 * scale):
            return np.nan
        return float(np.sqrt(max(value, 0.0) / Ts))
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
        return ct.ss([], [], [], [[1.0 / d]], G.dt)
    return ct.ss(G.A - G.B @ G.C / d, G.B / d, -G.C / d, [[1.0 / d]], G.dt)


def minreal(sys, tol: float = 1e-8) -> ct.StateSpace:
    """Minimal realization (SLICOT), silently."""
    G = as_ss(sys)
    if G.nstates == 0:
        return G
    return ct.minreal(G, tol=tol, verbose=False)


def zpk_tf(sys) -> ct.TransferFunction:
    """Transfer function of a SISO state-space system from its zeros, poles and gain.

    ``G = h_r Π(s − z_i)/Π(s − p_i)`` with the transfer zeros z_i (SLICOT ab08nd through
    :func:`control.zeros`), the poles p_i = eig(A) and the high-frequency gain h_r: D, or for
    a discrete system the first nonzero Markov parameter ``C A^{r−1} B`` at the relative
    degree r. ``control.tf`` of a discrete system with a delay chain was measured to leave
    leading numerator coefficients of 1e-16 where the delay puts exact zeros (relative degree
    2 read for 5); this keeps the structure.
    """
    G = as_ss(sys)
    if G.nstates == 0:
        return ct.tf([float(G.D[0, 0])], [1.0], G.dt)
    d = float(G.D[0, 0])
    if d != 0.0:
        gain = d
    elif is_discrete(G):
        r = _markov_relative_degree(G)
        if not np.isfinite(r):
            return ct.tf([0.0], [1.0], G.dt)
        gain = float((G.C @ np.linalg.matrix_power(G.A, r - 1) @ G.B)[0, 0])
    else:
        return ct.tf(G)
    zeros = np.asarray(ct.zeros(G), complex)
    poles = np.linalg.eigvals(G.A)
    num = gain * (np.real(np.poly(zeros)) if zeros.size else np.array([1.0]))
    return ct.tf(num, np.real(np.poly(poles)), G.dt)


def zpk_discrete(sys) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain k of a discrete SISO state-space G(z) = k Π(z − zᵢ) / Π(z − pᵢ).

    The poles are the eigenvalues of A (a minimal realization is assumed), the zeros the
    transmission zeros (SLICOT ``ab08nd`` through :func:`control.zeros`), and k the first
    non-zero Markov parameter: D when G has as many zeros as poles, else C A^(r−1) B for the
    relative degree r = n − (number of zeros). Taken from the state space, not from
    :func:`control.tf`, which leaves ~1e-16 leading numerator coefficients where a strictly
    proper G has exact zeros (:func:`zpk_tf`). The zero system gives no zeros, no poles, k = 0.
    """
    G = as_ss(sys)
    A, B, C, D = (np.asarray(M, float) for M in (G.A, G.B, G.C, G.D))
    n = A.shape[0]
    p = np.linalg.eigvals(A) if n else np.array([], complex)
    z = np.asarray(ct.zeros(G), complex) if n else np.array([], complex)
    r = n - z.size
    k = float(D[0, 0]) if r == 0 else float((C @ np.linalg.matrix_power(A, r - 1) @ B)[0, 0])
    if k == 0.0:
        return np.array([], complex), np.array([], complex), 0.0
    return z, p, k


def zpk_string(sys, digits: int = 4) -> str:
    """Zeros, poles and gain of ``sys`` as one readable line (a discrete state space through
    :func:`zpk_discrete`: G(z) = gain · Π(z − zeros)/Π(z − poles))."""
    if isinstance(sys, ct.StateSpace) and is_discrete(sys) and timebase(sys) is not None:
        z, p, k = zpk_discrete(sys)
        z, p = np.sort_complex(z), np.sort_complex(p)
    else:
        tf = ct.tf(as_ss(sys)) if not isinstance(sys, ct.TransferFunction) else sys
        z = np.sort_complex(tf.zeros())
        p = np.sort_complex(tf.poles())
        num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
        den = np.trim_zeros(np.asarray(tf.den[0][0], float), "f")
        k = num[0] / den[0] if num.size else 0.0

    def fmt(xs):
        return "[" + ", ".join(f"{x.real:.{digits}g}" if abs(x.imag) < 1e-12 else f"{x:.{digits}g}" for x in xs) + "]"

    return f"zeros {fmt(z)}, poles {fmt(p)}, gain {k:.{digits}g}"
