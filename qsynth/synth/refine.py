"""Verification and grid refinement shared by the optimizing synthesizers.

A constraint ``|R(jω_k) Q(jω_k)| ≤ bound`` that holds on a grid can fail between grid points
(a lightly damped peak between two points is missed by tens of percent). The loop is a
cutting-plane method on the semi-infinite constraint of eq. (12):

1. solve on the current constraint grid;
2. verify ``‖R Q‖∞`` with :meth:`DesignProblem.rs_verified` (Hamiltonian method for a
   rational R, R's data 10× denser otherwise), and, where the problem bounds |Q| above a noise
   corner, sup |Q| over that whole band (exact, :func:`qsynth.synth.certificate.hf_peak`);
3. if either exceeds its bound, add the peak frequency, two neighbours a third of the local
   grid spacing away, and the largest local maxima of |RQ| above the bound on a 10× denser
   grid (:meth:`DesignProblem.with_extra_frequencies`), and solve again.

A synthesizer whose Q moves its poles between solves (fixed order) passes ``densify``: when the
constraint is active over a band, each re-solve slides the peak of |RQ| into the next gap of the
grid (on the robot's deployable loop a pole pair at the damping floor near 200 rad/s broke the
bound by 3–5 % at a new frequency in each of six refinements, and the design ended scaled,
FEASIBLE). From the second refinement on such a synthesizer also gets the third-points of every
interval where |RQ| comes within 1 % of the bound, and the next solve finds no gap there.

For a rational R the constraint also holds on guard frequencies beyond the design grid
(:func:`guard_frequencies`), because the exact norm looks at every frequency.

Two exits do not re-solve. A violation below ``polish_tol`` (relative) comes from solver
tolerances, not from the grid, and Q is scaled by ``g = min(bound/‖RQ‖∞, q_hf/sup|Q|) < 1``;
this is exact because both are homogeneous in Q. At the iteration limit the same scaling makes
the last Q feasible and the result says so (``converged = False``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import control as ct
import numpy as np
from scipy.optimize import minimize_scalar

from qsynth.core.lti import freqresp, minreal
from qsynth.synth.problem import DesignProblem
from qsynth.synth.compiled import RSNorm
from qsynth.synth.records import RefinementRecord, RefinementStep

__all__ = ["RefinementResult", "refine", "verify", "scale_q", "guard_frequencies", "trivial_message", "no_gain_message", "zero_q", "POLISH_TOL", "SCALE_SAFETY"]

#: A verified violation below this relative size is removed by scaling, not by re-solving.
POLISH_TOL = 1e-3
#: Scaling aims this far (relative) below the bound, so re-verification cannot round above it.
SCALE_SAFETY = 1e-8
#: The lowest point of the DC line (:func:`_dc_scale_to_bound`) is found to this width in g.
LINE_XTOL = 1e-3


@dataclass(frozen=True, eq=False)
class RefinementResult:
    """What the refinement loop ended with.

    Attributes
    ----------
    Q : control.StateSpace or None
        Last Q (scaled when ``scale < 1``); None when the first solve failed.
    problem : DesignProblem
        The problem with every refinement frequency that was added.
    verified : RSNorm or None
        Verification of the *unscaled* last Q.
    history : tuple of RefinementStep
        Per solve: iteration, constraint points, ‖RQ‖∞ on the grid and verified, peak ω.
    refinements : int
        Number of re-solves after added frequencies.
    converged : bool
        True when the last solve met the bound (up to ``polish_tol``) before the limit.
    scale : float
        Gain applied to the last Q (1.0 when none was needed).
    info : dict
        The last solve's own report (status, times, …).
    failed : bool
        True when the solver reported a failure; ``info`` says which.
    """

    Q: ct.StateSpace | None
    problem: DesignProblem
    verified: RSNorm | None
    history: tuple
    refinements: int
    converged: bool
    scale: float
    info: dict
    failed: bool = False

    def record(self) -> RefinementRecord:
        """The frozen record that goes into a Design's steps."""
        first = self.history[0] if self.history else None
        return RefinementRecord(
            refinements=int(self.refinements),
            converged=bool(self.converged),
            frequencies=tuple(float(x) for x in self.problem.extra_omega),
            history=tuple(self.history),
            first_rs_grid=None if first is None else float(first.rs_grid),
            first_rs_verified=None if first is None else float(first.rs_verified),
            scale=float(self.scale),
        )


