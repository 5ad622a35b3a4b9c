"""The order-n NLP of one problem (CasADi + IPOPT): the shared structure of
:mod:`qsynth.synth.fixed_order_structure` with the problem's numbers, its starts and its solves.

Starts are strictly feasible: projected onto the DC condition (the minimum-norm change of the
numerator) and scaled into the grid constraint; every Q handed back goes through
:meth:`DesignProblem.impose_dc`, which removes IPOPT's residual exactly. The constraint rows
(the grid's and the refinement frequencies) enter as parameters, and IPOPT sees a working set of
them (:meth:`FixedOrderNLP.working_set`) in a structure whose row count is the next multiple of ``SLOT_STEP``
(spare rows with c = 0 are inactive), so one IPOPT instance serves every solve of that size; an
empty row costs as much per iteration as a used one.

How this NLP came to converge and to run fast, and what was tried and not kept (measured on the
reference suite and the robot's ladders), is in ``docs/fixed_order.md``: the objective's scale
and the barrier, the pole box, the exact Hessian, one structure per shape, per-frequency
derivatives compiled to C, the working set of rows, and why a full solve keeps the best end of
its runs (``info["best"]`` of :meth:`FixedOrderNLP.solve`).
"""

from __future__ import annotations

import time

import control as ct
import numpy as np

from qsynth.core.errors import DesignError
from qsynth.core.lti import freqresp
from qsynth.synth.basis import Section, gobf_basis
from qsynth.synth.fixed_order_feasible import START_MARGIN, feasible_scaled
from qsynth.synth.fixed_order_structure import ITER_CHUNK, MIN_DAMPING, nlp_structure, settle_shift
from qsynth.synth.modes import slow_mode_rows
from qsynth.synth.problem import DesignProblem
from qsynth.synth.status import Status

__all__ = ["FixedOrderNLP", "MAX_CHUNKS", "SLOT_STEP", "SOLVE_TIGHTEN", "DISCRETE_CEILING", "CEILING_MARGIN", "START_MARGIN",
           "ROWS_EVERY", "ROWS_LEVEL", "ROWS_PEAK_LEVEL", "ROWS_ROUNDS", "ROWS_VIOLATION", "RUN_ITER", "lstsq"]

#: A full solve has ``MAX_CHUNKS · ITER_CHUNK`` = 300 IPOPT iterations in all.
MAX_CHUNKS = 12
#: IPOPT iterations of one run of a full solve; a run that reaches it restarts from its last
#: iterate (μ back at ``mu_init``, the multipliers estimated afresh). Runs of 25 lost the barrier's
#: progress too often (one polish on the robot's order-4 design took 599 iterations, 92 in longer
#: runs); on the reference suite and the robot's, case 1's and the deployable loop's ladders (64
#: designs) runs of 75 and of 150 each kept 60 objectives within 1e-6, 3 better, 1 worse by ≤ 2.6e-4;
#: runs of 300 made two worse (resonance-between-points at order 2 by 2.7×: another local optimum).
RUN_ITER = 75
#: The NLP uses ``bound·(1 − SOLVE_TIGHTEN)``.
SOLVE_TIGHTEN = 1e-6
#: On the unit circle the prototype's poles stay below the image of this fraction of the
#: Nyquist frequency (the image of Nyquist itself is infinite); above it a z-pole is a
#: negative real or a near-Nyquist mode of Q.
DISCRETE_CEILING = 0.8
#: Relative margin of the NLP's pole ceiling below the band's top (see FixedOrderNLP).
CEILING_MARGIN = 1e-3
#: Refinement slots come in steps of this many (the structure with the fewest that hold the
#: frequencies is used: an empty slot still costs its share of every IPOPT iteration).
SLOT_STEP = 16
#: The working set of constraint rows (:meth:`FixedOrderNLP.working_set`): every ``ROWS_EVERY``-th
#: constraint frequency, every one at ≥ ``ROWS_LEVEL`` of its bound and every local maximum of
#: c|Q| above ``ROWS_PEAK_LEVEL`` (with their neighbours).
ROWS_EVERY = 4
ROWS_LEVEL = 0.95
ROWS_PEAK_LEVEL = 0.285
#: Rounds of one solve: an omitted row the solution breaks joins the working set and IPOPT goes on.
ROWS_ROUNDS = 8
#: An omitted row counts as broken above 1 + this in c²|Q|² (or above the kept rows' own violation).
ROWS_VIOLATION = 1e-7
#: A run's end is a candidate for ``info["best"]`` (:meth:`FixedOrderNLP.solve`) when it holds every
#: amplitude row and breaks the NLP's other rows by at most this (they are O(1): the slow-mode rows
#: are relative to |q_p|).
BEST_INFEASIBILITY = 1e-6


