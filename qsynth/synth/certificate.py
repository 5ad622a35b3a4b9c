"""What a Q is proven to do on a problem: :func:`verify` gives its :class:`Certificate`.

A certificate is a list of statements about one Q, each with whether it holds:

* **robust stability** — every model R_k of the problem with ‖R_k Q‖∞ by each route the model
  has (:class:`~qsynth.models.deviation_model.ModelCheck`: exact on a rational model; for
  frequency data also on the data with the coherence radius, outside the data's band under a
  stated bound, and at peaks the data do not resolve), against bound = 1 − margin;
* **DC** — Q(0) equals the DC condition's target (the integral action it keeps);
* **objective** — J(Q) evaluates to a finite number;
* **roll-off** — sup |Q| above the noise corner against the problem's bound on |Q| (stated; not
  binding: it is a design target, and the paper's algorithm does not aim at it).

It is *accepted* when the synthesizer's status offers Q as a design and every binding statement
holds; then, and only then, a Design built on it is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.core.defaults import DEFAULT_TS, NOISE_REPORT_FRACTION
from qsynth.core.lti import freqresp
from qsynth.models.deviation_model import ModelCheck
from qsynth.synth.loop_maps import dc_gain, disturbance_sensitivity, noise_gain
from qsynth.synth.status import Status

__all__ = ["Certificate", "Statement", "verify", "DC_TOL", "NORM_TOL", "HF_NOTE_TOL", "noise_frequency"]

#: |Q(0) − target| allowed by the DC condition, relative to max(1, |target|): rounding only.
DC_TOL = 1e-9
#: Relative slack of ‖R Q‖∞ ≤ bound (rounding of the Hamiltonian value).
NORM_TOL = 1e-9
#: |Q| above the noise bound by more than this (relative; solver tolerances stay below) is stated.
HF_NOTE_TOL = 1e-3


@dataclass(frozen=True)
class Statement:
    """One claim of a certificate."""

    name: str  #: "robust stability", "DC", "objective", "roll-off"
    holds: bool
    text: str
    binding: bool = True  #: part of acceptance


def noise_frequency(Ts) -> float:
    """Where every certificate states |u/q| [rad/s]: NOISE_REPORT_FRACTION × π/Ts of the problem's
    Ts, or of :data:`~qsynth.core.defaults.DEFAULT_TS` for a continuous problem."""
    return NOISE_REPORT_FRACTION * np.pi / (DEFAULT_TS if Ts is None else Ts)


@dataclass(frozen=True)
class Certificate:
    """The proof of one Q on one problem (module docstring)."""

    bound: float
    time_base: str  #: "continuous time, every frequency" or "discrete, Ts = … s, the whole unit circle"
    models: tuple  #: ModelCheck per model
    status: Status  #: the synthesizer's status, VIOLATED when a binding statement fails
    order: int
    objective_name: str
    objective: float  #: J(Q), exact
    objective_grid: float
    output_norm: float  #: ‖W S‖₂, exact
    disturbance_norm: float  #: ‖W_d P S‖₂, exact
    weight_band: str
    rs_norm: float  #: max_k ‖R_k Q‖∞ over every route
    rs_norm_grid: float  #: on the constraint grid
    rs_peak_frequency: float
    rs_exact: bool  #: every model rational (Hamiltonian values only)
    q_hf_bound: float | None  #: the roll-off bound on |Q| above q_hf_frequency (None: none)
    q_hf_frequency: float | None
    q_hf_peak: float | None  #: sup |Q| above q_hf_frequency, on a dense grid
    noise_gain: float  #: |u/q| at noise_frequency
    noise_gain_nominal: float
    noise_frequency: float
    dc_mode: str
    q_dc: float
    dc_disturbance_gain: float  #: |P S(0)|
    statements: tuple  #: every Statement
    accepted: bool
    reasons: tuple = ()  #: why not accepted (empty when accepted)
    notes: tuple = ()  #: statements that fail without being binding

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
                    time_base=self.time_base, status=str(self.status), models=[m.as_dict() for m in self.models],
                    q_hf_bound=self.q_hf_bound, q_hf_frequency=self.q_hf_frequency, q_hf_peak=self.q_hf_peak,
                    noise_gain=self.noise_gain, noise_gain_nominal=self.noise_gain_nominal, dc_mode=self.dc_mode,
                    q_dc=self.q_dc, dc_disturbance_gain=self.dc_disturbance_gain)


def _model_checks(problem, Q) -> tuple:
    """Every model's check; for one rational model its Hamiltonian value alone."""
    if not problem.single_rational:
        return problem.model_checks(Q)
    rs = problem.rs_verified(Q)
    m = problem.models[0]
    return (ModelCheck(label=m.label, kind="rational", order=m.order, norm=rs.value, peak_frequency=rs.peak_frequency,
                       exact=rs.value, exact_peak=rs.peak_frequency,
                       holds=bool(rs.value <= problem.bound * (1 + NORM_TOL))),)


def _hf_peak(problem, Q) -> float | None:
    """sup |Q| above the noise corner on a dense grid (to π/Ts, or 10³ × the grid's top)."""
    if problem.q_hf_bound is None:
        return None
    top = np.pi / problem.Ts if problem.Ts is not None else 1e3 * problem.omega[-1]
    w0 = problem.q_hf_frequency
    w = np.geomspace(w0, max(top, w0 * 1.001), 2000)
    return float(np.max(np.abs(freqresp(Q, w))))