def scale_q(Q: ct.StateSpace, g: float) -> ct.StateSpace:
    """g·Q with the same state matrices."""
    return ct.ss(Q.A, Q.B, g * Q.C, g * Q.D, Q.dt)


def guard_frequencies(problem: DesignProblem, above: float = 2.0, below: float = 1.0) -> np.ndarray:
    """Constraint frequencies outside the design grid, ``above`` decades over its top and
    ``below`` under its start, at the grid's own log density — for rational R only.

    The exact ‖RQ‖∞ looks at every frequency; without these points an optimizer is free to
    make |RQ| large just above the grid, and refinement would chase that peak point by point.
    Frequency-data R is verified only inside its band, so it gets none.
    """
    if not problem.R_is_rational:
        return np.array([])
    w = problem.omega
    density = (w.size - 1) / np.log10(w[-1] / w[0])  # points per decade
    hi = np.logspace(np.log10(w[-1]), np.log10(w[-1]) + above, int(np.ceil(above * density)) + 1)[1:]
    if problem.Ts is not None:  # the unit circle ends at the Nyquist frequency
        ny = np.pi / problem.Ts
        n_hi = int(np.ceil(np.log10(ny / w[-1]) * density)) if ny > w[-1] * (1 + 1e-9) else 0
        hi = np.logspace(np.log10(w[-1]), np.log10(ny), n_hi + 1)[1:] if n_hi else np.array([])
    lo = np.logspace(np.log10(w[0]) - below, np.log10(w[0]), int(np.ceil(below * density / 4)) + 1)[:-1]
    return np.concatenate([lo, hi])


#: At most this many local maxima of |RQ| above the bound are added per refinement, besides
#: the verified peak and its two neighbours.
MAX_LOCAL_PEAKS = 8
#: Upper bound on the frequencies one refinement step adds.
POINTS_PER_REFINEMENT = 3 + MAX_LOCAL_PEAKS