class FixedOrderNLP:
    """The order-n NLP of one problem: the shared structure with this problem's numbers.

    Parameters
    ----------
    problem : DesignProblem
        With its guard frequencies already added (they are part of the base constraint grid).
    order : int
    n_slots : int
        Spare constraint frequencies for refinement.
    ipopt_options : dict, optional
        Merged into :data:`IPOPT_DEFAULTS` (``max_iter`` is per chunk: :data:`ITER_CHUNK`).
    slow_point : (complex, complex), optional
        (s_p, q_p): the slow-mode condition Q(s_p) = q_p at the prototype point s_p
        (:func:`qsynth.synth.modes.slow_mode_point`), one equality row for a real s_p, two for a
        complex one; starts are projected onto it with the DC condition.
    """

    def __init__(self, problem: DesignProblem, order: int, n_slots: int, ipopt_options: dict | None = None,
                 slow_point: tuple | None = None):
        self.problem = problem
        self.n = int(order)
        self.rolloff = bool(problem.rolloff)
        self.n_slots = int(n_slots)
        self.base_extra = frozenset(problem.extra_omega)
        w = problem.omega
        # the NLP's ceiling sits CEILING_MARGIN below the band's top: a double real root on the
        # ceiling moves by √(constraint violation), so IPOPT's 1e-8 would put it 1e-4 above
        # poles and frequencies below are the prototype's (problem.axis: identity in continuous
        # time, ω' = (2/Ts) tan(ωTs/2) on the unit circle, where the ceiling is the image of
        # DISCRETE_CEILING·π/Ts: the prototype's image of Nyquist itself is infinite)
        self.axis = problem.axis
        ax = self.axis
        self.band_top = float(w[-1]) if not ax.discrete else float(min(w[-1], DISCRETE_CEILING * ax.nyquist))
        self.top = float(ax.warp(self.band_top)) * (1 - CEILING_MARGIN)
        self.bottom = float(ax.warp(w[0] / 10))
        self.wc = problem.constraint_omega
        self.has_hf = problem.q_hf_bound is not None
        self.dc_target = problem.dc_target
        self.sigma = settle_shift(problem.settle_time, problem.Ts, self.top)
        self.slow_point = None if slow_point is None else (complex(slow_point[0]), complex(slow_point[1]))
        sp = self.slow_point
        self.slow_rows = 0 if sp is None else slow_mode_rows(sp[0])
        k = np.clip(np.searchsorted(self.wc, w), 0, self.wc.size - 1)  # the constraint grid holds the objective's
        pairs = np.where(self.wc[k] == w, k, -1)
        self._shape = (self.n, self.rolloff, w.size, self.wc.size, ipopt_options,
                       self.dc_target is not None, self.sigma > 0, pairs, self.slow_rows)
        # the NLP's sizes (those of NLPStructure); its structures are built when a solve needs one
        self.nq, self.nr = self.n // 2, self.n % 2
        self.n_log = 2 * self.nq + self.nr
        self.nx = self.n_log + self.n + (0 if self.rolloff else 1)
        lo, hi = np.log(self.bottom), np.log(self.top)
        log_zmin = float(np.log(2 * MIN_DAMPING))
        lb, ub = [], []
        for _ in range(self.nq):  # α = log a1 (a1 = 2ζω_n), β = log a0 (a0 = ω_n²)
            lb += [log_zmin + lo, 2 * lo]
            ub += [np.log(2.0) + hi, 2 * hi]
        for _ in range(self.nr):
            lb += [lo]
            ub += [hi]
        self.lbx = np.array(lb + [-np.inf] * (self.nx - self.n_log))
        self.ubx = np.array(ub + [np.inf] * (self.nx - self.n_log))
        a, b = problem.objective_terms()
        self.j0 = float(np.sqrt(np.sum(np.abs(a) ** 2)))
        self.js = max(problem.pointwise_bound(), 1e-3 * self.j0, 1e-300)
        self._p_obj = np.concatenate([ax.warp(w), a.real, a.imag, b.real, b.imag])
        self._rc_base = np.abs(problem.R_response(self.wc))
        self.solves = 0

    def _q_expr(self, x, w):
        return self.structure(0).q_expr(x, w)

    # -- parameterization ---------------------------------------------------------------
    def sections(self, x) -> list:
        """The cascade sections of the head of ``x`` (the same map as :meth:`~qsynth.synth.fixed_order_structure.NLPStructure.quadratic`)."""
        x = np.asarray(x, float)
        sg = self.sigma
        secs = []
        for j in range(self.nq):
            al, be = float(np.exp(x[2 * j])), float(np.exp(x[2 * j + 1]))
            secs.append(Section(al + 2 * sg, be + sg * al + sg * sg))
        secs += [Section(float(np.exp(x[2 * self.nq + j])) + sg) for j in range(self.nr)]
        return secs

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

    def columns(self, x, omega) -> np.ndarray:
        """Q(jω) = columns @ x[n_log:] for the poles of ``x``: shape (len(ω), nx − n_log)."""
        P = gobf_basis(self.sections(x)).evaluate(self.axis.warp(omega)) * self.scales(x)[None, :]
        return P if self.rolloff else np.hstack([P, np.ones((P.shape[0], 1), complex)])

    def q_of(self, x) -> ct.StateSpace:
        x = np.asarray(x, float)
        basis = gobf_basis(self.sections(x))
        c = x[self.n_log: self.n_log + self.n] * self.scales(x)
        d = 0.0 if self.rolloff else float(x[-1])
        Q = basis.system(c, d)
        # the DC condition is imposed on the prototype (s = 0 is z = 1), then Q is realized
        Q = self.problem.impose_dc(Q) if self.dc_target is not None else Q
        return self.axis.realize(Q)

    def equalities(self, x) -> tuple[np.ndarray, np.ndarray] | None:
        """(E, t) of the numerator's equality conditions E x[n_log:] = t for the poles of ``x``:
        the DC condition Re Q(0) = q₀ and the slow-mode condition Q(s_p) = q_p (one or two rows);
        None without either."""
        rows, t = [], []
        if self.dc_target is not None:
            rows.append(self.columns(x, np.array([0.0]))[0].real)
            t.append(float(self.dc_target))
        if self.slow_point is not None:
            q_p = self.slow_point[1]
            e = self._slow_columns(x)
            rows.append(e.real)
            t.append(q_p.real)
            if self.slow_rows == 2:
                rows.append(e.imag)
                t.append(q_p.imag)
        return (np.array(rows), np.array(t)) if rows else None

    def dc_projected(self, x) -> np.ndarray:
        """``x`` with the minimum-norm change of its numerator that meets the equality conditions
        (:meth:`equalities`: Q(0) = q₀, and Q(s_p) = q_p with ``slow_point``; unchanged without
        them)."""
        x = np.array(x, float)
        eq = self.equalities(x)
        if eq is None:
            return x
        E, t = eq
        if np.any(np.linalg.norm(E, axis=1) > 0):
            x[self.n_log:] -= np.linalg.lstsq(E, E @ x[self.n_log:] - t, rcond=None)[0]
        return x

    def line_point(self, x, g: float) -> np.ndarray:
        """x_c + g (x − x_c) with x_c the minimum-norm numerator (poles of ``x``) that meets the
        equality conditions: every point of the line meets them when ``x`` does, and Q is affine
        in g (the line of :func:`qsynth.synth.refine._scale_to_bound`)."""
        x = np.asarray(x, float)
        base = x.copy()
        base[self.n_log:] = 0.0
        xd = self.dc_projected(base)
        y = x.copy()
        y[self.n_log:] = xd[self.n_log:] + float(g) * (x[self.n_log:] - xd[self.n_log:])
        return y

    def _slow_columns(self, x) -> np.ndarray:
        """Q(s_p) = columns @ x[n_log:] at the slow-mode point, for the poles of ``x``."""
        P = gobf_basis(self.sections(x)).evaluate_s(np.array([self.slow_point[0]]))[0] * self.scales(x)
        return P if self.rolloff else np.append(P, 1.0)

    def slow_residual(self, x) -> float:
        """|1 − Q(s_p)/q_p| at ``x`` (0 without ``slow_point``)."""
        if self.slow_point is None:
            return 0.0
        q = complex(self._slow_columns(x) @ np.asarray(x, float)[self.n_log:])
        return float(abs(1.0 - q / self.slow_point[1]))

    def objective_grid(self, x) -> float:
        """‖WS‖₂ on the grid at ``x`` (the NLP objective, unscaled): √Σ|a_k − b_k Q(jω_k)|² with Q
        from :meth:`columns` (the same sections as the NLP's; no structure needs building)."""
        x = np.asarray(x, float)
        a, b = self.problem.objective_terms()
        q = self.columns(x, self.problem.omega) @ x[self.n_log:]
        return float(np.sqrt(np.sum(np.abs(a - b * q) ** 2)))

    def head_of_poles(self, poles) -> np.ndarray:
        """Decision-vector head for ``poles`` (n of them, conjugate-closed), moved strictly
        inside the feasible pole set (box, ceiling, damping floor)."""
        p = np.asarray(poles, complex)
        sg = self.sigma
        lo, hi = self.bottom * 1.001, self.top * 0.999
        cplx, real = [], []
        for z in p:
            if sg > 0 and -z.real < sg * 1.001:  # the settling shift: move a slow pole left of −σ
                z = complex(-sg * 1.001 - 1e-3 * abs(z), z.imag)
            if z.imag > 1e-9 * abs(z):
                wn = float(np.clip(abs(z), lo, hi))
                zeta = float(np.clip(-z.real / abs(z), MIN_DAMPING * 1.01, 0.999))
                cplx.append((wn, zeta))
            elif abs(z.imag) <= 1e-9 * abs(z):
                real.append(float(np.clip(abs(z.real), max(lo, sg * 1.001), hi)))
        real.sort()
        quads = [(2 * zeta * wn, wn * wn) for wn, zeta in sorted(cplx)]
        single = [real.pop()] if self.nr else []  # the fastest real pole stands alone
        while len(real) >= 2:
            p1, p2 = real.pop(0), real.pop(0)
            quads.append((p1 + p2, p1 * p2))
        # the head: logs of the (shifted) coefficients, a1 − 2σ and a0 − σ a1 + σ² (both > 0)
        head = [v for a1, a0 in quads for v in (np.log(max(a1 - 2 * sg, 1e-300)),
                                                 np.log(max(a0 - sg * a1 + sg * sg, 1e-300)))]
        head += [np.log(max(s - sg, 1e-300)) for s in single]
        return np.clip(np.array(head, float), self.lbx[: self.n_log] + 1e-9, self.ubx[: self.n_log] - 1e-9)

    # -- starts ---------------------------------------------------------------------------
    def start_point(self, Q0: ct.StateSpace, poles) -> np.ndarray:
        """A strictly feasible x with the poles ``poles``: the better (on the grid objective) of
        the least-squares fit of ``Q0`` and the least-squares optimum of the objective, each
        scaled into the grid constraint."""
        pb = self.problem
        head = self.head_of_poles(poles)
        x = np.concatenate([head, np.zeros(self.nx - self.n_log)])
        w, wc = pb.omega, pb.constraint_omega
        a, b = pb.objective_terms()
        Pw, Pc = self.columns(x, w), self.columns(x, wc)
        rc = pb.R_response(wc) / pb.bound
        # (a) fit Q0 where the objective and the constraint look
        q0w, q0c = freqresp(Q0, w), freqresp(Q0, wc)
        M = np.vstack([b[:, None] * Pw, rc[:, None] * Pc])
        y = np.concatenate([b * q0w, rc * q0c])
        cands = [lstsq(M, y)]
        # (b) the unconstrained optimum of the objective for these poles
        cands.append(lstsq(b[:, None] * Pw, a))
        best, bestJ = None, np.inf
        for c in cands:
            xc = feasible_scaled(self, self.dc_projected(np.concatenate([head, c])), pb)
            J = self.objective_grid(xc)
            if J < bestJ:
                best, bestJ = xc, J
        return best

    # -- solve --------------------------------------------------------------------------
    def structure(self, slots: int):
        """The shared structure of this NLP with ``slots`` refinement slots (built on first use)."""
        n, rolloff, n_obj, n_wc, ipopt_options, has_dc, has_settle, pairs, slow = self._shape
        return nlp_structure(n, rolloff, n_obj, n_wc + int(slots), ipopt_options, has_dc, has_settle, pairs, slow)

    def _extra(self, extra_omega) -> tuple[np.ndarray, int]:
        """The refinement frequencies in ``extra_omega`` (sorted) and the slots that hold them: a
        multiple of :data:`SLOT_STEP` up to ``n_slots`` (none without refinement frequencies)."""
        extra = np.array(sorted(set(float(v) for v in extra_omega) - self.base_extra), float)
        if extra.size > self.n_slots:
            raise DesignError(f"{extra.size} refinement frequencies exceed the {self.n_slots} constraint slots")
        return extra, min(self.n_slots, SLOT_STEP * -(-extra.size // SLOT_STEP))

    def coefficients(self, omega, r_abs) -> np.ndarray:
        """c of the row c²|Q(jω)|² ≤ 1 at ``omega`` from |R| there (``r_abs``): the tighter of
        |R|/bound and, above the noise corner, 1/q_hf (one row bounds |Q(jω)|,
        :mod:`qsynth.synth.fixed_order_structure`), both bounds tightened by ``SOLVE_TIGHTEN``."""
        pb = self.problem
        c = np.asarray(r_abs, float) / (pb.bound * (1 - SOLVE_TIGHTEN))
        if self.has_hf:
            c = np.maximum(c, pb.hf_mask(omega).astype(float) / (float(pb.q_hf_bound) * (1 - SOLVE_TIGHTEN)))
        return c

    def _tail(self) -> list:
        """The parameters after the constraint rows: J_s, the ceiling, q₀ and σ where they apply."""
        sp = [] if self.slow_point is None else [self.slow_point[0].real, self.slow_point[0].imag,
                                                  self.slow_point[1].real, self.slow_point[1].imag,
                                                  1.0 / abs(self.slow_point[1])]
        return [self.js, self.top] + ([float(self.dc_target)] if self.dc_target is not None else []) + (
            [self.sigma] if self.sigma > 0 else []) + sp

    def parameters(self, extra_omega=()) -> np.ndarray:
        """The parameter vector of :class:`~qsynth.synth.fixed_order_structure.NLPStructure` with
        ``extra_omega`` in the spare slots (of the structure ``structure(slots)``, :meth:`_extra`);
        each constraint point's coefficient from :meth:`coefficients`."""
        extra, slots = self._extra(extra_omega)
        ws, c_slots = np.ones(slots), np.zeros(slots)
        ws[: extra.size] = extra
        if extra.size:
            c_slots[: extra.size] = self.coefficients(extra, np.abs(self.problem.R_response(extra)))
        c_base = self.coefficients(self.wc, self._rc_base)
        return np.concatenate([self._p_obj, self.axis.warp(self.wc), self.axis.warp(ws), c_base, c_slots,
                               self._tail()])

    # -- the working set of constraint rows ---------------------------------------------
    def rows(self, extra_omega=()) -> tuple[np.ndarray, np.ndarray]:
        """(ω, c) of every constraint frequency of the problem with ``extra_omega``, sorted in ω,
        with c from :meth:`coefficients` (the rows of :meth:`parameters`)."""
        extra, _ = self._extra(extra_omega)
        w = np.concatenate([self.wc, extra])
        r = np.concatenate([self._rc_base, np.abs(self.problem.R_response(extra))]) if extra.size else self._rc_base
        c = self.coefficients(w, r)
        order = np.argsort(w, kind="stable")
        return w[order], c[order]

    def ratios(self, x, w: np.ndarray, c: np.ndarray) -> np.ndarray:
        """c |Q(jω)| at ``x`` (≤ 1 where the row holds) on the frequencies ``w``."""
        return c * np.abs(self.columns(x, w) @ np.asarray(x, float)[self.n_log:])

    @staticmethod
    def working_set(v: np.ndarray) -> np.ndarray:
        """The rows IPOPT sees, from the ratios ``v`` on the sorted constraint frequencies: every
        :data:`ROWS_EVERY`-th, every one at ≥ :data:`ROWS_LEVEL` of its bound, every local maximum
        above :data:`ROWS_PEAK_LEVEL`, and the neighbours of the last two kinds."""
        near = v >= ROWS_LEVEL
        peak = np.zeros(v.size, bool)
        if v.size > 1:
            peak[1:-1] = (v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])
            peak[0], peak[-1] = v[0] >= v[1], v[-1] >= v[-2]
        s = near | (peak & (v >= ROWS_PEAK_LEVEL))
        keep = s.copy()
        keep[1:] |= s[:-1]
        keep[:-1] |= s[1:]
        keep[::ROWS_EVERY] = True
        return keep

    def _row_parameters(self, w: np.ndarray, c: np.ndarray, n_rows: int) -> np.ndarray:
        """The parameter vector of the structure with ``n_rows`` constraint rows holding (w, c)
        (the spare rows have c = 0: 0 ≤ 1)."""
        ws, cs = np.ones(n_rows), np.zeros(n_rows)
        ws[: w.size], cs[: w.size] = w, c
        return np.concatenate([self._p_obj, self.axis.warp(ws), cs, self._tail()])

    # -- solve --------------------------------------------------------------------------
    def solve(self, x0, extra_omega=(), screen: bool = False) -> tuple[np.ndarray, dict]:
        """IPOPT from ``x0`` on the working set of the constraint rows of the problem with
        ``extra_omega`` (:meth:`working_set` at ``x0``): one chunk of :data:`ITER_CHUNK`
        iterations when ``screen``, else IPOPT until it reports convergence, and when the
        solution breaks an omitted row by more than IPOPT breaks a kept one, those rows and the
        working set at the solution join and IPOPT goes on from there (at most
        :data:`ROWS_ROUNDS` rounds and :data:`MAX_CHUNKS` · :data:`ITER_CHUNK` iterations in all,
        in IPOPT runs of :data:`RUN_ITER`, each from the last iterate).

        ``info["best"]`` is (objective, x) of the best run end (at the iteration limit) that
        holds every row, or None: a restarted run can leave a good point (the robot's order-4
        polish from the order-3 optimum reached 0.589 after 75 iterations, inside every row,
        and ended at 1.90 after 300), and the caller keeps the better of the two."""
        n, rolloff, n_obj, _, ipopt_options, has_dc, has_settle, _, slow = self._shape
        w, c = self.rows(extra_omega)
        t0 = time.perf_counter()
        x = np.clip(np.asarray(x0, float), self.lbx, self.ubx)
        keep = self.working_set(self.ratios(x, w, c))
        iterations, status, success, rounds, best = 0, "", False, 0, None
        budget = ITER_CHUNK if screen else MAX_CHUNKS * ITER_CHUNK
        while budget - iterations >= ITER_CHUNK and rounds < ROWS_ROUNDS:
            rounds += 1
            idx = np.flatnonzero(keep)
            n_rows = SLOT_STEP * -(-idx.size // SLOT_STEP)
            shared = nlp_structure(n, rolloff, n_obj, n_rows, ipopt_options, has_dc, has_settle, slow_rows=slow)
            p = self._row_parameters(w[idx], c[idx], n_rows)
            while budget - iterations >= ITER_CHUNK:
                self.solves += 1
                # runs of RUN_ITER (a restart from the last iterate resets μ and the multipliers)
                solver = shared.solver_for(min(RUN_ITER, ITER_CHUNK * ((budget - iterations) // ITER_CHUNK)))
                try:
                    sol = solver(x0=x, lbx=self.lbx, ubx=self.ubx, lbg=shared.lbg, ubg=shared.ubg, p=p)
                except RuntimeError as exc:
                    return np.asarray(x0, float), {"ok": False, "status": Status.SOLVER_ERROR, "ipopt": "exception",
                                                   "success": False, "iterations": iterations, "rounds": rounds,
                                                   "message": f"IPOPT failed: {exc}", "time": time.perf_counter() - t0}
                st = solver.stats()
                xn = np.array(sol["x"]).ravel()
                # a run that stops at once still spends its share (no loop on zero-iteration runs)
                iterations += max(int(st.get("iter_count", 0)), 1)
                status, success = str(st.get("return_status")), bool(st.get("success"))
                if not np.all(np.isfinite(xn)):
                    return np.asarray(x0, float), {"ok": False, "status": Status.SOLVER_ERROR, "ipopt": status,
                                                   "success": False, "iterations": iterations, "rounds": rounds,
                                                   "message": f"IPOPT returned a non-finite point ({status})",
                                                   "time": time.perf_counter() - t0}
                x = xn
                if success or status != "Maximum_Iterations_Exceeded":
                    break
                inside = float(np.max(self.ratios(x, w, c))) ** 2 <= 1.0 + ROWS_VIOLATION
                if not screen and inside and _holds(shared, sol):
                    J = self.objective_grid(x)
                    if best is None or J < best[0]:
                        best = (J, x)
            if screen or not success:
                break
            v2 = self.ratios(x, w, c) ** 2
            tol = max(ROWS_VIOLATION, float(np.max(v2[keep])) - 1.0)
            broken = (v2 > 1.0 + tol) & ~keep
            if not broken.any():
                break
            keep |= broken | self.working_set(np.sqrt(v2))
        return x, {"ok": True, "ipopt": status, "success": success, "iterations": iterations, "rounds": rounds,
                   "time": time.perf_counter() - t0, "status": Status.OPTIMAL, "message": "", "best": best}


def _holds(shared, sol) -> bool:
    """IPOPT's last iterate of a run meets the NLP's own rows after the amplitude rows (the DC and
    slow-mode conditions, the damping floor, the ceiling) to :data:`BEST_INFEASIBILITY`."""
    g = np.asarray(sol["g"], float).ravel()[shared.n_amp:]
    lo, hi = shared.lbg[shared.n_amp:], shared.ubg[shared.n_amp:]
    tol = BEST_INFEASIBILITY
    return bool(np.all(np.isfinite(g)) and np.all(g >= lo - tol) and np.all(g <= hi + tol))


def lstsq(M: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Real least squares of a complex system (stacked real and imaginary parts)."""
    A = np.vstack([M.real, M.imag])
    rhs = np.concatenate([y.real, y.imag])
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return sol