def _hf_grid_peak(problem, Q) -> float:
    wc = problem.constraint_omega
    m = problem.hf_mask(wc)
    return float(np.max(np.abs(freqresp(Q, wc[m])))) if m.any() else 0.0


def _statements(problem, checks, objective: float, q0: float, hf_grid_peak: float | None, method: str) -> list:
    """Every statement about Q, in the order a failing one is reported."""
    bound = problem.bound
    worst = max(checks, key=lambda c: c.norm)
    out = [Statement("robust stability", bool(worst.norm <= bound * (1 + NORM_TOL)),
                     f"verified ‖RQ‖∞ = {worst.norm:.4f} exceeds the bound {bound:.4f}")]
    t = problem.dc_target
    dc_ok = t is None or abs(q0 - t) <= DC_TOL * max(1.0, abs(t))
    target = "free" if t is None else f"Q(0) = {t:.6g}"
    out.append(Statement("DC", bool(dc_ok),
                         f"Q(0) = {q0:.6g} breaks the DC condition dc = {problem.dc_mode!r} ({target})"))
    out.append(Statement("objective", bool(np.isfinite(objective)),
                         f"the objective {problem.objective_name} of this Q evaluates to {objective} (a numerical "
                         "failure of its Gramian): not a design"))
    if hf_grid_peak is not None:
        why = " (the paper's algorithm does not enforce it)" if method == "paper" else ""
        out.append(Statement("roll-off", bool(hf_grid_peak <= problem.q_hf_bound * (1 + HF_NOTE_TOL)),
                             f"|Q| reaches {hf_grid_peak:.3g} above {problem.q_hf_frequency:.4g} rad/s, "
                             f"{hf_grid_peak / problem.q_hf_bound:.3g}× the noise bound {problem.q_hf_bound:.3g}{why}",
                             binding=False))
    return out


def _judge(status, statements: list) -> tuple[Status, list]:
    """The final status and the notes: a design status becomes VIOLATED when robust stability or the
    DC condition (not for a trivial Q = 0) fails, SOLVER_ERROR when the objective is not finite; a
    failing roll-off statement of a design is noted."""
    st = Status(status)
    notes = []
    by = {s.name: s for s in statements}
    for name, becomes in (("robust stability", Status.VIOLATED), ("DC", Status.VIOLATED),
                          ("objective", Status.SOLVER_ERROR), ("roll-off", None)):
        s = by.get(name)
        if s is None or s.holds or not st.is_design or (name == "DC" and st == Status.TRIVIAL):
            continue
        notes.append(s.text)
        if becomes is not None:
            st = becomes
    return st, notes


def verify(problem, Q, status: Status = Status.FEASIBLE, method: str = "") -> Certificate:
    """The certificate of ``Q`` on ``problem`` (module docstring). ``Q`` must already be stable,
    proper and on the problem's time base (:func:`qsynth.synth.design.check_q`); ``status`` is
    what the synthesizer reports, ``method`` its name (it words one statement)."""
    checks = _model_checks(problem, Q)
    worst = max(checks, key=lambda c: c.norm)
    objective = problem.objective_exact(Q)
    q0 = dc_gain(Q)
    hf = _hf_grid_peak(problem, Q) if problem.q_hf_bound is not None else None
    statements = _statements(problem, checks, objective, q0, hf, method)
    final, notes = _judge(status, statements)
    reasons = [] if final.is_design else [f"the synthesizer's status is {str(final)!r}"]
    reasons += [f"{m.label}: ‖RQ‖∞ = {m.norm:.4f} at {m.peak_frequency:.4g} rad/s exceeds {problem.bound:.4g}"
                for m in checks if not m.holds]
    f = problem.factors
    wn = noise_frequency(problem.Ts)
    tb = "continuous time, every frequency" if problem.Ts is None else \
        f"discrete, Ts = {problem.Ts:g} s, the whole unit circle"
    return Certificate(
        bound=problem.bound, time_base=tb, models=tuple(checks), status=final, order=int(getattr(Q, "nstates", 0)),
        objective_name=problem.objective_name, objective=objective, objective_grid=problem.objective_grid(Q),
        output_norm=problem.output_norm(Q), disturbance_norm=problem.disturbance_norm(Q), weight_band=problem.band,
        rs_norm=float(worst.norm), rs_norm_grid=problem.rs_grid(Q), rs_peak_frequency=float(worst.peak_frequency),
        rs_exact=problem.rs_exact, q_hf_bound=problem.q_hf_bound, q_hf_frequency=problem.q_hf_frequency,
        q_hf_peak=_hf_peak(problem, Q), noise_gain=float(noise_gain(f, Q, [wn])[0]),
        noise_gain_nominal=float(noise_gain(f, 0.0, [wn])[0]), noise_frequency=float(wn), dc_mode=problem.dc_mode,
        q_dc=q0, dc_disturbance_gain=abs(dc_gain(disturbance_sensitivity(f, Q))), statements=tuple(statements),
        accepted=not reasons, reasons=tuple(reasons), notes=tuple(notes))
