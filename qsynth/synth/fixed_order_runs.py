"""The runs of one fixed order: the screening of every start and the polish of the best few.

Screening runs one chunk of IPOPT iterations from each start; the best ``N_POLISH`` screened
points are polished with the full solve and grid refinement (:func:`qsynth.synth.refine.refine`),
and each verified result is a candidate of the design (:mod:`qsynth.synth.fixed_order` picks the
best). A polish stops once one of its refinement steps converges above the best verified
candidate so far (refinement only adds constraint rows, so it cannot end below that point;
``StartRecord.objective_stopped``).

The starts are independent of each other, so both passes run on worker processes forked from
the calling process while there are cores (:mod:`qsynth.core.forked`; ``QSYNTH_WORKERS``), from
order :data:`FORK_FROM_ORDER` on: a design's outermost call sets them up (:func:`forked`) and the
order ladder's inner calls use them too. A worker builds its own :class:`~qsynth.synth.fixed_order_nlp.FixedOrderNLP` of each order
from the problem it was forked with, the caller's number for number. The stop rule is the one
thing that depends on the order in which polishes finish; each polish logs its converged steps,
and the outcomes are replayed in rank order (:func:`_as_in_turn`), so the records, the
candidates and the design are those of one process.

Only the start from the order below waits for that order; the other starts of every order of
the ladder (the paper's, the convex, the random ones) are known when the design begins. The
outermost call queues them ahead on the workers (:func:`plan_ahead`), lowest order first: each
one's screening, and once an order's are all screened, the polish of its best
:data:`AHEAD_POLISH` (the start from the order below can push only one of them out of the best
``N_POLISH``, so these are polished whatever it brings). They run while the designing process
works through the lower orders, and the order's own screening and polishes take their results
(:meth:`~qsynth.core.forked.ForkedWorkers.ahead`). A polish queued ahead is told the best of the
order's starts that verified as given among its own, which is no lower than the best the order
tells it in turn; the replay above makes its outcome the one in turn, as for any polish on a worker.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import threading

import numpy as np
from threadpoolctl import threadpool_limits

from qsynth.core.forked import ForkedWorkers, Task
from qsynth.core.limits import ORDER_RANGES
from qsynth.synth.fixed_order_feasible import constraint_peak, feasible_scaled
from qsynth.synth.fixed_order_nlp import FixedOrderNLP
from qsynth.synth.fixed_order_starts import dc_holds, hf_holds, reduce_order, start_poles, system_key
from qsynth.synth.modes import slow_mode_record
from qsynth.synth.refine import DENSE_MAX, POINTS_PER_REFINEMENT, refine, verify

__all__ = ["N_POLISH", "AHEAD_POLISH", "KEEP_TOL", "SLOW_TOL", "HF_TOL", "STOP_TOL", "FORK_FROM_ORDER", "forked",
           "nlp_args", "plan_ahead", "screen", "polish_best"]

#: Starts that go on from screening to the full solve and refinement. Which local optimum a full
#: solve with refinement ends in can turn on rounding (the path of IPOPT and of the refinement
#: steps from one screened point); with two, the deployable loop of the robot's joint 3 at order 3
#: ended in a local optimum 1.7× worse with one BLAS thread than with two, and order 4 3.9×
#: worse. A third polished start reaches the better optimum with either.
N_POLISH = 3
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


#: Orders below this screen and polish in the calling process: their tasks take 10–50 ms, less
#: than a worker spends building the NLP of an order (with workers from order 1, order 2 took
#: 1.1–1.2× as long as in one process on the robot, case 1 and the deployable loop).
FORK_FROM_ORDER = 3

#: Polishes of an order queued ahead: its best starts from screening other than the one from the
#: order below, which can take only one of the ``N_POLISH`` places.
AHEAD_POLISH = N_POLISH - 1
#: The board's places: one per polish of the running order, one per polish queued ahead.
_BOARD_SIZE = N_POLISH + AHEAD_POLISH * ORDER_RANGES["fixed-order"][1]

#: The design whose workers are running: its problem, guarded problem and workers (:func:`forked`),
#: whether its starts are queued ahead, and the board place of each polish queued ahead.
_FORKED: dict = {}
#: Held while an order's polishes begin, and while polishes are queued ahead for an order: none is
#: queued once its order's own polishes have begun (it would run for nobody).
_PLAN_LOCK = threading.Lock()
#: On a worker: the NLPs it has built, by their arguments (:func:`_worker_nlp`).
_WORKER_NLPS: dict = {}


@contextlib.contextmanager
def forked(problem, gp):
    """The workers of this design's screening and polishes: forked from this process
    (:class:`~qsynth.core.forked.ForkedWorkers`) by the outermost call, which sets ``_FORKED`` so
    that the workers find the problem there; the order ladder's inner calls on the same problem
    use them too, and a call on another problem inside it runs in this process.

    The whole design runs its BLAS at one thread, with workers or without, as the workers must
    (:mod:`qsynth.core.forked`): its result then depends neither on the machine's thread settings
    nor on the number of workers. Its matrices are small (tens of states, a few thousand
    frequencies); on the robot's ladder to order 4 one thread and two were equally fast within
    this machine's noise."""
    if _FORKED:
        yield _FORKED["workers"] if _FORKED["problem"] is problem else ForkedWorkers(1)
        return
    with threadpool_limits(1), ForkedWorkers(board=_BOARD_SIZE) as workers:
        _FORKED.update(problem=problem, gp=gp, workers=workers, planned=False, slots={}, begun=set())
        try:
            yield workers
        finally:
            _FORKED.clear()


