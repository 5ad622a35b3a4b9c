"""Fixed-order Q by nonlinear programming (CasADi + IPOPT) on the shared gridded problem.

Q of order n is a cascade of orthonormal sections whose poles and gains are the decision
variables; every decision vector is a stable, proper Q with its poles where the problem is
defined (:mod:`qsynth.synth.fixed_order_structure`: the parameterization and the NLP). The NLP
of one problem, its strictly feasible starts and its IPOPT solves are
:class:`~qsynth.synth.fixed_order_nlp.FixedOrderNLP`; the starts (the order ladder, the paper's
and the convex Q, random pole sets) and the guarantees they give are in
:mod:`qsynth.synth.fixed_order_starts`.

This module is the driver: it screens every start with one chunk of IPOPT iterations, polishes
the best ``N_POLISH`` with the full solve and grid refinement (:func:`qsynth.synth.refine.refine`),
and hands back the best verified candidate as a :class:`Design`. A polish stops once one of its
refinement steps converges above the best verified candidate so far (refinement only adds
constraint rows, so it cannot end below that point; ``StartRecord.objective_stopped``).
"""

from __future__ import annotations

import time

import numpy as np

from qsynth.core.errors import DesignError
from qsynth.core.limits import ORDER_RANGES
from qsynth.core.lti import as_ss
from qsynth.synth.design import Design, make_design
from qsynth.synth.fixed_order_feasible import START_MARGIN, constraint_peak, feasible_scaled
from qsynth.synth.fixed_order_nlp import DISCRETE_CEILING, FixedOrderNLP
from qsynth.synth.fixed_order_starts import (
    dc_holds,
    default_starts,
    hf_holds,
    memo,
    memo_of,
    random_starts,
    reduce_order,
    start_poles,
)
from qsynth.synth.fixed_order_structure import IPOPT_DEFAULTS, MIN_DAMPING
from qsynth.synth.modes import slow_mode_point, slow_mode_record, slow_mode_rows
from qsynth.synth.problem import DesignProblem
from qsynth.synth.records import NO_REFINEMENT, FixedOrderSteps, StartRecord
from qsynth.synth.refine import (
    DENSE_MAX,
    POINTS_PER_REFINEMENT,
    guard_frequencies,
    no_gain_message,
    refine,
    trivial_message,
    verify,
    zero_q,
)
from qsynth.synth.status import Status

__all__ = ["synthesize_fixed_order", "FixedOrderNLP", "IPOPT_DEFAULTS", "MIN_DAMPING", "MAX_ORDER",
           "DISCRETE_CEILING", "START_MARGIN"]

#: Starts that go on from screening to the full solve and refinement. Which local optimum a full
#: solve with refinement ends in can turn on rounding (the path of IPOPT and of the refinement
#: steps from one screened point); with two, the deployable loop of the robot's joint 3 at order 3
#: ended in a local optimum 1.7× worse with one BLAS thread than with two, and order 4 3.9×
#: worse. A third polished start reaches the better optimum with either.
N_POLISH = 3
#: Largest order accepted (the documented range, :data:`qsynth.core.limits.ORDER_RANGES`).
MAX_ORDER = ORDER_RANGES["fixed-order"][1]
#: A solve whose grid objective exceeds its start's by more than this (relative) is discarded and
#: the start kept; below it the difference is IPOPT's barrier tolerance, not a worse point.
KEEP_TOL = 1e-7
#: A start as given meets the slow-mode condition when |1 − Q(p)/Q_min(p)| is at most this.
SLOW_TOL = 1e-6
#: A refined point may exceed the noise bound on |Q| by this much (relative: IPOPT's tolerance,
#: well below the 1e-3 at which a Design notes it) and stay a candidate.
HF_TOL = 1e-4
#: A polish stops at a refinement step that converged more than this (relative) above the best
#: verified candidate so far: IPOPT's tolerance, not a worse optimum, lies below it.
STOP_TOL = 1e-6


