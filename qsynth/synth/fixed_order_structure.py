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
    subject to  |R(jω_i)|² |Q(jω_i)|² / bound² ≤ 1     on the constraint grid (with guards)
                |Q(jω_i)|² / q_hf² ≤ 1                   where the problem bounds |Q| (noise bound)
                Q(0) = q₀                                DC condition (``problem.dc_target``)

The DC condition is one more constraint block (an equality on Re Q(j0); Im Q(j0) = 0 for any
real Q) with q₀ a parameter of the shared structure. Every number of the problem is a
parameter, so one structure (and one IPOPT instance) serves every problem of its shape; it is
built once per process (:func:`nlp_structure`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from qsynth.core.errors import DesignError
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


def nlp_structure(order, rolloff, n_obj, n_con, has_hf, ipopt_options, has_dc: bool = False,
               has_settle: bool = False) -> NLPStructure:
    key = (int(order), bool(rolloff), int(n_obj), int(n_con), bool(has_hf),
           tuple(sorted((k, repr(v)) for k, v in (ipopt_options or {}).items())), bool(has_dc), bool(has_settle))
    s = _STRUCTURES.pop(key, None)
    if s is None:
        s = NLPStructure(order, rolloff, n_obj, n_con, has_hf, ipopt_options or {}, has_dc, has_settle)
    _STRUCTURES[key] = s
    while len(_STRUCTURES) > _MAX_STRUCTURES:
        _STRUCTURES.pop(next(iter(_STRUCTURES)))
    return s

