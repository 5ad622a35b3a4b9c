"""Fixed-order Q by nonlinear programming (CasADi + IPOPT) on the shared gridded problem.

Parameterization
----------------
Q of order n is a cascade of orthonormal sections (:mod:`qsynth.synth.basis`)

    Q(s) = d + Σ_k c_k φ_k(s)        (d = 0 with a roll-off: relative degree 1)

on ⌊n/2⌋ quadratic factors s² + e^α s + e^β and, for odd n, one real pole −e^θ. Every decision
vector is a stable, proper Q, and the pole set is kept where the problem is defined:

* every pole magnitude ≤ ``ω_top`` (the top of the design grid): boxes e^θ ≤ ω_top,
  e^β ≤ ω_top², e^α ≤ 2 ω_top and the one smooth constraint e^α/ω_top − e^β/ω_top² ≤ 1, which
  is exactly "both roots of s² + a₁ s + a₀ in the disc |s| ≤ ω_top" (for complex roots it
  follows from a₀ ≤ ω_top²; for real roots it is p(−ω_top) ≥ 0 with the vertex inside);
* every complex pair damped at least ``MIN_DAMPING``: a₁ ≥ 2 ζ_min √a₀, linear in (α, β);
* every pole magnitude ≥ ω_lo/10.

Above ω_top nothing the problem models is valid (the grid ends there), so a pole there is a
pole nobody checked; a mode with ζ < ζ_min is a resonance of the compensator itself.

The NLP (paper eq. 11–12 on the grid)
-------------------------------------
    minimize    Σ_k |a_k − b_k Q(jω_k)|² / J_s²
    subject to  |R(jω_i)|² |Q(jω_i)|² / bound² ≤ 1     on the constraint grid (with guards)
                |Q(jω_i)|² / q_hf² ≤ 1                   where the problem bounds |Q| (noise bound)
                Q(0) = q₀                                DC condition (``problem.dc_target``)

The DC condition is one more constraint block (an equality on Re Q(j0); Im Q(j0) = 0 for any
real Q) with q₀ a parameter of the shared structure. Starts are projected onto it (the
minimum-norm change of the numerator), and every Q handed back goes through
:meth:`DesignProblem.impose_dc`, which removes IPOPT's residual exactly.

Why IPOPT ran out of iterations before, and what fixed it (measured on the reference suite,
:mod:`qsynth.jobs.suite`, with ``benchmarks/fixed_order_suite.py``):

* **Scale and the barrier.** The objective was normalized by Q = 0, so at the optimum it was
  3e-3 while IPOPT's barrier started at μ = 0.1 on ~600 constraints: the first iterations
  threw the warm start away (the objective rose 200× in two steps) and crawled back along a
  curved valley with steps of 1e2–1e3 cut down by the line search. J_s is now the pointwise
  (non-causal) bound of the problem, a lower bound of the optimum, so f = O(1…10) there, and
  μ starts at ``IPOPT_DEFAULTS['mu_init']``, small because every start is strictly feasible.
* **The pole box.** Poles drifted to 10× above the grid, where the gridded objective no longer
  sees them and the problem is flat; the ceiling is now the grid's top, and the damping
  floor removes the flat valley of nearly undamped modes.
* Tried and rejected: a Gauss–Newton Hessian of the Lagrangian (positive semidefinite by
  construction). With the scaling above it converged on 73 % of the suite's runs at orders
  1–4 against 92 % with CasADi's exact Hessian: it drops the curvature of |RQ|² in the pole
  parameters, which is what decides the optimum once constraints are active.
* Building the NLP cost more than solving it (0.3 s against ~10 ms per IPOPT call): every
  problem number is now a parameter of one structure per shape, built once per process, and
  the screening and the full solve share it (a full solve is a sequence of chunks of
  ``ITER_CHUNK`` iterations, each restarted from the last iterate).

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

Refinement frequencies enter as NLP parameters (spare slots with |R|² = 0 are inactive), so one
IPOPT instance serves every refinement step.
"""

from __future__ import annotations

import time
import weakref

import casadi as ca
import control as ct
import numpy as np

from qsynth.core.errors import DesignError
from qsynth.core.limits import ORDER_RANGES
from qsynth.core.lti import as_ss, freqresp
from qsynth.synth.basis import Section, gobf_basis
from qsynth.synth.design import Design, make_design
from qsynth.synth.modes import prototype_floor
from qsynth.synth.problem import DesignProblem
from qsynth.synth.records import NO_REFINEMENT, FixedOrderSteps, StartRecord
from qsynth.synth.refine import (
    POINTS_PER_REFINEMENT,
    guard_frequencies,
    no_gain_message,
    refine,
    trivial_message,
    verify,
    zero_q,
)
from qsynth.synth.status import Status