def _dense_rq(problem: DesignProblem, Q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(w, dense, |R Q| on dense): the constraint grid (inside the data's band for frequency-data
    R) and the grid 10× denser in log ω, its points 10·k on w[k]."""
    w = problem.constraint_omega
    if not problem.R_is_rational:
        w = w[(w >= problem.omega[0]) & (w <= problem.omega[-1])]
    dense = np.exp(np.interp(np.linspace(0, w.size - 1, 10 * (w.size - 1) + 1), np.arange(w.size), np.log(w)))
    return w, dense, np.abs(problem.R_response(dense) * freqresp(Q, dense))


def _local_peaks(problem: DesignProblem, Q, bound: float, dense_rq=None) -> list[float]:
    """Local maxima of |R Q| above ``bound`` on a grid 10× denser than the constraint grid
    (``dense_rq``: :func:`_dense_rq` of the same Q, when already evaluated)."""
    _, dense, v = _dense_rq(problem, Q) if dense_rq is None else dense_rq
    k = np.nonzero((v[1:-1] > bound) & (v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]))[0] + 1
    k = k[np.argsort(v[k])[::-1]][:MAX_LOCAL_PEAKS]
    return [float(x) for x in dense[k]]


def _new_points(problem: DesignProblem, peak: float) -> list[float]:
    w = problem.constraint_omega
    lw = np.log(w)
    k = int(np.clip(np.searchsorted(w, peak), 1, w.size - 1))
    h = (lw[k] - lw[k - 1]) / 3.0
    pts = [peak, peak * np.exp(-h), peak * np.exp(h)]
    if problem.R_is_rational:  # the exact norm looks at every ω, so may the constraint
        top = np.pi / problem.Ts if problem.Ts is not None else np.inf
        return [p for p in pts if 0 < p <= top]
    lo, hi = problem.omega[0], problem.omega[-1]  # data R: only inside the verified band
    return [p for p in pts if lo <= p <= hi] or [float(np.clip(peak, lo, hi))]


def verify(problem: DesignProblem, Q) -> RSNorm:
    """``problem.rs_verified`` on Q and on its minimal realization, the larger of the two.

    The Hamiltonian method is exact in exact arithmetic, but with a lightly damped R it can
    miss the peak by a few 0.1 % on one realization of R·Q and not on another; the Design is
    verified on the minimal realization (``make_design``), so both are checked here.
    """
    a = problem.rs_verified(Q)
    if not getattr(Q, "nstates", 0):
        return a
    b = problem.rs_verified(minreal(Q, tol=1e-9))
    return a if a.value >= b.value else RSNorm(b.value, b.peak_frequency, b.exact, max(a.grid_value, b.grid_value))


def hf_verified(problem: DesignProblem, Q) -> tuple[float | None, float | None]:
    """sup |Q| above the noise corner, exact, and where (None, None: no noise bound)."""
    from qsynth.synth.certificate import hf_peak

    return hf_peak(problem, Q)


def _ratio(problem: DesignProblem, Q) -> float:
    """max(‖RQ‖∞/bound, sup_band |Q|/q_hf): ≤ 1 when Q meets both bounds."""
    r = verify(problem, Q).value / problem.bound
    hf, _ = hf_verified(problem, Q)
    return r if hf is None else max(r, hf / problem.q_hf_bound)


def refine(
    problem: DesignProblem,
    solve: Callable[[DesignProblem], tuple],
    max_refinements: int = 10,
    polish_tol: float = POLISH_TOL,
    densify: bool = False,
) -> RefinementResult:
    """Solve, verify, add the violating frequencies, solve again.

    Parameters
    ----------
    problem : DesignProblem
    solve : callable
        ``solve(problem) -> (Q, info)``; ``info["ok"]`` False stops the loop (solver failure).
    max_refinements : int
        Re-solves allowed after the first.
    polish_tol : float
        See the module docstring.
    densify : bool
        From refinement :data:`DENSIFY_AFTER` on, also add the third-points of every grid interval
        where |RQ| comes within :data:`DENSE_LEVEL` of the bound (module docstring).
    """
    bound = problem.bound
    prob = problem
    history = []
    Q, info, rs = None, {}, None
    for it in range(int(max_refinements) + 1):
        Q, info = solve(prob)
        if not info.get("ok", True) or Q is None:
            return RefinementResult(Q, prob, rs, tuple(history), max(it - 1, 0) if it else 0, False, 1.0, info, True)
        rs = verify(prob, Q)
        hf, hf_w = hf_verified(prob, Q)
        history.append(RefinementStep(it, int(prob.constraint_omega.size), float(rs.grid_value), float(rs.value),
                                      float(rs.peak_frequency), bool(info.get("kept_start", False)), hf, hf_w))
        ratio = max(rs.value / bound, 0.0 if hf is None else hf / prob.q_hf_bound)
        if ratio <= 1.0:
            return RefinementResult(Q, prob, rs, tuple(history), it, True, 1.0, info)
        line = info.get("line")
        if ratio <= 1 + polish_tol:
            Qs, g = _scale_to_bound(prob, Q, ratio, line)
            if g > 0 and _ratio(prob, Qs) <= 1.0:
                return RefinementResult(Qs, prob, rs, tuple(history), it, True, g, info)
            # the scaling cannot meet both bounds (with a DC condition its fixed DC part may
            # break the noise bound alone): refine the grid instead
        if it == max_refinements:
            break
        new = _violations(prob, Q, rs, hf, hf_w, densify and it >= DENSIFY_AFTER)
        if not new:
            break
        prob = prob.with_extra_frequencies(new)
    ratio = _ratio(prob, Q)
    if np.isfinite(ratio) and ratio > 0:
        Qs, g = _scale_to_bound(prob, Q, ratio, info.get("line"))
    else:
        Qs, g = scale_q(Q, 0.0), 0.0
    return RefinementResult(Qs, prob, rs, tuple(history), len(history) - 1, False, g, info)


#: With ``densify``, refinements from this one on also add the near-bound intervals (below).
DENSIFY_AFTER = 2
#: A constraint-grid interval is near the bound when |RQ| on the 10× denser grid inside it reaches
#: (1 − DENSE_LEVEL)·bound.
DENSE_LEVEL = 1e-2
#: At most this many near-bound intervals (the highest first) get their two third-points per refinement.
DENSE_MAX = 24


def _near_bound_points(problem: DesignProblem, Q, bound: float, dense_rq=None) -> list[float]:
    """The two points at a third and two thirds of every constraint-grid interval where |RQ|
    reaches (1 − DENSE_LEVEL)·bound on the 10× denser grid (at most DENSE_MAX intervals, highest
    first): where the next solve would find a gap when Q's poles move (``dense_rq`` as in
    :func:`_local_peaks`)."""
    w, dense, v = _dense_rq(problem, Q) if dense_rq is None else dense_rq
    interval = np.minimum(np.arange(dense.size) // 10, w.size - 2)
    peak = np.zeros(w.size - 1)
    np.maximum.at(peak, interval, v)
    k = np.nonzero(peak >= (1 - DENSE_LEVEL) * bound)[0]
    k = k[np.argsort(peak[k])[::-1]][:DENSE_MAX]
    lw = np.log(w)
    return [float(np.exp(lw[j] + t * (lw[j + 1] - lw[j]))) for j in k for t in (1 / 3, 2 / 3)]


def _violations(prob: DesignProblem, Q, rs: RSNorm, hf, hf_w, densify: bool = False) -> list[float]:
    """Constraint frequencies to add: around the verified ‖RQ‖∞ peak and the local maxima of |RQ|
    above the bound (with ``densify`` also :func:`_near_bound_points`), and around the peak of |Q|
    above the noise bound."""
    new = []
    if rs.value > prob.bound and np.isfinite(rs.peak_frequency):
        dense_rq = _dense_rq(prob, Q)  # one evaluation of |RQ| on the dense grid for both
        new += _new_points(prob, rs.peak_frequency) + _local_peaks(prob, Q, prob.bound, dense_rq)
        if densify:
            new += _near_bound_points(prob, Q, prob.bound, dense_rq)
    if hf is not None and hf > prob.q_hf_bound and hf_w is not None and np.isfinite(hf_w):
        new += [p for p in _new_points(prob, hf_w) if prob.hf_mask(np.array([p]))[0]]
    return new


def _scale_to_bound(problem: DesignProblem, Q, ratio: float, line=None, tries: int = 5):
    """Scale Q by g = 1/ratio (ratio = max(‖RQ‖∞/bound, sup|Q|/q_hf)) and re-verify the scaled Q
    (both realizations): the exact norm of a stiff realization can move by more than the safety
    factor between Q and g·Q, so the scaling is repeated until the verified value is inside.

    With a non-zero DC condition (dc = "observer": Q(0) = Q_min(0)) g·Q would break it, so the
    scaled Q is ``impose_dc(g·Q)`` = g·Q + (1 − g)·q₀·K with K fixed: affine in g, so both norms
    are convex in g and the largest g that verifies is found by bisection.

    A solver whose Q meets more equality conditions than the problem's DC condition (the
    slow-mode condition) hands its own line in ``info["line"]``: g ↦ Q(g), affine in g with
    Q(1) = Q and every Q(g) meeting the conditions; the same search runs along it.
    """
    t = problem.dc_target
    if line is not None or (t is not None and t != 0.0):
        return _dc_scale_to_bound(problem, Q, line=line)
    g = (1 - SCALE_SAFETY) / ratio
    for _ in range(tries):
        Qs = scale_q(Q, g)
        v = _ratio(problem, Qs)
        if v <= 1.0:
            return Qs, g
        g *= (1 - SCALE_SAFETY) / v
    return scale_q(Q, g), g


def _dc_scale_to_bound(problem: DesignProblem, Q, steps: int = 12, rtol: float = 1e-6, line=None):
    """The largest g (to ``rtol``) with ratio(impose_dc(g·Q)) ≤ 1 − SCALE_SAFETY, by regula falsi
    from the feasible end: the ratio v(g) is convex, so the chord from a feasible point (g_lo, v_lo)
    to (1, v(1)) lies above v, and where the chord reaches the target v is below it. Every step
    is therefore feasible (and re-verified: a step that is not, numerically, halves towards g_lo),
    and g_lo rises to the largest feasible g. The chord meets the target after a few steps on an
    almost affine v, where a bisection from [0, 1] needs 40 verifications. When the DC part alone
    (g = 0) breaks a bound, the feasible end is the line's lowest point (v is convex; found to
    ``LINE_XTOL``), if it meets the bounds: on the robot's deployable loop a fixed-order Q 1.6e-4
    above the bound had v(0) = 1.0022 but v(0.5) = 0.9987, and refinement went on without end."""
    target = 1.0 - SCALE_SAFETY

    def at(g):
        Qg = line(g) if line is not None else problem.impose_dc(scale_q(Q, g))
        return Qg, _ratio(problem, Qg)

    Q1, v1 = at(1.0)
    if v1 <= target:
        return Q1, 1.0
    lo = 0.0
    Q0, v0 = Qlo, vlo = at(lo)
    if not v0 <= target:
        # the DC part alone breaks a bound (or sits on it): v is convex on the line, so its
        # lowest point (bounded golden section) is a feasible end where any point of the line is
        if not np.isfinite(v1):
            return Qlo, 0.0
        # one probe next to g = 1 decides most cases: where v does not fall towards g < 1, the
        # convex v has its lowest point in [1 − LINE_XTOL, 1], above the target; where the probe
        # already meets the target it is the feasible end
        g_p = 1.0 - LINE_XTOL
        Qp, vp = at(g_p)
        if not vp < v1:
            return Q0, 0.0
        if vp <= target:
            lo, Qlo, vlo = g_p, Qp, vp
        else:
            lo = None
    if lo is None:
        res = minimize_scalar(lambda g: at(g)[1], bounds=(0.0, 1.0), method="bounded",
                              options={"xatol": LINE_XTOL})
        lo = float(res.x)
        Qlo, vlo = at(lo)
        if not vlo <= target:  # no point of the line meets the bounds
            return Q0, 0.0
    for _ in range(steps):
        g = lo + (1.0 - lo) * (target - vlo) / (v1 - vlo)
        if g - lo <= rtol * max(g, 1e-300):
            break
        Qg, v = at(g)
        while v > target and g - lo > rtol * max(g, 1e-300):  # rounding above the chord: back off
            g = 0.5 * (lo + g)
            Qg, v = at(g)
        if v > target:
            break
        lo, Qlo, vlo = g, Qg, v
    return Qlo, lo


#: Relative improvement of ‖WS‖₂ over Q = 0 below which a design counts as "Q ≈ 0".
TRIVIAL_GAIN = 1e-3


def _objective_symbol(problem: DesignProblem) -> str:
    """The objective's symbol, e.g. "‖W S‖₂" (from :attr:`DesignProblem.objective_name`)."""
    return problem.objective_name.split(": ", 1)[-1]


