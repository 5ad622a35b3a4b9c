"""The H∞ model-matching design of Q: :func:`synthesize_hinf`.

The generalized plant (:mod:`qsynth.synth.hinf_plant`) stacks the performance path the
objective names, weighted by W_p = k·(s′ + 10)/(s′ + 0.01) by default, the robust-stability
rows R_j u / bound of every model, the noise row W_n u (when the problem bounds |Q| above a
corner) and a regularizing row ε u, with y = w, so that u = Q y gives the closed loop
[k W_p G (Y − N Q); R_j Q / bound; W_n Q; ε Q]. On a discrete problem every block is mapped to its
continuous prototype by the exact bilinear change of variable (:class:`~qsynth.core.axis.Axis`),
which preserves H∞ norms; Q is synthesized there and mapped back.

For a gain k, the synthesized Q is the central H∞ controller at γ = 1 (SLICOT ``sb10ad``, the
routine behind :func:`control.hinfsyn`): it exists when the optimal γ of that k is below 1, and
then ‖R_j Q‖∞ ≤ bound for every model and ‖W_n Q‖∞ ≤ 1, hence |Q| ≤ q_hf_bound above the noise
corner. The DC condition is then imposed exactly (:meth:`~qsynth.synth.compiled.CompiledProblem.impose_dc`),
and the Q is verified: a k is *accepted* when the Design's certificate is accepted (robust
stability on every model and route, the DC condition) and the exact ‖W_n Q‖∞ ≤ 1 (the noise bound).

The gain k is maximized by bisection on log k, to a ratio of 1 + ``k_tol``:

1. from k₀ = 1/‖W_p G Y‖∞ (where Q = 0 already gives γ = 1), scan by factors of 10 for the
   largest k at which a controller exists (existence is monotone in k: the optimal γ grows
   with k), and bisect that boundary;
2. verify the Q at the largest k found; when its certificate is accepted it is the design
   (every larger k tried has no controller at γ = 1);
3. otherwise step down by factors of 10, verifying, to an accepted k, and bisect between it and
   the first failing k above it, verifying each midpoint.

A failure of the backend at some k (SLICOT's arithmetic errors, a mapped Q that is not stable)
counts as "no Q at this k" and is recorded; it is never raised. When no k is accepted the
Design has status INFEASIBLE (some Q was synthesized, none certified) or SOLVER_ERROR (no k gave
a controller, although a small enough k always has one in exact arithmetic), with a message
naming why.

The Q is of the generalized plant's order (up to its minimal realization). With
``reduce_to = r`` every synthesized Q′ is reduced by balanced truncation on the prototype axis
before the DC condition and the verification, so the bisection keeps the certificate of the
reduced Q.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace

import control as ct
import numpy as np

from qsynth.core.errors import DesignError, SolverFailure
from qsynth.core.lti import hinf_norm, minreal, zpk_string
from qsynth.synth.design import Design, check_q, make_design
from qsynth.synth.hinf_plant import (
    HinfBlocks,
    central_controller,
    closed_loop_rows,
    default_performance_weight,
    generalized_plant,
    hinf_blocks,
    with_gain,
)
from qsynth.synth.loop_maps import dc_gain
from qsynth.synth.modes import poles_within
from qsynth.synth.problem import DesignProblem
from qsynth.synth.records import _Record
from qsynth.synth.status import Status

__all__ = ["synthesize_hinf", "HinfSteps", "HinfTrial", "DEFAULT_EPS", "DEFAULT_K_TOL", "GAMMA"]

#: Gain of the regularizing row ε u (it makes D₁₂ full rank whatever the other rows are).
DEFAULT_EPS = 0.001  # the signature of synthesize_hinf repeats it as a literal (its docstring is read from source)
#: The bisection on k stops when the accepted and the failing k are within a ratio 1 + DEFAULT_K_TOL.
DEFAULT_K_TOL = 0.02
#: The γ every synthesized Q reaches: the stacked closed loop's H∞ norm is below it.
GAMMA = 1.0
#: Step of the scans on k, and how many steps each may take.
SCAN_FACTOR = 10.0
SCAN_STEPS = 8


@dataclass(frozen=True)
class HinfTrial(_Record):
    """One gain k tried.

    Attributes
    ----------
    k : float
    synthesized : bool
        A controller at γ = 1 exists and its Q (mapped back, DC imposed) is stable.
    verified : bool
        The Q was verified (certificate and noise bound).
    accepted : bool
    rs_norm : float or None
        Verified max_j ‖R_j Q‖∞ (None when not verified).
    noise_norm : float or None
        Exact ‖W_n Q‖∞ on the prototype axis (None: not verified, or no noise bound).
    order : int
        Order of the Q (0 when none).
    reason : str
        Why k has no Q or is not accepted ("" when accepted).
    """

    k: float
    synthesized: bool
    verified: bool = False
    accepted: bool = False
    rs_norm: float | None = None
    noise_norm: float | None = None
    order: int = 0
    reason: str = ""


@dataclass(frozen=True)
class HinfSteps(_Record):
    """Record of :func:`synthesize_hinf`.

    Attributes
    ----------
    performance_weight : str
        W_p / k on the prototype axis (zeros, poles, gain).
    noise_weight : str
        W_n on the prototype axis ("" when the problem has no noise bound).
    noise_corner : float or None
        Prototype frequency of the noise corner [rad/s].
    eps : float
        Gain of the regularizing row ε u.
    gamma : float
        The γ each synthesized Q reaches (:data:`GAMMA`).
    closed_loop_peak : float or None
        Largest ‖T_zw(jω′)‖ of the returned Q in the generalized plant at k (after the DC
        condition and any reduction) on the prototype of the constraint grid (:func:`_closed_loop_peak`): 1 up to what the DC
        condition changed; None when no Q was accepted.
    k : float or None
        The largest accepted gain (None when none).
    k_start : float
        k₀ = 1/‖W_p G Y‖∞.
    k_bracket : tuple of float
        (largest accepted k, smallest failing k above it); inf when none failed above.
    trials : tuple of HinfTrial
        Every k tried, in order.
    block_order : int
        States of the plant's blocks stacked.
    plant_order : int
        States of the minimal generalized plant (the controller's order).
    q_order : int
        Order of the returned Q (minimal realization).
    reduce_to : int or None
        The order asked for by balanced truncation (None: no reduction).
    dc_residual : float
        |Q(0) − q₀| of the controller before the DC condition was imposed (0 when free).
    """

    performance_weight: str
    noise_weight: str = ""
    noise_corner: float | None = None
    eps: float = DEFAULT_EPS
    gamma: float = GAMMA
    closed_loop_peak: float | None = None
    k: float | None = None
    k_start: float = math.nan
    k_bracket: tuple = ()
    trials: tuple = field(default=())
    block_order: int = 0
    plant_order: int = 0
    q_order: int = 0
    reduce_to: int | None = None
    dc_residual: float = 0.0


@dataclass(frozen=True, eq=False)
class _Candidate:
    k: float
    Q: object = None  #: on the problem's time base, DC imposed, minimal; None when none
    dc_residual: float = 0.0
    reason: str = ""
    design: Design | None = None
    noise_norm: float | None = None
    accepted: bool = False


#: Hankel singular values below this fraction of the largest are dropped from the prototype Q′:
#: the central controller carries copies of the generalized plant's modes that its zeros nearly
#: cancel (slow modes of R and of the weights), which a settling bound would otherwise count.
#: The truncation changes Q′ by at most 2 Σ of the dropped values (≤ 2·n·1e-8 of its H∞ norm).
HSV_TOL = 1e-8


def _hankel_minimal(K, reduce_to: int | None):
    """K by balanced truncation: to ``reduce_to`` states when given, and never keeping a state of
    Hankel singular value below :data:`HSV_TOL` × the largest."""
    if not K.nstates:
        return K
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SLICOT notes when the order asked exceeds the minimal one
        hsv = np.asarray(ct.hankel_singular_values(K), float)
        keep = int(np.sum(hsv > HSV_TOL * hsv[0])) if hsv.size and hsv[0] > 0 else K.nstates
        if reduce_to is not None:
            keep = min(keep, int(reduce_to))
        if keep < K.nstates:
            K = ct.balred(K, max(keep, 1), method="truncate")
    return K


def _check_options(eps, k_tol, reduce_to, noise_order) -> None:
    if not (isinstance(eps, (int, float)) and np.isfinite(eps) and eps > 0):
        raise DesignError(f"eps = {eps!r} must be a positive number (the regularizing row ε u)")
    if not (isinstance(k_tol, (int, float)) and np.isfinite(k_tol) and 0 < k_tol <= 1):
        raise DesignError(f"k_tol = {k_tol!r} must lie in (0, 1]")
    if reduce_to is not None and not (isinstance(reduce_to, (int, np.integer)) and not isinstance(reduce_to, bool)
                                      and reduce_to >= 1):
        raise DesignError(f"reduce_to = {reduce_to!r} must be a positive integer order or None")
    if not (isinstance(noise_order, (int, np.integer)) and not isinstance(noise_order, bool) and noise_order >= 1):
        raise DesignError(f"noise_order = {noise_order!r} must be a positive integer")


class _Search:
    """The trials of one synthesis: candidates by k (cached), synthesized cheaply, verified on demand."""

    def __init__(self, problem, blocks: HinfBlocks, plant, reduce_to, started):
        self.problem, self.blocks, self.plant = problem, blocks, plant
        self.reduce_to, self.started = reduce_to, started
        self.cands: dict[float, _Candidate] = {}
        self.order: list[float] = []

    def candidate(self, k: float) -> _Candidate:
        if k not in self.cands:
            self.cands[k] = self._synthesize(k)
            self.order.append(k)
        return self.cands[k]

    def synthesized(self, k: float) -> bool:
        return self.candidate(k).Q is not None

    def accepted(self, k: float) -> bool:
        c = self.candidate(k)
        if c.Q is not None and c.design is None:
            c = self.cands[k] = self._verify(c)
        return c.accepted

    def _synthesize(self, k: float) -> _Candidate:
        try:
            K = central_controller(with_gain(self.plant, self.blocks.performance_rows, k), GAMMA)
            K = _hankel_minimal(K, self.reduce_to)
            Q, residual = self._mapped(K)
            if self.problem.settle_time is not None and not poles_within(Q, self.problem.settle_time)[0]:
                Q, residual = self._settled(K, Q, residual)
        except (SolverFailure, ArithmeticError, ValueError) as exc:  # backend failures, an unstable map
            return _Candidate(k, reason=" ".join(str(exc).split()))
        return _Candidate(k, Q=Q, dc_residual=residual)

    def _mapped(self, K) -> tuple:
        """(Q on the problem's axis with its DC condition imposed, the DC residual before it)."""
        Q = check_q(self.problem.axis.realize(K), "the mapped H∞ controller")
        residual = 0.0 if self.problem.dc_target is None else abs(dc_gain(Q) - self.problem.dc_target)
        Q = self.problem.impose_dc(Q)
        if Q.nstates:  # the correction of C can leave near-uncancelled modes: minimal, then exact again
            Q = self.problem.impose_dc(minreal(Q, tol=1e-9))
        return Q, residual

    def _settled(self, K, Q, residual) -> tuple:
        """The highest balanced truncation of K whose Q meets the settling bound (the central
        controller's slow modes are nearly cancelled by its zeros; truncation drops them), or
        (Q, residual) unchanged when none does; the certificate then judges it."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for n in range(K.nstates - 1, 0, -1):
                try:
                    Qn, rn = self._mapped(ct.balred(K, n, method="truncate"))
                except (ArithmeticError, ValueError, DesignError):
                    continue
                if poles_within(Qn, self.problem.settle_time)[0]:
                    return Qn, rn
        return Q, residual

    def _verify(self, c: _Candidate) -> _Candidate:
        try:
            d = make_design(self.problem, c.Q, "hinf", Status.FEASIBLE, self.started)
            noise = None
            if self.blocks.noise is not None:
                noise = hinf_norm(self.blocks.noise * self.problem.axis.to_prototype(d.Q)).value
        except (ArithmeticError, ValueError) as exc:
            return _Candidate(c.k, c.Q, c.dc_residual, "verification failed: " + " ".join(str(exc).split()))
        ok = d.accepted and (noise is None or noise <= 1.0)
        why = [] if d.accepted else [*d.certificate.reasons, *d.certificate.notes]
        if noise is not None and noise > 1.0:
            why.append(f"‖W_n Q‖∞ = {noise:.6g} > 1, so |Q| may exceed the noise bound above the corner")
        why = "; ".join(why)
        return _Candidate(c.k, c.Q, c.dc_residual, "" if ok else why, d, noise, ok)

    def trials(self) -> tuple:
        out = []
        for k in self.order:
            c = self.cands[k]
            d = c.design
            out.append(HinfTrial(k=float(k), synthesized=c.Q is not None, verified=d is not None, accepted=c.accepted,
                                 rs_norm=None if d is None else float(d.rs_norm), noise_norm=c.noise_norm,
                                 order=0 if c.Q is None else int(c.Q.nstates), reason=c.reason))
        return tuple(out)


def _bisect(lo: float, hi: float, holds, k_tol: float) -> tuple[float, float]:
    """Largest k (lo, where ``holds``) and smallest failing k (hi), to a ratio 1 + k_tol, in log k."""
    while hi / lo > 1.0 + k_tol:
        m = math.sqrt(lo * hi)
        lo, hi = (m, hi) if holds(m) else (lo, m)
    return lo, hi


def _scan(k0: float, holds) -> tuple[float | None, float | None]:
    """(largest k that holds, smallest k above it that fails) on the grid k₀·10^j; None where the
    scan found none."""
    if holds(k0):
        lo = k0
        for _ in range(SCAN_STEPS):
            if not holds(lo * SCAN_FACTOR):
                return lo, lo * SCAN_FACTOR
            lo *= SCAN_FACTOR
        return lo, None
    hi = k0
    for _ in range(SCAN_STEPS):
        if holds(hi / SCAN_FACTOR):
            return hi / SCAN_FACTOR, hi
        hi /= SCAN_FACTOR
    return None, hi


def _search(search: _Search, k0: float, k_tol: float) -> tuple[float | None, float]:
    """The largest accepted k and the smallest failing k above it (module docstring, steps 1–3)."""
    lo, hi = _scan(k0, search.synthesized)
    if lo is None:
        return None, math.inf
    if hi is not None:
        lo, hi = _bisect(lo, hi, search.synthesized, k_tol)
    if search.accepted(lo):
        return lo, (math.inf if hi is None else hi)
    hi, k = lo, lo
    for _ in range(SCAN_STEPS):
        k /= SCAN_FACTOR
        if search.accepted(k):
            return _bisect(k, hi, search.accepted, k_tol)
        hi = k
    return None, math.inf


def _start_gain(plant, rows: int) -> float:
    """k₀ = 1/‖W_p G Y‖∞: the gain at which Q = 0 gives the performance rows a norm of 1."""
    A, B, C, D = (np.asarray(M, float) for M in (plant.A, plant.B, plant.C, plant.D))
    try:
        j0 = float(ct.linfnorm(ct.ss(A, B[:, :1], C[:rows], D[:rows, :1]))[0])
    except (ArithmeticError, ValueError):
        j0 = math.nan
    return 1.0 / j0 if np.isfinite(j0) and j0 > 0 else 1.0


def _closed_loop_peak(problem, blocks: HinfBlocks, k: float, Q) -> float | None:
    """max over a grid of ‖T_zw(jω′)‖ (one column, so its largest singular value is the column's
    2-norm): the prototype frequencies of the constraint grid, and on a continuous problem up
    to 1000 times its top."""
    w = problem.constraint_omega
    if problem.Ts is None:
        w = np.concatenate([w, w[-1] * np.logspace(0, 3, 100)[1:]])
    try:
        rows = closed_loop_rows(blocks, k, problem.axis.to_prototype(Q), problem.axis.warp(w))
    except (ArithmeticError, ValueError):
        return None
    return float(np.max(np.sqrt(np.sum(np.abs(rows) ** 2, axis=0))))


def _failure(problem, search: _Search, record: dict, started: float) -> Design:
    """No accepted k: INFEASIBLE with the Q of the largest verified k (its certificate says why),
    or SOLVER_ERROR with Q = 0 when no k gave a controller."""
    tried = [search.cands[k] for k in search.order]
    span = f"{len(tried)} gains k from {min(search.order):.3g} to {max(search.order):.3g}"
    verified = [c for c in tried if c.design is not None]
    if verified:
        c = max(verified, key=lambda c: c.k)
        steps = HinfSteps(**record, q_order=int(c.Q.nstates), dc_residual=float(c.dc_residual))
        message = f"no gain k gives an accepted certificate ({span} tried); at k = {c.k:.4g}: {c.reason}"
        return make_design(problem, c.Q, "hinf", Status.INFEASIBLE, started, steps, message)
    reason = next((c.reason for c in tried if c.reason), "no reason given")
    message = f"no gain k gives an H∞ controller at γ = {GAMMA:g} ({span} tried): {reason}"
    return make_design(problem, 0.0, "hinf", Status.SOLVER_ERROR, started, HinfSteps(**record), message)


def synthesize_hinf(
    problem: DesignProblem,
    performance_weight=None,
    eps: float = 0.001,
    noise_order: int = 2,
    k_tol: float = 0.02,
    reduce_to: int | None = None,
) -> Design:
    """Design Q by H∞ model matching with the performance weight's gain k maximized (module docstring).

    Parameters
    ----------
    problem : DesignProblem
    performance_weight : LTI, optional
        W_p / k, continuous and stable, on the prototype axis s′ (default (s′ + 10)/(s′ + 0.01),
        :func:`~qsynth.synth.hinf_plant.default_performance_weight`). It weights the objective's path: P S for
        "input-disturbance", S for "output", both for a sum.
    eps : float
        Gain of the regularizing row ε u that makes D₁₂ full rank (default 1e-3); where no other
        row bounds Q it keeps |Q| ≤ 1/ε.
    noise_order : int
        Order m of the noise weight W_n = c (s′/(s′ + a))^m / q_hf_bound (default 2).
    k_tol : float
        The bisection on k stops at a ratio 1 + k_tol between the accepted and the failing k (default 0.02).
    reduce_to : int, optional
        Reduce every synthesized Q to this order by balanced truncation on the prototype axis
        before it is verified (default None: Q keeps the generalized plant's order).
    """
    started = time.perf_counter()
    if not isinstance(problem, DesignProblem):
        raise DesignError(f"problem must be a DesignProblem, got a {type(problem).__name__}")
    _check_options(eps, k_tol, reduce_to, noise_order)
    blocks = hinf_blocks(problem, performance_weight, eps=float(eps), noise_order=int(noise_order))
    plant, block_order = generalized_plant(blocks)
    rows = blocks.performance_rows
    k0 = _start_gain(plant, rows)
    search = _Search(problem, blocks, plant, reduce_to, started)
    k, k_hi = _search(search, k0, float(k_tol))
    Wp = default_performance_weight() if performance_weight is None else performance_weight
    record = dict(performance_weight=zpk_string(Wp), noise_weight="" if blocks.noise is None else zpk_string(blocks.noise),
                  noise_corner=blocks.noise_corner,
                  eps=float(eps), k_start=float(k0), trials=search.trials(), block_order=int(block_order),
                  plant_order=int(plant.nstates), reduce_to=reduce_to)
    if k is None:
        return _failure(problem, search, record, started)
    best = search.cands[k]
    steps = HinfSteps(**record, k=float(k), k_bracket=(float(k), float(k_hi)), q_order=int(best.design.order),
                      dc_residual=float(best.dc_residual),
                      closed_loop_peak=_closed_loop_peak(problem, blocks, k, best.Q))
    top = "" if np.isfinite(k_hi) else " (the top of the scan: a controller exists at every k tried)"
    message = (f"H∞ model matching: k = {k:.4g}{top} in W_p = k·({steps.performance_weight}), γ = {GAMMA:g}, "
               f"generalized plant of order {plant.nstates}, Q of order {best.design.order}")
    # best.design is make_design's Design of this Q (verified in the search); only the record, the
    # message (with the certificate's notes, as make_design words them) and the time are new.
    d = best.design
    return replace(d, steps=steps, message="; ".join([message, *d.certificate.notes]),
                   solve_time=time.perf_counter() - started)
