"""The NLP structure of the fixed-order synthesizer: Q's coefficients as CasADi expressions.

Parameterization
----------------
Q of order n is a cascade of orthonormal sections (:mod:`qsynth.synth.basis`)

    Q(s) = d + Σ_k c_k φ_k(s)        (d = 0 with a roll-off: relative degree 1)

on ⌊n/2⌋ quadratic factors s² + e^α s + e^β and, for odd n, one real pole −e^θ. Every decision
vector is a proper Q with every pole in the open left half-plane (a₁ = e^α > 0, a₀ = e^β > 0),
and the pole set is kept where the problem is defined:

* every pole magnitude ≤ ``ω_top`` (the top of the design grid): boxes e^θ ≤ ω_top,
  e^β ≤ ω_top², e^α ≤ 2 ω_top and the one smooth constraint e^α/ω_top − e^β/ω_top² ≤ 1, which
  is exactly "both roots of s² + a₁ s + a₀ in the disc |s| ≤ ω_top" (for complex roots it
  follows from a₀ ≤ ω_top²; for real roots it is p(−ω_top) ≥ 0 with the vertex inside);
* every complex pair damped at least ``MIN_DAMPING``: a₁ ≥ 2 ζ_min √a₀, linear in (α, β);
* the real pole and every complex pair of magnitude ≥ ω_lo/10 (the boxes e^θ ≥ ω_lo/10 and
  e^β = |s|² ≥ (ω_lo/10)²). A real pair only has the product of its roots ≥ (ω_lo/10)², so its
  slower root is ≥ (ω_lo/10)²/ω_top where the ceiling holds (≥ (ω_lo/10)²/(2 ω_top) in the box).

Above ω_top nothing the problem models is valid (the grid ends there), so a pole there is a
pole nobody checked; a mode with ζ < ζ_min is a resonance of the compensator itself.

The NLP (paper eq. 11–12 on the grid)
-------------------------------------
    minimize    Σ_k |a_k − b_k Q(jω_k)|² / J_s²
    subject to  c_i² |Q(jω_i)|² ≤ 1,  c_i = max(|R(jω_i)|/bound, h_i/q_hf)   on the constraint grid
                Q(0) = q₀                                DC condition (``problem.dc_target``)

with h_i = 1 where the problem bounds |Q| (the noise bound) and 0 elsewhere: the robust-stability
row |R Q| ≤ bound and the noise row |Q| ≤ q_hf of one frequency are both a bound on |Q(jω_i)|, so
the tighter of the two is the same feasible set in one row. (Two rows per frequency, half of
them 0 ≤ 1 below the noise corner, doubled IPOPT's work per iteration, which grows with the
number of rows: 5.0 against 2.7 ms per iteration at order 3 on the robot's joint 3.)

The DC condition is one more constraint block (an equality on Re Q(j0); Im Q(j0) = 0 for any
real Q) with q₀ a parameter of the shared structure. Every number of the problem is a
parameter, so one structure (and one IPOPT instance) serves every problem of its shape; it is
built once per process (:func:`nlp_structure`). The terms of one frequency (an objective term, the
constraint rows of a constraint frequency) are small SX functions with their own derivatives,
mapped over the grid; nlpsol gets the gradient, the Jacobian and the Hessian of the Lagrangian
assembled from them, so building does not grow with the expanded graph of the whole grid. The
Hessian of one frequency is α (∇q_r∇q_rᵀ + ∇q_i∇q_iᵀ) + u_r ∇²q_r + u_i ∇²q_i (q = Q(jω)), linear in
(α, u): an objective point and the constraint point at the same ω (the constraint grid holds the
objective's) are one evaluation. The per-frequency derivative functions are compiled to C
(:mod:`qsynth.synth.compiled_points`) when a C compiler is at hand.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from qsynth.core.errors import DesignError
from qsynth.synth.compiled_points import compiled
from qsynth.synth.modes import prototype_floor

__all__ = ["NLPStructure", "nlp_structure", "settle_shift", "IPOPT_DEFAULTS", "ITER_CHUNK", "MIN_DAMPING"]

#: IPOPT options used unless ``ipopt_options`` overrides them. ``mu_init`` is small because
#: every start is strictly feasible and near a good point (:mod:`qsynth.synth.fixed_order_nlp`);
#: the Hessian is CasADi's exact one.
IPOPT_DEFAULTS = {"print_level": 0, "sb": "yes", "tol": 1e-8, "acceptable_tol": 1e-6,
                  "acceptable_iter": 10, "mu_init": 1e-4, "bound_push": 1e-8, "bound_frac": 1e-8}
#: IPOPT iterations of one chunk: the screening pass over all starts runs one chunk per start.
ITER_CHUNK = 25
#: Smallest damping ratio of a complex pole pair of Q.
MIN_DAMPING = 0.05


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


class NLPStructure:
    """The CasADi NLP of one shape (order, roll-off, grid sizes, |Q| bound or not): every number
    of the problem enters as a parameter, so one IPOPT instance serves every problem of that
    shape (built once per process: building is the expensive part of a small solve).

    Parameter vector: objective (ω, Re a, Im a, Re b, Im b) on ``n_obj`` points; constraint
    (ω, c) on ``n_con`` points (c = max(|R|/bound, hf flag/q_hf), module docstring; spare
    refinement slots have zeros); the objective scale J_s and the pole ceiling ω_top.
    """

    def __init__(self, order: int, rolloff: bool, n_obj: int, n_con: int, ipopt_options: dict,
                 has_dc: bool = False, has_settle: bool = False, pairs=None, slow_rows: int = 0):
        if slow_rows not in (0, 1, 2):
            raise DesignError(f"slow_rows = {slow_rows!r} must be 0, 1 (a real point) or 2 (a complex one)")
        self.slow_rows = int(slow_rows)
        self.pairs = tuple(int(c) for c in pairs) if pairs is not None else (-1,) * int(n_obj)
        self.has_dc = bool(has_dc)
        self.has_settle = bool(has_settle)
        self.n = int(order)
        self.rolloff = bool(rolloff)
        self.nq, self.nr = self.n // 2, self.n % 2
        self.n_log = 2 * self.nq + self.nr
        self.nx = self.n_log + self.n + (0 if self.rolloff else 1)
        self.n_obj, self.n_con = int(n_obj), int(n_con)
        self.np = (5 * self.n_obj + 2 * self.n_con + 2 + (1 if self.has_dc else 0) + (1 if self.has_settle else 0)
                   + (5 if self.slow_rows else 0))
        x, p, f, g_amp, js, top, q_dc = self._mapped()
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
        if self.slow_rows:  # (Q(s_p) − q_p)/|q_p| = 0 at the slow-mode point (Re; Im too when complex)
            sp = p[self.np - 5: self.np]  # s_p (re, im), q_p (re, im), 1/|q_p|: IPOPT's tolerance is absolute
            qr, qi = self.q_expr_at(x, sp[0], sp[1])
            g_dc += [(qr - sp[2]) * sp[4], (qi - sp[3]) * sp[4]][: self.slow_rows]
        g_small = ca.vertcat(*g_lin, *g_top, *g_box, *g_dc)
        g = ca.vertcat(g_amp, g_small)
        self.ng = int(g.shape[0])
        nd, nb = len(g_dc), len(g_box)
        self.lbg = np.concatenate([np.full(self.n_amp, -np.inf), np.zeros(self.nq), np.full(self.nq, -np.inf),
                                   np.full(nb, -np.inf), np.zeros(nd)])
        self.ubg = np.concatenate([np.ones(self.n_amp), np.full(self.nq, np.inf), np.ones(self.nq), np.ones(nb),
                                   np.zeros(nd)])

        opts = {**IPOPT_DEFAULTS, **(ipopt_options or {}), "max_iter": ITER_CHUNK}
        #: nlpsol's ``grad_f``, ``jac_g`` and ``hess_lag`` (:meth:`_mapped_derivatives`)
        self.derivatives = self._mapped_derivatives(g_small)
        # f and g are compiled functions CasADi cannot differentiate: no multipliers of p (nothing
        # here reads them), so nlpsol builds no gradient of its own
        sopts = {"print_time": False, "error_on_fail": False, "calc_lam_p": False, "no_nlp_grad": True,
                 "ipopt": opts, **self.derivatives}
        self.solver = ca.nlpsol("fixed_order", "ipopt", {"x": x, "f": f, "g": g, "p": p}, sopts)
        self._nlp, self._sopts = {"x": x, "f": f, "g": g, "p": p}, sopts
        self._runs = {ITER_CHUNK: self.solver}
        self.objective = ca.Function("J", [x, p], [f])
        #: (f, g) of (x, p) as CasADi's own graph: what the assembled derivatives are checked against
        self.functions = ca.Function("fg", [x, p], [self._reference[0], ca.vertcat(self._reference[1], g_small)])

    def solver_for(self, max_iter: int):
        """The same NLP's IPOPT with ``max_iter`` iterations in one run (built on first use, about
        2 ms; :data:`~qsynth.synth.fixed_order_nlp.RUN_ITER` says which runs a full solve uses)."""
        m = int(max_iter)
        if m not in self._runs:
            opts = {**self._sopts, "ipopt": {**self._sopts["ipopt"], "max_iter": m}}
            self._runs[m] = ca.nlpsol(f"fixed_order_{m}", "ipopt", self._nlp, opts)
        return self._runs[m]

    def _point_functions(self):
        """Per-frequency SX functions of (x, point parameters, σ): the objective term and the
        constraint rows of one frequency, each with its derivatives (small graphs, built fast).
        They depend on the order, the roll-off and the settling shift only, so structures of
        other grid sizes share them (:data:`_POINTS`)."""
        key = (self.n, self.rolloff, self.has_settle)
        if key not in _POINTS:
            _POINTS[key] = self._build_point_functions()
        return _POINTS[key]

    def _build_point_functions(self):
        xs = ca.SX.sym("x", self.nx)
        ss = ca.SX.sym("s", 1 if self.has_settle else 0)
        self._sigma = ss[0] if self.has_settle else None
        po = ca.SX.sym("po", 5)
        qr, qi = self.q_expr(xs, po[0])
        rr, ri = po[1] - (po[3] * qr - po[4] * qi), po[2] - (po[3] * qi + po[4] * qr)
        fk = rr * rr + ri * ri
        pc = ca.SX.sym("pc", 2)
        cr, ci = self.q_expr(xs, pc[0])
        gk = (pc[1] * cr) ** 2 + (pc[1] * ci) ** 2
        lk, lf = ca.SX.sym("l", 1), ca.SX.sym("lf")
        # ∇²|a − bq|² = 2|b|² (∇q_r∇q_rᵀ + ∇q_i∇q_iᵀ) + 2 (u_r ∇²q_r + u_i ∇²q_i), u from the residual;
        # λ |c q|² = κ |q|² with κ = λ c²: ∇² = 2κ (∇q_r∇q_rᵀ + ∇q_i∇q_iᵀ + q_r ∇²q_r + q_i ∇²q_i)
        ws = ca.SX.sym("w")
        curv = self._curvature(xs, ws, ss)
        ur, ui = -(rr * po[3] + ri * po[4]), rr * po[4] - ri * po[3]
        kap = lk[0] * pc[1] ** 2
        self._sigma = None
        cse = {"cse": True}  # common subexpressions of the small graphs, once
        fns = dict(
            f=ca.Function("f_pt", [xs, po, ss], [fk], cse),
            grad_f=ca.Function("grad_f_pt", [xs, po, ss], [ca.gradient(fk, xs)], cse),
            hess_f=ca.Function("hess_f_pt", [xs, po, ss], [2 * curv(xs, po[0], ss, po[3] ** 2 + po[4] ** 2, ur, ui)], cse),
            g=ca.Function("g_pt", [xs, pc, ss], [gk], cse),
            jac_g=ca.Function("jac_g_pt", [xs, pc, ss], [ca.densify(ca.jacobian(gk, xs))], cse),
            hess_g=ca.Function("hess_g_pt", [xs, pc, ss, lk], [2 * kap * curv(xs, pc[0], ss, 1.0, cr, ci)], cse),
            # an objective point and the constraint point at the same ω: H is linear in (α, u), one curvature
            hess_pair=ca.Function("hess_pair_pt", [xs, po, pc, ss, lk, lf], [2 * curv(
                xs, po[0], ss, lf * (po[3] ** 2 + po[4] ** 2) + kap, lf * ur + kap * qr, lf * ui + kap * qi)], cse),
        )
        # every term IPOPT evaluates, compiled; the SX f and g stay for the reference graph
        # (``functions``), which CasADi differentiates in the tests of the assembled derivatives
        return {**fns, "f_sx": fns["f"], "g_sx": fns["g"],
                **compiled({k: fns[k] for k in ("f", "g", "grad_f", "jac_g", "hess_f", "hess_g", "hess_pair")})}

    def _mapped(self):
        """The same NLP with the per-frequency terms as small SX functions mapped over the grid,
        and its derivatives (gradient, Jacobian, Hessian of the Lagrangian) assembled from the
        per-frequency derivatives: building costs a fraction of the expanded graph's."""
        fp = self._point_functions()
        x = ca.MX.sym("x", self.nx)
        p = ca.MX.sym("p", self.np)
        no, nc, nx = self.n_obj, self.n_con, self.nx
        P_obj = ca.reshape(p[: 5 * no], no, 5).T
        P_con = ca.reshape(p[5 * no: 5 * no + 2 * nc], nc, 2).T
        k = 5 * no + 2 * nc
        js, top = p[k], p[k + 1]
        k += 2
        q_dc = None
        if self.has_dc:
            q_dc = p[k]
            k += 1
        sig = p[k] if self.has_settle else ca.MX(0, 1)

        def mapped(name, n, *args, summed=()):
            return fp[name].map(name + "_map", "serial", n, [0, 2], list(summed))(*args)

        s2 = 1 / (js * js)
        f = ca.sum2(mapped("f", no, x, P_obj, sig)) * s2
        grad_f = mapped("grad_f", no, x, P_obj, sig, summed=[0]) * s2
        G = mapped("g", nc, x, P_con, sig)
        m = G.shape[0]
        g_amp = ca.vec(G.T)
        # the same f and rows from the SX functions: the graph CasADi differentiates (``functions``)
        self._reference = (ca.sum2(mapped("f_sx", no, x, P_obj, sig)) * s2, ca.vec(mapped("g_sx", nc, x, P_con, sig).T))
        J = mapped("jac_g", nc, x, P_con, sig)  # m × (nx·nc): the row blocks of the points side by side
        jac_amp = ca.vertcat(*[ca.reshape(J[j, :], nx, nc).T for j in range(m)])
        self._mapped_parts = dict(x=x, p=p, f=f, grad_f=grad_f, g_amp=g_amp, jac_amp=jac_amp, fp=fp, P_obj=P_obj,
                                  P_con=P_con, sig=sig, m=m, s2=s2)
        self._sigma = sig if self.has_settle else None
        return x, p, f, g_amp, js, top, q_dc

    def _mapped_derivatives(self, g_small) -> dict:
        """nlpsol's ``grad_f``, ``jac_g`` and ``hess_lag`` of the mapped NLP (``g_small``: the
        constraints after the per-frequency rows, in x only, differentiated as they are)."""
        d = self._mapped_parts
        x, p = d["x"], d["p"]
        nc, m, na = self.n_con, d["m"], self.n_amp
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        Lk = ca.reshape(lam_g[:na], nc, m).T
        H = self._hessian_sum(d, x, lam_f * d["s2"], Lk)
        if g_small.shape[0]:
            H = H + ca.triu(ca.hessian(ca.dot(lam_g[na:], g_small), x)[0])
        g = ca.vertcat(d["g_amp"], g_small)
        jac = ca.vertcat(d["jac_amp"], ca.jacobian(g_small, x)) if g_small.shape[0] else d["jac_amp"]
        return {"grad_f": ca.Function("grad_f", [x, p], [d["f"], d["grad_f"]]),
                "jac_g": ca.Function("jac_g", [x, p], [g, jac]),
                "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [ca.triu(H)])}

    def _hessian_sum(self, d, x, lf, Lk):
        """Σ of the per-frequency Hessians (upper triangles): one curvature per objective point and
        its constraint point at the same ω (``self.pairs``), one per point left over."""
        fp, sig = d["fp"], d["sig"]
        ko = [k for k, c in enumerate(self.pairs) if c >= 0]
        kc = [self.pairs[k] for k in ko]
        ro = [k for k, c in enumerate(self.pairs) if c < 0]
        rc = sorted(set(range(self.n_con)) - set(kc))
        parts = []
        if ko:
            parts.append(fp["hess_pair"].map("hess_pair_map", "serial", len(ko), [0, 3, 5], [0])(
                x, d["P_obj"][:, ko], d["P_con"][:, kc], sig, Lk[:, kc], lf))
        if ro:
            parts.append(lf * fp["hess_f"].map("hess_f_map", "serial", len(ro), [0, 2], [0])(x, d["P_obj"][:, ro], sig))
        if rc:
            parts.append(fp["hess_g"].map("hess_g_map", "serial", len(rc), [0, 2], [0])(
                x, d["P_con"][:, rc], sig, Lk[:, rc]))
        return sum(parts[1:], parts[0])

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

    def q_basis(self, x, w) -> list:
        """(Re, Im) of the column of every numerator variable at ω (a CasADi vector): Q(jω) =
        Σ_k x[n_log + k] (Re + j Im)_k, with the sections of basis.py; the poles are the head of x."""
        w2 = w * w
        chr_, chi = 1.0, 0.0  # all-pass chain
        cols = []
        for j in range(self.nq):
            a1, a0 = self.quadratic(x, j)
            dr, di = a0 - w2, a1 * w  # den(jω)
            m = dr * dr + di * di
            ir, ii = dr / m, -di / m  # 1/den
            # φ_a = √(2a1) jω/den, φ_b = √(2a1a0)/den (times the chain)
            # scaled by σ_a = √(a1/2), σ_b = √(a0/(2a1)): a1 jω/den (unit peak), a0/den (unit DC)
            cols.append(_cmul(chr_, chi, *_cmul(0.0, a1 * w, ir, ii)))
            cols.append(_cmul(chr_, chi, a0 * ir, a0 * ii))
            apr, api = (dr * dr - di * di) / m, -2 * dr * di / m  # conj(den)/den
            chr_, chi = _cmul(chr_, chi, apr, api)
        for j in range(self.nr):
            pp = self.real_pole(x, j)
            m = pp * pp + w2
            gr, gi = pp * pp / m, -pp * w / m  # p/(jω + p) = σ √(2p)/(jω + p), σ = √(p/2)
            cols.append(_cmul(chr_, chi, gr, gi))
            chr_, chi = _cmul(chr_, chi, (w2 - pp * pp) / m, 2 * pp * w / m)
        if not self.rolloff:
            cols.append((1.0, 0.0))
        return cols

    def q_expr(self, x, w):
        """(Re Q(jω), Im Q(jω)) for a CasADi vector ω."""
        qr, qi = 0.0, 0.0
        for k, (cr, ci) in enumerate(self.q_basis(x, w), start=self.n_log):
            qr, qi = qr + x[k] * cr, qi + x[k] * ci
        return qr, qi

    def q_basis_at(self, x, sr, si) -> list:
        """(Re, Im) of every numerator column at the complex point s = sr + j si: the sections of
        :meth:`q_basis` written for any s (a1 s/den, a0/den, the all-pass den(−s)/den(s); p/(s + p)
        and (s − p)/(s + p)); at s = jω the same values as :meth:`q_basis`."""
        s2r, s2i = sr * sr - si * si, 2 * sr * si
        chr_, chi = 1.0, 0.0
        cols = []
        for j in range(self.nq):
            a1, a0 = self.quadratic(x, j)
            dr, di = s2r + a1 * sr + a0, s2i + a1 * si  # den(s)
            m = dr * dr + di * di
            ir, ii = dr / m, -di / m
            cols.append(_cmul(chr_, chi, *_cmul(a1 * sr, a1 * si, ir, ii)))
            cols.append(_cmul(chr_, chi, a0 * ir, a0 * ii))
            chr_, chi = _cmul(chr_, chi, *_cmul(s2r - a1 * sr + a0, s2i - a1 * si, ir, ii))
        for j in range(self.nr):
            pp = self.real_pole(x, j)
            dr, di = sr + pp, si
            m = dr * dr + di * di
            ir, ii = dr / m, -di / m
            cols.append(_cmul(chr_, chi, pp * ir, pp * ii))
            chr_, chi = _cmul(chr_, chi, *_cmul(sr - pp, si, ir, ii))
        if not self.rolloff:
            cols.append((1.0, 0.0))
        return cols

    def q_expr_at(self, x, sr, si):
        """(Re Q(s), Im Q(s)) at the complex point s = sr + j si."""
        qr, qi = 0.0, 0.0
        for k, (cr, ci) in enumerate(self.q_basis_at(x, sr, si), start=self.n_log):
            qr, qi = qr + x[k] * cr, qi + x[k] * ci
        return qr, qi

    def _curvature(self, xs, w, ss) -> ca.Function:
        """H(x, ω, σ, α, u_r, u_i) = α (∇q_r ∇q_rᵀ + ∇q_i ∇q_iᵀ) + u_r ∇²q_r + u_i ∇²q_i at one
        frequency (q = Q(jω)). Every per-frequency Hessian is of this form; Q is linear in the
        numerator, so ∇²q has only the pole–pole and pole–numerator blocks, built as such."""
        nl = self.n_log
        cols = self.q_basis(xs, w)
        Pr, Pi = ca.vertcat(*[c[0] for c in cols]), ca.vertcat(*[c[1] for c in cols])
        c = xs[nl:]
        Jq = ca.jacobian(ca.vertcat(ca.dot(Pr, c), ca.dot(Pi, c)), xs)
        al, ur, ui = ca.SX.sym("al"), ca.SX.sym("ur"), ca.SX.sym("ui")
        psi = ur * Pr + ui * Pi
        th = xs[:nl]
        H_tc = ca.jacobian(psi, th).T
        H_tt = ca.hessian(ca.dot(psi, c), th)[0]
        H_s = ca.vertcat(ca.horzcat(H_tt, H_tc), ca.horzcat(H_tc.T, ca.SX(c.shape[0], c.shape[0])))
        # the upper triangle only (what IPOPT reads): the lower one is never computed
        return ca.Function("curvature", [xs, w, ss, al, ur, ui], [ca.triu(ca.densify(al * ca.mtimes(Jq.T, Jq) + H_s))])


#: Per-frequency functions by (order, roll-off, settling shift), built once per process: every
#: structure of that kind, whatever its grid sizes, maps the same ones (building them and loading
#: their compiled C was two thirds of building a structure).
_POINTS: dict = {}

#: Built NLP structures, most recently used last (building costs ~0.1 s; solving ~10 ms).
_STRUCTURES: dict = {}
_MAX_STRUCTURES = 24


def nlp_structure(order, rolloff, n_obj, n_con, ipopt_options, has_dc: bool = False,
                  has_settle: bool = False, pairs=None, slow_rows: int = 0) -> NLPStructure:
    """The structure of this shape (built on first use). ``pairs[k]``: the constraint point at the
    ω of objective point k, or −1 (their Hessians are then evaluated together); ``slow_rows``: the
    equality rows of the slow-mode condition (0, 1 at a real point, 2 at a complex one)."""
    pairs = tuple(int(c) for c in pairs) if pairs is not None else None
    key = (int(order), bool(rolloff), int(n_obj), int(n_con),
           tuple(sorted((k, repr(v)) for k, v in (ipopt_options or {}).items())), bool(has_dc), bool(has_settle), pairs,
           int(slow_rows))
    s = _STRUCTURES.pop(key, None)
    if s is None:
        s = NLPStructure(order, rolloff, n_obj, n_con, ipopt_options or {}, has_dc, has_settle, pairs, int(slow_rows))
    _STRUCTURES[key] = s
    while len(_STRUCTURES) > _MAX_STRUCTURES:
        _STRUCTURES.pop(next(iter(_STRUCTURES)))
    return s

