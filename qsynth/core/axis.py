"""The axis of a design problem: the continuous frequency axis or the unit circle, and the exact
bilinear change of variable between a discrete Q and its continuous prototype."""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.systems import as_ss

__all__ = ["Axis"]


@dataclass(frozen=True)
class Axis:
    """The frequency axis of a problem: continuous (``Ts = None``) or the unit circle (dt = Ts).

    The optimizing synthesizers parameterize Q by a stable, proper *prototype* Q'(s) and realize

        Q = Q'                                   (continuous)
        Q(z) = Q'(s) at s = (2/Ts)(z − 1)/(z + 1)  (discrete: the bilinear map, exact)

    The bilinear map is a bijection between stable proper rational functions of s and of z, so
    "every decision vector is a stable Q" carries over, and Q(e^{jωTs}) = Q'(j ω'), ω' =
    (2/Ts) tan(ωTs/2) (:meth:`warp`). It is a change of variable, not an approximation: the
    objective and the constraint are evaluated with the discrete factors and the discrete R on
    the unit circle, and Q is verified there. The Tustin images of the Laguerre functions of
    pole a span exactly the discrete Laguerre space of pole α = (1 − aTs/2)/(1 + aTs/2) (with
    the constant), so the convex program's basis is the discrete Laguerre basis up to a change
    of coordinates that the SVD orthonormalization removes.
    """

    Ts: float | None = None

    @property
    def discrete(self) -> bool:
        return self.Ts is not None

    @property
    def nyquist(self) -> float:
        return np.pi / self.Ts if self.Ts is not None else np.inf

    def warp(self, omega) -> np.ndarray:
        """Prototype frequency ω' of ω (identity for continuous)."""
        w = np.asarray(omega, float)
        if self.Ts is None:
            return w
        return (2.0 / self.Ts) * np.tan(np.minimum(w, self.nyquist * (1 - 1e-12)) * self.Ts / 2)

    def unwarp(self, omega_p) -> np.ndarray:
        w = np.asarray(omega_p, float)
        return w if self.Ts is None else (2.0 / self.Ts) * np.arctan(w * self.Ts / 2)

    def realize(self, prototype) -> ct.StateSpace:
        """Q from its prototype Q' (identity, or the exact bilinear map at Ts)."""
        Qp = as_ss(prototype)
        if self.Ts is None:
            return Qp
        if Qp.nstates == 0:
            return ct.ss([], [], [], Qp.D, self.Ts)
        Qd = ct.sample_system(ct.ss(Qp.A, Qp.B, Qp.C, Qp.D), self.Ts, method="tustin")
        return ct.ss(Qd.A, Qd.B, Qd.C, Qd.D, self.Ts)

    def to_prototype(self, Q) -> ct.StateSpace:
        """The prototype Q'(s) = Q(z) at z = (1 + sTs/2)/(1 − sTs/2), exact (identity for
        continuous). With M = (I + A_d)⁻¹: A = (2/Ts) M (A_d − I), B = (2/Ts) M B_d,
        C = 2 C_d M, D = D_d − C_d M B_d (substitute z and expand; needs no z-pole at −1)."""
        Qs = as_ss(Q)
        if self.Ts is None:
            return Qs
        if Qs.nstates == 0:
            return ct.ss([], [], [], Qs.D)
        n = Qs.nstates
        M = np.linalg.inv(np.eye(n) + Qs.A)
        k = 2.0 / self.Ts
        return ct.ss(k * M @ (Qs.A - np.eye(n)), k * M @ Qs.B, 2.0 * Qs.C @ M, Qs.D - Qs.C @ M @ Qs.B)

    def prototype_poles(self, Q) -> np.ndarray:
        """Poles of the prototype of Q: s = (2/Ts)(z − 1)/(z + 1) of its z-poles (z = −1 maps to
        a pole far above every grid: clipped by the caller)."""
        Qs = as_ss(Q)
        p = np.linalg.eigvals(Qs.A) if Qs.nstates else np.array([], complex)
        if self.Ts is None:
            return p
        den = p + 1.0
        den = np.where(np.abs(den) < 1e-12, 1e-12, den)
        return (2.0 / self.Ts) * (p - 1.0) / den


