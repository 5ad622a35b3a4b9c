"""Fixed-order Q by nonlinear programming (CasADi + IPOPT) on the shared gridded problem.

Q of order n is parameterized so that *every* decision vector is a stable, proper Q:

    Q(s) = d + Σ_k c_k φ_k(s)        (d = 0 with a roll-off: relative degree 1)

where φ_k are the orthonormal cascade functions of :mod:`qsynth.synth.basis` built on
⌊n/2⌋ quadratic factors s² + e^α s + e^β and, for odd n, one real pole −e^θ. Quadratic factors
with positive coefficients hold any pair of stable poles (complex or real, distinct or repeated),
so this covers every stable denominator of degree n; the numerator (c, d) is free. Compared with
free polynomial coefficients the orthonormal numerator is well scaled, and repeated poles — the
Laguerre Q of the convex program — are exactly representable.

CasADi has no complex numbers, so Q(jω_k) is carried as (Re, Im) through the section products.
The NLP (paper eq. 11–12 on the grid):

    minimize    Σ_k |a_k − b_k Q(jω_k)|² / Σ_k |a_k|²                (scaled so Q = 0 gives 1)
    subject to  |R(jω_i)|² |Q(jω_i)|² / bound² ≤ 1    on the constraint grid (with guards)

The numerator variables are the gains of unit-DC (unit-peak) sections, c = σ(x) ⊙ x_c, and
poles are boxed in [ω_lo/10, POLE_CEILING·ω_hi]: without the box a first-order lead drifts its
pole above the grid, where the gridded objective no longer sees it, and IPOPT does not converge.

Refinement frequencies enter as NLP parameters (spare slots with |R|² = 0 are inactive), so one
IPOPT instance serves every refinement step.

Starts: the given ``starts`` (any stable Q: reduced by balanced truncation when of higher order,
padded with inactive sections when of lower); by default the paper's Q, the convex Q of the same
order, the convex Q of order ``reduce_from`` reduced by ``control.balred``; and ``n_random``
random pole sets. For each start the numerator is first set by the convex program with those
poles fixed (a feasible start on the grid). All starts get a short screening solve
(``SCREEN_ITER`` IPOPT iterations); the best ``N_POLISH`` go on to the full solve, which is
refined and verified
(:func:`qsynth.synth.refine.refine`); the best verified result is kept, and a start that
already verifies at this order is itself a candidate — so the result is never worse than the
best start.
"""

from __future__ import annotations

import time

import casadi as ca
import control as ct
import numpy as np

from ..errors import DesignError
from ..lti import as_ss
from .basis import Section, gobf_basis
from .convex import ConvexProgram, synthesize_convex
from .design import Design, Status, make_design
from .problem import DesignProblem
from .refine import POINTS_PER_REFINEMENT, guard_frequencies, no_gain_message, refine, trivial_message, zero_q

__all__ = ["synthesize_fixed_order", "FixedOrderNLP", "IPOPT_DEFAULTS"]

#: IPOPT options used unless ``ipopt_options`` overrides them.
IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes", "max_iter": 200, "tol": 1e-9, "constr_viol_tol": 1e-10,
                  "acceptable_tol": 1e-6}
#: IPOPT iterations of the screening pass over all starts.
SCREEN_ITER = 40
#: Starts that go on from screening to the full solve and refinement.
N_POLISH = 2
#: Poles and natural frequencies are kept below POLE_CEILING × the grid's top: above the grid
#: a pole no longer changes the gridded objective, and the optimizer would drift there.
POLE_CEILING = 10.0
#: The NLP uses ``bound·(1 − SOLVE_TIGHTEN)``.
SOLVE_TIGHTEN = 1e-6