def nlp_args(n: int, max_refinements: int, ipopt_options, point) -> tuple:
    """The arguments of :class:`FixedOrderNLP` after the problem, for order n."""
    return (n, (POINTS_PER_REFINEMENT + 2 * DENSE_MAX) * max_refinements, ipopt_options,
            None if point is None else point[1:])


def _worker_nlp(args: tuple):
    """On a worker: the problem the workers were forked with, its guarded problem, and the NLP
    of ``args`` (built once per worker: the caller's, number for number)."""
    problem, gp = _FORKED["problem"], _FORKED["gp"]
    key = repr(args)
    if key not in _WORKER_NLPS:
        _WORKER_NLPS[key] = FixedOrderNLP(gp, *args)
    return problem, gp, _WORKER_NLPS[key]


def _remote_screen(args, Q0, rec, point):
    """A worker's :func:`_screen_one`."""
    problem, gp, nlp = _worker_nlp(args)
    return _counted(nlp, lambda: _screen_one(problem, gp, nlp, Q0, rec, point))


def _remote_polish(args, xs, rec, max_refinements, best, rank):
    """A worker's :func:`_polished`, told ``best`` and, while it runs, the lower bound the caller
    writes on the board for its ``rank`` (:func:`polish_best`)."""
    problem, gp, nlp = _worker_nlp(args)
    board = _FORKED["workers"].board
    told = (lambda: min(best, board[rank])) if board is not None else best
    return _counted(nlp, lambda: _polished(problem, gp, nlp, xs, rec, max_refinements, told))


def _workers_for(nlp, workers):
    """``workers`` for the tasks of ``nlp``'s order from :data:`FORK_FROM_ORDER` on, else this process."""
    return workers if workers is not None and nlp.n >= FORK_FROM_ORDER else ForkedWorkers(1)


def screen(problem, gp, nlp, named, records, candidates, point=None, workers=None, args=None) -> list:
    """One chunk of IPOPT from every start (on ``workers``, :func:`forked`: the same numbers); a
    start that verifies as given joins ``candidates``. Returns (rank objective, index, point) of
    every start that could be reduced to order n."""
    screened = []

    def task(idx):
        Q0, rec = named[idx][1], dict(records[idx])
        return Task(lambda: _counted(nlp, lambda: _screen_one(problem, gp, nlp, Q0, rec, point)),
                    _remote_screen, (args, Q0, rec, point), ahead=_screen_key(nlp.n, named[idx][0], Q0))

    def take(idx, value):
        (rec, candidate, entry), solves = value
        records[idx] = rec
        nlp.solves += solves
        if candidate is not None:
            candidates.append((candidate[0], idx) + candidate[1:])
        if entry is not None:
            screened.append((entry[0], idx, entry[1]))

    _workers_for(nlp, workers).run(len(named), task, take)
    return screened