__all__ = ["synthesize_fixed_order", "FixedOrderNLP", "IPOPT_DEFAULTS", "MIN_DAMPING", "MAX_ORDER"]

#: IPOPT options used unless ``ipopt_options`` overrides them. ``mu_init`` is small because
#: every start is strictly feasible and near a good point (module docstring); the Hessian is
#: CasADi's exact one.
IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes", "tol": 1e-8, "acceptable_tol": 1e-6,
                  "acceptable_iter": 10, "mu_init": 1e-4, "bound_push": 1e-8, "bound_frac": 1e-8}
#: IPOPT iterations of one chunk: the screening pass over all starts runs one chunk per start.
ITER_CHUNK = 25
#: Chunks of a full solve (each restarts IPOPT from the last iterate): at most 300 iterations.
MAX_CHUNKS = 12
#: Starts that go on from screening to the full solve and refinement.
N_POLISH = 2
#: Smallest damping ratio of a complex pole pair of Q.
MIN_DAMPING = 0.05
#: Largest order accepted (the documented range, :data:`qsynth.core.limits.ORDER_RANGES`).
MAX_ORDER = ORDER_RANGES["fixed-order"][1]
#: The NLP uses ``bound·(1 − SOLVE_TIGHTEN)``.
SOLVE_TIGHTEN = 1e-6
#: On the unit circle the prototype's poles stay below the image of this fraction of the
#: Nyquist frequency (the image of Nyquist itself is infinite); above it a z-pole is a
#: negative real or a near-Nyquist mode of Q.
DISCRETE_CEILING = 0.8
#: Relative margin of the NLP's pole ceiling below the band's top (see FixedOrderNLP).
CEILING_MARGIN = 1e-3
#: A solve whose grid objective exceeds its start's by more than this (relative) is discarded and
#: the start kept; below it the difference is IPOPT's barrier tolerance, not a worse point.
KEEP_TOL = 1e-7
#: A refined point may exceed the noise bound on |Q| by this much (relative: IPOPT's tolerance,
#: well below the 1e-3 at which a Design notes it) and stay a candidate.
HF_TOL = 1e-4
#: Starts are scaled to ``bound·(1 − START_MARGIN)`` on the grid: strictly inside the constraint.
START_MARGIN = 1e-3


def _cmul(ar, ai, br, bi):
    return ar * br - ai * bi, ar * bi + ai * br


def settle_shift(settle_time: float | None, Ts: float | None, top: float) -> float:
    """σ of the settling constraint in the prototype: every pole of Q with Re s < −σ.

    Continuous: σ = 1/settle. Discrete: a z-pole inside |z| ≤ ρ = e^{−Ts/settle} is a prototype
    pole inside the disc with centre −R₀ = −(2/Ts)(1 + ρ²)/(1 − ρ²) through −σ₀ = −(2/Ts) tanh(Ts/(2·settle)).
    A pole of modulus m with Re s = −x lies in it iff x ≥ σ₀ + (m² − σ₀²)/(2R₀). With the damping
    floor (x ≥ ζ_min m) and the ceiling m ≤ top ≤ R₀ ζ_min, x ≥ σ = σ₀ + (σ₀/ζ_min)²/R₀ suffices,
    so the half-plane Re s < −σ that the shift makes by construction lies inside the disc.
    """
    if settle_time is None:
        return 0.0
    if Ts is None:
        return 1.0 / float(settle_time)
    s0 = prototype_floor(settle_time, Ts)
    rho = np.exp(-Ts / settle_time)
    R0 = (2.0 / Ts) * (1 + rho * rho) / (1 - rho * rho)
    if top > R0 * MIN_DAMPING:
        raise DesignError(f"the settling time {settle_time:g} s is too short for Ts = {Ts:g} s: the pole ceiling "
                          f"{top:.4g} rad/s exceeds the disc it allows")
    return float(s0 + (s0 / MIN_DAMPING) ** 2 / R0)


