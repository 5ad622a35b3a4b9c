"""The compiled design problem: every number a synthesizer needs, resolved once and frozen.

Objective (paper eq. 11 made finite): J(Q)² = w_S ‖W S(Q)‖₂² + w_d ‖W_d P S(Q)‖₂², with
S = (Y − N Q) U⁻¹ D and P S = N (Y − N Q) U⁻¹; on the grid J² ≈ Σ_k |a_k − b_k Q(jω_k)|² with
trapezoid weights (:func:`qsynth.synth.compile.objective_terms`). Constraint (eq. 9–12, with a
margin): |R_k(jω) Q(jω)| ≤ bound = 1 − margin for every model k, the DC condition Q(0) = q₀ and,
where the problem has one, the noise bound |Q| ≤ q_hf_bound above q_hf_frequency.

Built by :func:`qsynth.synth.compile.compile_problem`; refinement makes new problems with
:meth:`CompiledProblem.with_extra_frequencies`, which only adds constraint frequencies.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import control as ct
import numpy as np

from qsynth.core.axis import Axis
from qsynth.core.band_peak import band_sup
from qsynth.core.lti import as_ss, freqresp, h2_norm, hinf_norm, is_discrete
from qsynth.models.deviation_model import DeviationModel, ModelCheck
from qsynth.synth.loop_maps import disturbance_sensitivity, noise_rho
from qsynth.synth.modes import pole_radius

__all__ = ["CompiledProblem", "RSNorm"]

#: Grids whose R response a problem keeps, and the bytes they may take (the oldest go first).
_RESPONSE_CACHE = 64
_RESPONSE_CACHE_BYTES = 16 * 2**20


@dataclass(frozen=True)
class RSNorm:
    """max_k ‖R_k Q‖∞ with where it peaks and how it was computed."""

    value: float
    peak_frequency: float
    exact: bool
    grid_value: float


@dataclass(frozen=True, eq=False)
class CompiledProblem:
    """A design problem with every default resolved (module docstring). Build it with
    :func:`~qsynth.synth.compile.compile_problem`; synthesizers and certificates read it."""

    spec: object  #: the ProblemSpec it was compiled from
    factors: object
    Ts: float | None
    omega: np.ndarray  #: objective grid [rad/s], read-only
    weight: ct.StateSpace  #: W on the problem's time base
    disturbance_weight: ct.StateSpace  #: W_d on the problem's time base
    objective: object  #: "output", "input-disturbance" or ("sum", α)
    objective_weights: tuple  #: (w_S, w_d) of J²
    models: tuple  #: the model set, one DeviationModel per R_k
    margin: float
    rolloff: bool
    dc_mode: str  #: "zero", "observer" or "free" ("auto" resolved)
    dc_target: float | None  #: the value Q(0) must take, None when free
    noise_factor: float | None
    q_hf_bound: float | None  #: bound on |Q| above q_hf_frequency (None: none)
    q_hf_frequency: float | None
    extra_omega: tuple = ()  #: constraint-only frequencies (refinement)
    terms: tuple = field(default=(), repr=False)  #: objective terms (a, b) on omega, read-only
    settle_time: float | None = None  #: no pole of Q slower than this [s] (None: no constraint)
    nominal_time_constant: float = 0.0  #: slowest mode of the nominal (Q = 0) loop [s]
    #: R_response of the grids asked for (shared with the refined problems, whose R is the same)
    response_cache: dict = field(default_factory=dict, repr=False, compare=False)

    # -- what the problem is ------------------------------------------------------------
    @property
    def axis(self) -> Axis:
        return Axis(self.Ts)

    @property
    def R(self):
        """R as given, a rational one as state space on the problem's time base (a model set: the tuple)."""
        if self.spec.many:
            return tuple(self.spec.R)
        m = self.models[0]
        return m.model if m.data is None and not isinstance(self.spec.R, DeviationModel) else self.spec.R

    @property
    def pole_radius(self) -> float | None:
        """ρ = e^{−Ts/settle}: every z-pole of Q in |z| ≤ ρ (discrete problems with a settling constraint)."""
        if self.settle_time is None or self.Ts is None:
            return None
        return pole_radius(self.settle_time, self.Ts)

    @property
    def bound(self) -> float:
        return 1.0 - float(self.margin)

    @property
    def objective_name(self) -> str:
        """The objective as one phrase, e.g. ``"output: ‖W S‖₂"`` (every Design carries it)."""
        obj = self.objective
        if obj == "output":
            return "output: ‖W S‖₂"
        if obj == "input-disturbance":
            return "input-disturbance: ‖W_d P S‖₂"
        return f"sum: (‖W S‖₂² + {obj[1]:g}·‖W_d P S‖₂²)^½"

    @property
    def objective_label(self) -> str:
        """The objective as given: "output", "input-disturbance" or "sum:α"."""
        obj = self.objective
        return obj if isinstance(obj, str) else f"sum:{obj[1]:g}"

    @property
    def band(self) -> str:
        txt = f"{self.omega[0]:.3g}–{self.omega[-1]:.3g} rad/s"
        return txt if self.Ts is None else txt + f" (unit circle, Ts = {self.Ts:g} s)"

    @cached_property
    def constraint_omega(self) -> np.ndarray:
        """Objective grid plus refinement frequencies and the data points (and unresolved
        intervals) of frequency-data models (sorted, unique)."""
        extra = [m.constraint_frequencies() for m in self.models]
        w = np.unique(np.concatenate([self.omega, np.asarray(self.extra_omega, float), *extra]))
        w.setflags(write=False)
        return w

    @property
    def R_is_rational(self) -> bool:
        """Every model's envelope is defined on the whole axis (frequency data come with a stable
        rational fit and an assumed bound outside their band), so the constraint may look at any ω."""
        return True

    @property
    def single_rational(self) -> bool:
        """One model, and it is rational: R(jω) is complex and ‖R Q‖∞ one Hamiltonian value."""
        return len(self.models) == 1 and self.models[0].data is None

    @property
    def rs_exact(self) -> bool:
        """Every model is rational, so the verified ‖R_k Q‖∞ are all Hamiltonian values."""
        return all(m.data is None for m in self.models)

    def R_response(self, omega) -> np.ndarray:
        """R(jω) for one rational model (complex); otherwise the envelope max_k |R_k| (real):
        the constraint is on magnitudes, so |R_k Q| ≤ bound ∀k ⇔ max_k |R_k| |Q| ≤ bound.
        Read-only; a grid asked for before is answered from :attr:`response_cache` (a solve asks
        for the same constraint grid at every start and refinement step, and an R with a Padé
        delay is evaluated by one linear solve per point)."""
        w = np.asarray(omega, dtype=float).ravel()
        key = w.tobytes()
        hit = self.response_cache.get(key)
        if hit is not None:
            return hit
        if self.single_rational:
            r = freqresp(self.models[0].model, w)
        else:
            r = np.max(np.vstack([m.envelope(w) for m in self.models]), axis=0)
        r.setflags(write=False)
        cache = self.response_cache
        cache[key] = r
        while len(cache) > 1 and (len(cache) > _RESPONSE_CACHE
                                  or sum(v.nbytes for v in cache.values()) > _RESPONSE_CACHE_BYTES):
            cache.pop(next(iter(cache)))
        return r

    def __getstate__(self) -> dict:
        """Pickled (a campaign's workers, a saved problem) without the response cache."""
        state = dict(self.__dict__)
        state["response_cache"] = {}
        return state

    def objective_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) with J(Q)² ≈ Σ |a_k − b_k Q(jω_k)|² on :attr:`omega`."""
        return self.terms

    def hf_mask(self, omega) -> np.ndarray:
        """Frequencies where ``q_hf_bound`` applies."""
        w0 = self.q_hf_frequency if self.q_hf_frequency is not None else self.omega[-1] / 10
        return np.asarray(omega) >= w0

    def with_extra_frequencies(self, freqs) -> "CompiledProblem":
        """The same problem with constraint frequencies added (grid refinement)."""
        new = tuple(self.extra_omega) + tuple(float(x) for x in np.atleast_1d(freqs) if np.isfinite(x) and x > 0)
        return replace(self, extra_omega=new)

    def noise_rho(self, k: float, omega) -> np.ndarray:
        """ρ_k(ω): |Q| ≤ ρ_k gives |C_Q| ≤ k |C0| (:func:`qsynth.synth.loop_maps.noise_rho`)."""
        return noise_rho(self.factors, k, omega)

    # -- the DC condition -----------------------------------------------------------------
    def impose_dc(self, Q) -> ct.StateSpace:
        """Q with its DC gain set exactly to :attr:`dc_target` (unchanged when free).

        A solver meets the equality Q(0) = q₀ only to its tolerance (~1e-8); with
        h = −A⁻¹B, Q(0) = C h + D, so C' = C + (q₀ − Q(0)) hᵀ/‖h‖² gives Q'(0) = q₀ and changes
        Q elsewhere only by that residual (a static Q gets D = q₀ instead).
        """
        Qs = as_ss(Q)
        t = self.dc_target
        if t is None:
            return Qs
        if Qs.nstates == 0:
            return ct.ss([], [], [], [[t]], Qs.dt)
        A, B, C, D = (np.asarray(M, float) for M in (Qs.A, Qs.B, Qs.C, Qs.D))
        if is_discrete(Qs):  # DC is z = 1: Q(1) = C (I − A)⁻¹ B + D
            h = np.linalg.solve(np.eye(A.shape[0]) - A, B)[:, 0]
        else:
            h = -np.linalg.solve(A, B)[:, 0]
        r = t - float(C[0] @ h + D[0, 0])
        nh = float(h @ h)
        if nh == 0.0:
            return Qs
        return ct.ss(A, B, C + r * h[None, :] / nh, D, Qs.dt)

    # -- evaluation of a candidate Q ------------------------------------------------------
    def objective_grid(self, Q) -> float:
        a, b = self.terms
        return float(np.sqrt(np.sum(np.abs(a - b * freqresp(Q, self.omega)) ** 2)))

    def objective_exact(self, Q) -> float:
        """J(Q) exactly: (w_S ‖W S‖₂² + w_d ‖W_d P S‖₂²)^½ from Gramians."""
        ws, wd = self.objective_weights
        total = 0.0
        if ws > 0:
            total += ws * self.output_norm(Q) ** 2
        if wd > 0:
            total += wd * self.disturbance_norm(Q) ** 2
        return float(np.sqrt(total))

    def output_norm(self, Q) -> float:
        """‖W S(Q)‖₂ (eq. 11 weighted), exact."""
        return h2_norm(self.weight * self.factors.sensitivity(Q))

    def disturbance_norm(self, Q) -> float:
        """‖W_d P S(Q)‖₂, P S = N (Y − N Q) U⁻¹, exact."""
        return h2_norm(self.disturbance_weight * disturbance_sensitivity(self.factors, Q))

    def rs_grid(self, Q, omega=None) -> float:
        w = self.constraint_omega if omega is None else omega
        return float(np.max(np.abs(self.R_response(w) * freqresp(Q, w))))

    def model_checks(self, Q) -> tuple[ModelCheck, ...]:
        """Every model's ‖R_k Q‖∞ by each route it has (:meth:`DeviationModel.check`)."""
        Qs = as_ss(Q)
        return tuple(m.check(Qs, self.bound, peak=band_sup) for m in self.models)

    def rs_verified(self, Q) -> RSNorm:
        """max_k ‖R_k Q‖∞: exact (Hamiltonian) for a rational model; for frequency data the
        larger of the exact value on its fit, the dense check of the data with the coherence
        radius, the out-of-band assumption and the unresolved peaks."""
        grid_value = self.rs_grid(Q)
        if self.single_rational:
            h = hinf_norm(self.models[0].model * as_ss(Q))
            return RSNorm(h.value, h.peak_frequency, True, grid_value)
        worst = max(self.model_checks(Q), key=lambda c: c.norm)
        return RSNorm(worst.norm, worst.peak_frequency, self.rs_exact, grid_value)

    def pointwise_bound(self) -> float:
        """Lower bound: the non-causal optimum with Q(jω_k) free at each grid point.

        min over |Q_k| ≤ ρ_k of |a_k − b_k Q_k| = |b_k| (|Q_min,k| − ρ_k)₊ with Q_min = Y N⁻¹
        and ρ_k = bound/|R_k| (also ≤ q_hf_bound where that applies): the radial projection
        of Q_min onto the disc. Closed form, no solver.
        """
        a, b = self.terms
        w = self.omega
        qmin = np.abs(a / b)
        rho = self.bound / np.maximum(np.abs(self.R_response(w)), 1e-300)
        if self.q_hf_bound is not None:
            rho = np.where(self.hf_mask(w), np.minimum(rho, self.q_hf_bound), rho)
        return float(np.sqrt(np.sum((np.abs(b) * np.maximum(qmin - rho, 0.0)) ** 2)))