def _screen_one(problem, gp, nlp, Q0, rec: dict, point=None) -> tuple:
    """The screening of the start ``Q0``: (``rec`` updated, its candidate (objective, Q, None,
    None) when it verifies as given or None, (rank objective, point) or None when it cannot be
    reduced to order n)."""
    n = nlp.n
    Qr = reduce_order(Q0, n, gp.axis)
    if Qr is None:
        rec["failure"] = "balanced truncation failed"
        return rec, None, None
    candidate = None
    if _verifies(problem, gp, Qr, point):
        Jg = problem.objective_grid(Qr)
        rec.update(verified_as_given=True, objective_as_given=Jg)
        candidate = (Jg, Qr, None, None)
    x0 = nlp.start_point(Qr, start_poles(Qr, n, nlp.top, nlp.axis))
    J0 = nlp.objective_grid(x0)
    x1, info = nlp.solve(x0, screen=True)
    J1, x1f = np.inf, x1
    if info["ok"]:
        x1f = feasible_scaled(nlp, x1, gp)
        J1 = nlp.objective_grid(x1f)
    rec.update(objective_start=J0, objective_screened=J1, screen_status=info.get("ipopt", ""),
               rank_objective=min(J0, J1))
    return rec, candidate, (min(J0, J1), x1f if J1 < J0 else x0)


def _counted(nlp, fn) -> tuple:
    """(``fn()``, the IPOPT solves it made on ``nlp``), leaving ``nlp.solves`` as it was: the caller
    adds the count, so it is the same whether ``fn`` ran here or in a forked child."""
    before = nlp.solves
    try:
        value = fn()
        return value, nlp.solves - before
    finally:
        nlp.solves = before


def polish_best(problem, gp, nlp, screened, records, candidates, max_refinements, workers=None, args=None) -> None:
    """Polish the best ``N_POLISH`` screened starts in rank order; each verified result joins
    ``candidates``, and each polish is told the best candidate so far (:func:`_polish`).

    The polishes run on ``workers`` (:func:`forked`). Polish k is then told the best candidate of
    the polishes before it whose predecessors have all finished, which may be above the best of
    all of them that one worker tells it (so it can only stop later, never earlier); while it
    runs, the board of the workers brings it the lower bound as more of them finish. Each polish
    logs its converged steps, and its outcome is replayed in rank order with the best it would
    have been told in turn (:func:`_as_in_turn`): the records, the candidates and the design are
    those of one worker."""
    chosen = sorted(screened, key=lambda c: (c[0], c[1]))[:N_POLISH]
    keys = [_polish_key(nlp.n, records[idx]["label"], xs) for _, idx, xs in chosen]
    with _PLAN_LOCK:
        _FORKED.get("begun", set()).add(nlp.n)
    own = [c[0] for c in candidates]  # the starts verified as given
    finished, replayed = {}, []

    def told(k: int) -> float:
        """The best candidate polish k is told in turn: of the starts and the polishes before it."""
        return min(own + [out[1][0] for out in replayed[:k] if out[1] is not None], default=np.inf)

    w = _workers_for(nlp, workers)
    board = getattr(w, "board", None)

    def replay() -> None:  # every finished polish whose predecessors are all replayed
        while len(replayed) in finished:
            k = len(replayed)
            replayed.append(_as_in_turn(finished.pop(k), told(k), records[chosen[k][1]]))
        if board is not None:  # the polishes still running: what they would be told now
            slots = _FORKED.get("slots", {})
            for j in range(len(replayed), len(chosen)):
                board[j] = told(len(replayed))
                if keys[j] in slots:  # queued ahead: it reads its own place
                    board[slots[keys[j]]] = told(len(replayed))

    def task(k):
        replay()
        best = told(len(replayed))  # ≥ told(k): the polishes before k that are not replayed are left out
        xs, rec = chosen[k][2], dict(records[chosen[k][1]])
        return Task(lambda: _counted(nlp, lambda: _polished(problem, gp, nlp, xs, rec, max_refinements, best)),
                    _remote_polish, (args, xs, rec, max_refinements, best, k), ahead=keys[k])

    def take(k, value) -> None:
        finished[k] = value
        replay()

    w.run(len(chosen), task, take)
    replay()
    for (_, idx, _), (rec, c, _, solves) in zip(chosen, replayed):
        records[idx] = rec
        nlp.solves += solves
        if c is not None:
            candidates.append((c[0], idx) + c[1:])