class _Structure:
    """The CasADi NLP of one shape (order, roll-off, grid sizes, |Q| bound or not): every number
    of the problem enters as a parameter, so one IPOPT instance serves every problem of that
    shape (built once per process: building is the expensive part of a small solve).

    Parameter vector: objective (ω, Re a, Im a, Re b, Im b) on ``n_obj`` points; constraint
    (ω, |R|/bound, hf flag/q_hf) on ``n_con`` points (spare refinement slots have zeros); the
    objective scale J_s and the pole ceiling ω_top.
    """

    def __init__(self, order: int, rolloff: bool, n_obj: int, n_con: int, has_hf: bool, ipopt_options: dict,
                 has_dc: bool = False, has_settle: bool = False):
        self.has_dc = bool(has_dc)
        self.has_settle = bool(has_settle)
        self.n = int(order)
        self.rolloff = bool(rolloff)
        self.nq, self.nr = self.n // 2, self.n % 2
        self.n_log = 2 * self.nq + self.nr
        self.nx = self.n_log + self.n + (0 if self.rolloff else 1)
        self.n_obj, self.n_con, self.has_hf = int(n_obj), int(n_con), bool(has_hf)
        self.np = 5 * self.n_obj + 3 * self.n_con + 2 + (1 if self.has_dc else 0) + (1 if self.has_settle else 0)
        x = ca.SX.sym("x", self.nx)
        p = ca.SX.sym("p", self.np)
        k = 0

        def take(m):
            nonlocal k
            v = p[k: k + m]
            k += m
            return v

        wo, ar, ai, br, bi = (take(self.n_obj) for _ in range(5))
        wc, rc, hc = (take(self.n_con) for _ in range(3))
        js, top = take(1), take(1)
        q_dc = take(1) if self.has_dc else None
        self._sigma = take(1) if self.has_settle else None
        qr, qi = self.q_expr(x, wo)
        res = ca.vertcat(ar - (br * qr - bi * qi), ai - (br * qi + bi * qr)) / js
        f = ca.sumsqr(res)
        cr, ci = self.q_expr(x, wc)
        # |R Q|²/bound² and, where flagged, |Q|²/q_hf² (inactive slots have zero rows)
        amp_r, amp_i = [rc * cr], [rc * ci]
        if self.has_hf:
            amp_r.append(hc * cr)
            amp_i.append(hc * ci)
        ar_, ai_ = ca.vertcat(*amp_r), ca.vertcat(*amp_i)
        g_amp = ar_**2 + ai_**2
        self.n_amp = int(g_amp.shape[0])
        log_zmin = float(np.log(2 * MIN_DAMPING))
        g_lin, g_top, g_box = [], [], []
        for j in range(self.nq):  # damping floor (linear in α, β without a shift) and the pole ceiling
            al, be = x[2 * j], x[2 * j + 1]
            a1, a0 = self.quadratic(x, j)
            g_lin.append(al - be / 2 - log_zmin if not self.has_settle else ca.log(a1) - ca.log(a0) / 2 - log_zmin)
            g_top.append(a1 / top - a0 / top**2)
            if self.has_settle:  # the box bounds the shifted coefficients: bound a1, a0 themselves
                g_box += [a1 / (2 * top), a0 / top**2]
        g_dc = []
        if self.has_dc:  # Re Q(j0) − q₀ = 0 (the DC condition)
            dr, _ = self.q_expr(x, ca.DM([0.0]))
            g_dc.append(dr - q_dc)
        g = ca.vertcat(g_amp, *g_lin, *g_top, *g_box, *g_dc)
        self.ng = int(g.shape[0])
        nd, nb = len(g_dc), len(g_box)
        self.lbg = np.concatenate([np.full(self.n_amp, -np.inf), np.zeros(self.nq), np.full(self.nq, -np.inf),
                                   np.full(nb, -np.inf), np.zeros(nd)])
        self.ubg = np.concatenate([np.ones(self.n_amp), np.full(self.nq, np.inf), np.ones(self.nq), np.ones(nb),
                                   np.zeros(nd)])

        opts = {**IPOPT_DEFAULTS, **(ipopt_options or {}), "max_iter": ITER_CHUNK}
        self.solver = ca.nlpsol("fixed_order", "ipopt", {"x": x, "f": f, "g": g, "p": p},
                                {"print_time": False, "error_on_fail": False, "ipopt": opts})
        self.objective = ca.Function("J", [x, p], [f])

    def quadratic(self, x, j):
        """(a1, a0) of the j-th quadratic factor s² + a1 s + a0 from the head of ``x``: e^α, e^β, or
        with the settling shift σ, a1 = e^α + 2σ, a0 = e^β + σ e^α + σ² (the roots of
        (s − σ)-shifted Hurwitz polynomial: every root has Re s < −σ, by construction)."""
        al, be = ca.exp(x[2 * j]), ca.exp(x[2 * j + 1])
        if not self.has_settle:
            return al, be
        sg = self._sigma
        return al + 2 * sg, be + sg * al + sg * sg

    def real_pole(self, x, j):
        """The j-th real pole magnitude: e^θ, or e^θ + σ with the settling shift."""
        pp = ca.exp(x[2 * self.nq + j])
        return pp if not self.has_settle else pp + self._sigma

    def q_expr(self, x, w):
        """(Re Q(jω), Im Q(jω)) for a CasADi vector ω, with the sections of basis.py."""
        w2 = w * w
        chr_, chi = 1.0, 0.0  # all-pass chain
        qr, qi = 0.0, 0.0
        k = self.n_log
        i = 0
        for j in range(self.nq):
            a1, a0 = self.quadratic(x, j)
            i += 2
            dr, di = a0 - w2, a1 * w  # den(jω)
            m = dr * dr + di * di
            ir, ii = dr / m, -di / m  # 1/den
            # φ_a = √(2a1) jω/den, φ_b = √(2a1a0)/den (times the chain)
            # scaled by σ_a = √(a1/2), σ_b = √(a0/(2a1)): a1 jω/den (unit peak), a0/den (unit DC)
            far, fai = _cmul(chr_, chi, *_cmul(0.0, a1 * w, ir, ii))
            fbr, fbi = _cmul(chr_, chi, a0 * ir, a0 * ii)
            qr, qi = qr + x[k] * far + x[k + 1] * fbr, qi + x[k] * fai + x[k + 1] * fbi
            k += 2
            apr, api = (dr * dr - di * di) / m, -2 * dr * di / m  # conj(den)/den
            chr_, chi = _cmul(chr_, chi, apr, api)
        for j in range(self.nr):
            pp = self.real_pole(x, j)
            i += 1
            m = pp * pp + w2
            gr, gi = pp * pp / m, -pp * w / m  # p/(jω + p) = σ √(2p)/(jω + p), σ = √(p/2)
            far, fai = _cmul(chr_, chi, gr, gi)
            qr, qi = qr + x[k] * far, qi + x[k] * fai
            k += 1
            chr_, chi = _cmul(chr_, chi, (w2 - pp * pp) / m, 2 * pp * w / m)
        if not self.rolloff:
            qr = qr + x[k]
        return qr, qi


