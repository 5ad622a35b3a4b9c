"""Stable basis functions for the Ritz approximation of Q (paper eq. 11–12).

Q is a linear combination of fixed stable functions (Boyd & Barratt 1991, ch. 15)

    Q(s) = θ₀ + Σ_{k=1}^{n} θ_k φ_k(s)                     (θ₀ = 0 with a roll-off)

and the *order* of Q is n, the number of states of the realization below.

Both bases here are generalized orthonormal basis functions (Takenaka–Malmquist / Kautz):

    φ_k(s) = √(2 p_k)/(s + p_k) · Π_{j<k} (s − p_j)/(s + p_j)             (real p_k > 0)

and, for a quadratic factor s² + a₁ s + a₀ (a₁, a₀ > 0), the Kautz pair

    √(2 a₁) s/(s² + a₁ s + a₀),   √(2 a₁ a₀)/(s² + a₁ s + a₀),   all-pass (s² − a₁ s + a₀)/(s² + a₁ s + a₀).

They are orthonormal in H2 for any pole set, nested (the basis of order n is a prefix of the
basis of order 2n, so the convex optimum cannot get worse with order), and realized as a
cascade of first- and second-order sections with all-pass links, so the realization stays well
conditioned even with repeated poles — where the partial fractions (a/(s+a))^k
are not.

* ``"laguerre"`` (default): every p_k = a. One tuning number, an exactly nested family, and
  the cascade is a lower-triangular Toeplitz A with −a on the diagonal: its conditioning does
  not grow with n.
* ``"poles"``: distinct real poles from a van der Corput sequence in log ω over a band, so the
  first n poles are always a prefix of the first 2n (nested) and spread evenly at every n.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.errors import DesignError

__all__ = ["Basis", "Section", "laguerre_basis", "pole_basis", "gobf_basis", "make_basis", "van_der_corput"]


@dataclass(frozen=True)
class Section:
    """One cascade section: a real pole (``a0 = None``, pole ``a1``) or s² + a1 s + a0."""

    a1: float
    a0: float | None = None

    @property
    def size(self) -> int:
        return 1 if self.a0 is None else 2


@dataclass(frozen=True, eq=False)
class Basis:
    """A nested set of orthonormal stable functions realized as one cascade.

    Attributes
    ----------
    name : str
    sections : tuple of Section
    A, B : ndarray
        Cascade realization, ``x' = A x + B u``.
    C : ndarray, shape (n, n)
        Row k gives φ_k = C[k] x.
    """

    name: str
    sections: tuple
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    def evaluate(self, omega) -> np.ndarray:
        """φ_k(jω) on a grid, shape (len(ω), n), from the closed-form section products."""
        return self.evaluate_s(1j * np.asarray(omega, float))

    def evaluate_s(self, points) -> np.ndarray:
        """φ_k(s) at complex points s (e.g. a pole of the loop inside the left half-plane), shape
        (len(s), n): the same section products as :meth:`evaluate`, which is s = jω."""
        s = np.asarray(points, complex).ravel()[:, None]
        cols = []
        chain = np.ones((s.shape[0], 1), complex)
        for sec in self.sections:
            if sec.a0 is None:
                p = sec.a1
                cols.append(chain * np.sqrt(2 * p) / (s + p))
                chain = chain * (s - p) / (s + p)
            else:
                a1, a0 = sec.a1, sec.a0
                den = s * s + a1 * s + a0
                cols.append(chain * np.sqrt(2 * a1) * s / den)
                cols.append(chain * np.sqrt(2 * a1 * a0) / den)
                chain = chain * (s * s - a1 * s + a0) / den
        if not cols:
            return np.zeros((s.shape[0], 0), complex)
        return np.hstack(cols)

    def system(self, theta, d: float = 0.0) -> ct.StateSpace:
        """Q = d + Σ θ_k φ_k as one state-space realization (output map θᵀ C)."""
        theta = np.asarray(theta, float).ravel()
        if theta.size != self.n:
            raise DesignError(f"basis of order {self.n} needs {self.n} coefficients, got {theta.size}")
        if self.n == 0:
            return ct.ss([], [], [], [[float(d)]])
        return ct.ss(self.A, self.B, (theta @ self.C)[None, :], [[float(d)]])


def gobf_basis(sections, name: str = "gobf") -> Basis:
    """The orthonormal cascade of ``sections`` (see the module docstring).

    Realization per section with input u_k (the all-pass chain so far):
    real pole p:  x' = −p x + u_k,  φ = √(2p) x,  u_{k+1} = u_k − 2p x;
    quadratic (ω_n = √a₀), scaled so both states have unit scale:
    w₁' = ω_n w₂,  w₂' = −ω_n w₁ − a₁ w₂ + u_k,  φ_a = √(2a₁) w₂,  φ_b = √(2a₁) w₁,
    u_{k+1} = u_k − 2a₁ w₂.
    """
    secs = tuple(sections)
    n = sum(s.size for s in secs)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((n, n))
    # the chain input of the current section as a row over (states, u): u_k = L x + 1·u
    L = np.zeros(n)
    i = 0
    for sec in secs:
        if sec.a1 <= 0 or (sec.a0 is not None and sec.a0 <= 0):
            raise DesignError(f"basis section {sec} is not stable: its coefficients must be positive")
        if sec.a0 is None:
            p = sec.a1
            A[i, :] += L
            A[i, i] += -p
            B[i, 0] = 1.0
            C[i, i] = np.sqrt(2 * p)
            L = L.copy()
            L[i] += -2 * p
            i += 1
        else:
            a1, wn = sec.a1, np.sqrt(sec.a0)
            A[i, i + 1] = wn
            A[i + 1, :] += L
            A[i + 1, i] += -wn
            A[i + 1, i + 1] += -a1
            B[i + 1, 0] = 1.0
            C[i, i + 1] = np.sqrt(2 * a1)
            C[i + 1, i] = np.sqrt(2 * a1)
            L = L.copy()
            L[i + 1] += -2 * a1
            i += 2
    return Basis(name, secs, A, B, C)


def laguerre_basis(order: int, pole: float) -> Basis:
    """Laguerre functions √(2a)/(s+a)·((s−a)/(s+a))^{k−1}, k = 1…order."""
    _check_order(order)
    if not (np.isfinite(pole) and pole > 0):
        raise DesignError(f"Laguerre pole a = {pole!r} rad/s must be positive")
    return gobf_basis([Section(float(pole))] * int(order), f"laguerre(a={pole:.4g})")


def van_der_corput(k: int) -> float:
    """k-th point (k ≥ 1) of the base-2 van der Corput sequence in (0, 1)."""
    x, denom = 0.0, 1.0
    while k:
        denom *= 2
        k, r = divmod(k, 2)
        x += r / denom
    return x


def pole_basis(order: int, band: tuple[float, float]) -> Basis:
    """Orthonormal functions of distinct real poles p_k = lo·(hi/lo)^{v_k}, v_k the van der
    Corput sequence (v = ½, ¼, ¾, ⅛, …): nested, and evenly spread in log ω at every order."""
    _check_order(order)
    lo, hi = map(float, band)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise DesignError(f"pole band {band!r} must satisfy 0 < low < high")
    poles = [lo * (hi / lo) ** van_der_corput(k) for k in range(1, int(order) + 1)]
    return gobf_basis([Section(p) for p in poles], f"poles({lo:.3g}–{hi:.3g})")


def make_basis(kind: str, order: int, pole: float, band: tuple[float, float]) -> Basis:
    """``kind`` ∈ {"laguerre", "poles"}."""
    if kind == "laguerre":
        return laguerre_basis(order, pole)
    if kind == "poles":
        return pole_basis(order, band)
    raise DesignError(f"unknown basis {kind!r}; choose 'laguerre' or 'poles'")


def _check_order(order) -> None:
    if not (isinstance(order, (int, np.integer)) and order >= 0):
        raise DesignError(f"basis order = {order!r} must be a non-negative integer")
