"""What a Q is proven to do on a problem: :func:`verify` gives its :class:`Certificate`.

A certificate is a list of statements about one Q, each with whether it holds:

* **robust stability** — every model R_k of the problem with ‖R_k Q‖∞ by each route the model
  has (:class:`~qsynth.models.deviation_model.ModelCheck`: exact on a rational model; for
  frequency data also on the data with the coherence radius, outside the data's band under a
  stated bound, and at peaks the data do not resolve), against bound = 1 − margin;
* **outside the data** — for frequency data that do not cover the axis (ending below π/Ts, or in
  continuous time anywhere, or starting above the lowest grid frequency): the |R| the bound
  tolerates there, bound ÷ sup |Q| (exact); it holds only when the problem states a bound on
  |R| there (``r_outside``), which the robust-stability statement then checks; otherwise the
  certificate is not accepted and says "holds only if |R| ≤ X above Y rad/s";
* **DC** — Q(0) equals the DC condition's target (the integral action it keeps);
* **objective** — J(Q) evaluates to a finite number;
* **roll-off** — sup |Q| over the whole band above the noise corner (exact: the level-set method,
  :mod:`qsynth.core.band_peak`) against the problem's bound on |Q|, which keeps
  |u/q| ≤ k |u/q|_PID there;
* **settling** — every pole of Q no slower than the problem's settling time (when it has one).

It is *accepted* when the synthesizer's status offers Q as a design and every statement holds;
then, and only then, a Design built on it is accepted. Every certificate also states the slowest
mode of Q and of the nominal closed loop with Q (:mod:`qsynth.synth.modes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.core.band_peak import band_peak
from qsynth.core.defaults import DEFAULT_TS, NOISE_REPORT_FRACTION
from qsynth.core.lti import as_ss
from qsynth.models.deviation_model import ModelCheck
from qsynth.synth.loop_maps import dc_gain, disturbance_sensitivity, noise_gain
from qsynth.synth.modes import POLE_TOL, closed_loop_time_constant, slowest_time_constant
from qsynth.synth.status import Status

__all__ = ["Certificate", "Statement", "verify", "DC_TOL", "NORM_TOL", "HF_TOL", "noise_frequency", "hf_peak"]

#: |Q(0) − target| allowed by the DC condition, relative to max(1, |target|): rounding only.
DC_TOL = 1e-9
#: Relative slack of ‖R Q‖∞ ≤ bound (rounding of the Hamiltonian value).
NORM_TOL = 1e-9
#: Relative slack of sup |Q| ≤ q_hf_bound above the noise corner (the solvers impose the bound
#: tightened by 1e-6; this is rounding of the exact band peak).
HF_TOL = 1e-6


@dataclass(frozen=True)
class Statement:
    """One claim of a certificate."""

    name: str  #: "robust stability", "outside the data", "DC", "objective", "roll-off", "settling"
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
    q_hf_peak: float | None  #: sup |Q| above q_hf_frequency, exact
    q_hf_peak_frequency: float | None
    noise_gain: float  #: |u/q| at noise_frequency
    noise_gain_nominal: float
    noise_frequency: float
    dc_mode: str
    q_dc: float
    dc_disturbance_gain: float  #: |P S(0)|
    settle_time: float | None  #: the problem's settling constraint [s] (None: none)
    q_time_constant: float  #: slowest pole of Q [s]
    closed_loop_time_constant: float  #: slowest mode of the nominal loop with Q [s]
    statements: tuple  #: every Statement
    accepted: bool
    reasons: tuple = ()  #: why not accepted (empty when accepted)
    notes: tuple = ()  #: statements that fail without being binding

    def _holds(self, name: str) -> bool:
        return all(st.holds for st in self.statements if st.name == name)

    @property
    def norm(self) -> float:
        """max_k ‖R_k Q‖∞ over every route."""
        return max(m.norm for m in self.models)

    def paragraph(self) -> str:
        """The certificate in one paragraph."""
        head = (f"Certificate ({'ACCEPTED' if self.accepted else 'NOT accepted'}): ‖R_k Q‖∞ ≤ {self.bound:.4g} "
                f"is checked against {len(self.models)} model{'s' if len(self.models) > 1 else ''} "
                f"({self.time_base}). ")
        body = ". ".join(m.sentence(self.bound) + _verdict(m, self.bound) for m in self.models) + ". "
        if self.q_hf_bound is not None:
            roll = (f"Roll-off: |Q| ≤ {self.q_hf_bound:.4g} above {self.q_hf_frequency:.4g} rad/s "
                    f"(exact sup there {self.q_hf_peak:.4g}){'' if self._holds('roll-off') else ' — FAILS'}; ")
        else:
            roll = "Roll-off: no bound on |Q| at high frequency; "
        roll += f"|u/q| at 0.5 Nyquist {self.noise_gain:.4g} (nominal {self.noise_gain_nominal:.4g}). "
        dc = f"DC: Q(0) = {self.q_dc:.6g} (dc = {self.dc_mode!r}), |PS(0)| = {self.dc_disturbance_gain:.3g}. "
        settle = (f"Modes: the slowest pole of Q has τ = {self.q_time_constant:.4g} s"
                  + ("" if self.settle_time is None else f" (bound {self.settle_time:.4g} s)")
                  + f", the nominal loop with Q τ = {self.closed_loop_time_constant:.4g} s.")
        why = "" if self.accepted else " Not accepted because: " + "; ".join(self.reasons) + "."
        return head + body + roll + dc + settle + why

    def as_dict(self) -> dict:
        return dict(accepted=self.accepted, reasons=list(self.reasons), bound=self.bound, norm=self.norm,
                    time_base=self.time_base, status=str(self.status), models=[m.as_dict() for m in self.models],
                    q_hf_bound=self.q_hf_bound, q_hf_frequency=self.q_hf_frequency, q_hf_peak=self.q_hf_peak,
                    noise_gain=self.noise_gain, noise_gain_nominal=self.noise_gain_nominal, dc_mode=self.dc_mode,
                    q_dc=self.q_dc, dc_disturbance_gain=self.dc_disturbance_gain,
                    q_hf_peak_frequency=self.q_hf_peak_frequency, settle_time=self.settle_time,
                    q_time_constant=self.q_time_constant, closed_loop_time_constant=self.closed_loop_time_constant,
                    statements=[dict(name=st.name, holds=st.holds, text=st.text) for st in self.statements])


def _verdict(m: ModelCheck, bound: float) -> str:
    if m.holds:
        return " — holds"
    if m.assumption is not None and m.norm <= bound * (1 + NORM_TOL):
        return f" — holds only if {m.assumption}"
    return " — FAILS"


def _model_checks(problem, Q) -> tuple:
    """Every model's check; for one rational model its Hamiltonian value alone."""
    if not problem.single_rational:
        return problem.model_checks(Q)
    rs = problem.rs_verified(Q)
    m = problem.models[0]
    return (ModelCheck(label=m.label, kind="rational", order=m.order, norm=rs.value, peak_frequency=rs.peak_frequency,
                       exact=rs.value, exact_peak=rs.peak_frequency,
                       holds=bool(rs.value <= problem.bound * (1 + NORM_TOL))),)


