"""One design problem shared by every synthesizer: :class:`DesignProblem`.

Objective (paper eq. 11 made finite): the weighted H2 norm of the sensitivity

    J(Q) = ‖W S(Q)‖₂,    S(Q) = (Y − N Q) U⁻¹ D

S → 1 at high frequency, so the unweighted ‖S‖₂ of eq. (11) is infinite; W is strictly
proper (default a first-order low-pass ω_w/(s + ω_w), ω_w = 10 rad/s, which stresses the band
where the PID loop alone rejects disturbances poorly). On the grid,

    J² ≈ Σ_k |a_k − b_k Q(jω_k)|²,   a_k = c_k W Y U⁻¹ D,  b_k = c_k W N U⁻¹ D,  c_k = √(q_k/π)

with trapezoid weights q_k, i.e. the one-sided integral over the grid's band (eq. 13).

Constraint (paper eq. 9–12, with a margin): ``|R(jω) Q(jω)| ≤ bound = 1 − margin`` on the
constraint grid; verified exactly (Hamiltonian H∞) when R is rational, and on R's frequency
data made 10× denser when it is not. R must be stable (the small-gain theorem of eq. 9 needs
R ∈ RH∞): an unstable rational R is an :class:`~qsynth.core.errors.UnstableError`.

Objectives (``objective=``)
---------------------------
* ``"output"`` (default, eq. 11 weighted): J = ‖W S‖₂, S = (Y − N Q) U⁻¹ D.
* ``"input-disturbance"``: J = ‖W_d P S‖₂ with P S = N (Y − N Q) U⁻¹, the path from a torque
  disturbance at the plant input to the angle (what the paper's Fig. 9 measures). Default
  W_d = ω_w/(s + ω_w), the same low-pass as W: above ω_w it is ω_w/s, the spectrum of a step
  disturbance (so the norm weighs the step response of the disturbance path), and it is
  bounded at DC so that J stays finite when P S(0) ≠ 0 (Ki = 0 without the DOB's integral
  action). P S is strictly proper (N is), so W_d only needs to be stable and proper.
* ``("sum", α)``, α ≥ 0: J² = ‖W S‖₂² + α ‖W_d P S‖₂².

Every objective has the form J² ≈ Σ_t Σ_k |a_tk − b_tk Q(jω_k)|² over its terms t, and each
term has a_tk = b_tk Q_min(jω_k) (both paths carry the factor Y − N Q), so the terms of one
frequency combine exactly into one row: b̃_k = (Σ_t |b_tk|²)^½, ã_k = b̃_k Q_min(jω_k), and
Σ_t |a_tk − b_tk Q|² = |ã_k − b̃_k Q|². The synthesizers and :meth:`pointwise_bound` see one
row per frequency whatever the objective.

Integral action (``dc=``)
-------------------------
At DC, P S(0) = N(0)(Y(0) − N(0) Q(0))/U(0). With an integrating nominal controller
(Ki > 0: Y(0) = 1/C0(0) = 0) P S(0) = −N(0)² Q(0)/U(0), so a constant disturbance is rejected
exactly when Q(0) = 0; with Ki = 0, Q(0) = Q_min(0) = Y(0)/N(0) gives the DOB's own integral
action. ``dc="auto"`` (default) imposes Q(0) = 0 when the nominal controller
integrates and nothing otherwise; ``"zero"``, ``"observer"`` (Q(0) = Q_min(0)) and ``"free"``
choose explicitly. The synthesizers impose it as a linear equality on Q's coefficients and
:meth:`~qsynth.synth.compiled.CompiledProblem.impose_dc` removes the solver's residual exactly.

Noise and roll-off (``noise_factor=``)
--------------------------------------
The feedback controller equivalent to the 2-DOF structure is C_Q = (X + D Q)/(Y − N Q)
(C_Q = C0 = X/Y at Q = 0), and its gain |u/q| near Nyquist carries encoder quantization to the
torque. By the triangle inequality,

    |Q(jω)| ≤ ρ_k(ω) = (k − 1)|X||Y| / (|Y||D| + k|X||N|)   ⇒   |C_Q(jω)| ≤ k |C0(jω)|.

With ``noise_factor = k`` (default 2, :data:`qsynth.core.defaults.DEFAULT_NOISE_FACTOR`) and no explicit
``q_hf_bound``, the problem bounds |Q| ≤ q_hf_bound = min_{ω ≥ ω_n} ρ_k(ω) (ω up to 10⁴ × the
grid's top and ω = ∞) above ω_n = ``q_hf_frequency``, default
:data:`~qsynth.core.defaults.NOISE_CORNER_FRACTION` × the grid's top (3000 rad/s on the default grid, which covers
0.5 × Nyquist = 3927 rad/s at the paper's Ts = 400 µs, and lies above where the DOB works). So
|C_Q| ≤ k |C0| at every frequency above ω_n where the synthesizer enforces the bound (the
constraint grid and its guards). ``noise_factor=None`` turns the default off.
"""