class FixedOrderNLP:
    """The order-n NLP of one problem, built once; solved from any start and refinement set."""

    def __init__(self, problem: DesignProblem, order: int, n_slots: int, ipopt_options: dict | None = None):
        self.problem = problem
        self.n = int(order)
        self.rolloff = bool(problem.rolloff)
        self.nq, self.nr = self.n // 2, self.n % 2
        self.n_log = 2 * self.nq + self.nr
        self.nx = self.n_log + self.n + (0 if self.rolloff else 1)
        self.n_slots = int(n_slots)
        self.base_extra = frozenset(problem.extra_omega)
        w = problem.omega
        lo, hi = np.log(w[0] / 10), np.log(w[-1] * POLE_CEILING)
        lb, ub = [], []
        for _ in range(self.nq):  # α = log a1 (a1 = 2ζω_n), β = log ω_n²
            lb += [np.log(1e-3) + lo, 2 * lo]
            ub += [np.log(40.0) + hi, 2 * hi]
        for _ in range(self.nr):
            lb += [lo]
            ub += [hi]
        self.lbx = np.array(lb + [-np.inf] * (self.nx - self.n_log))
        self.ubx = np.array(ub + [np.inf] * (self.nx - self.n_log))

        a, b = problem.objective_terms()
        j0 = float(np.sum(np.abs(a) ** 2))
        x = ca.SX.sym("x", self.nx)
        qr, qi = self._q_expr(x, ca.DM(w))
        br, bi, ar, ai = (ca.DM(v) for v in (b.real, b.imag, a.real, a.imag))
        er = ar - (br * qr - bi * qi)
        ei = ai - (br * qi + bi * qr)
        f = ca.sumsqr(er) / j0 + ca.sumsqr(ei) / j0
        wc = problem.constraint_omega
        r2 = np.abs(problem.R_response(wc)) ** 2
        p = ca.SX.sym("p", 2 * self.n_slots + 1)  # slot ω, slot |R|², bound²
        cr, ci = self._q_expr(x, ca.DM(wc))
        g_base = ca.DM(r2) * (cr**2 + ci**2) / p[-1]
        sr, si = self._q_expr(x, p[: self.n_slots])
        g_slot = p[self.n_slots: 2 * self.n_slots] * (sr**2 + si**2) / p[-1]
        g = ca.vertcat(g_base, g_slot)
        self.ng = g.shape[0]
        opts = {**IPOPT_DEFAULTS, **(ipopt_options or {})}
        nlp = {"x": x, "f": f, "g": g, "p": p}
        self.solver = ca.nlpsol("fixed_order", "ipopt", nlp, {"ipopt": opts, "print_time": False, "error_on_fail": False})
        screen = {**opts, "max_iter": min(int(opts["max_iter"]), SCREEN_ITER)}
        self.screen_solver = ca.nlpsol("fixed_order_screen", "ipopt", nlp,
                                       {"ipopt": screen, "print_time": False, "error_on_fail": False})
        self.objective = ca.Function("J", [x], [f])
        self.solves = 0

    # -- parameterization ---------------------------------------------------------------
    def _q_expr(self, x, w):
        """(Re Q(jω), Im Q(jω)) for a CasADi vector ω, with the sections of basis.py."""
        w2 = w * w
        chr_, chi = 1.0, 0.0  # all-pass chain
        qr, qi = 0.0, 0.0
        k = self.n_log
        i = 0

        def cmul(ar, ai, br, bi):
            return ar * br - ai * bi, ar * bi + ai * br

        for _ in range(self.nq):
            a1, a0 = ca.exp(x[i]), ca.exp(x[i + 1])
            i += 2
            dr, di = a0 - w2, a1 * w  # den(jω)
            m = dr * dr + di * di
            ir, ii = dr / m, -di / m  # 1/den
            # φ_a = √(2a1) jω/den, φ_b = √(2a1a0)/den (times the chain)
            # scaled by σ_a = √(a1/2), σ_b = √(a0/(2a1)): a1 jω/den (unit peak), a0/den (unit DC)
            far, fai = cmul(chr_, chi, *cmul(0.0, a1 * w, ir, ii))
            fbr, fbi = cmul(chr_, chi, a0 * ir, a0 * ii)
            qr, qi = qr + x[k] * far + x[k + 1] * fbr, qi + x[k] * fai + x[k + 1] * fbi
            k += 2
            apr, api = (dr * dr - di * di) / m, -2 * dr * di / m  # conj(den)/den
            chr_, chi = cmul(chr_, chi, apr, api)
        for _ in range(self.nr):
            pp = ca.exp(x[i])
            i += 1
            m = pp * pp + w2
            gr, gi = pp * pp / m, -pp * w / m  # p/(jω + p) = σ √(2p)/(jω + p), σ = √(p/2)
            far, fai = cmul(chr_, chi, gr, gi)
            qr, qi = qr + x[k] * far, qi + x[k] * fai
            k += 1
            chr_, chi = cmul(chr_, chi, (w2 - pp * pp) / m, 2 * pp * w / m)
        if not self.rolloff:
            qr = qr + x[k]
        return qr, qi

    def scales(self, x) -> np.ndarray:
        """σ with c = σ ⊙ x_c: the NLP's numerator variables are the gains of unit-DC/peak
        sections, which keeps them O(1) as the poles move (orthonormal c grow like √p)."""
        sig = []
        for sec in self.sections(x):
            if sec.a0 is None:
                sig.append(np.sqrt(sec.a1 / 2))
            else:
                sig += [np.sqrt(sec.a1 / 2), np.sqrt(sec.a0 / (2 * sec.a1))]
        return np.array(sig)

    def feasible_scaled(self, x, problem: DesignProblem) -> np.ndarray:
        """``x`` with its numerator scaled so that |RQ| ≤ bound on ``problem``'s constraint grid
        (an interior warm start after refinement added frequencies)."""
        x = np.array(x, float)
        v = problem.rs_grid(self.q_of(x))
        lim = problem.bound * (1 - 1e-3)
        if np.isfinite(v) and v > lim:
            x[self.n_log:] *= lim / v
        return x

    def sections(self, x) -> list:
        x = np.asarray(x, float)
        secs = [Section(float(np.exp(x[2 * j])), float(np.exp(x[2 * j + 1]))) for j in range(self.nq)]
        secs += [Section(float(np.exp(x[2 * self.nq + j]))) for j in range(self.nr)]
        return secs

    def q_of(self, x) -> ct.StateSpace:
        x = np.asarray(x, float)
        basis = gobf_basis(self.sections(x))
        c = x[self.n_log: self.n_log + self.n] * self.scales(x)
        d = 0.0 if self.rolloff else float(x[-1])
        return basis.system(c, d)

    def log_params(self, poles) -> np.ndarray:
        """Decision-vector head for ``poles`` (n of them, stable, conjugate-closed)."""
        p = np.asarray(poles, complex)
        cplx = sorted([z for z in p if z.imag > 1e-9 * abs(z)], key=abs)
        real = sorted([-z.real for z in p if abs(z.imag) <= 1e-9 * abs(z)])
        quads = [(-2 * z.real, abs(z) ** 2) for z in cplx]
        single = []
        if self.nr:
            single = [real.pop()]  # the fastest real pole stands alone
        while len(real) >= 2:
            p1, p2 = real.pop(0), real.pop(0)
            quads.append((p1 + p2, p1 * p2))
        head = [v for a1, a0 in quads for v in (np.log(a1), np.log(a0))] + [np.log(s) for s in single]
        return np.clip(np.array(head, float), self.lbx[: self.n_log], self.ubx[: self.n_log])

    # -- solve --------------------------------------------------------------------------
    def solve(self, x0, extra_omega=(), screen: bool = False) -> tuple[np.ndarray, dict]:
        """IPOPT from ``x0`` with ``extra_omega`` in the slots (``screen``: ``SCREEN_ITER`` iterations)."""
        solver = self.screen_solver if screen else self.solver
        extra = np.array(sorted(set(extra_omega) - self.base_extra), float)
        if extra.size > self.n_slots:
            raise DesignError(f"{extra.size} refinement frequencies exceed the {self.n_slots} constraint slots")
        pw, pr = np.ones(self.n_slots), np.zeros(self.n_slots)
        pw[: extra.size] = extra
        pr[: extra.size] = np.abs(self.problem.R_response(extra)) ** 2 if extra.size else []
        p = np.concatenate([pw, pr, [(self.problem.bound * (1 - SOLVE_TIGHTEN)) ** 2]])
        t0 = time.perf_counter()
        self.solves += 1
        try:
            sol = solver(x0=np.clip(x0, self.lbx, self.ubx), lbx=self.lbx, ubx=self.ubx,
                              lbg=-np.inf, ubg=1.0, p=p)
        except RuntimeError as exc:
            return np.asarray(x0, float), {"ok": False, "status": Status.SOLVER_ERROR, "ipopt": "exception",
                                           "message": f"IPOPT failed: {exc}", "time": time.perf_counter() - t0}
        st = solver.stats()
        x = np.array(sol["x"]).ravel()
        ok = bool(np.all(np.isfinite(x)))
        return x, {"ok": ok, "ipopt": st.get("return_status"), "success": bool(st.get("success")),
                   "iterations": st.get("iter_count"), "time": time.perf_counter() - t0,
                   "status": Status.OPTIMAL if ok else Status.SOLVER_ERROR,
                   "message": "" if ok else f"IPOPT returned a non-finite point ({st.get('return_status')})"}


