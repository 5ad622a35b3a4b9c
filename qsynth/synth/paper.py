"""The paper's simple algorithm (section 4, steps 2a–2e).

    (2a) Q_min = Y N⁻¹                       makes Y − N Q = 0, i.e. S = 0; improper
    (2b) check ‖R Q_min Q_filter‖∞ ≤ bound (exact; the paper's band check of the improper
         Q_min alone, max_{ω ≤ ω_c} |R Q_min|, is recorded as ``rs_qmin_band``)
    (2c) if violated, lower the gain:  g = bound / ‖R Q_min Q_filter‖∞   (closed form)
    (2d) Q_filter = 1/(s/ω_c + 1) · Π_k 1/(s/p_k + 1), order chosen so Q is strictly proper
    (2e) Q = g Q_min Q_filter, verified again by :func:`make_design`

The extra poles p_k (the filter order beyond the first) default to the fast real zeros of
Q_min (those above the corner) — for the PID factorization those are 1/τ and 1/τ_d, so the filter
cancels them and Q keeps the low order of the paper's Q3 — and to multiples of 10 ω_c where
Q_min has too few such zeros.

The default corner (``cutoff=None``) is the highest ω_c for which g = 1 keeps
‖R Q‖∞ ≤ bound and, where the problem bounds |Q| above a noise corner, sup |Q| there within that
bound (``noise_bound=True``: step 2d's filter cuts the high-frequency gain). When no corner in the
search band does (the condition already fails at low frequency), step 2c is needed and the
corner is the one that, with its closed-form gain, gives the smallest objective on the grid.

Integral action (the problem's DC condition, :attr:`DesignProblem.dc_target`): with Ki > 0,
Y = 1/C_PID has a zero at s = 0, so Q_min = Y N⁻¹ has one too and Q = g Q_min Q_filter has
Q(0) = 0 whatever g and ω_c: the DOB leaves the PID's integral action alone, no DC-blocking
factor is needed. With Ki = 0 and ``dc="observer"``, Q(0) = g Q_min(0), which is the DOB's
integral action when step 2c keeps g = 1; a lowered gain g < 1 breaks it, and the Design then
says so (status VIOLATED). In both cases the rounding left in Q(0) by the minimal realization
(≤ 1e-6 relative) is removed by :meth:`DesignProblem.impose_dc`.
"""

from __future__ import annotations

import time

import control as ct
import numpy as np
from scipy.optimize import brentq

from qsynth.core.errors import DesignError
from qsynth.core.lti import freqresp, relative_degree
from qsynth.synth.certificate import hf_peak
from qsynth.synth.design import Design, make_design
from qsynth.synth.problem import DesignProblem
from qsynth.synth.loop_maps import dc_gain
from qsynth.synth.records import PaperSteps
from qsynth.synth.status import Status

__all__ = ["synthesize_paper", "paper_filter", "TRIVIAL_GAIN", "DC_ROUNDING"]

#: Below this gain factor of step 2c the design is reported as TRIVIAL (Q ≈ 0).
TRIVIAL_GAIN = 1e-3
#: A DC residual |Q(0) − q₀| below this (relative to max(1, |q₀|)) is rounding and is removed.
DC_ROUNDING = 1e-6
#: Most filter poles ``rolloff`` adds at the corner.
MAX_ROLLOFF = 4
#: A grid value of ‖RQ‖ this far (relative) above a bound proves the verified value is too (the grid
#: sup is a lower bound of the exact one; the margin covers rounding).
GRID_SURE = 1e-9
#: Corners scanned (log-spaced over the search band, from the top) for the highest feasible one.
CORNER_SCAN = 40
#: The default corner is found to this fraction of its bracket's width in log ω (2⁻³⁰, what 30
#: bisection steps gave).
CORNER_XTOL = 2.0 ** -30


def paper_filter(cutoff: float, extra_poles=()) -> ct.TransferFunction:
    """Q_filter = 1/(s/ω_c + 1) · Π 1/(s/p + 1) (unit DC gain)."""
    den = np.array([1.0 / cutoff, 1.0])
    for p in extra_poles:
        den = np.polymul(den, [1.0 / p, 1.0])
    return ct.tf([1.0], den)


