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
action (design.md §6). ``dc="auto"`` (default) imposes Q(0) = 0 when the nominal controller
integrates and nothing otherwise; ``"zero"``, ``"observer"`` (Q(0) = Q_min(0)) and ``"free"``
choose explicitly. The synthesizers impose it as a linear equality on Q's coefficients and
:meth:`DesignProblem.impose_dc` removes the solver's residual exactly.

Noise and roll-off (``noise_factor=``)
--------------------------------------
The feedback controller equivalent to the 2-DOF structure is C_Q = (X + D Q)/(Y − N Q)
(C_Q = C0 = X/Y at Q = 0), and its gain |u/q| near Nyquist carries encoder quantization to the
torque (design.md §6). By the triangle inequality,

    |Q(jω)| ≤ ρ_k(ω) = (k − 1)|X||Y| / (|Y||D| + k|X||N|)   ⇒   |C_Q(jω)| ≤ k |C0(jω)|.

With ``noise_factor = k`` (default :data:`DEFAULT_NOISE_FACTOR` = 2) and no explicit
``q_hf_bound``, the problem bounds |Q| ≤ q_hf_bound = min_{ω ≥ ω_n} ρ_k(ω) (ω up to 10⁴ × the
grid's top and ω = ∞) above ω_n = ``q_hf_frequency``, default
:data:`NOISE_CORNER_FRACTION` × the grid's top (3000 rad/s on the default grid, which covers
0.5 × Nyquist = 3927 rad/s at the paper's Ts = 400 µs, and lies above where the DOB works). So
|C_Q| ≤ k |C0| at every frequency above ω_n where the synthesizer enforces the bound (the
constraint grid and its guards). ``noise_factor=None`` turns the default off.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import control as ct
import numpy as np

from qsynth.core.errors import DataError, DesignError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import FREQUENCY_POINTS_MAX, MODELS_MAX
from qsynth.core.lti import (
    as_ss,
    freqresp,
    h2_norm,
    hinf_norm,
    is_discrete,
    is_stable,
    log_grid,
    quadrature_weights,
    require_finite,
    timebase,
)
from qsynth.factors.coprime import CoprimeFactors
from qsynth.models.deviation_model import (
    UNRESOLVED_FACTOR,
    DeviationModel,
    ModelCheck,
    deviation_model,
)

__all__ = ["DesignProblem", "default_weight", "RSNorm", "DEFAULT_WEIGHT_CORNER", "Axis", "OBJECTIVES", "DC_MODES",
           "DEFAULT_NOISE_FACTOR", "NOISE_CORNER_FRACTION", "dc_gain", "noise_gain", "disturbance_sensitivity",
           "integrates"]

#: Corner of the default weight W = ω_w/(s + ω_w) [rad/s].
DEFAULT_WEIGHT_CORNER = 10.0
#: Objective names (``("sum", α)`` combines the first two).
OBJECTIVES = ("output", "input-disturbance", "sum")
#: DC conditions on Q (module docstring, "Integral action").
DC_MODES = ("auto", "zero", "observer", "free")
#: Default factor k of the noise bound |C_Q| ≤ k |C0| above the noise corner.
DEFAULT_NOISE_FACTOR = 2.0
#: Default noise corner as a fraction of the design grid's top frequency.
NOISE_CORNER_FRACTION = 0.3
#: |Y(0)| below this fraction of max |Y| on 1e-2 … 1e4 rad/s counts as Y(0) = 0 (general factors).
INTEGRATOR_TOL = 1e-9


def _is_number(x) -> bool:
    """A finite real number (not a bool, not a string)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and bool(np.isfinite(x))


def _frequencies(values, what: str, allow_empty: bool = False) -> np.ndarray:
    """``values`` as a float array (at least 1-D) of finite frequencies [rad/s], or :class:`DataError` naming
    the entry."""
    try:
        w = np.atleast_1d(np.array(values, dtype=float))
    except (TypeError, ValueError):
        raise DataError(f"{what} must be numbers in rad/s, got {values!r:.80}") from None
    if w.size == 0 and not allow_empty:
        raise DataError(f"{what} is empty")
    bad = ~np.isfinite(w)
    if bad.any():
        raise DataError(f"{what}: entry {int(np.flatnonzero(bad)[0])} is {float(w[bad][0])}; frequencies must be finite")
    return w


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
    |Y(0)| ≤ :data:`INTEGRATOR_TOL` · max |Y(jω)| on 1e-2 … 1e4 rad/s.
    """
    info = factors.info or {}
    if info.get("kind") in ("pid", "pid-discrete") and "gains" in info:
        return float(info["gains"].Ki) > 0
    y0 = abs(dc_gain(factors.Y))
    ymax = float(np.max(np.abs(freqresp(factors.Y, log_grid(1e-2, 1e4, 200)))))
    return y0 <= INTEGRATOR_TOL * max(ymax, 1e-300)


def disturbance_sensitivity(factors: CoprimeFactors, Q=0.0) -> ct.StateSpace:
    """P S = N (Y − N Q) U⁻¹: torque disturbance at the plant input → angle (design.md §6)."""
    Qs = as_ss(Q)
    return factors.N * (factors.Y - factors.N * Qs) * factors.Uinv


def noise_gain(factors: CoprimeFactors, Q, omega) -> np.ndarray:
    """|u/q|(jω) = |C_Q(jω)| = |(X + D Q)/(Y − N Q)| on ``omega`` (design.md §6; X = 1 for the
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
    """The shared problem: minimize J(Q) (default ‖W S(Q)‖₂, eq. 11) subject to ‖R Q‖∞ ≤ 1 − margin,
    the DC condition on Q and the noise bound on |Q| above a corner (module docstring).

    Parameters
    ----------
    factors : CoprimeFactors
    R : control.StateSpace, FrequencyData, DeviationModel, or a list of them
        Plant deviation(s). One model or a model set (poses, payloads): every synthesizer keeps
        ‖R_k Q‖∞ ≤ bound for every k. A rational model is verified exactly; frequency data get
        a stable rational fit, a coherence radius and an out-of-band bound (:mod:`.models`).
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
        Bound on |Q(jω)| above ``q_hf_frequency`` (default: the grid's top decade). When given
        it is used as is; when None it is derived from ``noise_factor``.
    q_hf_frequency : float, optional
        Where ``q_hf_bound`` starts [rad/s] (default: the grid's top / 10 for a given bound,
        :data:`NOISE_CORNER_FRACTION` × the grid's top for the noise bound).
    extra_omega : array
        Constraint-only frequencies added by grid refinement.
    objective : str or ("sum", float)
        ``"output"`` (default: ‖W S‖₂, eq. 11), ``"input-disturbance"`` (‖W_d P S‖₂) or
        ``("sum", α)`` (J² = ‖W S‖₂² + α ‖W_d P S‖₂²); see the module docstring.
    disturbance_weight : LTI, optional
        W_d, stable and proper (default :func:`default_weight`).
    dc : {"auto", "zero", "observer", "free"}
        The DC condition on Q (module docstring, "Integral action"); "auto" keeps the nominal
        controller's integral action (Q(0) = 0 when it integrates).
    noise_factor : float or None
        k > 1 of the noise bound |C_Q| ≤ k |C0| above ``q_hf_frequency`` (default 2); None
        turns it off. Ignored when ``q_hf_bound`` is given.
    r_outside : float, optional
        Assumed bound on |R| outside the band of frequency data (default: the largest |R| the
        data show, enlarged by the coherence radius); stated in every certificate.
    unresolved_factor : float
        At a peak the data do not resolve, |R| is taken as this factor times what the data and
        the fit show there (default :data:`~qsynth.models.deviation_model.UNRESOLVED_FACTOR`).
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
    objective: object = "output"
    disturbance_weight: object = None
    dc: str = "auto"
    noise_factor: float | None = DEFAULT_NOISE_FACTOR
    r_outside: float | None = None
    unresolved_factor: float = UNRESOLVED_FACTOR
    models: tuple = field(default=(), compare=False, repr=False)
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        m = self.margin
        if not (isinstance(m, (int, float, np.floating)) and np.isfinite(m) and 0 <= m < 1):
            raise DesignError(f"robust-stability margin = {m!r} must lie in [0, 1)")
        Ts = getattr(self.factors, "Ts", None)
        top = 1e4 if Ts is None else np.pi / Ts
        given = self.R
        many = isinstance(given, (list, tuple))
        items = list(given) if many else [given]
        if not items:
            raise DataError("the model set R is empty; give at least one deviation")
        if len(items) > MODELS_MAX:
            raise DataError(f"the model set R has {len(items)} models, above the {MODELS_MAX} a design checks")
        for k, item in enumerate(items):
            if not isinstance(item, (ct.StateSpace, ct.TransferFunction, FrequencyData, DeviationModel)):
                where = f" (model {k + 1} of {len(items)})" if many else ""
                raise DataError(f"R must be a control.StateSpace or FrequencyData{where}, got {type(item).__name__}")
        models = tuple(
            deviation_model(item, Ts, label=(f"R{k + 1}" if many else "R"), r_outside=self.r_outside,
                            unresolved_factor=self.unresolved_factor)
            for k, item in enumerate(items))
        object.__setattr__(self, "models", models)
        if not many:
            m = models[0]
            object.__setattr__(self, "R", m.model if m.data is None and not isinstance(given, DeviationModel) else given)
        else:
            object.__setattr__(self, "R", tuple(items))
        his = [m.band[1] for m in models if m.band is not None]
        if Ts is None and his:
            top = max(top, max(his))
        w = log_grid(1e-2, top, 400) if self.omega is None else _frequencies(self.omega, "the design grid")
        if w.size > FREQUENCY_POINTS_MAX:
            raise DataError(f"the design grid has {w.size} points, above the {FREQUENCY_POINTS_MAX} a design takes")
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
        object.__setattr__(self, "weight", require_finite(W, "the weight W"))
        if self.q_hf_bound is not None and not (_is_number(self.q_hf_bound) and self.q_hf_bound > 0):
            raise DesignError(f"high-frequency bound on |Q| = {self.q_hf_bound!r} must be positive")
        if self.q_hf_frequency is not None and not (_is_number(self.q_hf_frequency) and self.q_hf_frequency > 0):
            raise DesignError(f"high-frequency bound corner = {self.q_hf_frequency!r} rad/s must be positive")
        extra = _frequencies(self.extra_omega, "the extra constraint frequencies", allow_empty=True)
        extra = extra.ravel()
        if extra.size and not (np.all(extra > 0)):
            raise DataError(f"the extra constraint frequency {float(extra[extra <= 0][0])!r} rad/s must be positive")
        if extra.size > FREQUENCY_POINTS_MAX:
            raise DataError(f"{extra.size} extra constraint frequencies are above the {FREQUENCY_POINTS_MAX} a design takes")
        object.__setattr__(self, "extra_omega", tuple(sorted(float(x) for x in extra)))
        self._check_objective()
        if self.dc not in DC_MODES:
            raise DesignError(f"dc = {self.dc!r} must be one of {', '.join(map(repr, DC_MODES))}")
        k = self.noise_factor
        if k is not None and not (isinstance(k, (int, float, np.floating)) and np.isfinite(k) and k > 1):
            raise DesignError(f"noise factor = {k!r} must be a number above 1 (|C_Q| ≤ k |C0|), or None for no bound")
        if self.q_hf_bound is None and k is not None:
            w0 = NOISE_CORNER_FRACTION * w[-1] if self.q_hf_frequency is None else float(self.q_hf_frequency)
            if self.q_hf_frequency is None and his:  # above measured data only the roll-off holds (.models)
                w0 = min(w0, min(his))
            object.__setattr__(self, "q_hf_frequency", w0)
            object.__setattr__(self, "q_hf_bound", self.noise_q_bound(float(k), w0))

    def _check_objective(self) -> None:
        obj = self.objective
        if isinstance(obj, str):
            if obj not in ("output", "input-disturbance"):
                raise DesignError(f"objective = {obj!r} must be 'output', 'input-disturbance' or ('sum', alpha)")
            alpha = None
        elif isinstance(obj, (tuple, list)) and len(obj) == 2 and obj[0] == "sum":
            alpha = obj[1]
            if not (isinstance(alpha, (int, float, np.floating)) and not isinstance(alpha, bool)
                    and np.isfinite(alpha) and alpha >= 0):
                raise DesignError(f"the weight alpha of objective ('sum', alpha) = {alpha!r} must be a non-negative number")
            object.__setattr__(self, "objective", ("sum", float(alpha)))
        else:
            raise DesignError(f"objective = {obj!r} must be 'output', 'input-disturbance' or ('sum', alpha)")
        Wd = default_weight() if self.disturbance_weight is None else as_ss(self.disturbance_weight)
        if self.Ts is not None and not is_discrete(Wd):
            Wd = Axis(self.Ts).realize(Wd)  # its Tustin image on a discrete problem, as for W
        elif self.Ts is not None and timebase(Wd) != self.Ts:
            raise DesignError(f"the disturbance weight W_d has dt = {Wd.dt} but the factors have Ts = {self.Ts:g} s")
        Wd = require_finite(Wd, "the disturbance weight W_d")
        if Wd.nstates and not is_stable(Wd):
            raise DesignError("the disturbance weight W_d must be stable")
        object.__setattr__(self, "disturbance_weight", Wd)

    # -- objective, DC and noise ---------------------------------------------------------
    @property
    def objective_weights(self) -> tuple[float, float]:
        """(weight of ‖W S‖₂², weight of ‖W_d P S‖₂²) in J²."""
        obj = self.objective
        if obj == "output":
            return (1.0, 0.0)
        if obj == "input-disturbance":
            return (0.0, 1.0)
        return (1.0, float(obj[1]))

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
    def dc_mode(self) -> str:
        """The DC condition in force: "zero", "observer" or "free" ("auto" resolved)."""
        if "dc_mode" not in self._cache:
            m = self.dc
            if m == "auto":
                m = "zero" if integrates(self.factors) else "free"
            self._cache["dc_mode"] = m
        return self._cache["dc_mode"]

    @property
    def dc_target(self) -> float | None:
        """The value Q(0) must take (0 or Q_min(0) = Y(0)/N(0)), None when free."""
        m = self.dc_mode
        if m == "free":
            return None
        if m == "zero":
            return 0.0
        n0 = dc_gain(self.factors.N)
        if n0 == 0:
            raise DesignError("dc = 'observer' needs N(0) ≠ 0, but the plant has a zero at s = 0")
        return dc_gain(self.factors.Y) / n0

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
        C2 = C + r * h[None, :] / nh
        return ct.ss(A, B, C2, D, Qs.dt)

    def noise_rho(self, k: float, omega) -> np.ndarray:
        """ρ_k(ω) = (k − 1)|X||Y| / (|Y||D| + k|X||N|): |Q| ≤ ρ_k ⇒ |C_Q| ≤ k |C0| (module docstring)."""
        f = self.factors
        w = np.asarray(omega, float)
        X, Y, N, D = (np.abs(freqresp(g, w)) for g in (f.X, f.Y, f.N, f.D))
        return (k - 1) * X * Y / np.maximum(Y * D + k * X * N, 1e-300)

    def noise_q_bound(self, k: float, w0: float) -> float:
        """min of ρ_k over ω ≥ w0 (up to 10⁴ × the grid's top) and at ω = ∞ (the D matrices)."""
        f = self.factors
        top = max(float(self.omega[-1]), w0)
        if self.Ts is not None:  # the unit circle ends at Nyquist; no limit ω → ∞ beyond it
            ny = np.pi / self.Ts
            w = np.logspace(np.log10(min(w0, ny)), np.log10(ny), 400)
            rho = float(np.min(self.noise_rho(k, w)))
        else:
            w = np.logspace(np.log10(w0), np.log10(top) + 4, 400)
            rho = float(np.min(self.noise_rho(k, w)))
            X, Y, N, D = (abs(float(as_ss(g).D[0, 0])) for g in (f.X, f.Y, f.N, f.D))
            den = Y * D + k * X * N
            if den > 0:
                rho = min(rho, (k - 1) * X * Y / den)
        if not (np.isfinite(rho) and rho > 0):
            raise DesignError(f"the noise bound |C_Q| ≤ {k:g}|C0| above {w0:.4g} rad/s leaves no room for Q "
                              f"(|Q| ≤ {rho:.3g}); choose a higher corner or noise_factor=None")
        return rho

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
        """Objective grid plus refinement frequencies and the data points (and unresolved
        intervals) of frequency-data models (sorted, unique)."""
        extra = [m.constraint_frequencies() for m in self.models]
        return np.unique(np.concatenate([self.omega, np.asarray(self.extra_omega, float), *extra]))

    @property
    def band(self) -> str:
        txt = f"{self.omega[0]:.3g}–{self.omega[-1]:.3g} rad/s"
        return txt if self.Ts is None else txt + f" (unit circle, Ts = {self.Ts:g} s)"

    @property
    def R_is_rational(self) -> bool:
        """Every model's envelope is defined on the whole axis (frequency data come with a stable
        rational fit and an assumed bound outside their band), so the constraint may look at any ω."""
        return True

    @property
    def rs_exact(self) -> bool:
        """Every model is rational, so the verified ‖R_k Q‖∞ are all Hamiltonian values."""
        return all(m.data is None for m in self.models)

    def R_response(self, omega) -> np.ndarray:
        """R(jω) for one rational model (complex); otherwise the envelope max_k |R_k| (real):
        the constraint is on magnitudes, so |R_k Q| ≤ bound ∀k ⇔ max_k |R_k| |Q| ≤ bound."""
        if len(self.models) == 1 and self.models[0].data is None:
            return freqresp(self.models[0].model, omega)
        return np.max(np.vstack([m.envelope(omega) for m in self.models]), axis=0)

    def objective_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) with J(Q)² ≈ Σ |a_k − b_k Q(jω_k)|² on :attr:`omega`.

        Output term: a = c W Y U⁻¹ D, b = c W N U⁻¹ D; input-disturbance term:
        a = c W_d N Y U⁻¹, b = c W_d N N U⁻¹ (c_k = √(q_k/π)). With both, the rows of one
        frequency are combined exactly (module docstring): b̃ = (|b₁|² + α|b₂|²)^½,
        ã = b̃ · Σ conj(b_t) a_t / b̃², the least-squares ratio, which is Q_min(jω_k).
        """
        if "ab" not in self._cache:
            w = self.omega
            f = self.factors
            c = np.sqrt(quadrature_weights(w) / np.pi)
            uinv, Yw, Nw = freqresp(f.Uinv, w), freqresp(f.Y, w), freqresp(f.N, w)
            ws, wd = self.objective_weights
            terms = []
            if ws > 0:
                common = np.sqrt(ws) * c * freqresp(self.weight, w) * uinv * freqresp(f.D, w)
                terms.append((common * Yw, common * Nw))
            if wd > 0:
                common = np.sqrt(wd) * c * freqresp(self.disturbance_weight, w) * uinv * Nw
                terms.append((common * Yw, common * Nw))
            if not terms:  # ("sum", 0) has ws = 1, so this cannot happen; kept for clarity
                raise DesignError("the objective has no term")
            if len(terms) == 1:
                self._cache["ab"] = terms[0]
            else:
                bb = np.sqrt(sum(np.abs(b) ** 2 for _, b in terms))
                ab = sum(np.conj(b) * a for a, b in terms)
                self._cache["ab"] = (ab / np.maximum(bb, 1e-300), bb.astype(complex))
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
        """J(Q) exactly: the H2 norm of the stacked system [√w_S W S; √w_d W_d P S] from
        Gramians, (w_S ‖W S‖₂² + w_d ‖W_d P S‖₂²)^½ (:attr:`objective_weights`)."""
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
        return tuple(m.check(Qs, self.bound) for m in self.models)

    def rs_verified(self, Q) -> RSNorm:
        """max_k ‖R_k Q‖∞: exact (Hamiltonian) for a rational model; for frequency data the
        larger of the exact value on its fit, the dense check of the data with the coherence
        radius, the out-of-band assumption and the unresolved peaks (:mod:`.models`)."""
        grid_value = self.rs_grid(Q)
        if len(self.models) == 1 and self.models[0].data is None:
            h = hinf_norm(self.models[0].model * as_ss(Q))
            return RSNorm(h.value, h.peak_frequency, True, grid_value)
        checks = self.model_checks(Q)
        worst = max(checks, key=lambda c: c.norm)
        return RSNorm(worst.norm, worst.peak_frequency, self.rs_exact, grid_value)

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
