"""Fixed-order Q by nonlinear programming (CasADi + IPOPT) on the shared gridded problem.

Q of order n is a cascade of orthonormal sections whose poles and gains are the decision
variables; every decision vector is a stable, proper Q with its poles where the problem is
defined (:mod:`qsynth.synth.fixed_order_structure`: the parameterization and the NLP). The NLP
of one problem, its strictly feasible starts and its IPOPT solves are
:class:`~qsynth.synth.fixed_order_nlp.FixedOrderNLP`; the starts (the order ladder, the paper's
and the convex Q, random pole sets) and the guarantees they give are in
:mod:`qsynth.synth.fixed_order_starts`.

This module is the driver: it gathers the starts of order n, has every start screened with one
chunk of IPOPT iterations and the best few polished with the full solve and grid refinement
(:mod:`qsynth.synth.fixed_order_runs`, on forked workers while there are cores, the same numbers
as in one process; the outermost call of a ladder queues the starts of its higher orders that do
not come from the order below on the workers ahead), and hands back the best verified candidate
as a :class:`Design`.
"""

from __future__ import annotations

import time

import numpy as np

from qsynth.core.errors import DesignError
from qsynth.core.limits import ORDER_RANGES
from qsynth.core.lti import as_ss
from qsynth.synth.design import Design, make_design
from qsynth.synth.fixed_order_feasible import START_MARGIN
from qsynth.synth.fixed_order_runs import FORK_FROM_ORDER, forked, nlp_args, plan_ahead, polish_best, screen
from qsynth.synth.fixed_order_nlp import DISCRETE_CEILING, FixedOrderNLP
from qsynth.synth.fixed_order_starts import default_starts, memo, memo_of, random_starts, system_key
from qsynth.synth.fixed_order_structure import IPOPT_DEFAULTS, MIN_DAMPING
from qsynth.synth.modes import slow_mode_point, slow_mode_record, slow_mode_rows
from qsynth.synth.problem import DesignProblem
from qsynth.synth.records import NO_REFINEMENT, FixedOrderSteps, StartRecord
from qsynth.synth.refine import guard_frequencies, no_gain_message, trivial_message, zero_q
from qsynth.synth.status import Status

__all__ = ["synthesize_fixed_order", "FixedOrderNLP", "IPOPT_DEFAULTS", "MIN_DAMPING", "MAX_ORDER",
           "DISCRETE_CEILING", "START_MARGIN"]

#: Largest order accepted (the documented range, :data:`qsynth.core.limits.ORDER_RANGES`).
MAX_ORDER = ORDER_RANGES["fixed-order"][1]


def _options_key(order, starts, n_random, seed, max_refinements, reduce_from, ipopt_options, slow_mode=False):
    ipo = tuple(sorted((k, str(v)) for k, v in (ipopt_options or {}).items()))
    # starts by content, not id(): an id can be reused by a later object once the first is freed
    st = None if starts is None else tuple(system_key(q) for q in starts)
    return ("fixed-order", int(order), st, int(n_random), int(seed), int(max_refinements), int(reduce_from), ipo,
            bool(slow_mode))