def _reduce(Q: ct.StateSpace, n: int) -> ct.StateSpace | None:
    """Q brought to at most n states (minimal realization, then balanced truncation)."""
    Q = as_ss(Q)
    if Q.nstates > n:
        Q = ct.minreal(Q, tol=1e-9, verbose=False)
    if Q.nstates > n:
        try:
            Q = ct.balred(Q, n, method="truncate")
        except Exception:  # noqa: BLE001 - slycot raises plain exceptions; the start is skipped
            return None
    return Q


def _start_poles(Q: ct.StateSpace, n: int, fill: float) -> np.ndarray:
    p = np.linalg.eigvals(Q.A) if Q.nstates else np.array([])
    p = p[p.real < 0]
    extra = n - p.size
    if extra > 0:
        top = max([fill] + list(np.abs(p)))
        p = np.concatenate([p, -top * 3.0 ** np.arange(1, extra + 1)])
    return p


def synthesize_fixed_order(
    problem: DesignProblem,
    order: int = 2,
    starts=None,
    n_random: int = 4,
    seed: int = 0,
    max_refinements: int = 6,
    reduce_from: int = 16,
    ipopt_options: dict | None = None,
) -> Design:
    """Best stable Q of McMillan degree ≤ ``order`` for eq. 11–12 on the grid, by IPOPT.

    Parameters
    ----------
    problem : DesignProblem
    order : int
        n ≥ 1; Q has relative degree 0 (1 with ``problem.rolloff``).
    starts : sequence of LTI, optional
        Start Q's. Default: the paper's Q, the convex Q of order n, and the convex Q of order
        ``reduce_from`` reduced to n. Given starts replace these defaults.
    n_random : int
        Random pole sets added to the starts (log-uniform over the grid), drawn with ``seed``.
    max_refinements : int
        Re-solves allowed per start by grid refinement.
    ipopt_options : dict, optional
        Merged into :data:`IPOPT_DEFAULTS`.

    Returns
    -------
    Design
        OPTIMAL (IPOPT converged and verified: a local optimum), FEASIBLE (the best candidate is a
        start, or a refinement limit was hit and Q scaled to the bound), TRIVIAL, INFEASIBLE
        (order n cannot improve on Q = 0), or SOLVER_ERROR when no start produced a Q.
    """
    started = time.perf_counter()
    if not (isinstance(order, (int, np.integer)) and order >= 1):
        raise DesignError(f"fixed order = {order!r} must be an integer ≥ 1")
    if not (isinstance(n_random, (int, np.integer)) and n_random >= 0):
        raise DesignError(f"n_random = {n_random!r} must be a non-negative integer")
    method = "fixed-order"
    n = int(order)
    triv = trivial_message(problem)
    if triv is not None:
        return make_design(problem, zero_q(), method, Status.TRIVIAL, started, {"order": n}, triv)
    gp = problem.with_extra_frequencies(guard_frequencies(problem))
    w = problem.omega

    named = []
    if starts is None:
        from .paper import synthesize_paper

        named.append(("paper", synthesize_paper(problem).Q))
        for m, label in ((n, f"convex {n}"), (reduce_from, f"convex {reduce_from} reduced")):
            d = synthesize_convex(problem, order=m)
            if d.status in (Status.OPTIMAL, Status.FEASIBLE):
                named.append((label, d.Q))
    else:
        named += [(f"start {i}", as_ss(q)) for i, q in enumerate(starts)]
    rng = np.random.default_rng(seed)
    for i in range(int(n_random)):
        poles = -np.exp(rng.uniform(np.log(10 * w[0]), np.log(w[-1]), n))
        named.append((f"random {i}", ct.ss(np.diag(poles), np.ones((n, 1)), np.zeros((1, n)), [[0.0]])))

    nlp = FixedOrderNLP(gp, n, POINTS_PER_REFINEMENT * max_refinements, ipopt_options)
    candidates, log, screened = [], [], []
    fill = float(np.sqrt(w[0] * w[-1]))
    for label, Q0 in named:
        Qr = _reduce(Q0, n)
        if Qr is None:
            log.append({"start": label, "skipped": "balred failed"})
            continue
        v = gp.rs_verified(Qr)
        if v.value <= problem.bound and (not problem.rolloff or abs(Qr.D[0, 0]) == 0):
            candidates.append((problem.objective_grid(Qr), Qr, None, label + " (as given)", None))
        head = nlp.log_params(_start_poles(Qr, n, fill))
        x0 = np.concatenate([head, np.zeros(nlp.nx - nlp.n_log)])
        # numerator of the start: the convex program with these poles fixed (feasible on the grid)
        prog = ConvexProgram(gp, gobf_basis(nlp.sections(x0)), n_slots=1)
        Qc, _ = prog.solve()
        if Qc is not None:
            theta = prog.T @ prog.eta.value
            c, d = (theta, []) if nlp.rolloff else (theta[1:], [theta[0]])
            x0[nlp.n_log:] = np.concatenate([c / nlp.scales(x0), d])
        x1, info = nlp.solve(x0, screen=True)  # screening pass
        J1 = float(nlp.objective(x1)) if info["ok"] else np.inf
        screened.append((J1, label, x1 if info["ok"] else x0))
        log.append({"start": label, "screen_objective_grid": float(np.sqrt(J1) * problem.objective_grid(zero_q()))
                    if np.isfinite(J1) else None, "screen_ipopt": info.get("ipopt")})
    for J1, label, x1 in sorted(screened, key=lambda c: c[0])[:N_POLISH]:
        state = {"x": x1}

        def solve(prob, state=state):
            x0 = nlp.feasible_scaled(state["x"], prob)
            x, info = nlp.solve(x0, prob.extra_omega)
            state["x"] = x
            return nlp.q_of(x), info

        res = refine(gp, solve, max_refinements)
        entry = {"start": label, "ipopt": res.info.get("ipopt"), "refinements": res.refinements,
                 "converged": res.converged}
        if res.failed or res.Q is None:
            log.append({**entry, "failed": res.info.get("message", "")})
            continue
        J = res.problem.objective_grid(res.Q)
        entry["objective_grid"] = J
        log.append(entry)
        candidates.append((J, res.Q, res, label, res.info))
    steps = {"order": n, "starts": tuple(log), "solves": nlp.solves}
    if not candidates:
        return make_design(problem, zero_q(), method, Status.SOLVER_ERROR, started, steps,
                           f"no start of order {n} produced a Q (IPOPT failed from all {len(named)} starts)")
    J, Q, res, label, info = min(candidates, key=lambda c: c[0])
    steps["best_start"] = label
    final_problem = res.problem if res is not None else gp
    if res is not None:
        steps.update(res.steps())
        steps["ipopt"] = info.get("ipopt")
        ok = res.converged and info.get("success", False)
        status = Status.OPTIMAL if ok else Status.FEASIBLE
        msg = "" if res.converged else (f"refinement limit of {max_refinements} reached; Q scaled by "
                                        f"{res.scale:.4g} to meet the bound")
        if res.converged and not info.get("success", False):
            msg = f"IPOPT ended with {info.get('ipopt')!r}; the verified point is kept"
    else:
        status, msg = Status.FEASIBLE, f"the start '{label}' is the best verified Q of order {n}"
    ng = no_gain_message(problem, Q, f"a fixed-order Q of order {n}")
    if ng is not None:
        return make_design(final_problem, zero_q(), method, Status.INFEASIBLE, started, steps, ng)
    return make_design(final_problem, Q, method, status, started, steps, msg)