def _extra_poles(qmin: ct.TransferFunction, cutoff: float, count: int) -> tuple[float, ...]:
    """The ``count`` fastest real left-half-plane zeros of Q_min above ``cutoff``, filled up
    with 10 ω_c, 20 ω_c, … where there are too few."""
    z = qmin.zeros()
    real = z[(np.abs(z.imag) <= 1e-9 * np.abs(z)) & (z.real < 0)].real
    fast = np.sort(np.abs(real))[::-1]
    poles = [p for p in fast[:count] if p > cutoff]
    k = 1
    while len(poles) < count:
        poles.append(10.0 * k * cutoff)
        k += 1
    return tuple(sorted(float(p) for p in poles))


def _q(qmin, gain, cutoff, extra):
    Ts = qmin.dt if (qmin.dt not in (0, None) and qmin.dt is not True) else None
    F = paper_filter(cutoff, extra) if Ts is None else paper_filter_discrete(cutoff, extra, Ts)
    Q = ct.minreal(gain * qmin * F, tol=1e-7, verbose=False)
    return Q


def paper_filter_discrete(cutoff: float, extra_poles, Ts: float) -> ct.TransferFunction:
    """Q_filter(z) = Π (1 − a)/(z − a), a = e^{−p Ts} for p = ω_c and each extra pole (unit DC
    gain, relative degree 1 per factor; p = inf gives a = 0, one sample of delay)."""
    num, den = np.array([1.0]), np.array([1.0])
    for p in (cutoff, *extra_poles):
        a = 0.0 if not np.isfinite(p) else float(np.exp(-p * Ts))
        num = np.polymul(num, [1.0 - a])
        den = np.polymul(den, [1.0, -a])
    return ct.tf(num, den, Ts)


def qmin_discrete(factors) -> ct.TransferFunction:
    """Q_min(z) = Y N⁻¹ as a (non-causal) transfer function in z, with the sampling zeros of N
    (zeros with negative real part, or on/outside the unit circle) replaced by their DC gain:
    each factor (z − z_s) of N becomes (1 − z_s). Those zeros are artefacts of the hold, near
    z = −1; inverted they would be poles of Q at or near Nyquist (a Q that rings at π/Ts, or
    an unstable one), which no low-pass filter removes. Q_min(1) is unchanged."""
    from qsynth.core.lti import zpk_tf

    Ts = factors.Ts
    # N in zeros/poles/gain form: ct.tf(N) of a factor with delay states leaves 1e-13 numerator
    # coefficients where exact zeros belong, and with them the wrong relative degree
    # (qsynth.factors.discrete.q_min_tf measured the same)
    tN, tY = zpk_tf(factors.N), ct.tf(factors.Y)
    nN, dN = np.asarray(tN.num[0][0], float), np.asarray(tN.den[0][0], float)
    nY, dY = np.asarray(tY.num[0][0], float), np.asarray(tY.den[0][0], float)
    nN = np.trim_zeros(nN, "f")
    zN = np.roots(nN) if nN.size > 1 else np.array([])
    bad = (zN.real < 0) | (np.abs(zN) >= 1.0)
    kept = np.real_if_close(np.poly(zN[~bad])) if (~bad).any() else np.array([1.0])
    gain = nN[0] * np.prod(1.0 - zN[bad]).real
    num = _exact_origin(np.polymul(nY, _exact_origin(dN)))
    den = _exact_origin(np.real(np.polymul(dY, gain * np.asarray(kept, complex))))
    return ct.minreal(ct.tf(num, den, Ts), tol=1e-9, verbose=False)


def _exact_origin(poly, rel: float = 1e-10) -> np.ndarray:
    """``poly`` (descending powers of z) with trailing coefficients below ``rel`` × its largest
    set to 0: the delay states of N put poles exactly at z = 0, which the realization-to-
    polynomial step returns as coefficients of 1e-16…1e-13; left in, they become spurious
    zeros of Q_min near the origin instead of exact delays (and the filter's extra poles,
    :func:`_extra_poles_discrete`, would miss them)."""
    p = np.array(poly, float)
    tol = rel * float(np.max(np.abs(p))) if p.size else 0.0
    k = p.size
    while k > 1 and abs(p[k - 1]) <= tol:
        k -= 1
    p[k:] = 0.0
    return p