from __future__ import annotations

from dataclasses import FrozenInstanceError

from qsynth.core.defaults import DEFAULT_MARGIN, DEFAULT_NOISE_FACTOR
from qsynth.models.deviation_model import UNRESOLVED_FACTOR
from qsynth.synth.compile import compile_problem
from qsynth.synth.compiled import CompiledProblem, RSNorm
from qsynth.synth.spec import ProblemSpec

__all__ = ["DesignProblem", "RSNorm"]


class DesignProblem:
    """The shared problem: minimize J(Q) (default ‖W S(Q)‖₂, eq. 11) subject to ‖R Q‖∞ ≤ 1 − margin,
    the DC condition on Q and the noise bound on |Q| above a corner (module docstring).

    Parameters
    ----------
    factors : CoprimeFactors
    R : control.StateSpace, FrequencyData, DeviationModel, or a list of them
        Plant deviation(s). One model or a model set (poses, payloads): every synthesizer keeps
        ‖R_k Q‖∞ ≤ bound for every k. A rational model is verified exactly; frequency data get
        a stable rational fit, a coherence radius and an out-of-band bound (:mod:`qsynth.models.deviation_model`).
    omega : array, optional
        Objective/constraint grid [rad/s] (default :data:`~qsynth.core.defaults.GRID_POINTS` points from
        ``GRID_LOW`` to ``GRID_HIGH`` rad/s, or to π/Ts on the unit circle).
    weight : LTI, optional
        W (default :func:`~qsynth.synth.loop_maps.default_weight`).
    margin : float
        Robust-stability margin, ``bound = 1 − margin`` (default 0.05).
    rolloff : bool
        Require Q strictly proper.
    q_hf_bound : float, optional
        Bound on |Q(jω)| above ``q_hf_frequency`` (default: the grid's top decade). When given
        it is used as is; when None it is derived from ``noise_factor``.
    q_hf_frequency : float, optional
        Where ``q_hf_bound`` starts [rad/s] (default: the grid's top / 10 for a given bound,
        :data:`~qsynth.core.defaults.NOISE_CORNER_FRACTION` × the grid's top for the noise bound).
    extra_omega : array
        Constraint-only frequencies added by grid refinement.
    objective : str or ("sum", float)
        ``"output"`` (default: ‖W S‖₂, eq. 11), ``"input-disturbance"`` (‖W_d P S‖₂) or
        ``("sum", α)`` (J² = ‖W S‖₂² + α ‖W_d P S‖₂²); see the module docstring.
    disturbance_weight : LTI, optional
        W_d, stable and proper (default :func:`~qsynth.synth.loop_maps.default_weight`).
    dc : {"auto", "zero", "observer", "free"}
        The DC condition on Q (module docstring, "Integral action"); "auto" keeps the nominal
        controller's integral action (Q(0) = 0 when it integrates).
    noise_factor : float or None
        k > 1 of the noise bound |C_Q| ≤ k |C0| above ``q_hf_frequency`` (default 2); None
        turns it off. Ignored when ``q_hf_bound`` is given.
    r_outside : float, optional
        The user's bound on |R| outside the band of frequency data, below and above it, where R
        was not measured. Without it the design is constrained there by the largest enlarged |R̂|
        of the band's edge decades, and a certificate on data that do not cover the axis (ending
        below π/Ts, or starting above the grid's lowest frequency) is not accepted: it states the
        |R| it tolerates there, bound ÷ sup |Q|.
    unresolved_factor : float
        At a peak the data do not resolve, |R| is taken as this factor times what the data and
        the fit show there (default :data:`~qsynth.models.deviation_model.UNRESOLVED_FACTOR`).
    settle : float, "pid" or None
        No pole of Q slower than this time constant [s] (every z-pole in |z| ≤ e^{−Ts/settle}):
        ``"pid"`` for the nominal loop's own slowest mode, None (default) for no constraint
        (:mod:`qsynth.synth.modes`).

    A problem is immutable: ``problem.spec`` holds the options as given
    (:class:`~qsynth.synth.spec.ProblemSpec`), ``problem.compiled`` what they resolve to
    (:class:`~qsynth.synth.compiled.CompiledProblem`, by
    :func:`~qsynth.synth.compile.compile_problem`), and every attribute of the compiled
    problem (``omega``, ``bound``, ``models``, ``R_response``, ``objective_exact``, …), then of
    the spec, reads through.
    """

    __slots__ = ("spec", "compiled")

    def __init__(self, factors, R, omega=None, weight=None, margin: float = DEFAULT_MARGIN, rolloff: bool = False,
                 q_hf_bound: float | None = None, q_hf_frequency: float | None = None, extra_omega=(),
                 objective="output", disturbance_weight=None, dc: str = "auto",
                 noise_factor: float | None = DEFAULT_NOISE_FACTOR, r_outside: float | None = None,
                 unresolved_factor: float = UNRESOLVED_FACTOR, settle=None):
        spec = ProblemSpec(factors, R, omega=omega, weight=weight, margin=margin, rolloff=rolloff,
                           q_hf_bound=q_hf_bound, q_hf_frequency=q_hf_frequency, extra_omega=extra_omega,
                           objective=objective, disturbance_weight=disturbance_weight, dc=dc,
                           noise_factor=noise_factor, r_outside=r_outside, unresolved_factor=unresolved_factor,
                           settle=settle)
        object.__setattr__(self, "spec", spec)
        object.__setattr__(self, "compiled", compile_problem(spec))

    @classmethod
    def from_compiled(cls, compiled: CompiledProblem) -> "DesignProblem":
        """The problem of an already compiled one (refinement: the same problem, more frequencies)."""
        self = object.__new__(cls)
        object.__setattr__(self, "spec", compiled.spec)
        object.__setattr__(self, "compiled", compiled)
        return self

    def __getattr__(self, name):
        if name in ("spec", "compiled"):  # not set yet: a failed __init__
            raise AttributeError(name)
        try:
            return getattr(self.compiled, name)
        except AttributeError:
            return getattr(self.spec, name)  # an option the compiled problem does not restate

    def __reduce__(self):
        # pickled as its compiled problem (for worker processes); __setattr__ is closed
        return (DesignProblem.from_compiled, (self.compiled,))

    def __setattr__(self, name, value):
        raise FrozenInstanceError(f"a DesignProblem is immutable; cannot set {name!r}")

    def __repr__(self) -> str:
        c = self.compiled
        return (f"DesignProblem({c.objective_name}, {len(c.models)} model(s), bound {c.bound:g}, "
                f"band {c.band}, dc {c.dc_mode})")

    def with_extra_frequencies(self, freqs) -> "DesignProblem":
        """The same problem with constraint frequencies added (grid refinement)."""
        return DesignProblem.from_compiled(self.compiled.with_extra_frequencies(freqs))