def synthesize_fixed_order(
    problem: DesignProblem,
    order: int = 2,
    starts=None,
    n_random: int = 2,
    seed: int = 0,
    max_refinements: int = 6,
    reduce_from: int = 16,
    ipopt_options: dict | None = None,
    ladder: bool = True,
    slow_mode: bool = False,
) -> Design:
    """Best stable Q of McMillan degree ≤ ``order`` for eq. 11–12 on the grid, by IPOPT.

    Parameters
    ----------
    problem : DesignProblem
    order : int
        1 ≤ n ≤ :data:`MAX_ORDER`; Q has relative degree 0 (1 with ``problem.rolloff``).
    starts : sequence of LTI, optional
        Start Q's (reduced by balanced truncation when of higher order, padded with inactive
        poles when of lower). Default: the paper's Q and the convex Q of order ``reduce_from``
        reduced to n. Given starts replace these defaults.
    n_random : int
        Random pole sets added to the starts (log-uniform over the grid), drawn with ``seed``.
    max_refinements : int
        Re-solves allowed per start by grid refinement.
    ipopt_options : dict, optional
        Merged into :data:`IPOPT_DEFAULTS`.
    ladder : bool
        Use the result of order n − 1 (same options; memoized on ``problem``) as a start, which
        makes the result monotone in n (module docstring).
    slow_mode : bool
        Also require Q(p) = Q_min(p) at the slowest pole p of the nominal loop, as the convex
        method's ``slow_mode`` does (:func:`qsynth.synth.convex.synthesize_convex`): one or two
        equality rows of the NLP through Q evaluated at p's prototype point, so the loop's slow
        mode leaves the disturbance response. ``steps.slow_mode_residual`` says how closely the
        returned Q meets it.

    Returns
    -------
    Design
        OPTIMAL (IPOPT reported success on the last solve, and the point is verified),
        FEASIBLE (the best candidate is a start as given, the last solve kept its start, or a
        refinement limit was hit and Q scaled to the bound), TRIVIAL, INFEASIBLE (order n cannot
        improve on Q = 0), or SOLVER_ERROR when no start produced a Q. ``steps`` is a
        :class:`~qsynth.synth.records.FixedOrderSteps`.
    """
    started = time.perf_counter()
    _check_options(order, n_random, max_refinements, reduce_from)
    key = _options_key(order, starts, n_random, seed, max_refinements, reduce_from, ipopt_options, slow_mode)
    if ladder and key in memo_of(problem):
        return memo_of(problem)[key]
    n = int(order)
    triv = trivial_message(problem)
    if triv is not None:
        return make_design(problem, zero_q(problem.Ts), "fixed-order", Status.TRIVIAL, started, FixedOrderSteps(n),
                           triv)
    gp = problem.with_extra_frequencies(guard_frequencies(problem))
    point = slow_mode_point(gp) if slow_mode else None
    few = _too_few_parameters(gp, n, point)
    if few is not None:
        return memo(problem, key, make_design(problem, zero_q(problem.Ts), "fixed-order", Status.INFEASIBLE, started,
                                              FixedOrderSteps(n), few), ladder)
    with forked(problem, gp) as workers:
        _plan_ahead(problem, gp, workers, n, starts, n_random, seed, max_refinements, reduce_from, ipopt_options,
                    ladder, slow_mode, point)
        named, lower = _starts(problem, n, starts, n_random, seed, max_refinements, reduce_from, ipopt_options,
                               ladder, slow_mode)
        args = nlp_args(n, max_refinements, ipopt_options, point)
        nlp = FixedOrderNLP(gp, *args)
        records: dict[int, dict] = {i: {"label": label} for i, (label, _) in enumerate(named)}
        candidates = []  # (objective_grid, index, Q, RefinementResult or None, info or None)
        screened = screen(problem, gp, nlp, named, records, candidates, point, workers, args)
        polish_best(problem, gp, nlp, screened, records, candidates, max_refinements, workers, args)
    start_records = tuple(StartRecord(**records[i]) for i in range(len(named)))
    base = dict(order=n, starts=start_records, solves=nlp.solves, lower_orders=tuple(lower),
                pole_ceiling=nlp.band_top, min_damping=MIN_DAMPING)
    d = _result(problem, gp, named, records, candidates, base, started, max_refinements, point)
    return memo(problem, key, d, ladder)


def _check_options(order, n_random, max_refinements, reduce_from) -> None:
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= MAX_ORDER):
        raise DesignError(f"fixed order = {order!r} must be an integer from 1 to {MAX_ORDER}")
    if not (isinstance(n_random, (int, np.integer)) and n_random >= 0):
        raise DesignError(f"n_random = {n_random!r} must be a non-negative integer")
    if not (isinstance(max_refinements, (int, np.integer)) and max_refinements >= 0):
        raise DesignError(f"max_refinements = {max_refinements!r} must be a non-negative integer")
    if not (isinstance(reduce_from, (int, np.integer)) and reduce_from >= 1):
        raise DesignError(f"reduce_from = {reduce_from!r} must be a positive integer")


def _plan_ahead(problem, gp, workers, n, starts, n_random, seed, max_refinements, reduce_from, ipopt_options,
                ladder, slow_mode, point) -> None:
    """With the ``ladder``, queue on the workers the starts of its orders that do not come from the
    order below (:func:`~qsynth.synth.fixed_order_runs.plan_ahead`): the orders from
    :data:`FORK_FROM_ORDER` to n that are not memoized and have parameters to optimize, with the
    starts :func:`_starts` will give them, the random ones first (they need no design)."""
    if not ladder:
        return
    orders = [m for m in range(FORK_FROM_ORDER, n + 1)
              if _options_key(m, starts, n_random, seed, max_refinements, reduce_from, ipopt_options, slow_mode)
              not in memo_of(problem) and _too_few_parameters(gp, m, point) is None]
    given = None if starts is None else _given_starts(starts)
    plan_ahead(problem, gp, workers, {m: nlp_args(m, max_refinements, ipopt_options, point) for m in orders},
               {m: random_starts(problem, m, n_random, seed) for m in orders},
               (lambda: default_starts(problem, reduce_from)) if given is None else (lambda: given),
               max_refinements, point)