def _extra_poles_discrete(qmin: ct.TransferFunction, cutoff: float, count: int, Ts: float) -> tuple[float, ...]:
    """As :func:`_extra_poles` in z: the fastest real zeros z ∈ [0, 1) of Q_min, as rad/s
    p = −ln(z)/Ts (z = 0, a delay of Q_min's, gives p = inf), above ``cutoff``."""
    z = np.asarray(qmin.zeros(), complex)
    real = z[(np.abs(z.imag) <= 1e-9) & (z.real >= 0) & (z.real < 1)].real
    with np.errstate(divide="ignore"):
        fast = np.sort(-np.log(real) / Ts)[::-1]
    poles = [float(p) for p in fast[:count] if p > cutoff]
    k = 1
    while len(poles) < count:
        poles.append(10.0 * k * cutoff)
        k += 1
    return tuple(sorted(poles))


class _Paper:
    """The quantities of one run of the algorithm: Q_min, the filter's order and extra poles, and
    the checks of a candidate Q = g Q_min Q_filter(ω_c)."""

    def __init__(self, problem: DesignProblem, filter_order, extra_poles, noise_bound: bool, rolloff: int = 0):
        self.problem = problem
        f = problem.factors
        self.Ts = getattr(f, "Ts", None)
        self.qmin = f.Y_over_N if self.Ts is None else qmin_discrete(f)
        need = max(1, 1 - relative_degree(self.qmin))
        self.order = need if filter_order is None else int(filter_order)
        if self.order < need:
            raise DesignError(f"filter order {self.order} is too low: Q_min has relative degree "
                              f"{relative_degree(self.qmin)}, so a strictly proper Q needs order ≥ {need}")
        self.extra_poles = extra_poles
        self.noise = bool(noise_bound) and problem.q_hf_bound is not None
        self.rolloff = int(rolloff)

    def base_extras(self, wc):
        """The filter's poles beyond the corner: given, or the fast zeros of Q_min (module docstring)."""
        if self.extra_poles is not None:
            return tuple(self.extra_poles)
        if self.Ts is not None:
            return _extra_poles_discrete(self.qmin, wc, self.order - 1, self.Ts)
        return _extra_poles(self.qmin, wc, self.order - 1)

    def extras(self, wc):
        """:meth:`base_extras` and ``rolloff`` more poles at the corner itself."""
        return tuple(sorted(self.base_extras(wc) + (float(wc),) * self.rolloff))

    def q(self, g, wc):
        return _q(self.qmin, g, wc, self.extras(wc))

    def rs(self, g, wc) -> float:
        return self.problem.rs_verified(self.q(g, wc)).value

    def hf(self, g, wc) -> float:
        """sup |Q| above the noise corner (0 when the noise bound is not asked for)."""
        return hf_peak(self.problem, self.q(g, wc))[0] if self.noise else 0.0

    def unit_gain_ok(self, wc, target: float) -> bool:
        """g = 1 meets ‖RQ‖∞ ≤ target·bound and, when asked, the noise bound (target relative)."""
        return self.excess(wc, target) <= 0.0

    def excess(self, wc, target: float) -> float:
        """How far g = 1 at the corner ``wc`` is from the bounds: max(‖RQ‖∞/(target·bound),
        sup|Q|/(target·q_hf)) − 1, ≤ 0 where both hold. Where the grid already shows ‖RQ‖ or |Q|
        above its bound, that grid ratio (a lower bound of the exact one, so of the same sign) is
        returned without the exact norm or the noise peak."""
        pb = self.problem
        q = self.q(1.0, wc)
        lim = target * pb.bound
        grid = pb.rs_grid(q) / lim  # a lower bound of the verified one: above the bound, no need to verify
        if grid > 1 + GRID_SURE:
            return grid - 1.0
        if self.noise:  # the same for the noise bound: |Q| on the grid points inside its band
            hf_grid = self._hf_grid(q) / (target * pb.q_hf_bound)
            if hf_grid > 1 + GRID_SURE:
                return hf_grid - 1.0
        v = pb.rs_verified(q).value / lim
        if v <= 1.0 and self.noise:
            v = max(v, self.hf(1.0, wc) / (target * pb.q_hf_bound))
        return v - 1.0

    def _hf_grid(self, q) -> float:
        """max |Q| on the constraint grid's points above the noise corner (``hf_mask``), to π/Ts on
        the unit circle: a lower bound of :func:`hf_peak`'s exact peak over that band."""
        pb = self.problem
        w = pb.constraint_omega
        inside = pb.hf_mask(w) & (w <= (np.inf if self.Ts is None else np.pi / self.Ts))
        return float(np.max(np.abs(freqresp(q, w[inside])))) if inside.any() else 0.0

    def gain(self, wc) -> float:
        """Step 2c in closed form: both ‖R g Q‖∞ and sup |g Q| are g times their value at g = 1."""
        pb = self.problem
        g = min(1.0, pb.bound / self.rs(1.0, wc))
        if self.noise:
            g = min(g, pb.q_hf_bound / max(self.hf(1.0, wc), 1e-300))
        return g