def _screen_key(n: int, label: str, Q0) -> tuple:
    return ("screen", int(n), label, system_key(Q0))


def _polish_key(n: int, label: str, xs) -> tuple:
    return ("polish", int(n), label, np.asarray(xs, float).tobytes())


def plan_ahead(problem, gp, workers, args: dict, randoms: dict, others, max_refinements: int, point=None) -> None:
    """Queue ahead on ``workers`` (module docstring) the starts of the orders in ``args`` (order →
    :func:`nlp_args`) that do not come from the order below: ``randoms`` (order → (label, Q) of its
    random starts) at once, then ``others()`` (the (label, Q) that come before them in every order;
    computed here, while the workers screen the random ones). Only the outermost call of a design
    on workers plans; elsewhere this does nothing."""
    if getattr(workers, "workers", 1) <= 1 or _FORKED.get("workers") is not workers or _FORKED.get("planned"):
        return
    _FORKED["planned"] = True
    orders = [m for m in sorted(args) if m >= FORK_FROM_ORDER]
    groups = {m: _AheadOrder(workers, m, args[m], max_refinements, point) for m in orders}
    for m in orders:
        for i, (label, Q) in enumerate(randoms[m]):
            groups[m].add((1, i), label, Q)
    first = others() if orders else []
    for m in orders:
        for i, (label, Q) in enumerate(first):
            groups[m].add((0, i), label, Q)
        groups[m].close()


class _AheadOrder:
    """The starts of one order queued ahead: their screenings, and once all are in, the polishes
    of the best :data:`AHEAD_POLISH` (:func:`plan_ahead`). The screenings' values arrive in a
    thread of the workers (:meth:`~qsynth.core.forked.ForkedWorkers.ahead`)."""

    def __init__(self, workers, m: int, args: tuple, max_refinements: int, point):
        self.workers, self.m, self.args, self.max_refinements, self.point = workers, m, args, max_refinements, point
        self.positions: dict = {}  # screening key → position among the order's starts (after the ladder's)
        self.values: dict = {}
        self.closed = self.fired = False
        self.lock = threading.Lock()

    def add(self, position: tuple, label: str, Q0) -> None:
        key = _screen_key(self.m, label, Q0)
        self.positions[key] = position
        rec = {"label": label}
        self.workers.ahead(key, Task(functools.partial(_remote_screen, self.args, Q0, dict(rec), self.point),
                                     _remote_screen, (self.args, Q0, rec, self.point)),
                           then=functools.partial(self._screened, key), priority=self.m)

    def close(self) -> None:
        with self.lock:
            self.closed = True
        self._maybe_polish()

    def _screened(self, key, value) -> None:
        with self.lock:
            self.values[key] = value
        self._maybe_polish()

    def _maybe_polish(self) -> None:
        with self.lock:
            if self.fired or not self.closed or len(self.values) < len(self.positions):
                return
            self.fired = True
        entries, best = [], np.inf
        for key, ((rec, candidate, entry), _) in self.values.items():
            if candidate is not None:
                best = min(best, candidate[0])
            if entry is not None:
                entries.append((entry[0], self.positions[key], rec, entry[1]))
        board = self.workers.board
        with _PLAN_LOCK:
            if _FORKED.get("workers") is not self.workers or self.m in _FORKED["begun"]:
                return  # the design has ended, or this order's polishes have begun without these
            for r, (_, _, rec, xs) in enumerate(sorted(entries, key=lambda e: e[:2])[:AHEAD_POLISH]):
                key = _polish_key(self.m, rec["label"], xs)
                slot = N_POLISH + AHEAD_POLISH * (self.m - 1) + r
                if board is not None:
                    board[slot] = best
                _FORKED["slots"][key] = slot
                call = (self.args, xs, dict(rec), self.max_refinements, best, slot)
                self.workers.ahead(key, Task(functools.partial(_remote_polish, *call), _remote_polish, call),
                                   priority=self.m + 0.5)