def _starts(problem, n, starts, n_random, seed, max_refinements, reduce_from, ipopt_options, ladder,
            slow_mode=False):
    """(label, Q) of every start of order n, and the objectives of the accepted lower orders."""
    named, lower = [], []
    if ladder and n > 1:
        prev = synthesize_fixed_order(problem, n - 1, starts, n_random, seed, max_refinements, reduce_from,
                                      ipopt_options, ladder, slow_mode)
        lower = list(prev.steps.lower_orders) + [prev.objective_grid] if prev.accepted else list(prev.steps.lower_orders)
        if prev.accepted and prev.Q.nstates:
            named.append((f"order {n - 1} optimum", prev.Q))
    if starts is None:
        named += default_starts(problem, reduce_from)
    else:
        named += _given_starts(starts)
    return named + random_starts(problem, n, n_random, seed), lower


def _given_starts(starts) -> list:
    """(label, Q) of the starts a caller gave (the labels also key their work queued ahead)."""
    return [(f"start {i}", as_ss(q)) for i, q in enumerate(starts)]


def _too_few_parameters(problem, n: int, point) -> str | None:
    """A sentence when Q of order n has no more parameters (n poles, n or n + 1 numerator gains)
    than the equality conditions it must meet (DC: 1; slow mode: 1 at a real pole, 2 at a
    complex one), so nothing is left to optimize; else None."""
    if point is None:
        return None
    rows = (problem.dc_target is not None) + slow_mode_rows(point[1])
    free = 2 * n + (0 if problem.rolloff else 1)
    if free > rows:
        return None
    what = "the slow-mode condition Q(p) = Q_min(p)" + (" and the DC condition" if problem.dc_target is not None else "")
    return (f"a fixed-order Q of order {n} has {free} parameters and {what} take {rows}: none is left to "
            f"optimize; use order {n + 1} or more")


def _result(problem, gp, named, records, candidates, base, started, max_refinements, point=None) -> Design:
    """The Design of the best candidate (or SOLVER_ERROR without one, INFEASIBLE without gain)."""
    method, n = "fixed-order", base["order"]
    if not candidates:
        return make_design(problem, zero_q(problem.Ts), method, Status.SOLVER_ERROR, started, FixedOrderSteps(**base),
                           f"no start of order {n} produced a verified Q ({len(named)} starts: "
                           + "; ".join(sorted({r.get('failure', 'IPOPT failed') for r in records.values()})) + ")")
    J, idx, Q, res, info = min(candidates, key=lambda c: (c[0], c[1]))
    label = named[idx][0]
    if point is not None:
        base = {**base, **dict(zip(("slow_mode_tau", "slow_mode_residual"), slow_mode_record(gp, point, Q)))}
    if res is not None:
        success = bool(info.get("success", False)) and not info.get("kept_start", False)
        steps = FixedOrderSteps(**base, best_start=label, best_is_start_as_given=False,
                                ipopt_status=str(info.get("ipopt", "")), ipopt_success=success,
                                ipopt_iterations=int(records[idx].get("iterations", 0)), refinement=res.record())
        final_problem = res.problem
        status, msg = _solved_status(res, info, success, max_refinements)
    else:
        steps = FixedOrderSteps(**base, best_start=label, best_is_start_as_given=True, refinement=NO_REFINEMENT)
        final_problem = gp
        status, msg = Status.FEASIBLE, f"the start '{label}' as given is the best verified Q of order ≤ {n}"
    ng = no_gain_message(problem, Q, f"a fixed-order Q of order {n}")
    if ng is not None:
        return make_design(final_problem, zero_q(problem.Ts), method, Status.INFEASIBLE, started, steps, ng)
    return make_design(final_problem, Q, method, status, started, steps, msg)


def _solved_status(res, info: dict, success: bool, max_refinements: int) -> tuple:
    """(status, message) of a candidate that came out of a solve with refinement."""
    if not res.converged:
        return Status.FEASIBLE, (f"refinement limit of {max_refinements} reached; Q scaled by "
                                 f"{res.scale:.4g} to meet the bound")
    if info.get("kept_start", False):
        return Status.FEASIBLE, ("the last IPOPT solve did not improve on its feasible start "
                                 f"({info.get('ipopt')!s}); the start is kept")
    if not success:
        return Status.FEASIBLE, f"IPOPT ended with {info.get('ipopt')!s}; the verified point is kept"
    return Status.OPTIMAL, ""