def _search_band(run: _Paper, search_band) -> tuple[float, float]:
    if search_band is not None:
        return search_band
    pb = run.problem
    finite = [p for p in run.base_extras(pb.omega[0]) if np.isfinite(p)] or [pb.omega[-1]]
    lo, hi = 10 * pb.omega[0], 0.5 * min(finite)
    if run.Ts is not None:
        hi = min(hi, 0.5 * np.pi / run.Ts)
    return lo, hi


def _default_cutoff(run: _Paper, search_band) -> tuple[float, str]:
    """The highest corner at which g = 1 meets the bounds (the scan of ``CORNER_SCAN`` corners from
    the top, then :func:`_highest_feasible` between the highest feasible one and the next); where
    none does, the corner whose closed-form gain gives the smallest objective on the grid."""
    lo, hi = _search_band(run, search_band)
    cands = np.logspace(np.log10(lo), np.log10(hi), CORNER_SCAN)
    target = 1 - 1e-7  # slack for the minimal realization of the final Q
    # the highest candidate that meets the bounds: scanned from the top, the first that does
    k = next((i for i in range(len(cands) - 1, -1, -1) if run.unit_gain_ok(cands[i], target)), None)
    what = "‖RQ‖∞ ≤ bound" + (" and |Q| ≤ the noise bound" if run.noise else "")
    if k is not None:
        a, b = cands[k], cands[min(k + 1, len(cands) - 1)]
        if b > a:
            a = _highest_feasible(run, a, b, target)
        if k == len(cands) - 1:
            return float(a), f"top of the search band ({hi:.4g} rad/s, half the smallest extra pole): {what} there at g = 1"
        return float(a), f"highest corner with {what} at g = 1"
    best = None
    for wc in cands:
        J = run.problem.objective_grid(run.gain(wc) * ct.ss(run.q(1.0, wc)))
        if best is None or J < best[0]:
            best = (J, wc)
    return float(best[1]), f"2c needed at every corner: corner of least objective with its gain ({what})"


def _highest_feasible(run: _Paper, a: float, b: float, target: float) -> float:
    """The highest corner found feasible in [a, b] (a feasible, b not), to ``CORNER_XTOL`` of the
    interval in log ω: Brent's method on :meth:`_Paper.excess` (a continuous margin), which needs
    about 7 exact norms where bisection to the same width needed 30. Only evaluated corners are
    returned, and only feasible ones, so the corner meets the bounds as checked."""
    best = [a]

    def margin(log_w: float) -> float:
        w = float(np.exp(log_w))
        e = run.excess(w, target)
        if e <= 0.0:
            best[0] = max(best[0], w)
            return min(e, -1e-300)  # brentq needs a strict sign: exactly on the bound is feasible
        return e

    la, lb = float(np.log(a)), float(np.log(b))
    brentq(margin, la, lb, xtol=(lb - la) * CORNER_XTOL, rtol=4 * np.finfo(float).eps, maxiter=100)
    return float(best[0])


