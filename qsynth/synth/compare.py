"""One table comparing every synthesizer on one :class:`DesignProblem` (issue 3).

Rows are plain dicts so that benchmarks, reports and tests can format them as they like:

    method, requested order, states (McMillan degree of Q), objective (exact ‖WS‖₂, Gramian),
    objective_grid (the gridded value that every optimizer minimizes), ratio (objective_grid /
    the pointwise non-causal bound on the same grid, ≥ 1), rs_norm (verified ‖RQ‖∞),
    status, accepted, solve_time [s], refinements.
"""

from __future__ import annotations

import control as ct

from qsynth.synth.convex import synthesize_convex
from qsynth.synth.design import Design, make_design
from qsynth.synth.fixed_order import synthesize_fixed_order
from qsynth.synth.paper import synthesize_paper
from qsynth.synth.problem import DesignProblem
from qsynth.synth.status import Status

__all__ = ["order_table", "crossing_order", "format_table"]


def _row(d: Design, method: str, order, bound: float) -> dict:
    return {
        "method": method,
        "order": order,
        "states": d.order,
        "objective": d.objective,
        "objective_grid": d.objective_grid,
        "ratio": d.objective_grid / bound if bound > 0 else float("inf"),
        "rs_norm": d.rs_norm,
        "rs_exact": d.rs_exact,
        "status": d.status,
        "accepted": d.accepted,
        "solve_time": d.solve_time,
        "refinements": getattr(getattr(d.steps, "refinement", None), "refinements", 0),
        "design": d,
    }


def order_table(problem: DesignProblem, convex_orders=(1, 2, 4, 8, 16, 32, 64), fixed_orders=(1, 2, 3, 4, 5, 6),
                paper_cutoffs=(None, 100.0), include_pid: bool = True, fixed_options: dict | None = None) -> list[dict]:
    """Design with every method and order; one dict per design (``design`` holds the Design).

    The fixed-order synthesizer runs with its default starts (the paper's Q, the convex Q of
    order 16 reduced, random pole sets) and its ladder (order n − 1's result).
    """
    import time

    pb = problem.pointwise_bound()
    rows = []
    if include_pid:
        d0 = make_design(problem, ct.ss([], [], [], [[0.0]]), "pid", Status.FEASIBLE, time.perf_counter())
        rows.append(_row(d0, "PID only (Q = 0)", 0, pb))
    for wc in paper_cutoffs:
        d = synthesize_paper(problem, cutoff=wc)
        rows.append(_row(d, "paper" + ("" if wc is None else f" (cutoff {wc:g})"), "-", pb))
    convex = {}
    for n in convex_orders:
        d = synthesize_convex(problem, order=int(n))
        convex[int(n)] = d
        rows.append(_row(d, "convex", int(n), pb))
    for n in fixed_orders:
        # the ladder inside the synthesizer makes order n start from order n − 1 (memoized on
        # the problem), so the rows are monotone in n and each row's time is that order's own
        d = synthesize_fixed_order(problem, order=int(n), **(fixed_options or {}))
        rows.append(_row(d, "fixed-order", int(n), pb))
    return rows


def crossing_order(rows, max_fixed: int = 4, key: str = "objective_grid"):
    """Lowest convex order whose ``key`` is ≤ the best accepted fixed-order result of order
    ≤ ``max_fixed``; None when no convex order in the table reaches it. Returns (order, best)."""
    fixed = [r[key] for r in rows if r["method"] == "fixed-order" and r["order"] <= max_fixed and r["accepted"]]
    if not fixed:
        return None, None
    best = min(fixed)
    conv = sorted((r["order"], r[key]) for r in rows if r["method"] == "convex" and r["accepted"])
    for n, v in conv:
        if v <= best:
            return n, best
    return None, best


def format_table(rows, pointwise: float | None = None) -> str:
    """The rows as fixed-width text."""
    head = f"{'method':<22}{'order':>6}{'states':>7}{'‖WS‖₂ exact':>13}{'‖WS‖₂ grid':>12}{'grid/bound':>11}" \
           f"{'‖RQ‖∞ exact':>13}{'status':>11}{'refine':>7}{'time [s]':>10}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['method']:<22}{str(r['order']):>6}{r['states']:>7}{r['objective']:>13.5f}{r['objective_grid']:>12.5f}"
                     f"{r['ratio']:>11.3f}{r['rs_norm']:>13.4f}{r['status']:>11}{r['refinements']:>7}{r['solve_time']:>10.2f}")
    if pointwise is not None:
        lines.append(f"pointwise (non-causal) lower bound on the grid: {pointwise:.5f}")
    return "\n".join(lines)