#: Built NLP structures, most recently used last (building costs ~0.3 s; solving ~10 ms).
_STRUCTURES: dict = {}
_MAX_STRUCTURES = 24


def _structure(order, rolloff, n_obj, n_con, has_hf, ipopt_options, has_dc: bool = False,
               has_settle: bool = False) -> _Structure:
    key = (int(order), bool(rolloff), int(n_obj), int(n_con), bool(has_hf),
           tuple(sorted((k, repr(v)) for k, v in (ipopt_options or {}).items())), bool(has_dc), bool(has_settle))
    s = _STRUCTURES.pop(key, None)
    if s is None:
        s = _Structure(order, rolloff, n_obj, n_con, has_hf, ipopt_options or {}, has_dc, has_settle)
    _STRUCTURES[key] = s
    while len(_STRUCTURES) > _MAX_STRUCTURES:
        _STRUCTURES.pop(next(iter(_STRUCTURES)))
    return s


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
    """

    def __init__(self, problem: DesignProblem, order: int, n_slots: int, ipopt_options: dict | None = None):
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
        self.st = _structure(self.n, self.rolloff, w.size, self.wc.size + self.n_slots, self.has_hf, ipopt_options,
                             self.dc_target is not None, self.sigma > 0)
        self.nq, self.nr, self.n_log, self.nx = self.st.nq, self.st.nr, self.st.n_log, self.st.nx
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
        self._p_default = self.parameters(())
        self.solves = 0

    def _q_expr(self, x, w):
        return self.st.q_expr(x, w)

    # -- parameterization ---------------------------------------------------------------
    def sections(self, x) -> list:
        """The cascade sections of the head of ``x`` (the same map as :meth:`_Structure.quadratic`)."""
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

    def dc_projected(self, x) -> np.ndarray:
        """``x`` with the minimum-norm change of its numerator that makes Q(0) = q₀ (the DC
        condition; unchanged when the problem has none)."""
        x = np.array(x, float)
        if self.dc_target is None:
            return x
        e = self.columns(x, np.array([0.0]))[0].real
        ee = float(e @ e)
        if ee > 0:
            x[self.n_log:] -= e * (float(e @ x[self.n_log:]) - self.dc_target) / ee
        return x

    def objective_grid(self, x) -> float:
        """‖WS‖₂ on the grid at ``x`` (the NLP objective, unscaled)."""
        f = float(self.st.objective(np.asarray(x, float), self._p_default))
        return float(np.sqrt(max(f, 0.0)) * self.js)

    def constraint_peak(self, x, problem: DesignProblem) -> float:
        """max over ``problem``'s constraint grid of |RQ|/bound and |Q|/q_hf (≤ 1: feasible)."""
        Q = self.q_of(x)
        wc = problem.constraint_omega
        qv = freqresp(Q, wc)
        v = np.max(np.abs(problem.R_response(wc) * qv)) / problem.bound
        if problem.q_hf_bound is not None:
            m = problem.hf_mask(wc)
            if m.any():
                v = max(v, float(np.max(np.abs(qv[m]))) / problem.q_hf_bound)
        return float(v)

    def feasible_scaled(self, x, problem: DesignProblem) -> np.ndarray:
        """``x`` with its numerator scaled so that it is strictly inside ``problem``'s grid
        constraints (scaling is exact: |R g Q| = g |R Q|)."""
        x = np.array(x, float)
        v = self.constraint_peak(x, problem)
        if self.dc_target is not None and self.dc_target != 0.0:
            return self._dc_feasible_scaled(x, v, problem)
        if np.isfinite(v) and v > 1 - START_MARGIN:
            x[self.n_log:] *= (1 - START_MARGIN) / v
        elif not np.isfinite(v):
            x[self.n_log:] = 0.0
        return x

    def _dc_feasible_scaled(self, x, v: float, problem: DesignProblem, steps: int = 30) -> np.ndarray:
        """With Q(0) = q₀ ≠ 0 a plain scaling breaks the DC condition: shrink the numerator toward
        its minimum-norm part with Q(0) = q₀ instead, x(g) = x_dc + g (x − x_dc). |R Q(g)| is the
        modulus of an affine function of g, so the peak is convex in g: bisection finds the
        largest g ≤ 1 strictly inside."""
        if np.isfinite(v) and v <= 1 - START_MARGIN:
            return x
        base = x.copy()
        base[self.n_log:] = 0.0
        xd = self.dc_projected(base)

        def point(g):
            y = x.copy()
            y[self.n_log:] = xd[self.n_log:] + g * (x[self.n_log:] - xd[self.n_log:])
            return y

        vd = self.constraint_peak(xd, problem)
        if not vd <= 1 - START_MARGIN:  # no point of the line is strictly inside: keep the lower peak
            return x if (np.isfinite(v) and v <= vd) else xd
        lo, hi = 0.0, 1.0
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            if self.constraint_peak(point(mid), problem) <= 1 - START_MARGIN:
                lo = mid
            else:
                hi = mid
        return point(lo)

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
        cands = [_lstsq(M, y)]
        # (b) the unconstrained optimum of the objective for these poles
        cands.append(_lstsq(b[:, None] * Pw, a))
        best, bestJ = None, np.inf
        for c in cands:
            xc = self.feasible_scaled(self.dc_projected(np.concatenate([head, c])), pb)
            J = self.objective_grid(xc)
            if J < bestJ:
                best, bestJ = xc, J
        return best

    # -- solve --------------------------------------------------------------------------
    def parameters(self, extra_omega=()) -> np.ndarray:
        """The parameter vector of :class:`_Structure` with ``extra_omega`` in the spare slots."""
        extra = np.array(sorted(set(float(v) for v in extra_omega) - self.base_extra), float)
        if extra.size > self.n_slots:
            raise DesignError(f"{extra.size} refinement frequencies exceed the {self.n_slots} constraint slots")
        pb = self.problem
        ws, rs, hs = np.ones(self.n_slots), np.zeros(self.n_slots), np.zeros(self.n_slots)
        ws[: extra.size] = extra
        bound = pb.bound * (1 - SOLVE_TIGHTEN)
        if extra.size:
            rs[: extra.size] = np.abs(pb.R_response(extra))
        hb = np.zeros(self.wc.size)
        if self.has_hf:
            q_hf = float(pb.q_hf_bound) * (1 - SOLVE_TIGHTEN)
            hb = pb.hf_mask(self.wc).astype(float) / q_hf
            if extra.size:
                hs[: extra.size] = pb.hf_mask(extra).astype(float) / q_hf
        tail = [self.js, self.top] + ([float(self.dc_target)] if self.dc_target is not None else []) + (
            [self.sigma] if self.sigma > 0 else [])
        return np.concatenate([self._p_obj, self.axis.warp(self.wc), self.axis.warp(ws), self._rc_base / bound,
                               rs / bound, hb, hs, tail])

    def solve(self, x0, extra_omega=(), screen: bool = False) -> tuple[np.ndarray, dict]:
        """IPOPT from ``x0`` with ``extra_omega`` in the slots: one chunk of :data:`ITER_CHUNK`
        iterations when ``screen``, else chunks until IPOPT reports convergence (at most
        :data:`MAX_CHUNKS`; each chunk restarts from the last iterate)."""
        solver = self.st.solver
        p = self.parameters(extra_omega)
        t0 = time.perf_counter()
        x = np.clip(np.asarray(x0, float), self.lbx, self.ubx)
        iterations, status, success = 0, "", False
        for _ in range(1 if screen else MAX_CHUNKS):
            self.solves += 1
            try:
                sol = solver(x0=x, lbx=self.lbx, ubx=self.ubx, lbg=self.st.lbg, ubg=self.st.ubg, p=p)
            except RuntimeError as exc:
                return np.asarray(x0, float), {"ok": False, "status": Status.SOLVER_ERROR, "ipopt": "exception",
                                               "success": False, "iterations": iterations,
                                               "message": f"IPOPT failed: {exc}", "time": time.perf_counter() - t0}
            st = solver.stats()
            xn = np.array(sol["x"]).ravel()
            iterations += int(st.get("iter_count", 0))
            status, success = str(st.get("return_status")), bool(st.get("success"))
            if not np.all(np.isfinite(xn)):
                return np.asarray(x0, float), {"ok": False, "status": Status.SOLVER_ERROR, "ipopt": status,
                                               "success": False, "iterations": iterations,
                                               "message": f"IPOPT returned a non-finite point ({status})",
                                               "time": time.perf_counter() - t0}
            x = xn
            if success or status != "Maximum_Iterations_Exceeded":
                break
        return x, {"ok": True, "ipopt": status, "success": success, "iterations": iterations,
                   "time": time.perf_counter() - t0, "status": Status.OPTIMAL, "message": ""}


