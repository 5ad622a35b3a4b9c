"""Exact and gridded H-infinity and H2 norms of SISO systems.

Norm conventions
----------------
* H-infinity: ``‖G‖∞ = sup_ω |G(jω)|`` (paper eq. 10). Exact value by the Hamiltonian
  method (SLICOT ``ab13dd`` through :func:`control.linfnorm`, and the level-set iteration of
  :mod:`qsynth.core.band_peak`), with the peak frequency that grid refinement needs.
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

from qsynth.core.band_peak import band_peak
from qsynth.core.frequency_response import quadrature_weights
from qsynth.core.systems import as_ss, is_stable, timebase

__all__ = ["HinfNorm", "hinf_norm", "h2_norm", "grid_hinf", "grid_h2"]


@dataclass(frozen=True)
class HinfNorm:
    """Exact H-infinity norm and the frequency (rad/s) where it is attained."""

    value: float
    peak_frequency: float

    def __float__(self) -> float:
        return float(self.value)


def hinf_norm(sys, tol: float = 1e-10) -> HinfNorm:
    """Exact ‖G‖∞ of a stable system by the Hamiltonian method (paper eq. 10).

    Two exact methods, the larger value returned: SLICOT ``ab13dd`` (through
    :func:`control.linfnorm`; its symplectic-pencil form for a discrete system, sup over the
    unit circle) and the level-set iteration of :func:`qsynth.core.band_peak.band_peak` over
    the band where the response can peak (continuous: two decades beyond the poles on either
    side, above which |G| tends to |D|, which ``ab13dd`` covers; discrete: (0, π/Ts], from 10⁻⁸
    π/Ts), which starts from a log and a linear grid and polishes the peak it finds. Either
    can only miss a peak, never invent one, so the larger is the supremum. ``ab13dd`` alone is
    not enough: on discrete R·Q with poles at |z| ≈ 0.9987 it was measured 3–7 % below the
    supremum (found by both the level set and a 2·10⁶-point grid). The peak frequency is in
    rad/s in both cases. Returns ``HinfNorm(inf, nan)`` for a system that is not stable.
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
    else:
        hi = np.pi / Ts
        lo = hi * 1e-8
    v, w = band_peak(G, lo, hi)
    if v > value:
        return HinfNorm(float(v), float(w))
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
