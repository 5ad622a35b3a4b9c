"""The result every synthesizer returns: Q, its certificate, what the synthesizer did and how long
it took (:class:`Design`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control as ct
import numpy as np

from qsynth.core.errors import DataError, DesignError, ImproperError, UnstableError
from qsynth.core.lti import is_stable, minreal, relative_degree, require_finite, zpk_string
from qsynth.synth.certificate import Certificate, verify
from qsynth.synth.loop_maps import dc_gain
from qsynth.synth.records import GivenSteps
from qsynth.synth.status import Status

__all__ = ["check_q", "Design", "make_design", "DC_ROUNDING"]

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


@dataclass(frozen=True, eq=False)
class Design:
    """A designed free parameter Q and what proves it: Q, its :class:`~qsynth.synth.certificate.Certificate`,
    the synthesizer's steps and its time.

    Attributes
    ----------
    method : str
    Q : control.StateSpace
        Stable, proper (strictly proper where a roll-off was asked), minimal.
    certificate : Certificate
        Every statement about Q on the problem (robust stability on every model and route, DC,
        objective, roll-off) and whether it is accepted.
    steps : record
        What the synthesizer did, a frozen record with fixed fields (:mod:`qsynth.synth.records`:
        ``PaperSteps``, ``ConvexSteps``, ``FixedOrderSteps``, ``GivenSteps``).
    solve_time : float
        Wall time of the synthesis [s].
    message : str
        What the synthesizer and the certificate note, in one line.

    The certificate's numbers read through: ``order``, ``objective`` (exact; ``objective_grid`` on
    the design grid), ``rs_norm`` (verified max_k ‖R_k Q‖∞; exact when ``rs_exact``), ``rs_norm_grid``,
    ``rs_peak_frequency``, ``bound``, ``status``, ``objective_name``, ``output_norm`` (‖W S‖₂),
    ``disturbance_norm`` (‖W_d P S‖₂), ``q_dc``, ``dc_mode``, ``dc_disturbance_gain`` (|P S(0)|),
    ``noise_gain`` and ``noise_gain_nominal`` (|u/q| at 0.5 π/Ts), ``q_hf_bound``, ``q_hf_frequency``,
    ``weight_band``, ``settle_time``, ``q_time_constant`` and ``closed_loop_time_constant`` (the
    slowest modes of Q and of the nominal loop with Q [s]).
    """

    method: str
    Q: ct.StateSpace
    certificate: Certificate
    steps: object = field(default_factory=GivenSteps)
    solve_time: float = 0.0
    message: str = ""

    def __getattr__(self, name):
        if name in _FROM_CERTIFICATE:
            return getattr(self.certificate, name)
        raise AttributeError(f"'Design' object has no attribute {name!r}")

    @property
    def accepted(self) -> bool:
        """A usable design: the certificate is accepted (a design status, every binding statement holds)."""
        return self.certificate.accepted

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


#: Certificate fields a Design reads through.
_FROM_CERTIFICATE = frozenset({
    "order", "objective", "objective_grid", "rs_norm", "rs_norm_grid", "rs_peak_frequency", "rs_exact", "bound",
    "status", "weight_band", "objective_name", "output_norm", "disturbance_norm", "q_dc", "dc_mode",
    "dc_disturbance_gain", "noise_gain", "noise_gain_nominal", "q_hf_bound", "q_hf_frequency", "settle_time",
    "q_time_constant", "closed_loop_time_constant"})


def make_design(problem, Q, method: str, status: str, started: float, steps=None, message: str = "") -> Design:
    """Verify ``Q`` on ``problem`` and wrap it as a :class:`Design` (``started`` = perf_counter at start).

    Q is checked (stable, proper, on the problem's time base) and made minimal; a DC residual of
    rounding size left by the minimal realization is removed exactly.
    """
    Qs = _on_time_base(check_q(Q), problem.Ts)
    Qm = minreal(Qs, tol=1e-9) if Qs.nstates else Qs
    target = problem.dc_target
    if target is not None and abs(dc_gain(Qm) - target) <= DC_ROUNDING * max(1.0, abs(target)):
        Qm = problem.impose_dc(Qm)  # the minimal realization moved Q(0) by rounding (~1e-11): remove it
    elapsed = time.perf_counter() - started
    cert = verify(problem, Qm, Status(status), method)
    notes = [message] if message else []
    notes += list(cert.notes)
    return Design(method=method, Q=Qm, certificate=cert, steps=GivenSteps() if steps is None else steps,
                  solve_time=elapsed, message="; ".join(notes))