def _lstsq(M: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Real least squares of a complex system (stacked real and imaginary parts)."""
    A = np.vstack([M.real, M.imag])
    rhs = np.concatenate([y.real, y.imag])
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return sol


def _reduce(Q: ct.StateSpace, n: int, axis) -> ct.StateSpace | None:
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


def _start_poles(Q: ct.StateSpace, n: int, top: float, axis) -> np.ndarray:
    """Q's prototype poles padded to n with inactive ones between its fastest pole and the ceiling."""
    p = axis.prototype_poles(Q)
    p = p[np.isfinite(p) & (p.real < 0)]
    extra = n - p.size
    if extra > 0:
        fast = max([1.0] + list(np.abs(p)))
        base = np.sqrt(min(fast, top) * top)
        p = np.concatenate([p, -base * 0.7 ** np.arange(extra)])
    return p


def _system_key(q) -> tuple:
    Q = as_ss(q)
    return tuple(np.asarray(M, float).tobytes() for M in (Q.A, Q.B, Q.C, Q.D)) + (str(Q.dt),)


def _options_key(order, starts, n_random, seed, max_refinements, reduce_from, ipopt_options):
    ipo = tuple(sorted((k, str(v)) for k, v in (ipopt_options or {}).items()))
    # starts by content, not id(): an id can be reused by a later object once the first is freed
    st = None if starts is None else tuple(_system_key(q) for q in starts)
    return ("fixed-order", int(order), st, int(n_random), int(seed), int(max_refinements), int(reduce_from), ipo)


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
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= MAX_ORDER):
        raise DesignError(f"fixed order = {order!r} must be an integer from 1 to {MAX_ORDER}")
    if not (isinstance(n_random, (int, np.integer)) and n_random >= 0):
        raise DesignError(f"n_random = {n_random!r} must be a non-negative integer")
    if not (isinstance(max_refinements, (int, np.integer)) and max_refinements >= 0):
        raise DesignError(f"max_refinements = {max_refinements!r} must be a non-negative integer")
    if not (isinstance(reduce_from, (int, np.integer)) and reduce_from >= 1):
        raise DesignError(f"reduce_from = {reduce_from!r} must be a positive integer")
    key = _options_key(order, starts, n_random, seed, max_refinements, reduce_from, ipopt_options)
    if ladder and key in _memo_of(problem):
        return _memo_of(problem)[key]
    method = "fixed-order"
    n = int(order)
    triv = trivial_message(problem)
    if triv is not None:
        return make_design(problem, zero_q(problem.Ts), method, Status.TRIVIAL, started, FixedOrderSteps(n), triv)
    gp = problem.with_extra_frequencies(guard_frequencies(problem))
    w = problem.omega

    named = []
    lower = []
    if ladder and n > 1:
        prev = synthesize_fixed_order(problem, n - 1, starts, n_random, seed, max_refinements, reduce_from,
                                      ipopt_options, ladder)
        lower = list(prev.steps.lower_orders) + [prev.objective_grid] if prev.accepted else list(prev.steps.lower_orders)
        if prev.accepted and prev.Q.nstates:
            named.append((f"order {n - 1} optimum", prev.Q))
    if starts is None:
        named += _default_starts(problem, reduce_from)
    else:
        named += [(f"start {i}", as_ss(q)) for i, q in enumerate(starts)]
    rng = np.random.default_rng(seed)
    for i in range(int(n_random)):
        ax = problem.axis
        top = w[-1] if not ax.discrete else min(w[-1], DISCRETE_CEILING * ax.nyquist)
        poles = -np.exp(rng.uniform(np.log(ax.warp(10 * w[0])), np.log(ax.warp(top)), n))
        named.append((f"random {i}", ax.realize(ct.ss(np.diag(poles), np.ones((n, 1)), np.zeros((1, n)), [[0.0]]))))

    nlp = FixedOrderNLP(gp, n, POINTS_PER_REFINEMENT * max_refinements, ipopt_options)
    records: dict[int, dict] = {}
    candidates = []  # (objective_grid, index, Q, RefinementResult or None, info or None)
    screened = []
    for idx, (label, Q0) in enumerate(named):
        rec = {"label": label}
        records[idx] = rec
        Qr = _reduce(Q0, n, gp.axis)
        if Qr is None:
            rec["failure"] = "balanced truncation failed"
            continue
        v = gp.rs_verified(Qr)
        if (v.value <= problem.bound and (not problem.rolloff or abs(Qr.D[0, 0]) == 0) and _hf_holds(gp, Qr)
                and _dc_holds(gp, Qr)):
            Jg = problem.objective_grid(Qr)
            rec.update(verified_as_given=True, objective_as_given=Jg)
            candidates.append((Jg, idx, Qr, None, None))
        x0 = nlp.start_point(Qr, _start_poles(Qr, n, nlp.top, nlp.axis))
        J0 = nlp.objective_grid(x0)
        x1, info = nlp.solve(x0, screen=True)
        J1, x1f = np.inf, x1
        if info["ok"]:
            x1f = nlp.feasible_scaled(x1, gp)
            J1 = nlp.objective_grid(x1f)
        rec.update(objective_start=J0, objective_screened=J1, screen_status=info.get("ipopt", ""),
                   rank_objective=min(J0, J1))
        screened.append((min(J0, J1), idx, x1f if J1 < J0 else x0))
    for _, idx, xs in sorted(screened, key=lambda c: (c[0], c[1]))[:N_POLISH]:
        rec = records[idx]
        rec["polished"] = True
        state = {"x": xs, "iterations": 0}

        def solve(prob, state=state):
            x0 = nlp.feasible_scaled(state["x"], prob)
            J0 = nlp.objective_grid(x0)
            x, info = nlp.solve(x0, prob.extra_omega)
            state["iterations"] += int(info.get("iterations", 0))
            # the start counts only when it is feasible (with a DC condition and the noise bound
            # the scaling cannot always bring it inside; then IPOPT's point must do)
            start_ok = nlp.constraint_peak(x0, prob) <= 1.0
            keep = not info["ok"] and start_ok
            if info["ok"]:
                xf = nlp.feasible_scaled(x, prob)
                keep = start_ok and nlp.objective_grid(xf) > J0 * (1 + KEEP_TOL)
                x = xf
            if keep:  # never hand back a point worse than the feasible-scaled start
                x = x0
                info = {**info, "ok": True, "kept_start": True, "success": False}
            state["x"] = x
            return nlp.q_of(x), info

        res = refine(gp, solve, max_refinements)
        rec.update(final_status=res.info.get("ipopt", ""), iterations=state["iterations"],
                   refinements=res.refinements)
        if res.failed or res.Q is None:
            rec["failure"] = res.info.get("message", "") or "solver failure"
            continue
        if not res.converged and not verify(gp, res.Q).value <= problem.bound:
            rec["failure"] = "the refinement limit was reached and no scaling along the DC condition meets the bound"
            continue
        if not _hf_holds(res.problem, res.Q, tol=HF_TOL):
            rec["failure"] = "breaks the noise bound on |Q| (its start could not be brought inside it)"
            continue
        J = problem.objective_grid(res.Q)
        rec["objective_final"] = J
        candidates.append((J, idx, res.Q, res, res.info))

    start_records = tuple(StartRecord(**records[i]) for i in range(len(named)))
    base = dict(order=n, starts=start_records, solves=nlp.solves, lower_orders=tuple(lower),
                pole_ceiling=nlp.band_top, min_damping=MIN_DAMPING)
    if not candidates:
        d = make_design(problem, zero_q(problem.Ts), method, Status.SOLVER_ERROR, started, FixedOrderSteps(**base),
                        f"no start of order {n} produced a verified Q ({len(named)} starts: "
                        + "; ".join(sorted({r.get('failure', 'IPOPT failed') for r in records.values()})) + ")")
        return _memo(problem, key, d, ladder)
    J, idx, Q, res, info = min(candidates, key=lambda c: (c[0], c[1]))
    label = named[idx][0]
    if res is not None:
        success = bool(info.get("success", False)) and not info.get("kept_start", False)
        steps = FixedOrderSteps(**base, best_start=label, best_is_start_as_given=False,
                                ipopt_status=str(info.get("ipopt", "")), ipopt_success=success,
                                ipopt_iterations=int(records[idx].get("iterations", 0)), refinement=res.record())
        final_problem = res.problem
        if not res.converged:
            status, msg = Status.FEASIBLE, (f"refinement limit of {max_refinements} reached; Q scaled by "
                                            f"{res.scale:.4g} to meet the bound")
        elif info.get("kept_start", False):
            status, msg = Status.FEASIBLE, ("the last IPOPT solve did not improve on its feasible start "
                                            f"({info.get('ipopt')!s}); the start is kept")
        elif not success:
            status, msg = Status.FEASIBLE, f"IPOPT ended with {info.get('ipopt')!s}; the verified point is kept"
        else:
            status, msg = Status.OPTIMAL, ""
    else:
        steps = FixedOrderSteps(**base, best_start=label, best_is_start_as_given=True, refinement=NO_REFINEMENT)
        final_problem = gp
        status, msg = Status.FEASIBLE, f"the start '{label}' as given is the best verified Q of order ≤ {n}"
    ng = no_gain_message(problem, Q, f"a fixed-order Q of order {n}")
    if ng is not None:
        d = make_design(final_problem, zero_q(problem.Ts), method, Status.INFEASIBLE, started, steps, ng)
    else:
        d = make_design(final_problem, Q, method, status, started, steps, msg)
    return _memo(problem, key, d, ladder)


