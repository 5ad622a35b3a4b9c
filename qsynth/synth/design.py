"""The result every synthesizer returns: Q with its proof."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control as ct
import numpy as np

from qsynth.core.errors import DataError, DesignError, ImproperError, UnstableError
from qsynth.core.lti import (
    freqresp,
    is_stable,
    minreal,
    relative_degree,
    require_finite,
    zpk_string,
)
from qsynth.models.deviation_model import ModelCheck
from qsynth.synth.certificate import certify
from qsynth.synth.problem import (
    DesignProblem,
    RSNorm,
    dc_gain,
    disturbance_sensitivity,
    noise_gain,
)
from qsynth.synth.records import GivenSteps
from qsynth.synth.status import Status

__all__ = ['NOISE_TS', 'DC_TOL', 'HF_NOTE_TOL', 'DC_ROUNDING', 'check_q', 'Design', 'make_design']


#: Sampling period at which every Design reports |u/q| at 0.5 × Nyquist (the paper's 400 µs,
#: :data:`qsynth.core.presets.TS`) [s].
NOISE_TS = 400e-6


#: |Q(0) − target| allowed by the DC condition, relative to max(1, |target|): rounding only,
#: because :meth:`DesignProblem.impose_dc` sets the DC gain exactly.
DC_TOL = 1e-9


#: |Q| above the noise bound by more than this (relative; solver tolerances stay below) is noted
#: in the Design's message. The noise bound is a design target, not part of the certificate.
HF_NOTE_TOL = 1e-3


#: A DC residual below this (relative) is rounding, removed exactly by ``impose_dc``.
DC_ROUNDING = 1e-6


def check_q(Q, name: str = "Q") -> ct.StateSpace:
    """Q as state space, or a named error if it is not stable and proper (Q ∈ RH∞)."""
    if isinstance(Q, ct.TransferFunction):
        rd = relative_degree(Q)
        if rd < 0:
            raise ImproperError(f"{name} has relative degree {rd}; it must be proper (Q in RH∞)")
    if Q is None or isinstance(Q, (str, bytes)):
        raise DataError(f"{name} must be a control.StateSpace, TransferFunction or number, got {Q!r}")
    Qs = require_finite(Q, name)
    if Qs.nstates and not is_stable(Qs):
        p = np.linalg.eigvals(Qs.A)
        worst = p[np.argmax(p.real)]
        raise UnstableError(f"{name} has a pole at {worst:.6g}; it must be stable (Q in RH∞)")
    return Qs


@dataclass(frozen=True, eq=False)
class Design:
    """A designed free parameter Q and what proves it.

    Attributes
    ----------
    method : str
    Q : control.StateSpace
        Stable, proper (strictly proper where a roll-off was asked).
    order : int
        McMillan degree of Q (minimal realization).
    objective : float
        The problem's objective J(Q), exact (Gramians; ‖W S(Q)‖₂ by default, see
        ``objective_name``); ``objective_grid`` is the same on the design grid.
    rs_norm : float
        Verified ‖R Q‖∞: exact when ``rs_exact``, else on R's data 10× denser.
    rs_norm_grid : float
        ‖R Q‖∞ on the constraint grid the synthesizer used.
    bound : float
        1 − margin.
    status : str
        One of :class:`Status`.
    solve_time : float
        Wall time of the synthesis [s].
    steps : record
        What the synthesizer did, a frozen record with fixed fields (:mod:`qsynth.synth.records`:
        ``PaperSteps``, ``ConvexSteps``, ``FixedOrderSteps``, ``GivenSteps``).
    objective_name : str
        What ``objective`` measures (:attr:`DesignProblem.objective_name`).
    output_norm, disturbance_norm : float
        Exact ‖W S‖₂ and ‖W_d P S‖₂ of Q, whatever the objective.
    q_dc : float
        Q(0) = −C A⁻¹ B + D.
    dc_mode : str
        The DC condition of the problem ("zero", "observer", "free").
    dc_disturbance_gain : float
        |P S(0)| = |N(0)(Y(0) − N(0) Q(0))/U(0)|, the steady angle per unit constant torque
        disturbance (0: integral action).
    noise_gain : float
        |u/q| = |C_Q| = |(X + D Q)/(Y − N Q)| at ω = 0.5 π/Ts, Ts = :data:`NOISE_TS`.
    noise_gain_nominal : float
        The same for Q = 0 (the nominal controller, e.g. the PID).
    q_hf_bound : float or None
        The bound on |Q| the problem imposed above ``q_hf_frequency`` (None: none).
    certificate : Certificate
        What the robust-stability claim proves against what (:mod:`qsynth.synth.certificate`):
        every model with its norm by each route, the roll-off and DC statements, accepted or not.
    """

    method: str
    Q: ct.StateSpace
    order: int
    objective: float
    objective_grid: float
    rs_norm: float
    rs_norm_grid: float
    rs_peak_frequency: float
    rs_exact: bool
    bound: float
    status: str
    solve_time: float
    weight_band: str
    steps: object = field(default_factory=GivenSteps)
    message: str = ""
    objective_name: str = "output: ‖W S‖₂"
    output_norm: float = float("nan")
    disturbance_norm: float = float("nan")
    q_dc: float = float("nan")
    dc_mode: str = "free"
    dc_disturbance_gain: float = float("nan")
    noise_gain: float = float("nan")
    noise_gain_nominal: float = float("nan")
    q_hf_bound: float | None = None
    q_hf_frequency: float | None = None
    certificate: object = None

    @property
    def accepted(self) -> bool:
        """A usable design: an accepted status, the verified constraint holding and, where
        there is one, an accepted :attr:`certificate` (every model, every route)."""
        ok = self.status in Status.ACCEPTED and self.rs_norm <= self.bound * (1 + 1e-9)
        return ok and (self.certificate is None or self.certificate.accepted)

    @property
    def zpk(self) -> str:
        return zpk_string(self.Q)

    def summary(self) -> str:
        how = "exact" if self.rs_exact else "dense grid"
        name = self.objective_name.split(":", 1)[-1].strip()
        return (
            f"{self.method:<14} order {self.order:>3}  {name} = {self.objective:.6g}  "
            f"‖RQ‖∞ = {self.rs_norm:.4f} ({how}, bound {self.bound:.3g})  {self.status}  {self.solve_time:.3g} s  "
            f"|PS(0)| = {self.dc_disturbance_gain:.3g}  |u/q|(½ Nyquist) = {self.noise_gain:.4g} "
            f"(nominal {self.noise_gain_nominal:.4g})"
        )


def _on_time_base(Q: ct.StateSpace, Ts) -> ct.StateSpace:
    """Q on the problem's time base: a static gain takes it; a dynamic Q must already have it."""
    q_ts = Q.dt if (Q.dt not in (0, None) and Q.dt is not True) else None
    if Q.nstates == 0:
        return ct.ss([], [], [], Q.D, 0 if Ts is None else Ts)
    if q_ts != Ts:
        q_txt = "continuous" if q_ts is None else f"discrete with dt = {q_ts:g} s"
        p_txt = "continuous" if Ts is None else f"discrete with Ts = {Ts:g} s"
        raise DesignError(f"Q is {q_txt} but the problem is {p_txt}; Q must have the problem's time base")
    return Q