def _polished(problem, gp, nlp, xs, rec: dict, max_refinements: int, best) -> tuple:
    """:func:`_polish` from ``xs`` told ``best``: (``rec`` updated, its candidate or None, the log
    of its converged steps), with the candidate's solver line (a closure) dropped, so that it
    pickles: only the refinement it came out of used it."""
    log = []
    c = _polish(problem, gp, nlp, xs, rec, max_refinements, best, log)
    if c is not None:
        J, Q, res, info = c
        info = {k: v for k, v in info.items() if k != "line"}
        c = (J, Q, dataclasses.replace(res, info=info), info)
    return rec, c, log


def _as_in_turn(out: tuple, best: float, rec0: dict) -> tuple:
    """The outcome ``out`` = ((rec, candidate, log), solves) of a polish told some best ≥ ``best``,
    as it would have been told ``best``: the same unless one of its converged steps lies above
    ``best`` (:data:`STOP_TOL`), where it would have stopped; then its records at that step
    (``rec0``: the start's records before the polish). Returns (rec, candidate, log, solves)."""
    (rec, c, log), solves = out
    for J, ipopt, iterations, call, step_solves in log:
        if J > best * (1 + STOP_TOL):
            rec = dict(rec0, polished=True, final_status=ipopt, iterations=iterations, refinements=max(call - 1, 0))
            _stopped(rec, J, best)
            return rec, None, log, step_solves
    return rec, c, log, solves


def _stopped(rec: dict, J: float, best: float) -> None:
    rec.update(objective_stopped=J,
               failure=(f"stopped at a converged step of objective {J:.6g}, above the best "
                        f"verified candidate's {best:.6g}: refinement only adds constraints"))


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


def _step_solver(nlp, state: dict, best=np.inf):
    """The solve of one refinement step from ``state["x"]``, which it updates: never a point
    worse than the feasible-scaled start.

    When IPOPT converged (a local optimum on this step's grid) to a point whose grid objective is
    above ``best`` (the best verified candidate so far; a number, or a function that gives it now)
    by more than :data:`STOP_TOL`, the step reports ``ok`` False, and ``state["stopped"]`` that
    objective and ``state["stopped_best"]`` the best: refinement only adds constraint rows, so
    the polish cannot end below it. A solve that ran out of iterations, or kept its start, has not
    reached an optimum and goes on."""
    best_now = best if callable(best) else (lambda: best)

    def solve(prob):
        call = state.get("calls", 0)
        state["calls"] = call + 1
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
        converged = info["ok"] and info.get("success") and not info.get("kept_start")
        if converged and "log" in state:  # what a replay with a lower best needs (_as_in_turn)
            state["log"].append((Jf, info.get("ipopt", ""), state["iterations"], call, nlp.solves - state["solves0"]))
        bound = best_now() if converged else np.inf
        if converged and Jf > bound * (1 + STOP_TOL):
            state["stopped"], state["stopped_best"] = Jf, bound
            return nlp.q_of(x), {**info, "ok": False, "stopped": True,
                                 "message": "stopped above the best verified candidate"}
        if nlp.slow_point is not None:  # refinement's last scaling keeps the slow-mode condition too
            info = {**info, "line": lambda g, x=x: nlp.q_of(nlp.line_point(x, g))}
        return nlp.q_of(x), info

    return solve


def _polish(problem, gp, nlp, xs, rec: dict, max_refinements: int, best=np.inf, log: list | None = None):
    """The full solve with refinement from the screened point ``xs``: (objective, Q, result, info)
    of a verified candidate, or None (the reason in ``rec``). ``best``: the best verified
    candidate's grid objective so far (or a function that gives it now); the polish stops at a
    converged step above it (:func:`_step_solver`). ``log``, when given, receives (objective, IPOPT status, iterations,
    step, solves) of every converged step."""
    rec["polished"] = True
    state = {"x": xs, "iterations": 0, "solves0": nlp.solves}
    if log is not None:
        state["log"] = log
    res = refine(gp, _step_solver(nlp, state, best), max_refinements, densify=True)
    rec.update(final_status=res.info.get("ipopt", ""), iterations=state["iterations"], refinements=res.refinements)
    if "stopped" in state:
        _stopped(rec, state["stopped"], state["stopped_best"])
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