def synthesize_paper(
    problem: DesignProblem,
    cutoff: float | None = None,
    gain: float | None = None,
    filter_order: int | None = None,
    extra_poles=None,
    search_band: tuple[float, float] | None = None,
    noise_bound: bool = True,
    rolloff: int = 0,
) -> Design:
    """Design Q by the paper's algorithm (section 4).

    Parameters
    ----------
    problem : DesignProblem
    cutoff : float, optional
        Filter corner ω_c [rad/s] (the paper: 100 rad/s in case 1, 20 rad/s in case 2).
        Default: the highest that keeps ‖R Q‖∞ ≤ bound with g = 1 (see module docstring).
    gain : float, optional
        Fix the gain factor g of step 2c (the paper's case 2: 0.954) instead of computing
        it; a fixed gain is not rescaled in 2e, and a violation is reported as such.
    filter_order : int, optional
        Default: the smallest making Q strictly proper, 1 − reldeg(Q_min).
    extra_poles : sequence of float, optional
        The filter's poles beyond the corner [rad/s] (see module docstring).
    search_band : (float, float), optional
        Band searched for the default corner (default: 10× the grid start up to half the
        smallest extra pole).
    noise_bound : bool
        Where the problem bounds |Q| above a noise corner, the default corner and the gain of
        step 2c meet that bound too (step 2d: the filter cuts the high-frequency gain). A given
        ``cutoff`` or ``gain`` is used as given, and the certificate says whether it holds.
    rolloff : int
        Filter poles added at the corner (default 0): |Q| then falls as ω^−(1+rolloff) more above
        it, so a corner can stay high while sup |Q| above the band of frequency data meets what
        the bound tolerates there against a stated |R| (``r_outside``; the default corner and the
        gain of step 2c meet every route of the check, that one included).
    """
    started = time.perf_counter()
    if cutoff is not None and not (np.isfinite(cutoff) and cutoff > 0):
        raise DesignError(f"filter cutoff = {cutoff!r} rad/s must be positive")
    if gain is not None and not (np.isfinite(gain) and gain > 0):
        raise DesignError(f"gain factor = {gain!r} must be positive")
    if isinstance(rolloff, bool) or not isinstance(rolloff, (int, np.integer)) or not 0 <= rolloff <= MAX_ROLLOFF:
        raise DesignError(f"roll-off = {rolloff!r} must be a whole number of extra filter poles in 0 … {MAX_ROLLOFF}")
    run = _Paper(problem, filter_order, extra_poles, noise_bound, rolloff)
    steps: dict = {"filter_order": run.order}
    if cutoff is None:
        cutoff, steps["cutoff_rule"] = _default_cutoff(run, search_band)
    else:
        steps["cutoff_rule"] = "given"
    return _finish(run, float(cutoff), gain, steps, started)


def _finish(run: _Paper, cutoff: float, gain, steps: dict, started: float) -> Design:
    """Steps 2b–2e at the chosen corner, and the Design."""
    problem = run.problem
    w = problem.constraint_omega
    rq_min = np.abs(problem.R_response(w) * freqresp(run.qmin, w))  # |R Q_min| on the grid (2b)
    ex = run.extras(cutoff)
    band = w <= cutoff
    steps.update(cutoff=cutoff, extra_poles=ex, rs_qmin_band=float(rq_min[band].max()) if band.any() else 0.0)
    rs1 = run.rs(1.0, cutoff)
    steps.update(rs_unit_gain=float(rs1), step_2b_ok=bool(rs1 <= problem.bound))
    if gain is None:
        # 2b/2c on Q_min·Q_filter, whose ‖R Q‖∞ is exact (Q_min alone is improper and has no
        # H∞ norm); ‖R g Q‖∞ = g ‖R Q‖∞ and sup |g Q| = g sup |Q|, so the gain is closed-form.
        g = run.gain(cutoff)
        g = 1.0 if g >= 1.0 else g * (1 - 1e-7)
        steps["gain_rule"] = "1 (2b holds)" if g == 1.0 else (
            "2c: bound / ‖R Q_min Q_filter‖∞" + (", or the noise bound / sup |Q_min Q_filter|" if run.noise else ""))
    else:
        g = float(gain)
        steps["gain_rule"] = "given"
    Q = ct.ss(_q(run.qmin, g, cutoff, ex))
    t = problem.dc_target
    if t is not None and abs(dc_gain(Q) - t) <= DC_ROUNDING * max(1.0, abs(t)):
        Q = problem.impose_dc(Q)
    steps["gain"] = float(g)
    rec = PaperSteps(**{**steps, "extra_poles": tuple(float(p) for p in ex)})
    if g < TRIVIAL_GAIN:
        return make_design(problem, ct.ss(Q), "paper", Status.TRIVIAL, started, rec,
                           f"R is so large that only Q ≈ 0 fits: the gain of Q_min had to fall to {g:.3g}")
    return make_design(problem, ct.ss(Q), "paper", Status.FEASIBLE, started, rec)