def _hf_holds(problem: DesignProblem, Q, tol: float = 0.0) -> bool:
    """The optional |Q| bound on the constraint grid, within ``tol`` (relative); a start or a
    refined point that breaks it is not a candidate."""
    if problem.q_hf_bound is None:
        return True
    wc = problem.constraint_omega
    m = problem.hf_mask(wc)
    return not m.any() or float(np.max(np.abs(freqresp(Q, wc[m])))) <= problem.q_hf_bound * (1 + tol)


def _dc_holds(problem: DesignProblem, Q) -> bool:
    """The DC condition (a start that breaks it is not a candidate as given)."""
    from qsynth.synth.certificate import DC_TOL
    from qsynth.synth.loop_maps import dc_gain

    t = problem.dc_target
    return t is None or abs(dc_gain(Q) - t) <= DC_TOL * max(1.0, abs(t))


def _default_starts(problem: DesignProblem, reduce_from: int) -> list:
    """The paper's Q and the convex Q of order ``reduce_from`` (memoized on the problem)."""
    key = ("fixed-order starts", int(reduce_from))
    memo = _memo_of(problem)
    if key not in memo:
        from qsynth.synth.convex import synthesize_convex
        from qsynth.synth.paper import synthesize_paper

        out = []
        dp = synthesize_paper(problem)
        if dp.accepted and dp.Q.nstates:
            out.append(("paper", dp.Q))
        dc = synthesize_convex(problem, order=int(reduce_from))
        if dc.accepted and dc.Q.nstates:
            out.append((f"convex {reduce_from} reduced", dc.Q))
        memo[key] = tuple(out)
    return list(memo[key])


#: Designs of lower orders and default starts, per compiled problem (the ladder reuses them);
#: entries go with the problem.
_MEMO: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _memo_of(problem: DesignProblem) -> dict:
    return _MEMO.setdefault(problem.compiled, {})


def _memo(problem: DesignProblem, key, d: Design, ladder: bool) -> Design:
    if ladder:
        _memo_of(problem)[key] = d
    return d
