"""sup |G| over a frequency band, exactly: the level-set method on the Hamiltonian.

For a stable continuous G = (A, B, C, D) and a level γ ≠ |D|, the frequencies where
|G(jω)| = γ are the imaginary eigenvalues jω of

    H(γ) = [[A + B R⁻¹ D C,     B R⁻¹ Bᵀ          ],
            [−Cᵀ (1 + D R⁻¹ D) C, −(A + B R⁻¹ D C)ᵀ]],   R = γ² − D²

(Boyd, Balakrishnan & Kabamba 1989). So the set where |G| > γ is a union of intervals between
those crossings, and sup over a band [a, b] is found by the Bruinsma–Steinbuch iteration restricted
to the band: from the largest value seen, take the crossings of a level just above it, evaluate
|G| at the middle of every interval that lies in the band, and repeat until no interval rises
above the level. python-control's ``norm(sys, p="inf")`` (SLICOT AB13DD) gives the peak over the
whole axis only, so this is written here; it is checked against a dense grid in the tests.

A discrete G is handled through its continuous prototype (the exact bilinear change of variable,
:class:`~qsynth.core.axis.Axis`): G(e^{jωTs}) = G′(jω′), ω′ = (2/Ts) tan(ωTs/2).
"""

from __future__ import annotations

import numpy as np

from qsynth.core.axis import Axis
from qsynth.core.frequency_response import freqresp, response_function
from qsynth.core.systems import as_ss, is_discrete, timebase

__all__ = ["band_peak", "band_sup", "BAND_RTOL"]

#: Relative accuracy of the band peak (the iteration stops when a level this far above the
#: largest value seen has no crossing interval in the band).
BAND_RTOL = 1e-9
#: Points of the even grid on the unit circle that seeds the peak of a discrete G.
UNIT_CIRCLE_SEED = 512
#: Largest number of level-set iterations (each at least doubles the accuracy; 30 is ample).
MAX_ITER = 30


def _crossings(A, B, C, D: float, gamma: float) -> np.ndarray:
    """Frequencies ω ≥ 0 where |G(jω)| = γ (imaginary eigenvalues of H(γ))."""
    r = gamma * gamma - D * D
    if r == 0.0:
        r = np.finfo(float).eps * gamma * gamma
    Ar = A + np.outer(B[:, 0], C[0]) * (D / r)
    n = A.shape[0]
    H = np.block([[Ar, np.outer(B[:, 0], B[:, 0]) / r],
                  [-np.outer(C[0], C[0]) * (1.0 + D * D / r), -Ar.T]])
    ev = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(ev))) if ev.size else 1.0)
    on_axis = ev[np.abs(ev.real) <= 1e-8 * scale]
    w = np.sort(np.abs(on_axis.imag))
    return w[: 2 * n]


def band_peak(G, lo: float, hi: float) -> tuple[float, float]:
    """(sup |G(jω)|, where) over ω ∈ [lo, hi] rad/s of a stable LTI G (discrete: its unit circle
    frequencies, hi ≤ π/Ts), to :data:`BAND_RTOL` relative."""
    Gs = as_ss(G)
    lo, hi = float(lo), float(hi)
    if Gs.nstates == 0:
        return abs(float(Gs.D[0, 0])), lo
    if is_discrete(Gs):
        ax = Axis(timebase(Gs))
        Gp = ax.to_prototype(Gs)
        wp = ax.warp(np.array([lo, hi]))
        # a seed on the unit circle itself, evenly in ω: the prototype's log grid spends its points
        # on the decades the bilinear map stretches towards π/Ts, and the level set of an
        # ill-conditioned prototype can miss an interior peak that this grid sees
        w = np.linspace(lo, hi, UNIT_CIRCLE_SEED)
        vals = np.abs(freqresp(Gs, w))
        k = int(np.argmax(vals))
        at, left, right = ax.warp(w[[k, max(k - 1, 0), min(k + 1, w.size - 1)]])
        v, wpk = _peak(Gp, float(wp[0]), float(wp[1]), seed=(float(vals[k]), float(at), float(left), float(right)))
        return v, float(ax.unwarp(wpk))
    return _peak(Gs, lo, hi)


def band_sup(G, lo: float, hi: float) -> tuple[float, float]:
    """(sup |G|, where) over [lo, hi] like :func:`band_peak`, where ``hi`` may be ∞ (or beyond
    π/Ts): a discrete G to π/Ts; a continuous G to far above every pole of it, beyond which |G|
    tends to |D| (then "where" is ∞)."""
    Gs = as_ss(G)
    lo, hi = float(lo), float(hi)
    if is_discrete(Gs):
        return band_peak(Gs, lo, min(hi, np.pi / timebase(Gs)))
    if np.isfinite(hi):
        return band_peak(Gs, lo, hi)
    poles = np.abs(np.linalg.eigvals(np.asarray(Gs.A, float))) if Gs.nstates else np.array([])
    top = max([1.0, 1e3 * lo, *(1e3 * poles)])
    v, w = band_peak(Gs, lo, max(top, lo * 1.001 + 1e-300))
    d = abs(float(Gs.D[0, 0]))
    return (v, w) if v >= d else (d, float("inf"))


def _peak(G, lo: float, hi: float, seed=None) -> tuple[float, float]:
    """``seed``: (value, where, bracket low, bracket high) of a largest value already seen."""
    A, B, C = (np.asarray(M, float) for M in (G.A, G.B, G.C))
    D = float(G.D[0, 0])
    grid = np.geomspace(max(lo, 1e-300), max(hi, lo * (1 + 1e-12)), 64) if lo > 0 else np.linspace(lo, hi, 64)
    vals = np.abs(freqresp(G, grid))
    k = int(np.argmax(vals))
    best, where = float(vals[k]), float(grid[k])
    bracket = (float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)]))
    if seed is not None and seed[0] > best:
        best, where, bracket = float(seed[0]), float(seed[1]), (float(seed[2]), float(seed[3]))
    if not best > 0:  # G vanishes on the grid (Q = 0): no level set to iterate on
        return _polish(G, best, where, (lo, hi))
    for _ in range(MAX_ITER):
        level = best * (1 + 2 * BAND_RTOL)
        cuts = np.unique(np.clip(np.concatenate([[lo], _crossings(A, B, C, D, level), [hi]]), lo, hi))
        if cuts.size < 2:
            break
        mids = 0.5 * (cuts[:-1] + cuts[1:])
        mv = np.abs(freqresp(G, mids))
        j = int(np.argmax(mv))
        if mv[j] <= level:
            break
        best, where, bracket = float(mv[j]), float(mids[j]), (float(cuts[j]), float(cuts[j + 1]))
    return _polish(G, best, where, bracket)


def _polish(G, best: float, where: float, bracket: tuple) -> tuple[float, float]:
    """The local maximum of |G| in ``bracket`` (Brent's method), where the level set's last
    interval left it: the crossings of a sharp peak are computed to eigenvalue accuracy only."""
    from scipy.optimize import minimize_scalar

    a, b = bracket
    if not b > a:
        return best, where
    f = response_function(G)  # decomposed once: the search evaluates one point at a time
    res = minimize_scalar(lambda w: -abs(complex(f([w])[0])), bounds=(a, b), method="bounded",
                          options={"xatol": 1e-12 * max(abs(b), 1.0)})
    if res.success and -res.fun > best:
        return float(-res.fun), float(res.x)
    return best, where
