"""What a design's robust-stability claim proves, against what (``Design.certificate``).

A certificate lists every model of the problem with its ‖R_k Q‖∞ by each route the model has
(:class:`~qsynth.models.deviation_model.ModelCheck`: exact on a rational model; for frequency data also
on the data with the coherence radius, outside the data's band under a stated bound, and at
peaks the data do not resolve), the roll-off statement (|Q| and |u/q| above the noise corner)
and the DC condition. It is *accepted* only when the synthesizer's status is a design, every
route of every model holds, and Q is stable and proper (it is, or there would be no Design).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Certificate"]


@dataclass(frozen=True)
class Certificate:
    """The proof of one Design (module docstring)."""

    bound: float
    time_base: str  #: "continuous" or "discrete, Ts = … s (whole unit circle)"
    models: tuple  #: ModelCheck per model
    status: str
    q_hf_bound: float | None  #: the roll-off bound on |Q| above q_hf_frequency (None: none)
    q_hf_frequency: float | None
    q_hf_peak: float | None  #: sup |Q| above q_hf_frequency, on a dense grid
    noise_gain: float  #: |u/q| at 0.5 × Nyquist
    noise_gain_nominal: float
    dc_mode: str
    q_dc: float
    dc_disturbance_gain: float
    accepted: bool
    reasons: tuple = ()  #: why not accepted (empty when accepted)

    @property
    def norm(self) -> float:
        """max_k ‖R_k Q‖∞ over every route."""
        return max(m.norm for m in self.models)

    def paragraph(self) -> str:
        """The certificate in one paragraph."""
        head = (f"Certificate ({'ACCEPTED' if self.accepted else 'NOT accepted'}): ‖R_k Q‖∞ ≤ {self.bound:.4g} "
                f"is checked against {len(self.models)} model{'s' if len(self.models) > 1 else ''} "
                f"({self.time_base}). ")
        body = ". ".join(m.sentence(self.bound) + (" — holds" if m.holds else " — FAILS") for m in self.models) + ". "
        if self.q_hf_bound is not None:
            roll = (f"Roll-off: |Q| ≤ {self.q_hf_bound:.4g} is imposed above {self.q_hf_frequency:.4g} rad/s "
                    f"(sup there {self.q_hf_peak:.4g}); ")
        else:
            roll = "Roll-off: no bound on |Q| at high frequency; "
        roll += f"|u/q| at 0.5 Nyquist {self.noise_gain:.4g} (nominal {self.noise_gain_nominal:.4g}). "
        dc = f"DC: Q(0) = {self.q_dc:.6g} (dc = {self.dc_mode!r}), |PS(0)| = {self.dc_disturbance_gain:.3g}."
        why = "" if self.accepted else " Not accepted because: " + "; ".join(self.reasons) + "."
        return head + body + roll + dc + why

    def as_dict(self) -> dict:
        return dict(accepted=self.accepted, reasons=list(self.reasons), bound=self.bound, norm=self.norm,
                    time_base=self.time_base, status=self.status, models=[m.as_dict() for m in self.models],
                    q_hf_bound=self.q_hf_bound, q_hf_frequency=self.q_hf_frequency, q_hf_peak=self.q_hf_peak,
                    noise_gain=self.noise_gain, noise_gain_nominal=self.noise_gain_nominal, dc_mode=self.dc_mode,
                    q_dc=self.q_dc, dc_disturbance_gain=self.dc_disturbance_gain)


def certify(problem, Q, status: str, accepted_statuses, checks, noise_gain: float, noise_gain_nominal: float,
            q_dc: float, dc_disturbance_gain: float) -> Certificate:
    """The :class:`Certificate` of ``Q`` on ``problem`` from its model checks."""
    from qsynth.core.lti import freqresp

    reasons = []
    if status not in accepted_statuses:
        reasons.append(f"the synthesizer's status is {status!r}")
    for m in checks:
        if not m.holds:
            reasons.append(f"{m.label}: ‖RQ‖∞ = {m.norm:.4f} at {m.peak_frequency:.4g} rad/s exceeds {problem.bound:.4g}")
    peak = None
    if problem.q_hf_bound is not None:
        top = np.pi / problem.Ts if problem.Ts is not None else 1e3 * problem.omega[-1]
        w0 = problem.q_hf_frequency
        w = np.geomspace(w0, max(top, w0 * 1.001), 2000)
        peak = float(np.max(np.abs(freqresp(Q, w))))
    tb = "continuous time, every frequency" if problem.Ts is None else \
        f"discrete, Ts = {problem.Ts:g} s, the whole unit circle"
    return Certificate(bound=problem.bound, time_base=tb, models=tuple(checks), status=status,
                       q_hf_bound=problem.q_hf_bound, q_hf_frequency=problem.q_hf_frequency, q_hf_peak=peak,
                       noise_gain=noise_gain, noise_gain_nominal=noise_gain_nominal, dc_mode=problem.dc_mode,
                       q_dc=q_dc, dc_disturbance_gain=dc_disturbance_gain, accepted=not reasons,
                       reasons=tuple(reasons))