def hf_peak(problem, Q) -> tuple[float | None, float | None]:
    """(sup |Q|, where) over the band above the noise corner, exactly: to π/Ts on the unit circle;
    in continuous time to far above every pole and zero of Q (beyond, |Q| tends to |D|)."""
    if problem.q_hf_bound is None:
        return None, None
    w0 = problem.q_hf_frequency
    if problem.Ts is not None:
        return band_peak(Q, w0, np.pi / problem.Ts)
    Qs = as_ss(Q)
    scale = max([1.0, 1e3 * float(problem.omega[-1])] + [1e3 * abs(complex(p)) for p in np.linalg.eigvals(Qs.A)]
                if Qs.nstates else [1.0])
    v, w = band_peak(Qs, w0, max(scale, w0 * 1.001))
    d = abs(float(Qs.D[0, 0]))
    return (v, w) if v >= d else (d, float("inf"))


def _statements(problem, checks, objective: float, q0: float, hf: float | None, tq: float, method: str) -> list:
    """Every statement about Q, in the order a failing one is reported."""
    bound = problem.bound
    worst = max(checks, key=lambda c: c.norm)
    rs_ok = bool(worst.norm <= bound * (1 + NORM_TOL))
    out = [Statement("robust stability", rs_ok,
                     f"verified ‖RQ‖∞ = {worst.norm:.4f} {'is within' if rs_ok else 'exceeds'} the bound {bound:.4f}")]
    assumed = [c for c in checks if c.assumption is not None]
    if assumed:
        out.append(Statement("outside the data", False, "; ".join(
            f"{c.label}: holds only if {c.assumption} (R was not measured there; state a bound on |R| there: "
            "r_outside)" for c in assumed)))
    t = problem.dc_target
    dc_ok = t is None or abs(q0 - t) <= DC_TOL * max(1.0, abs(t))
    target = "free" if t is None else f"Q(0) = {t:.6g}"
    out.append(Statement("DC", bool(dc_ok),
                         f"Q(0) = {q0:.6g} {'meets' if dc_ok else 'breaks'} the DC condition dc = {problem.dc_mode!r} "
                         f"({target})"))
    obj_ok = bool(np.isfinite(objective))
    out.append(Statement("objective", obj_ok,
                         f"the objective {problem.objective_name} of this Q is {objective:.6g}" if obj_ok else
                         f"the objective {problem.objective_name} of this Q evaluates to {objective} (a numerical "
                         "failure of its Gramian): not a design"))
    if hf is not None:
        why = " (the paper's algorithm with a given corner does not enforce it)" if method == "paper" else ""
        hf_ok = bool(hf <= problem.q_hf_bound * (1 + HF_TOL))
        out.append(Statement("roll-off", hf_ok,
                             f"|Q| reaches {hf:.3g} above {problem.q_hf_frequency:.4g} rad/s, "
                             f"{hf / problem.q_hf_bound:.3g}× the noise bound {problem.q_hf_bound:.3g}"
                             + ("" if hf_ok else why)))
    if problem.settle_time is not None:
        st_ok = bool(tq <= problem.settle_time * (1 + POLE_TOL))
        out.append(Statement("settling", st_ok,
                             f"Q's slowest mode has time constant {tq:.4g} s, "
                             f"{'within' if st_ok else 'slower than'} the settling bound {problem.settle_time:.4g} s"))
    return out


