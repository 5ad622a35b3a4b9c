"""Bringing a point of the fixed-order NLP strictly inside the grid constraints.

A start (or a solver's point on a refined grid) may break the constraint rows |R Q| ≤ bound and
|Q| ≤ q_hf. Its numerator is shrunk until it is strictly inside, at ``bound · (1 − START_MARGIN)``:
without an equality condition by the plain scaling g·Q (exact: |R g Q| = g |R Q|); with the DC
or the slow-mode condition along the line x(g) = x_0 + g (x − x_0) through the minimum-norm
numerator x_0 that meets them (:meth:`~qsynth.synth.fixed_order_nlp.FixedOrderNLP.line_point`),
on which the peak is convex in g.

``nlp`` is a :class:`~qsynth.synth.fixed_order_nlp.FixedOrderNLP`: its Q (``q_of``), its line
(``line_point``) and its conditions (``dc_target``, ``slow_point``).
"""

from __future__ import annotations

import numpy as np

from qsynth.core.lti import freqresp
from qsynth.synth.problem import DesignProblem

__all__ = ["START_MARGIN", "constraint_peak", "feasible_scaled"]

#: Starts are scaled to ``bound·(1 − START_MARGIN)`` on the grid: strictly inside the constraint.
START_MARGIN = 1e-3


def constraint_peak(nlp, x, problem: DesignProblem) -> float:
    """max over ``problem``'s constraint grid of |RQ|/bound and |Q|/q_hf (≤ 1: feasible)."""
    Q = nlp.q_of(x)
    wc = problem.constraint_omega
    qv = freqresp(Q, wc)
    v = np.max(np.abs(problem.R_response(wc) * qv)) / problem.bound
    if problem.q_hf_bound is not None:
        m = problem.hf_mask(wc)
        if m.any():
            v = max(v, float(np.max(np.abs(qv[m]))) / problem.q_hf_bound)
    return float(v)


def feasible_scaled(nlp, x, problem: DesignProblem) -> np.ndarray:
    """``x`` with its numerator scaled so that it is strictly inside ``problem``'s grid
    constraints (scaling is exact: |R g Q| = g |R Q|)."""
    x = np.array(x, float)
    v = constraint_peak(nlp, x, problem)
    if (nlp.dc_target is not None and nlp.dc_target != 0.0) or nlp.slow_point is not None:
        return _dc_feasible_scaled(nlp, x, v, problem)
    if np.isfinite(v) and v > 1 - START_MARGIN:
        x[nlp.n_log:] *= (1 - START_MARGIN) / v
    elif not np.isfinite(v):
        x[nlp.n_log:] = 0.0
    return x


def _dc_feasible_scaled(nlp, x, v: float, problem: DesignProblem, steps: int = 30) -> np.ndarray:
    """With Q(0) = q₀ ≠ 0 (or the slow-mode condition) a plain scaling breaks the condition:
    shrink the numerator toward its minimum-norm part that meets it instead, x(g) = x_dc + g (x − x_dc). |R Q(g)| is the
    modulus of an affine function of g, so the peak is convex in g: bisection finds the
    largest g ≤ 1 strictly inside."""
    if np.isfinite(v) and v <= 1 - START_MARGIN:
        return x
    xd = nlp.line_point(x, 0.0)

    def point(g):
        return nlp.line_point(x, g)

    vd = constraint_peak(nlp, xd, problem)
    if not vd <= 1 - START_MARGIN:  # no point of the line is strictly inside: keep the lower peak
        return x if (np.isfinite(v) and v <= vd) else xd
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if constraint_peak(nlp, point(mid), problem) <= 1 - START_MARGIN:
            lo = mid
        else:
            hi = mid
    return point(lo)