def _system_key(q) -> tuple:
    Q = as_ss(q)
    return tuple(np.asarray(M, float).tobytes() for M in (Q.A, Q.B, Q.C, Q.D)) + (str(Q.dt),)


def _options_key(order, starts, n_random, seed, max_refinements, reduce_from, ipopt_options, slow_mode=False):
    ipo = tuple(sorted((k, str(v)) for k, v in (ipopt_options or {}).items()))
    # starts by content, not id(): an id can be reused by a later object once the first is freed
    st = None if starts is None else tuple(_system_key(q) for q in starts)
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
    named, lower = _starts(problem, n, starts, n_random, seed, max_refinements, reduce_from, ipopt_options, ladder,
                           slow_mode)
    nlp = FixedOrderNLP(gp, n, (POINTS_PER_REFINEMENT + 2 * DENSE_MAX) * max_refinements, ipopt_options,
                        None if point is None else point[1:])
    records: dict[int, dict] = {i: {"label": label} for i, (label, _) in enumerate(named)}
    candidates = []  # (objective_grid, index, Q, RefinementResult or None, info or None)
    screened = _screen(problem, gp, nlp, named, records, candidates, point)
    _polish_best(problem, gp, nlp, screened, records, candidates, max_refinements)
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
        named += [(f"start {i}", as_ss(q)) for i, q in enumerate(starts)]
    return named + random_starts(problem, n, n_random, seed), lower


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


def _screen(problem, gp, nlp, named, records, candidates, point=None) -> list:
    """One chunk of IPOPT from every start; a start that verifies as given joins ``candidates``.
    Returns (rank objective, index, point) of every start that could be reduced to order n."""
    n = nlp.n
    screened = []
    for idx, (label, Q0) in enumerate(named):
        rec = records[idx]
        Qr = reduce_order(Q0, n, gp.axis)
        if Qr is None:
            rec["failure"] = "balanced truncation failed"
            continue
        if _verifies(problem, gp, Qr, point):
            Jg = problem.objective_grid(Qr)
            rec.update(verified_as_given=True, objective_as_given=Jg)
            candidates.append((Jg, idx, Qr, None, None))
        x0 = nlp.start_point(Qr, start_poles(Qr, n, nlp.top, nlp.axis))
        J0 = nlp.objective_grid(x0)
        x1, info = nlp.solve(x0, screen=True)
        J1, x1f = np.inf, x1
        if info["ok"]:
            x1f = feasible_scaled(nlp, x1, gp)
            J1 = nlp.objective_grid(x1f)
        rec.update(objective_start=J0, objective_screened=J1, screen_status=info.get("ipopt", ""),
                   rank_objective=min(J0, J1))
        screened.append((min(J0, J1), idx, x1f if J1 < J0 else x0))
    return screened


def _polish_best(problem, gp, nlp, screened, records, candidates, max_refinements) -> None:
    """Polish the best ``N_POLISH`` screened starts in rank order; each verified result joins
    ``candidates``, and each polish is told the best candidate so far (:func:`_polish`)."""
    for _, idx, xs in sorted(screened, key=lambda c: (c[0], c[1]))[:N_POLISH]:
        best = min((c[0] for c in candidates), default=np.inf)
        c = _polish(problem, gp, nlp, xs, records[idx], max_refinements, best)
        if c is not None:
            candidates.append((c[0], idx) + c[1:])


def _verifies(problem, gp, Q, point=None) -> bool:
    """Q as given meets every constraint of ``gp`` (and the slow-mode condition at ``point``,
    within :data:`SLOW_TOL`): the cheap conditions first, and with one rational R the grid's
    ‖RQ‖ (a lower bound of the exact norm) before the Hamiltonian."""
    if (problem.rolloff and abs(Q.D[0, 0]) != 0) or not (hf_holds(gp, Q) and dc_holds(gp, Q)):
        return False
    if point is not None and not slow_mode_record(gp, point, Q)[1] <= SLOW_TOL:
        return False
    if gp.single_rational and not gp.rs_grid(Q) <= problem.bound:
        return False
    return gp.rs_verified(Q).value <= problem.bound


