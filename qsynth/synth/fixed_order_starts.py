"""Starts of the fixed-order synthesizer, and the per-problem memo of the order ladder.

Starts and the guarantees they give
-----------------------------------
* **The ladder**: the result of order n − 1 (same problem and options, computed once and
  memoized on the problem), with one inactive pole added. The span of the cascade depends on
  the pole set only, so the numerator that reproduces order n − 1 exactly is found by least
  squares; the start *is* the order-(n − 1) optimum, and that Q as given is a candidate, so
  **order n is never worse than order n − 1**.
* The paper's Q and the convex Q of order ``reduce_from``, reduced by balanced truncation;
  ``n_random`` random pole sets; any ``starts`` given.

For each start the numerator is the better of (a) the least-squares fit of the start Q and (b)
the least-squares optimum of the objective, each scaled to meet the grid constraint: a
strictly feasible start. Screening runs ``ITER_CHUNK`` IPOPT iterations from each start and
ranks it by the better of its start point and its screened point; the best ``N_POLISH`` go on
to the full solve with refinement. A refinement step never hands back a point worse than the
feasible-scaled point it started from. Every start that already verifies is a candidate, so
**the result is never worse than its best start**.

"""

from __future__ import annotations

import weakref

import control as ct
import numpy as np

from qsynth.core.lti import as_ss, freqresp
from qsynth.synth.design import Design
from qsynth.synth.fixed_order_nlp import DISCRETE_CEILING
from qsynth.synth.problem import DesignProblem

__all__ = ["reduce_order", "start_poles", "random_starts", "default_starts", "hf_holds", "dc_holds",
           "memo_of", "memo", "system_key"]


def system_key(q) -> tuple:
    """A key of the system ``q`` by content (its matrices' bytes and its sampling time)."""
    Q = as_ss(q)
    return tuple(np.asarray(M, float).tobytes() for M in (Q.A, Q.B, Q.C, Q.D)) + (str(Q.dt),)


def reduce_order(Q: ct.StateSpace, n: int, axis) -> ct.StateSpace | None:
    """Q brought to at most n states (minimal realization, then balanced truncation). On the
    unit circle the truncation is done on the prototype (``axis.to_prototype``), because
    ``control.balred`` treats every system as continuous (and drops dt)."""
    Q = as_ss(Q)
    if Q.nstates <= n:
        return Q
    Qp = axis.to_prototype(Q)
    Qp = ct.minreal(Qp, tol=1e-9, verbose=False)
    if Qp.nstates > n:
        try:
            Qp = ct.balred(Qp, n, method="truncate")
        except Exception:  # noqa: BLE001 - slycot raises plain exceptions; the start is skipped
            return None
    return axis.realize(Qp)


def start_poles(Q: ct.StateSpace, n: int, top: float, axis) -> np.ndarray:
    """Q's prototype poles padded to n with inactive ones between its fastest pole and the ceiling."""
    p = axis.prototype_poles(Q)
    p = p[np.isfinite(p) & (p.real < 0)]
    extra = n - p.size
    if extra > 0:
        fast = max([1.0] + list(np.abs(p)))
        base = np.sqrt(min(fast, top) * top)
        p = np.concatenate([p, -base * 0.7 ** np.arange(extra)])
    return p




def random_starts(problem: DesignProblem, n: int, n_random: int, seed: int) -> list:
    """``n_random`` Q's of order n with poles drawn log-uniformly over the grid (10 ω_lo to the
    ceiling, in the prototype's frequencies) with ``seed``; labelled "random i"."""
    w = problem.omega
    rng = np.random.default_rng(seed)
    out = []
    for i in range(int(n_random)):
        ax = problem.axis
        top = w[-1] if not ax.discrete else min(w[-1], DISCRETE_CEILING * ax.nyquist)
        poles = -np.exp(rng.uniform(np.log(ax.warp(10 * w[0])), np.log(ax.warp(top)), n))
        out.append((f"random {i}", ax.realize(ct.ss(np.diag(poles), np.ones((n, 1)), np.zeros((1, n)), [[0.0]]))))
    return out


def hf_holds(problem: DesignProblem, Q, tol: float = 0.0) -> bool:
    """The optional |Q| bound on the constraint grid, within ``tol`` (relative); a start or a
    refined point that breaks it is not a candidate."""
    if problem.q_hf_bound is None:
        return True
    wc = problem.constraint_omega
    m = problem.hf_mask(wc)
    return not m.any() or float(np.max(np.abs(freqresp(Q, wc[m])))) <= problem.q_hf_bound * (1 + tol)


def dc_holds(problem: DesignProblem, Q) -> bool:
    """The DC condition (a start that breaks it is not a candidate as given)."""
    from qsynth.synth.certificate import DC_TOL
    from qsynth.synth.loop_maps import dc_gain

    t = problem.dc_target
    return t is None or abs(dc_gain(Q) - t) <= DC_TOL * max(1.0, abs(t))


def default_starts(problem: DesignProblem, reduce_from: int) -> list:
    """The paper's Q and the convex Q of order ``reduce_from`` (memoized on the problem)."""
    key = ("fixed-order starts", int(reduce_from))
    m = memo_of(problem)
    if key not in m:
        from qsynth.synth.convex import synthesize_convex
        from qsynth.synth.paper import synthesize_paper

        out = []
        dp = synthesize_paper(problem)
        if dp.accepted and dp.Q.nstates:
            out.append(("paper", dp.Q))
        dc = synthesize_convex(problem, order=int(reduce_from))
        if dc.accepted and dc.Q.nstates:
            out.append((f"convex {reduce_from} reduced", dc.Q))
        m[key] = tuple(out)
    return list(m[key])


#: Designs of lower orders and default starts, per compiled problem (the ladder reuses them);
#: entries go with the problem.
_MEMO: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def memo_of(problem: DesignProblem) -> dict:
    return _MEMO.setdefault(problem.compiled, {})


def memo(problem: DesignProblem, key, d: Design, ladder: bool) -> Design:
    if ladder:
        memo_of(problem)[key] = d
    return d
