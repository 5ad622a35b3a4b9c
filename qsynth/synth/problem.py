"""One design problem shared by every synthesizer: objective, constraint, grid, verification.

Objective (paper eq. 11 made finite): the weighted H2 norm of the sensitivity

    J(Q) = ‖W S(Q)‖₂,    S(Q) = (Y − N Q) U⁻¹ D

S → 1 at high frequency, so the unweighted ‖S‖₂ of eq. (11) is infinite; W is strictly
proper (default a first-order low-pass ω_w/(s + ω_w), ω_w = 10 rad/s, which stresses the band
where the PID loop alone rejects disturbances poorly). On the grid,

    J² ≈ Σ_k |a_k − b_k Q(jω_k)|²,   a_k = c_k W Y U⁻¹ D,  b_k = c_k W N U⁻¹ D,  c_k = √(q_k/π)

with trapezoid weights q_k, i.e. the one-sided integral over the grid's band (eq. 13).

Constraint (paper eq. 9–12, with a margin): ``|R(jω) Q(jω)| ≤ bound = 1 − margin`` on the
constraint grid; verified exactly (Hamiltonian H∞) when R is rational, and on R's frequency
data made 10× denser when it is not.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import control as ct
import numpy as np

from ..errors import DataError, DesignError
from ..factorization import CoprimeFactors
from ..frequency_data import FrequencyData
from ..lti import as_ss, freqresp, grid_hinf, h2_norm, hinf_norm, is_discrete, log_grid, quadrature_weights, timebase

__all__ = ["DesignProblem", "default_weight", "RSNorm", "DEFAULT_WEIGHT_CORNER", "Axis"]

#: Corner of the default weight W = ω_w/(s + ω_w) [rad/s].
DEFAULT_WEIGHT_CORNER = 10.0


def default_weight(corner: float = DEFAULT_WEIGHT_CORNER) -> ct.StateSpace:
    """First-order low-pass ``ω_w/(s + ω_w)`` (strictly proper, so ‖W S‖₂ is finite)."""
    if not (np.isfinite(corner) and corner > 0):
        raise DesignError(f"weight corner = {corner!r} rad/s must be positive")
    return ct.ss(ct.tf([corner], [1.0, corner]))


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


@dataclass(frozen=True)
class RSNorm:
    """‖R Q‖∞ with where it peaks and how it was computed."""

    value: float
    peak_frequency: float
    exact: bool
    grid_value: float


@dataclass(frozen=True, eq=False)
class DesignProblem:
    """The shared problem: minimize ‖W S(Q)‖₂ subject to ‖R Q‖∞ ≤ 1 − margin.

    Parameters
    ----------
    factors : CoprimeFactors
    R : control.StateSpace or FrequencyData
        Plant deviation (rational: exact verification; data: dense-grid verification).
    omega : array, optional
        Objective/constraint grid [rad/s] (default 1e-2 … 1e4 rad/s, 400 points, clipped to
        the band of frequency-data R).
    weight : LTI, optional
        W (default :func:`default_weight`).
    margin : float
        Robust-stability margin, ``bound = 1 − margin`` (default 0.05).
    rolloff : bool
        Require Q strictly proper.
    q_hf_bound : float, optional
        Bound on |Q(jω)| above ``q_hf_frequency`` (default: the grid's top decade).
    extra_omega : array
        Constraint-only frequencies added by grid refinement.
    """

    factors: CoprimeFactors
    R: object
    omega: np.ndarray | None = None
    weight: object = None
    margin: float = 0.05
    rolloff: bool = False
    q_hf_bound: float | None = None
    q_hf_frequency: float | None = None
    extra_omega: tuple = ()
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        m = self.margin
        if not (isinstance(m, (int, float, np.floating)) and np.isfinite(m) and 0 <= m < 1):
            raise DesignError(f"robust-stability margin = {m!r} must lie in [0, 1)")
        Ts = getattr(self.factors, "Ts", None)
        top = 1e4 if Ts is None else np.pi / Ts
        if isinstance(self.R, FrequencyData):
            lo, hi = self.R.omega[0], self.R.omega[-1]
            if Ts is not None and lo >= top:
                raise DataError(f"R's frequency data start at {lo:.6g} rad/s, above the Nyquist frequency "
                                f"π/Ts = {top:.6g} rad/s of the discrete factors")
            if self.omega is None:
                w = log_grid(max(1e-2, lo), min(top, hi), 400)
            else:
                w = np.asarray(self.omega, float)
        elif isinstance(self.R, (ct.StateSpace, ct.TransferFunction)):
            R = as_ss(self.R)
            r_ts = timebase(R) if is_discrete(R) else None
            static = R.nstates == 0
            if Ts is not None and r_ts != Ts and not (static and r_ts is None):
                what = "continuous" if r_ts is None else f"discrete with dt = {r_ts:g} s"
                raise DesignError(f"R is {what} but the factors are discrete with Ts = {Ts:g} s; give R on the "
                                  "factors' time base (qs.deviation(discrete_factors, plant) samples it exactly)")
            if Ts is None and r_ts is not None:
                raise DesignError(f"R is discrete with dt = {r_ts:g} s but the factors are continuous; "
                                  f"factorize with Ts = {r_ts:g} for a discrete problem")
            if Ts is not None and static and r_ts is None:
                R = ct.ss([], [], [], R.D, Ts)
            object.__setattr__(self, "R", R)
            w = log_grid(1e-2, top, 400) if self.omega is None else np.asarray(self.omega, float)
        else:
            raise DataError(f"R must be a control.StateSpace or FrequencyData, got {type(self.R).__name__}")
        if w.ndim != 1 or w.size < 2 or np.any(~np.isfinite(w)) or np.any(np.diff(w) <= 0) or w[0] <= 0:
            raise DataError("the design grid must be 1-D, positive and strictly increasing")
        if Ts is not None and w[-1] > top * (1 + 1e-12):
            raise DataError(f"the design grid ends at {w[-1]:.6g} rad/s, above the Nyquist frequency π/Ts = "
                            f"{top:.6g} rad/s of the discrete factors")
        object.__setattr__(self, "omega", w)
        W = default_weight() if self.weight is None else as_ss(self.weight)
        if Ts is None:
            if is_discrete(W):
                raise DesignError(f"the weight W is discrete (dt = {W.dt}) but the factors are continuous")
            if not (W.nstates and abs(W.D[0, 0]) == 0):
                raise DesignError("the weight W must be strictly proper so that ‖W S‖₂ is finite")
        elif not is_discrete(W):
            W = Axis(Ts).realize(W)  # a continuous weight on a discrete problem: its Tustin image
        elif timebase(W) != Ts:
            raise DesignError(f"the weight W has dt = {W.dt} but the factors have Ts = {Ts:g} s")
        object.__setattr__(self, "weight", W)
        if self.q_hf_bound is not None and not (np.isfinite(self.q_hf_bound) and self.q_hf_bound > 0):
            raise DesignError(f"high-frequency bound on |Q| = {self.q_hf_bound!r} must be positive")
        object.__setattr__(self, "extra_omega", tuple(sorted(float(x) for x in self.extra_omega)))

    # -- derived quantities --------------------------------------------------------------
    @property
    def Ts(self) -> float | None:
        """Sampling period of a discrete problem [s] (the factors'), None for a continuous one."""
        return getattr(self.factors, "Ts", None)

    @property
    def axis(self) -> Axis:
        return Axis(self.Ts)

    @property
    def bound(self) -> float:
        return 1.0 - float(self.margin)

    @property
    def constraint_omega(self) -> np.ndarray:
        """Objective grid plus refinement frequencies (sorted, unique)."""
        return np.unique(np.concatenate([self.omega, np.asarray(self.extra_omega, float)]))

    @property
    def band(self) -> str:
        txt = f"{self.omega[0]:.3g}–{self.omega[-1]:.3g} rad/s"
        return txt if self.Ts is None else txt + f" (unit circle, Ts = {self.Ts:g} s)"

    @property
    def R_is_rational(self) -> bool:
        return isinstance(self.R, ct.StateSpace)

    def R_response(self, omega) -> np.ndarray:
        return self.R.at(omega) if isinstance(self.R, FrequencyData) else freqresp(self.R, omega)

    def objective_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) with J(Q)² ≈ Σ |a_k − b_k Q(jω_k)|² on :attr:`omega`."""
        if "ab" not in self._cache:
            w = self.omega
            f = self.factors
            c = np.sqrt(quadrature_weights(w) / np.pi)
            common = c * freqresp(self.weight, w) * freqresp(f.Uinv, w) * freqresp(f.D, w)
            self._cache["ab"] = (common * freqresp(f.Y, w), common * freqresp(f.N, w))
        return self._cache["ab"]

    def hf_mask(self, omega) -> np.ndarray:
        """Frequencies where ``q_hf_bound`` applies."""
        w0 = self.q_hf_frequency if self.q_hf_frequency is not None else self.omega[-1] / 10
        return np.asarray(omega) >= w0

    def with_extra_frequencies(self, freqs) -> "DesignProblem":
        """The same problem with constraint frequencies added (grid refinement)."""
        new = tuple(self.extra_omega) + tuple(float(x) for x in np.atleast_1d(freqs) if np.isfinite(x) and x > 0)
        return replace(self, extra_omega=new, _cache={})

    # -- evaluation of a candidate Q ------------------------------------------------------
    def objective_grid(self, Q) -> float:
        a, b = self.objective_terms()
        return float(np.sqrt(np.sum(np.abs(a - b * freqresp(Q, self.omega)) ** 2)))

    def objective_exact(self, Q) -> float:
        """‖W S(Q)‖₂ from the Gramian of a state-space realization."""
        return h2_norm(self.weight * self.factors.sensitivity(Q))

    def rs_grid(self, Q, omega=None) -> float:
        w = self.constraint_omega if omega is None else omega
        return float(np.max(np.abs(self.R_response(w) * freqresp(Q, w))))

    def rs_verified(self, Q) -> RSNorm:
        """‖R Q‖∞: exact (Hamiltonian) for rational R, else on R's data made 10× denser."""
        grid_value = self.rs_grid(Q)
        if self.R_is_rational:
            h = hinf_norm(self.R * as_ss(Q))
            return RSNorm(h.value, h.peak_frequency, True, grid_value)
        dense = self.R.densified(10)
        lo, hi = self.omega[0], self.omega[-1]
        keep = (dense.omega >= lo) & (dense.omega <= hi)
        g = grid_hinf(dense.values[keep] * freqresp(Q, dense.omega[keep]), dense.omega[keep])
        return RSNorm(g.value, g.peak_frequency, False, grid_value)

    def pointwise_bound(self) -> float:
        """Lower bound: the non-causal optimum with Q(jω_k) free at each grid point.

        min over |Q_k| ≤ ρ_k of |a_k − b_k Q_k| = |b_k| (|Q_min,k| − ρ_k)₊ with Q_min = Y N⁻¹
        and ρ_k = bound/|R_k| (also ≤ q_hf_bound where that applies): the radial projection
        of Q_min onto the disc. Closed form, no solver.
        """
        a, b = self.objective_terms()
        w = self.omega
        qmin = np.abs(a / b)
        rho = self.bound / np.maximum(np.abs(self.R_response(w)), 1e-300)
        if self.q_hf_bound is not None:
            rho = np.where(self.hf_mask(w), np.minimum(rho, self.q_hf_bound), rho)
        return float(np.sqrt(np.sum((np.abs(b) * np.maximum(qmin - rho, 0.0)) ** 2)))
