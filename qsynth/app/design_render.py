"""What ``qsynth design`` prints: the result as text (:func:`design_text`) or as its JSON design
file (:func:`design_json`, the record of :func:`qsynth.codegen.design_record.design_record`)."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np

from qsynth.codegen.design_record import DesignResult, design_record

__all__ = ["design_text", "design_json"]

#: relative error above which a printed coefficient form is flagged INACCURATE
_FORM_ERROR = 1e-6


def _fmt_row(xs, digits: int = 8) -> str:
    return "[" + ", ".join(f"{float(x):.{digits}g}" for x in xs) + "]"


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def design_json(result: DesignResult) -> str:
    """The design file of ``result`` as JSON text (indent 1)."""
    return json.dumps(design_record(result), indent=1, default=_json_default)


def _coefficient_lines(result: DesignResult) -> list[str]:
    """Q(z) at Ts as second-order sections and as a direct form, each flagged when inaccurate."""
    c = result.coefficients
    how_z = "as designed" if c.method == "designed" else "Tustin of the continuous design"
    bad_sos = c.sos_rel_error > _FORM_ERROR
    warn_sos = (f", INACCURATE: relative error {c.sos_rel_error:.2g} (poles too near z = 1 for these "
                "coefficients; use the state space of --json)") if bad_sos else ""
    lines = [f"Q(z), Ts={result.Ts:g} s ({how_z}), second-order sections [b0 b1 b2 1 a1 a2], gain "
             f"{c.sos.gain:.8g}{warn_sos}:"]
    lines += [f"              {_fmt_row(row)}" for row in c.sos.sections]
    use = "" if bad_sos else ", use the sections"
    warn = f", INACCURATE: relative error {c.direct_form_rel_error:.2g}{use}" if c.direct_form_rel_error > _FORM_ERROR else ""
    return lines + [f"Q(z) direct form b(z⁻¹)/a(z⁻¹){warn}:", f"              b = {_fmt_row(c.b)}",
                    f"              a = {_fmt_row(c.a)}"]


def _norm_lines(result: DesignResult) -> list[str]:
    """‖RQ‖∞ and how it was computed, the objective and the two H2 norms against Q = 0."""
    d = result.design
    how = "exact (Hamiltonian)" if d.rs_exact else "dense grid (10× the data)"
    if d.rs_exact and result.discrete:
        how = "exact on the unit circle (discrete Hamiltonian)"
    at = f" at {d.rs_peak_frequency:.4g} rad/s" if math.isfinite(d.rs_peak_frequency) else ""
    return [f"‖RQ‖∞         {d.rs_norm:.4f}{at}, {how}; bound {d.bound:.3g}",
            f"objective     {d.objective_name} = {d.objective:.5g}  (Q = 0: {result.objective_q0:.5g}; "
            f"pointwise bound {result.pointwise_bound:.4g})",
            f"‖W S‖₂        {d.output_norm:.5g}  (Q = 0: {result.output_q0:.5g})",
            f"‖W_d P S‖₂    {d.disturbance_norm:.5g}  (Q = 0: {result.disturbance_q0:.5g})"]


def _loop_lines(result: DesignResult) -> list[str]:
    """DC, the noise gain |u/q| and the closed loop with the true plant."""
    d, problem, n = result.design, result.problem, result.noise
    hf = (f"; |Q| ≤ {problem.q_hf_bound:.4g} above {problem.q_hf_frequency:.4g} rad/s"
          if problem.q_hf_bound is not None else "; no high-frequency bound")
    lines = [f"DC            Q(0) = {d.q_dc:.4g} (dc {d.dc_mode}); constant-disturbance gain |P S(0)| = "
             f"{d.dc_disturbance_gain:.3g}",
             f"noise         |u/q| at 0.5 × Nyquist ({n.frequency:.4g} rad/s) {n.gain:.4g}, PID {n.gain_pid:.4g} "
             f"(ratio {n.gain / n.gain_pid:.3g}){hf}"]
    if result.loop_stable is not None:
        lines.append(f"closed loop   with the true plant: {'stable' if result.loop_stable else 'UNSTABLE'} "
                     "(poles computed)")
    return lines


def design_text(result: DesignResult) -> str:
    """The result as ``qsynth design`` prints it (lines joined by newlines, no final one)."""
    d = result.design
    verdict = "" if result.usable else "  (NOT a usable design)"
    lines = [f"method        {d.method}   status {d.status}{verdict}",
             f"R             {result.R_source}",
             f"Q             order {d.order}: {d.zpk}"]
    lines += _coefficient_lines(result) + _norm_lines(result) + _loop_lines(result)
    lines += ["", textwrap.fill(d.certificate.paragraph(), width=110), ""]
    if d.message:
        lines.append(f"note          {d.message}")
    lines += [f"note          {n}" for n in result.notes]
    if result.bode is not None:
        lines.append(f"figure        {result.bode}")
    return "\n".join(lines)