def _step_solver(nlp, state: dict, best: float = np.inf):
    """The solve of one refinement step from ``state["x"]``, which it updates: never a point
    worse than the feasible-scaled start.

    When IPOPT converged (a local optimum on this step's grid) to a point whose grid objective is
    above ``best`` (the best verified candidate so far) by more than :data:`STOP_TOL`, the step
    reports ``ok`` False and ``state["stopped"]`` that objective: refinement only adds constraint
    rows, so the polish cannot end below it. A solve that ran out of iterations, or kept its start,
    has not reached an optimum and goes on."""
    def solve(prob):
        x0 = feasible_scaled(nlp, state["x"], prob)
        J0 = nlp.objective_grid(x0)
        x, info = nlp.solve(x0, prob.extra_omega)
        state["iterations"] += int(info.get("iterations", 0))
        # the start counts only when it is feasible (with a DC condition and the noise bound
        # the scaling cannot always bring it inside; then IPOPT's point must do)
        start_ok = constraint_peak(nlp, x0, prob) <= 1.0
        keep = not info["ok"] and start_ok
        Jf = J0
        if info["ok"]:
            xf = feasible_scaled(nlp, x, prob)
            Jf = nlp.objective_grid(xf)
            if info["best"] is not None and info["best"][0] < Jf:  # a run ended at a better point
                xf, Jf = info["best"][1], info["best"][0]
                info = {**info, "success": False, "ipopt": f"{info['ipopt']} (the best end of its runs kept)"}
            keep = start_ok and Jf > J0 * (1 + KEEP_TOL)
            x = xf
        if keep:  # never hand back a point worse than the feasible-scaled start
            x = x0
            info = {**info, "ok": True, "kept_start": True, "success": False}
        state["x"] = x
        # converged and not kept: x is IPOPT's point and Jf its objective
        if info["ok"] and info.get("success") and not info.get("kept_start") and Jf > best * (1 + STOP_TOL):
            state["stopped"] = Jf
            return nlp.q_of(x), {**info, "ok": False, "stopped": True,
                                 "message": "stopped above the best verified candidate"}
        if nlp.slow_point is not None:  # refinement's last scaling keeps the slow-mode condition too
            info = {**info, "line": lambda g, x=x: nlp.q_of(nlp.line_point(x, g))}
        return nlp.q_of(x), info

    return solve


def _polish(problem, gp, nlp, xs, rec: dict, max_refinements: int, best: float = np.inf):
    """The full solve with refinement from the screened point ``xs``: (objective, Q, result, info)
    of a verified candidate, or None (the reason in ``rec``). ``best``: the best verified
    candidate's grid objective so far; the polish stops at a converged step above it
    (:func:`_step_solver`)."""
    rec["polished"] = True
    state = {"x": xs, "iterations": 0}
    res = refine(gp, _step_solver(nlp, state, best), max_refinements, densify=True)
    rec.update(final_status=res.info.get("ipopt", ""), iterations=state["iterations"], refinements=res.refinements)
    if "stopped" in state:
        rec.update(objective_stopped=state["stopped"],
                   failure=(f"stopped at a converged step of objective {state['stopped']:.6g}, above the best "
                            f"verified candidate's {best:.6g}: refinement only adds constraints"))
        return None
    if res.failed or res.Q is None:
        rec["failure"] = res.info.get("message", "") or "solver failure"
        return None
    if not res.converged and not verify(gp, res.Q).value <= problem.bound:
        rec["failure"] = "the refinement limit was reached and no scaling along the DC condition meets the bound"
        return None
    if not hf_holds(res.problem, res.Q, tol=HF_TOL):
        rec["failure"] = "breaks the noise bound on |Q| (its start could not be brought inside it)"
        return None
    J = problem.objective_grid(res.Q)
    rec["objective_final"] = J
    return J, res.Q, res, res.info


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