def _judge(status, statements: list) -> tuple[Status, list]:
    """The final status and the notes: a design status becomes VIOLATED when robust stability, the
    statement outside the data, the DC condition (not for a trivial Q = 0), the roll-off or the
    settling statement fails, and
    SOLVER_ERROR when the objective is not finite; each failing statement is noted."""
    st = Status(status)
    notes = []
    by = {s.name: s for s in statements}
    for name, becomes in (("robust stability", Status.VIOLATED), ("outside the data", Status.VIOLATED),
                          ("DC", Status.VIOLATED),
                          ("objective", Status.SOLVER_ERROR), ("roll-off", Status.VIOLATED),
                          ("settling", Status.VIOLATED)):
        s = by.get(name)
        if s is None or s.holds or not st.is_design or (name == "DC" and st == Status.TRIVIAL):
            continue
        notes.append(s.text)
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
    hf, hf_w = hf_peak(problem, Q)
    tq = slowest_time_constant(Q)
    statements = _statements(problem, checks, objective, q0, hf, tq, method)
    final, notes = _judge(status, statements)
    reasons = [] if final.is_design else [f"the synthesizer's status is {str(final)!r}"]
    reasons += [f"{m.label}: ‖RQ‖∞ = {m.norm:.4f} at {m.peak_frequency:.4g} rad/s exceeds {problem.bound:.4g}"
                for m in checks if m.norm > problem.bound * (1 + NORM_TOL)]
    reasons += [s.text for s in statements if not s.holds and s.name == "outside the data"]
    # every other statement that fails (the DC condition also for a trivial Q = 0) is a reason too
    reasons += [f"{s.name}: {s.text}" for s in statements if not s.holds and s.name in ("roll-off", "settling", "DC")]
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
        q_hf_peak=hf, q_hf_peak_frequency=hf_w, noise_gain=float(noise_gain(f, Q, [wn])[0]),
        noise_gain_nominal=float(noise_gain(f, 0.0, [wn])[0]), noise_frequency=float(wn), dc_mode=problem.dc_mode,
        q_dc=q0, dc_disturbance_gain=abs(dc_gain(disturbance_sensitivity(f, Q))), settle_time=problem.settle_time,
        q_time_constant=tq, closed_loop_time_constant=closed_loop_time_constant(f, Q), statements=tuple(statements),
        accepted=not reasons, reasons=tuple(reasons), notes=tuple(notes))
