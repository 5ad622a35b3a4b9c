"""The conventional design (paper eq. 11–12) as a convex program (cvxpy + Clarabel).

With Q = θ₀ + Σ θ_k φ_k over a fixed stable basis (:mod:`qsynth.synth.basis`), the gridded
problem of :class:`DesignProblem` is a second-order-cone program in θ:

    minimize    Σ_k |a_k − b_k Φ_k θ|²                           (‖W S‖₂², eq. 11 weighted)
    subject to  |R(jω_i) Φ_i θ| ≤ bound          on every constraint frequency   (eq. 12)
                |Φ_i θ| ≤ q_hf_bound             where ``problem.hf_mask`` holds (noise bound)
                Φ(0) θ = q₀                      DC condition (``problem.dc_target``; Q(0) = 0
                                                 keeps the PID's integral action)

The DC row Φ(0) is the basis evaluated exactly at s = 0 (:meth:`Basis.evaluate` at ω = 0), so
the equality is exact on Q, not on a grid point near DC; the solver meets it to its tolerance
and :meth:`DesignProblem.impose_dc` removes that residual from the returned Q.

Conditioning: the weighted evaluation matrix M = [Re bΦ; Im bΦ] is factored by
an SVD, M = U S Vᵀ, and the program is solved in η = S Vᵀ θ, where the objective is
``‖η − Uᵀy‖²`` (identity Hessian); θ = V S⁻¹ η maps back. Directions with
s < ``RANK_TOL``·s_max do not change the objective and are dropped. Orders up to 64 solve.
Directions with s below ``SCALE_FLOOR``·s_max are scaled by that floor instead of by s
(η_i = s_floor (Vᵀθ)_i, objective weight s_i/s_floor on them): the objective barely sees them,
and scaling them by 1/s made the |Q| bound rows 1e10 large against a bound of 2e-3, which
Clarabel could not resolve (measured on the PID baseline with the input-disturbance objective,
orders 3–5: "inaccurate"/SolverError without the floor, optimal with it).

Re-solving: one :class:`ConvexProgram` per basis holds the cvxpy problem. The bound is a
Parameter, and refinement frequencies go into spare constraint slots whose rows are
Parameters (zero rows are inactive), so a refinement step only updates parameter values and
re-solves the cached DPP canonicalization.

Failures are returned, never raised: cvxpy's OPTIMAL_INACCURATE becomes a Design with status
INACCURATE (the inaccurate Q is kept for inspection), a ``cvxpy.error.SolverError`` or any other
solver status a Design with status SOLVER_ERROR and Q = 0; neither is ``accepted``.
Invalid options raise :class:`DesignError`.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np

from qsynth.core.errors import DesignError
from qsynth.synth.basis import Basis, Section, gobf_basis, make_basis
from qsynth.synth.design import Design, make_design
from qsynth.synth.modes import prototype_floor, slow_mode_point, slow_mode_record
from qsynth.synth.problem import DesignProblem
from qsynth.synth.records import ConvexSteps
from qsynth.synth.refine import (
    POINTS_PER_REFINEMENT,
    guard_frequencies,
    no_gain_message,
    refine,
    trivial_message,
    zero_q,
)
from qsynth.synth.status import Status

__all__ = ["ConvexProgram", "synthesize_convex", "default_pole", "dc_pole", "RANK_TOL"]

#: Relative singular-value cut of the weighted basis matrix.
RANK_TOL = 1e-12
#: Singular values below this fraction of the largest are floored in the variable scaling.
SCALE_FLOOR = 1e-5
#: The solve uses ``bound·(1 − SOLVE_TIGHTEN)`` so solver tolerance does not end above the bound.
SOLVE_TIGHTEN = 1e-6
#: The noise bound is imposed on the grid as ``q_hf_bound·(1 − HF_GRID_MARGIN)``: where |Q| lies
#: flat against it over a band it bulges between grid points by about 1e-3 (0.1 % measured on the
#: robot's joint 3), which refinement alone removes only slowly; this margin lets the exact sup|Q|
#: end inside the bound.
HF_GRID_MARGIN = 2e-3


def default_pole(problem: DesignProblem) -> float:
    """Default Laguerre pole a [rad/s]: the frequency where |R Q_min| first reaches the
    bound (above it Q must leave Q_min), clipped to the grid; the geometric middle of the
    grid when it never does. It depends on the problem only, not on the order, so bases of
    different orders stay nested."""
    w = problem.omega
    lo, hi = w[0], w[-1]
    r = np.abs(problem.R_response(w) * problem.factors.q_min_response(w))
    hit = np.nonzero(r >= problem.bound)[0]
    a = w[hit[0]] if hit.size else np.sqrt(w[0] * w[-1])
    return float(np.clip(a, lo, hi))


def dc_pole(problem: DesignProblem, pole: float) -> float:
    """Pole [rad/s] of the first basis section when the problem has a DC condition.

    Q(0) = q₀ pins Q at DC, but the optimum follows Q_min above a low corner: with Ki > 0,
    Q_min = Y N⁻¹ has a zero at s = 0 and rises to its plateau near the PID's integral corner
    (≈ Ki/Kp), so Q ≈ Q_min needs a pole there, which a Laguerre basis at the (fast) default
    pole does not have (measured on the PID baseline, order 8: ‖WS‖₂ 1.80 without it, 0.525
    with it, equal to the optimum without the DC condition). The corner is the lowest
    frequency where |Q_min(jω) − q₀| reaches 1/√2 of its median over [ω_lo, ``pole``],
    clipped to [ω_lo/10, ``pole``]."""
    w = problem.omega
    lo = float(w[0])
    grid = np.logspace(np.log10(lo) - 1, np.log10(max(pole, lo * 1.01)), 400)
    m = np.abs(problem.factors.q_min_response(grid) - float(problem.dc_target))
    ref = float(np.median(m[grid >= lo])) if np.any(grid >= lo) else float(np.median(m))
    hit = np.nonzero(m >= ref / np.sqrt(2))[0]
    p = grid[hit[0]] if hit.size else lo
    return float(np.clip(p, lo / 10, pole))


def _stack(M: np.ndarray) -> np.ndarray:
    return np.vstack([M.real, M.imag])


class ConvexProgram:
    """The cvxpy problem of one basis, built once and re-solved with new bounds/frequencies.

    Parameters
    ----------
    problem : DesignProblem
        Its objective grid, base constraint grid (``problem.omega``), R, hf bound, roll-off.
    basis : Basis
    n_slots : int
        Spare constraint frequencies for refinement.
    solver : str
    """

    def __init__(self, problem: DesignProblem, basis: Basis, n_slots: int = 40, solver: str = "CLARABEL",
                 solver_options: dict | None = None, interpolation: tuple | None = None):
        self.problem = problem
        self.basis = basis
        self.rolloff = bool(problem.rolloff)
        self.solver = solver
        self.solver_options = dict(solver_options or {})
        self.n_slots = int(n_slots)
        w = problem.omega
        a, b = problem.objective_terms()
        M = _stack(b[:, None] * self._phi(w))
        y = np.concatenate([a.real, a.imag])
        U, S, Vt = np.linalg.svd(M, full_matrices=False)
        keep = S > RANK_TOL * (S[0] if S.size else 1.0)
        Sf = np.maximum(S[keep], SCALE_FLOOR * (S[0] if S.size else 1.0))
        self.T = Vt[keep].T / Sf  # θ = T η
        self.dscale = S[keep] / Sf  # M θ = U diag(dscale) η: 1 except on floored directions
        self.rank = int(keep.sum())
        self.z = U[:, keep].T @ y
        self.const = float(y @ y - self.z @ self.z)
        r = self.rank
        self.eta = cp.Variable(r)
        self.bound = cp.Parameter(nonneg=True, value=problem.bound)
        self.base_extra = frozenset(problem.extra_omega)
        wc = problem.constraint_omega  # base constraint grid: design grid, guards, given extras
        Phi = self._phi(wc)
        G = problem.R_response(wc)[:, None] * Phi @ self.T
        cons = [cp.SOC(self.bound * np.ones(wc.size), cp.vstack([G.real @ self.eta, G.imag @ self.eta]), axis=0)]
        self.Sr = cp.Parameter((self.n_slots, r), value=np.zeros((self.n_slots, r)))
        self.Si = cp.Parameter((self.n_slots, r), value=np.zeros((self.n_slots, r)))
        cons.append(cp.SOC(self.bound * np.ones(self.n_slots), cp.vstack([self.Sr @ self.eta, self.Si @ self.eta]), axis=0))
        self.has_hf = problem.q_hf_bound is not None
        if self.has_hf:
            self.hf_bound = cp.Parameter(nonneg=True, value=float(problem.q_hf_bound))
            m = problem.hf_mask(wc)
            if m.any():
                H = Phi[m] @ self.T
                cons.append(cp.SOC(self.hf_bound * np.ones(int(m.sum())), cp.vstack([H.real @ self.eta, H.imag @ self.eta]), axis=0))
            self.Hr = cp.Parameter((self.n_slots, r), value=np.zeros((self.n_slots, r)))
            self.Hi = cp.Parameter((self.n_slots, r), value=np.zeros((self.n_slots, r)))
            cons.append(cp.SOC(self.hf_bound * np.ones(self.n_slots), cp.vstack([self.Hr @ self.eta, self.Hi @ self.eta]), axis=0))
        self.dc_target = problem.dc_target
        if self.dc_target is not None:
            # row scaled to unit norm: T = V S⁻¹ can make it 1e12 large, which Clarabel does not solve
            e = (self._phi(np.array([0.0])) @ self.T).real[0]
            ne = float(np.linalg.norm(e))
            if ne > 0:
                cons.append((e / ne) @ self.eta == float(self.dc_target) / ne)
        self.interpolation = interpolation
        if interpolation is not None:  # Q(s_p) = q_p at a prototype point s_p (real and imaginary rows)
            s_p, q_p = complex(interpolation[0]), complex(interpolation[1])
            P = self.basis.evaluate_s([s_p])
            e = ((P if self.rolloff else np.hstack([np.ones((1, 1), complex), P])) @ self.T)[0]
            for row, val in ((e.real, q_p.real), (e.imag, q_p.imag)):
                nr = float(np.linalg.norm(row))
                if nr > 1e-12 * max(1.0, float(np.linalg.norm(e))):
                    cons.append((row / nr) @ self.eta == val / nr)
        resid = self.eta - self.z if np.all(self.dscale == 1.0) else cp.multiply(self.dscale, self.eta) - self.z
        self.cvx = cp.Problem(cp.Minimize(cp.sum_squares(resid)), cons)
        self.solves = 0

    def _phi(self, w) -> np.ndarray:
        # the basis is a prototype in s, evaluated at the prototype frequency (problem.axis)
        P = self.basis.evaluate(self.problem.axis.warp(w))
        return P if self.rolloff else np.hstack([np.ones((len(w), 1), complex), P])

    def _set_slots(self, extra) -> None:
        extra = np.asarray(extra, float)
        if extra.size > self.n_slots:
            raise DesignError(f"{extra.size} refinement frequencies exceed the {self.n_slots} constraint slots")
        r = self.rank
        Sr, Si = np.zeros((self.n_slots, r)), np.zeros((self.n_slots, r))
        if extra.size:
            Phi = self._phi(extra) @ self.T
            G = self.problem.R_response(extra)[:, None] * Phi
            Sr[: extra.size], Si[: extra.size] = G.real, G.imag
        self.Sr.value, self.Si.value = Sr, Si
        if self.has_hf:
            Hr, Hi = np.zeros((self.n_slots, r)), np.zeros((self.n_slots, r))
            if extra.size:
                m = self.problem.hf_mask(extra)
                Hr[: extra.size][m], Hi[: extra.size][m] = Phi[m].real, Phi[m].imag
            self.Hr.value, self.Hi.value = Hr, Hi

    def q_of(self, eta) -> object:
        theta = self.T @ np.asarray(eta, float)
        if self.rolloff:
            Q = self.basis.system(theta, 0.0)
        else:
            Q = self.basis.system(theta[1:], theta[0])
        # the DC condition is imposed on the prototype (s = 0 is z = 1), then Q is realized
        Q = self.problem.impose_dc(Q) if self.dc_target is not None else Q
        return self.problem.axis.realize(Q)

    def solve(self, extra_omega=(), bound: float | None = None) -> tuple:
        """Solve with ``extra_omega`` in the slots; returns (Q or None, info dict)."""
        self._set_slots(sorted(set(extra_omega) - self.base_extra))
        self.bound.value = self.problem.bound * (1 - SOLVE_TIGHTEN) if bound is None else float(bound)
        if self.has_hf:
            self.hf_bound.value = float(self.problem.q_hf_bound) * (1 - HF_GRID_MARGIN)
        t0 = time.perf_counter()
        self.solves += 1
        try:
            self.cvx.solve(solver=self.solver, **self.solver_options)
        except cp.error.SolverError as exc:
            return None, {"ok": False, "status": Status.SOLVER_ERROR, "solver_status": "SolverError",
                          "message": f"{self.solver} failed: {exc}", "time": time.perf_counter() - t0}
        st = self.cvx.status
        info = {"solver_status": st, "time": time.perf_counter() - t0,
                "objective_squared": float(self.cvx.value + self.const) if self.cvx.value is not None else None}
        if st == cp.OPTIMAL:
            return self.q_of(self.eta.value), {**info, "ok": True, "status": Status.OPTIMAL}
        if st == cp.OPTIMAL_INACCURATE:
            Q = self.q_of(self.eta.value) if self.eta.value is not None else None
            return Q, {**info, "ok": False, "status": Status.INACCURATE,
                       "message": f"{self.solver} stopped with status {st!r}: not a design"}
        t = self.problem.dc_target
        if st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) and self.interpolation is not None:
            return None, {**info, "ok": False, "status": Status.INFEASIBLE,
                          "message": "no Q of this basis meets the slow-mode condition Q(p) = Q_min(p) at the loop's "
                                     "slowest pole" + ("" if t is None else f" and the DC condition Q(0) = {t:.6g}")
                                     + " together with the bound on ‖RQ‖ and the noise bound (the convex program is "
                                     "infeasible); a higher order may"}
        if st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) and t is not None and t != 0.0:
            # with a non-zero DC condition Q = 0 is not in the set: the basis may hold no Q that
            # meets Q(0) = q₀ and the bounds together
            return None, {**info, "ok": False, "status": Status.INFEASIBLE,
                          "message": f"no Q of this basis meets the DC condition Q(0) = {t:.6g} together with the bound on "
                                     "‖RQ‖ and the noise bound (the convex program is infeasible); a higher order or "
                                     "another DC condition may"}
        return None, {**info, "ok": False, "status": Status.SOLVER_ERROR,
                      "message": f"{self.solver} returned status {st!r} although Q = 0 is feasible: a numerical failure"}


def synthesize_convex(
    problem: DesignProblem,
    order: int = 8,
    basis: str = "laguerre",
    pole: float | None = None,
    band: tuple[float, float] | None = None,
    solver: str = "CLARABEL",
    max_refinements: int = 10,
    solver_options: dict | None = None,
    slow_mode: bool = False,
) -> Design:
    """Minimize ‖W S(Q)‖₂ over Q in the span of a basis, subject to ‖R Q‖∞ ≤ bound (eq. 11–12).

    Parameters
    ----------
    problem : DesignProblem
    order : int
        Number of basis functions = states of Q. Q = θ₀ + Σ_{k≤order} θ_k φ_k (no θ₀ with
        ``problem.rolloff``); order 0 is a static gain.
    basis : {"laguerre", "poles"}
        See :mod:`qsynth.synth.basis`; Laguerre is the default.
    pole : float, optional
        Laguerre pole a [rad/s] (default :func:`default_pole`). With a DC condition
        (``problem.dc_target``) the first section's pole is :func:`dc_pole` instead. With a
        settling constraint (``problem.settle_time``) no basis pole is slower than it allows
        (:func:`qsynth.synth.modes.prototype_floor`), so every Q of the span meets it.
    band : (float, float), optional
        Pole band of the "poles" basis (default 10 ω_lo … ω_hi/10).
    solver : str
        A cvxpy conic solver (Clarabel by default).
    max_refinements : int
        Re-solves allowed by grid refinement (:func:`qsynth.synth.refine.refine`).
    slow_mode : bool
        Also require Q(p) = Q_min(p) = Y(p)/N(p) at the slowest pole p of the nominal loop (a
        pole of U⁻¹, which every Q keeps): its residue in the disturbance response
        N (Y − N Q) U⁻¹ is N(p)² (Q_min(p) − Q(p))·Res U⁻¹(p), so the slow mode leaves the
        response and it settles at the speed of the other modes (docs/deployable.md). Two
        equality rows (one for a real pole); met to the solver's tolerance, and the scaling a
        refinement may apply at its end moves it by that scaling's share
        (``steps.slow_mode_residual`` says how far).

    Returns
    -------
    Design
        Status OPTIMAL (verified), FEASIBLE (refinement limit reached, Q scaled to the bound),
        TRIVIAL (only Q ≈ 0 fits, Q = 0), INFEASIBLE (this basis cannot improve on Q = 0),
        INACCURATE or SOLVER_ERROR (see the module docstring).
    """
    started = time.perf_counter()
    if not (isinstance(order, (int, np.integer)) and order >= 0):
        raise DesignError(f"convex order = {order!r} must be a non-negative integer")
    if not (isinstance(max_refinements, (int, np.integer)) and max_refinements >= 0):
        raise DesignError(f"max_refinements = {max_refinements!r} must be a non-negative integer")
    if order == 0 and problem.rolloff:
        raise DesignError("convex order = 0 gives a static gain, which cannot be strictly proper (rolloff=True)")
    method = "convex"
    triv = trivial_message(problem)
    if triv is not None:
        return make_design(problem, zero_q(problem.Ts), method, Status.TRIVIAL, started, ConvexSteps(int(order)), triv)
    a = default_pole(problem) if pole is None else float(pole)
    B = _basis_of(problem, basis, int(order), a, band)
    problem = problem.with_extra_frequencies(guard_frequencies(problem))
    interp = slow_mode_point(problem) if slow_mode else None
    prog = ConvexProgram(problem, B, n_slots=POINTS_PER_REFINEMENT * max_refinements, solver=solver,
                         solver_options=solver_options, interpolation=None if interp is None else interp[1:])
    def solve(prob):
        return prog.solve(prob.extra_omega)

    res = refine(problem, solve, max_refinements)
    steps = ConvexSteps(int(order), B.name, float(a) if basis == "laguerre" else None, int(prog.rank), int(prog.solves),
                        str(solver), str(res.info.get("solver_status") or ""), res.record(),
                        *(() if interp is None else slow_mode_record(problem, interp, res.Q)))
    return _result(problem, res, steps, started, max_refinements, f"the {B.name} basis of order {order}")


def _result(problem: DesignProblem, res, steps: ConvexSteps, started: float, max_refinements: int,
            what: str) -> Design:
    """The Design of a refinement result (failed, at the limit, without gain, or optimal)."""
    method = "convex"
    if res.failed:
        st = res.info.get("status", Status.SOLVER_ERROR)
        Q = res.Q if (st == Status.INACCURATE and res.Q is not None) else zero_q(problem.Ts)
        return make_design(res.problem, Q, method, st, started, steps, res.info.get("message", ""))
    status, msg = Status.OPTIMAL, ""
    if not res.converged:
        status = Status.FEASIBLE
        msg = (f"refinement limit of {max_refinements} reached with ‖RQ‖∞ = {res.verified.value:.4g}; "
               f"Q scaled by {res.scale:.4g} to meet the bound")
    ng = no_gain_message(res.problem, res.Q, what)
    if ng is not None:
        return make_design(res.problem, zero_q(problem.Ts), method, Status.INFEASIBLE, started, steps, ng)
    return make_design(res.problem, res.Q, method, status, started, steps, msg)


def _basis_of(problem: DesignProblem, basis: str, order: int, a: float, band):
    """The basis of :func:`synthesize_convex`: ``basis`` of ``order`` sections with Laguerre pole
    ``a`` or pole band ``band`` (default 10 ω_lo … ω_hi/10), in the prototype's frequencies
    (``problem.axis``), no pole slower than the settling constraint allows, and with a DC
    condition a first section at the low corner of Q_min − q₀ (:func:`dc_pole`)."""
    w = problem.omega
    bnd = (10 * w[0], w[-1] / 10) if band is None else band
    ax = problem.axis
    floor = prototype_floor(problem.settle_time, problem.Ts)
    B = make_basis(basis, order, max(float(ax.warp(a)), floor),
                   tuple(max(float(v), floor) for v in ax.warp(np.asarray(bnd, float))))
    if problem.dc_target is not None and order >= 1:
        B = gobf_basis([Section(max(float(ax.warp(dc_pole(problem, a))), floor))] + list(B.sections[: order - 1]),
                       f"dc+{B.name}")
    return B
