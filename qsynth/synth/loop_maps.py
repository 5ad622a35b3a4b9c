"""The closed-loop maps of the 2-DOF structure that the design works with, each affine in Q
(X = 1 for the PID factorization):

    S = (Y − N Q) U⁻¹ D            sensitivity (output objective)
    P S = N (Y − N Q) U⁻¹           torque disturbance at the plant input → angle
    C_Q = (X + D Q)/(Y − N Q)       the equivalent feedback controller, |u/q| (noise)

and the DC facts the DC condition rests on.
"""

from __future__ import annotations

import control as ct
import numpy as np

from qsynth.core.defaults import DEFAULT_WEIGHT_CORNER, GRID_HIGH, GRID_LOW
from qsynth.core.errors import DesignError
from qsynth.core.lti import as_ss, freqresp, is_discrete, log_grid
from qsynth.factors.coprime import CoprimeFactors

__all__ = ["dc_gain", "value_at", "integrates", "disturbance_sensitivity", "noise_gain", "default_weight", "INTEGRATOR_TOL", "noise_rho", "noise_q_bound"]

#: |Y(0)| below this fraction of max |Y| on the default band counts as Y(0) = 0 (general factors).
INTEGRATOR_TOL = 1e-9


def value_at(sys, point: complex) -> complex:
    """G at one complex point (s, or z for a discrete system): C (point·I − A)⁻¹ B + D, exactly
    (:func:`dc_gain` is the point s = 0 / z = 1 in real arithmetic)."""
    G = as_ss(sys)
    if G.nstates == 0:
        return complex(G.D[0, 0])
    A = np.asarray(G.A, float)
    h = np.linalg.solve(point * np.eye(A.shape[0]) - A, np.asarray(G.B, float))
    return complex((np.asarray(G.C, float) @ h)[0, 0] + G.D[0, 0])


def dc_gain(sys) -> float:
    """G(0) = −C A⁻¹ B + D of a stable state-space system (or a scalar), exactly; for a
    discrete system G(z = 1) = C (I − A)⁻¹ B + D."""
    G = as_ss(sys)
    d = float(G.D[0, 0])
    if G.nstates == 0:
        return d
    A = np.asarray(G.A, float)
    if is_discrete(G):
        h = np.linalg.solve(np.eye(A.shape[0]) - A, np.asarray(G.B, float))
        return float((np.asarray(G.C, float) @ h)[0, 0] + d)
    h = np.linalg.solve(A, np.asarray(G.B, float))
    return float(-(np.asarray(G.C, float) @ h)[0, 0] + d)


def integrates(factors: CoprimeFactors) -> bool:
    """True when the nominal controller C0 = X/Y has a pole at s = 0, i.e. Y(0) = 0.

    PID factorization: ``Ki > 0`` (``factors.info["gains"]``). General factors:
    |Y(0)| ≤ :data:`INTEGRATOR_TOL` · max |Y(jω)| on the default band (:data:`~qsynth.core.defaults.GRID_LOW` … ``GRID_HIGH``).
    """
    info = factors.info or {}
    if info.get("kind") in ("pid", "pid-discrete") and "gains" in info:
        return float(info["gains"].Ki) > 0
    y0 = abs(dc_gain(factors.Y))
    ymax = float(np.max(np.abs(freqresp(factors.Y, log_grid(GRID_LOW, GRID_HIGH, 200)))))
    return y0 <= INTEGRATOR_TOL * max(ymax, 1e-300)


def disturbance_sensitivity(factors: CoprimeFactors, Q=0.0) -> ct.StateSpace:
    """P S = N (Y − N Q) U⁻¹: torque disturbance at the plant input → angle ."""
    Qs = as_ss(Q)
    return factors.N * (factors.Y - factors.N * Qs) * factors.Uinv


def noise_gain(factors: CoprimeFactors, Q, omega) -> np.ndarray:
    """|u/q|(jω) = |C_Q(jω)| = |(X + D Q)/(Y − N Q)| on ``omega`` ( X = 1 for the
    PID factorization, and Q = 0 gives the nominal controller's |C0|)."""
    w = np.atleast_1d(np.asarray(omega, float))
    f = factors
    q = freqresp(as_ss(Q), w)
    X, Y, N, D = (freqresp(g, w) for g in (f.X, f.Y, f.N, f.D))
    return np.abs((X + D * q) / (Y - N * q))


def default_weight(corner: float = DEFAULT_WEIGHT_CORNER) -> ct.StateSpace:
    """First-order low-pass ``ω_w/(s + ω_w)`` (strictly proper, so ‖W S‖₂ is finite)."""
    if not (np.isfinite(corner) and corner > 0):
        raise DesignError(f"weight corner = {corner!r} rad/s must be positive")
    return ct.ss(ct.tf([corner], [1.0, corner]))


def noise_rho(factors, k: float, omega) -> np.ndarray:
    """ρ_k(ω) = (k − 1)|X||Y| / (|Y||D| + k|X||N|): by the triangle inequality |Q| ≤ ρ_k gives
    |C_Q| ≤ k |C0|, C_Q = (X + D Q)/(Y − N Q) the equivalent feedback controller."""
    f = factors
    w = np.asarray(omega, float)
    X, Y, N, D = (np.abs(freqresp(g, w)) for g in (f.X, f.Y, f.N, f.D))
    return (k - 1) * X * Y / np.maximum(Y * D + k * X * N, 1e-300)


def noise_q_bound(factors, Ts, k: float, w0: float, grid_top: float) -> float:
    """min of ρ_k over ω ≥ w0: up to π/Ts on the unit circle; in continuous time up to 10⁴ × the
    grid's top and at ω = ∞ (the D matrices)."""
    f = factors
    if Ts is not None:  # the unit circle ends at Nyquist; no limit ω → ∞ beyond it
        ny = np.pi / Ts
        w = np.logspace(np.log10(min(w0, ny)), np.log10(ny), 400)
        rho = float(np.min(noise_rho(f, k, w)))
    else:
        top = max(grid_top, w0)
        w = np.logspace(np.log10(w0), np.log10(top) + 4, 400)
        rho = float(np.min(noise_rho(f, k, w)))
        X, Y, N, D = (abs(float(as_ss(g).D[0, 0])) for g in (f.X, f.Y, f.N, f.D))
        den = Y * D + k * X * N
        if den > 0:
            rho = min(rho, (k - 1) * X * Y / den)
    if not (np.isfinite(rho) and rho > 0):
        raise DesignError(f"the noise bound |C_Q| ≤ {k:g}|C0| above {w0:.4g} rad/s leaves no room for Q "
                          f"(|Q| ≤ {rho:.3g}); choose a higher corner or noise_factor=None")
    return rho
