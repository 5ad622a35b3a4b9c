"""Coprime factors P = N D⁻¹ with the Bezout identity X N + Y D = U (paper eq. 1–3): the record and its checks."""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from qsynth.core.errors import DesignError, FactorizationError, GainsError
from qsynth.core.lti import (
    as_ss,
    freqresp,
    is_discrete,
    log_grid,
    minreal,
    relative_degree,
    require_stable,
    ss_inverse,
    timebase,
)

__all__ = ['BEZOUT_TOL', 'CoprimeFactors', 'finish_factors']


#: Largest |X N + Y D − U| accepted on the check grid 1e-3 … 1e5 rad/s.
BEZOUT_TOL = 1e-9


def _poly(p) -> np.ndarray:
    return np.trim_zeros(np.atleast_1d(np.asarray(p, dtype=float)), "f")


def _tf(num, den) -> ct.TransferFunction:
    return ct.tf(_poly(num), _poly(den))


def _hurwitz_or_raise(poly, what: str, err=GainsError, tol: float = 1e-10) -> None:
    roots = np.roots(_poly(poly))
    if roots.size and np.max(roots.real) >= -tol:
        worst = roots[np.argmax(roots.real)]
        raise err(f"{what}: closed-loop pole at {worst:.6g} is not in the open left half-plane")


@dataclass(frozen=True)
class CoprimeFactors:
    """Stable factors of a SISO plant and its nominal controller, with U = X N + Y D.

    Attributes
    ----------
    N, D, X, Y, U, Uinv : control.StateSpace
        Factors in RH∞ (continuous time, or discrete with dt = Ts: every pole strictly inside
        the unit circle). ``Uinv = U⁻¹`` is stable too (U unimodular).
    plant : control.TransferFunction
        The nominal plant P = N D⁻¹ (may have a pole at s = 0); for discrete factors the
        sampled plant P_d = z⁻¹ ZOH{P e^{−s·delay}} (pole at z = 1).
    controller : control.TransferFunction
        The nominal controller C0 = Y⁻¹ X (paper eq. 4), e.g. C_PID, or the discrete PID C_d.
    Y_over_N : control.TransferFunction
        Q_min = Y N⁻¹ (section 4, step 2a); improper in general (non-causal in z: N carries
        the delays), so kept as a transfer function and only ever evaluated on a grid or
        multiplied by a filter (see :attr:`q_min_relative_degree`).
    info : dict
        How the factors were made (gains, τ, τ_d, or the general construction).
    Ts : float or None
        Sampling period [s] of discrete factors; None for continuous ones.
    """

    N: ct.StateSpace
    D: ct.StateSpace
    X: ct.StateSpace
    Y: ct.StateSpace
    U: ct.StateSpace
    Uinv: ct.StateSpace
    plant: ct.TransferFunction
    controller: ct.TransferFunction
    Y_over_N: ct.TransferFunction
    info: dict = field(default_factory=dict, compare=False)
    Ts: float | None = None

    # -- the 2-DOF structure -------------------------------------------------------------
    def free_parameter(self, Q) -> ct.StateSpace:
        """``Q`` as state space on the factors' time base, or :class:`DesignError` naming
        both when Q is continuous and the factors discrete (or the periods differ)."""
        if np.isscalar(Q) or getattr(Q, "dt", 0) is None:  # a gain, or no time base (python-control's None)
            return as_ss(Q)
        q_ts = timebase(Q) if is_discrete(Q) else None
        if is_discrete(Q) != (self.Ts is not None) or (self.Ts is not None and q_ts != self.Ts):
            q_txt = f"dt = {Q.dt!r}" if is_discrete(Q) else "continuous (dt = 0)"
            f_txt = f"Ts = {self.Ts!r} s" if self.Ts is not None else "continuous"
            raise DesignError(f"Q is {q_txt} but the factors are {f_txt}; Q must have the factors' time base")
        return as_ss(Q)

    def sensitivity(self, Q=0.0) -> ct.StateSpace:
        """S = (Y − N Q) U⁻¹ D (section 4); Q = 0 gives 1/(1 + P C0)."""
        Qs = self.free_parameter(Q)
        return (self.Y - self.N * Qs) * self.Uinv * self.D

    def complementary(self, Q=0.0) -> ct.StateSpace:
        """T = (X + Q D) U⁻¹ N, so that S + T = 1."""
        Qs = self.free_parameter(Q)
        return (self.X + Qs * self.D) * self.Uinv * self.N

    @property
    def feedforward(self) -> ct.StateSpace:
        """The paper's choice K = U⁻¹ (section 5.1): r → q is then N U⁻¹, the PID's tracking."""
        return self.Uinv

    def tracking(self, K=None) -> ct.StateSpace:
        """Nominal command response r → q = N K (with K = U⁻¹ by default)."""
        return self.N * (self.Uinv if K is None else as_ss(K))

    @property
    def beta_map(self) -> ct.StateSpace:
        """[q; u] → β = D q − N u (eq. 7), a 1×2 system."""
        return _row(self.D, -self.N)

    @property
    def xi_map(self) -> ct.StateSpace:
        """[q; u] → ξ = X q + Y u (eq. 8), a 1×2 system."""
        return _row(self.X, self.Y)

    def q_min_response(self, omega) -> np.ndarray:
        """Q_min(jω) = Y N⁻¹ on a grid; for discrete factors Y(z)/N(z) at z = e^{jωTs},
        from the two stable factors' own responses (no improper realization needed)."""
        if self.Ts is not None:
            w = np.asarray(omega, float)
            return freqresp(self.Y, w) / freqresp(self.N, w)
        return freqresp(self.Y_over_N, omega)

    @property
    def q_min_relative_degree(self) -> int:
        """Relative degree of Q_min = Y N⁻¹ (≤ 0): ``−k`` means Q_min leads by k samples
        (discrete) or has k excess zeros (continuous). A filter with relative degree ≥ k,
        e.g. ``((1 − a)/(z − a))^k`` or ``z^{−k}``, makes Q_min · filter proper (step 2d)."""
        return int(relative_degree(self.Y) - relative_degree(self.N))

    @property
    def q_min_unstable_poles(self) -> np.ndarray:
        """Zeros of N outside the stable region (Re ≥ 0, or |z| ≥ 1): poles of Q_min that a
        filter cannot remove. A fractional plant delay or a fast mode can put a sampling zero of
        N outside the unit circle."""
        z = np.asarray(ct.zeros(self.N), complex) if self.N.nstates else np.array([], complex)
        bad = np.abs(z) >= 1.0 if self.Ts is not None else z.real >= 0.0
        return z[bad]

    def bezout_residual(self, omega=None) -> float:
        """max over ω of |X N + Y D − U| (default grid 1e-3 … 1e5 rad/s, 2000 points; for
        discrete factors 1e-3 rad/s … π/Ts)."""
        if omega is None:
            w = log_grid(1e-3, 1e5, 2000) if self.Ts is None else log_grid(1e-3, Ts=self.Ts, n=2000)
        else:
            w = np.asarray(omega, float)
        lhs = freqresp(self.X, w) * freqresp(self.N, w) + freqresp(self.Y, w) * freqresp(self.D, w)
        return float(np.max(np.abs(lhs - freqresp(self.U, w))))