def zero_q(Ts: float | None = None) -> ct.StateSpace:
    """Q = 0, continuous or on the time base ``Ts``."""
    return ct.ss([], [], [], [[0.0]], 0 if Ts is None else Ts)


def trivial_message(problem: DesignProblem) -> str | None:
    """A plain sentence when even the non-causal optimum cannot improve on Q = 0, else None.

    The pointwise bound (``problem.pointwise_bound``) is the best any Q can do on the grid; if
    it improves ‖WS‖₂ over Q = 0 by less than ``TRIVIAL_GAIN``, R is so large that only Q ≈ 0
    meets ``|R Q| ≤ bound``, whatever the synthesizer.
    """
    j0 = problem.objective_grid(zero_q(problem.Ts))
    pw = problem.pointwise_bound()
    if j0 > 0 and pw >= j0 * (1 - TRIVIAL_GAIN):
        w = problem.omega
        return (f"only Q ≈ 0 fits: with min |R| = {np.min(np.abs(problem.R_response(w))):.3g} on the grid, even the "
                f"non-causal optimum improves {_objective_symbol(problem)} = {j0:.4g} by {100 * (1 - pw / j0):.3g} % (< {100 * TRIVIAL_GAIN:g} %); "
                f"Q = 0 returned")
    return None


def no_gain_message(problem: DesignProblem, Q, structure: str) -> str | None:
    """A sentence when ``Q`` (verified feasible) improves on Q = 0 by less than ``TRIVIAL_GAIN``
    although the pointwise bound says a real improvement exists: the structure is the limit."""
    j0 = problem.objective_grid(zero_q(problem.Ts))
    j = problem.objective_grid(Q)
    if j0 > 0 and j >= j0 * (1 - TRIVIAL_GAIN):
        pw = problem.pointwise_bound()
        return (f"{structure} cannot improve {_objective_symbol(problem)} = {j0:.4g} of Q = 0 by {100 * TRIVIAL_GAIN:g} % within "
                f"‖RQ‖∞ ≤ {problem.bound:.3g} (best {j:.4g}), although the non-causal optimum reaches {pw:.4g}")
    return None
