"""SISO state-space systems: conversion, time base, finiteness, stability and properness checks,
inverse, minimal realization, and zeros/poles/gain forms.

Everything is SISO. A system with ``dt = 0`` (or ``None``) is continuous time; a system with a
sampling period ``dt = Ts > 0`` is discrete time. Systems are held as
:class:`control.StateSpace` (a state space cannot hold an improper transfer function, so those are
refused by :func:`as_ss`); long transfer-function coefficient vectors are avoided because their
roots lose accuracy fast with the order.
"""

from __future__ import annotations

import copyreg

import control as ct
import numpy as np

from qsynth.core.errors import DataError, ImproperError, UnstableError

__all__ = [
    "STABILITY_TOL",
    "is_discrete",
    "timebase",
    "as_ss",
    "require_finite",
    "is_stable",
    "relative_degree",
    "require_stable",
    "require_proper",
    "ss_inverse",
    "minreal",
    "zpk_tf",
    "zpk_discrete",
    "zpk_string",
]

def _reduce_state_space(sys: ct.StateSpace):
    """Pickle a StateSpace as its matrices and time base (python-control 0.10 keeps two lambdas on
    every instance, which pickle refuses): designs and problems can then go to worker processes."""
    return ct.ss, (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D), sys.dt)


copyreg.pickle(ct.StateSpace, _reduce_state_space)

#: A pole with real part above ``-STABILITY_TOL`` (rad/s) counts as not stable; in discrete
#: time, a pole with modulus above ``1 - STABILITY_TOL``.
STABILITY_TOL = 1e-9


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