def _row(a, b) -> ct.StateSpace:
    """[a b] as a 1×2 state-space system."""
    a, b = as_ss(a), as_ss(b)
    sa = ct.append(a, b)  # diag(a, b)
    return ct.ss(sa.A, sa.B, np.ones((1, 2)) @ sa.C, np.ones((1, 2)) @ sa.D, sa.dt)


def _finish(N, D, X, Y, U_tf, plant_tf, ctrl_tf, info) -> CoprimeFactors:
    N, D, X, Y = (require_stable(minreal(as_ss(f)), name) for f, name in ((N, "N"), (D, "D"), (X, "X"), (Y, "Y")))
    if relative_degree(U_tf) != 0:
        raise FactorizationError(
            f"U = X N + Y D has relative degree {relative_degree(U_tf)}, so U⁻¹ is improper and U is not "
            "unimodular; with a derivative gain Kv > 0 the derivative filter tau_d must be > 0"
        )
    U = require_stable(minreal(ct.ss(U_tf)), "U")
    Uinv = ss_inverse(U, "U")
    try:
        require_stable(Uinv, "U⁻¹")
    except Exception as exc:  # re-raise as a factorization problem
        raise FactorizationError(f"U is not unimodular: {exc}") from exc
    yn = ct.tf(Y) / ct.tf(N)
    yn = ct.minreal(yn, tol=1e-9, verbose=False)
    f = CoprimeFactors(N=N, D=D, X=X, Y=Y, U=U, Uinv=Uinv, plant=plant_tf, controller=ctrl_tf, Y_over_N=yn, info=info)
    res = f.bezout_residual()
    if not res <= BEZOUT_TOL * max(1.0, float(np.max(np.abs(freqresp(U, log_grid(1e-3, 1e5, 50)))))):
        raise FactorizationError(f"Bezout identity X N + Y D = U fails: residual {res:.3g} exceeds {BEZOUT_TOL:g}")
    return f


def finish_factors(N, D, X, Y, U, Y_over_N, plant_tf, ctrl_tf, info, Ts) -> CoprimeFactors:
    """Checks shared by the discrete constructors: every factor stable (|z| < 1), U
    unimodular, Bezout on (0, π/Ts]."""
    N, D, X, Y = (require_stable(f, name) for f, name in ((N, "N"), (D, "D"), (X, "X"), (Y, "Y")))
    U = require_stable(U, "U")
    if abs(float(U.D[0, 0])) < 1e-12:
        raise FactorizationError(f"U = X N + Y D is strictly proper (U(∞) = {float(U.D[0, 0]):g}); U⁻¹ is not causal")
    Uinv = ss_inverse(U, "U")
    try:
        require_stable(Uinv, "U⁻¹")
    except Exception as exc:
        raise FactorizationError(f"U is not unimodular: {exc}") from exc
    f = CoprimeFactors(N=N, D=D, X=X, Y=Y, U=U, Uinv=Uinv, plant=plant_tf, controller=ctrl_tf, Y_over_N=Y_over_N,
                       info=info, Ts=Ts)
    res = f.bezout_residual()
    scale = max(1.0, float(np.max(np.abs(freqresp(U, log_grid(1e-3, Ts=Ts, n=50))))))
    if not res <= BEZOUT_TOL * scale:
        raise FactorizationError(f"Bezout identity X N + Y D = U fails: residual {res:.3g} exceeds {BEZOUT_TOL:g}")
    return f