def make_design(problem: DesignProblem, Q, method: str, status: str, started: float, steps=None, message: str = "") -> Design:
    """Evaluate ``Q`` on ``problem`` and wrap it as a :class:`Design` (``started`` = perf_counter at start)."""
    Qs = _on_time_base(check_q(Q), problem.Ts)
    Qm = minreal(Qs, tol=1e-9) if Qs.nstates else Qs
    target = problem.dc_target
    if target is not None and abs(dc_gain(Qm) - target) <= DC_ROUNDING * max(1.0, abs(target)):
        Qm = problem.impose_dc(Qm)  # the minimal realization moved Q(0) by rounding (~1e-11): remove it
    single = len(problem.models) == 1 and problem.models[0].data is None
    checks = None if single else problem.model_checks(Qm)
    if single:
        rs = problem.rs_verified(Qm)
    else:
        worst = max(checks, key=lambda c: c.norm)
        rs = RSNorm(worst.norm, worst.peak_frequency, problem.rs_exact, problem.rs_grid(Qm))
    elapsed = time.perf_counter() - started
    if status in Status.ACCEPTED and not rs.value <= problem.bound * (1 + 1e-9):
        message = (message + "; " if message else "") + (
            f"verified ‖RQ‖∞ = {rs.value:.4f} exceeds the bound {problem.bound:.4f}"
        )
        status = Status.VIOLATED
    f = problem.factors
    q0 = dc_gain(Qm)
    if (status in Status.ACCEPTED and status != Status.TRIVIAL and target is not None
            and not abs(q0 - target) <= DC_TOL * max(1.0, abs(target))):
        message = (message + "; " if message else "") + (
            f"Q(0) = {q0:.6g} breaks the DC condition dc = {problem.dc_mode!r} (Q(0) = {target:.6g})")
        status = Status.VIOLATED
    objective = problem.objective_exact(Qm)
    if status in Status.ACCEPTED and not np.isfinite(objective):
        message = (message + "; " if message else "") + (
            f"the objective {problem.objective_name} of this Q evaluates to {objective} (a numerical failure of "
            "its Gramian): not a design")
        status = Status.SOLVER_ERROR
    wn = 0.5 * np.pi / NOISE_TS
    if problem.q_hf_bound is not None and status in Status.ACCEPTED:
        wc = problem.constraint_omega
        m = problem.hf_mask(wc)
        peak = float(np.max(np.abs(freqresp(Qm, wc[m])))) if m.any() else 0.0
        if peak > problem.q_hf_bound * (1 + HF_NOTE_TOL):
            why = " (the paper's algorithm does not enforce it)" if method == "paper" else ""
            message = (message + "; " if message else "") + (
                f"|Q| reaches {peak:.3g} above {problem.q_hf_frequency:.4g} rad/s, {peak / problem.q_hf_bound:.3g}× the "
                f"noise bound {problem.q_hf_bound:.3g}{why}")
    noise = float(noise_gain(f, Qm, [wn])[0])
    noise0 = float(noise_gain(f, 0.0, [wn])[0])
    ps0 = abs(dc_gain(disturbance_sensitivity(f, Qm)))
    if checks is None:  # one rational model: the Hamiltonian value just computed is its check
        m = problem.models[0]
        checks = (ModelCheck(label=m.label, kind="rational", order=m.order, norm=rs.value, peak_frequency=rs.peak_frequency,
                             exact=rs.value, exact_peak=rs.peak_frequency, holds=bool(rs.value <= problem.bound * (1 + 1e-9))),)
    cert = certify(problem, Qm, status, Status.ACCEPTED, checks, noise, noise0, q0, ps0)
    return Design(
        method=method,
        Q=Qm,
        order=int(Qm.nstates),
        objective=objective,
        objective_grid=problem.objective_grid(Qm),
        rs_norm=rs.value,
        rs_norm_grid=rs.grid_value,
        rs_peak_frequency=rs.peak_frequency,
        rs_exact=rs.exact,
        bound=problem.bound,
        status=status,
        solve_time=elapsed,
        weight_band=problem.band,
        steps=GivenSteps() if steps is None else steps,
        message=message,
        objective_name=problem.objective_name,
        output_norm=problem.output_norm(Qm),
        disturbance_norm=problem.disturbance_norm(Qm),
        q_dc=q0,
        dc_mode=problem.dc_mode,
        dc_disturbance_gain=ps0,
        noise_gain=noise,
        noise_gain_nominal=noise0,
        q_hf_bound=problem.q_hf_bound,
        q_hf_frequency=problem.q_hf_frequency,
        certificate=cert,
    )
