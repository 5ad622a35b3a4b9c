"""The reproduce job as text: fixed-width tables and the sentences printed after them."""

from __future__ import annotations

import math

import numpy as np

from qsynth.app.report.rows import design_row
from qsynth.jobs.reproduce_records import Identification, Joint3Designs, ReproduceResult, StepCommand, TwoPayload, Violation

__all__ = ["format_table", "case_table", "sampled_case_table", "design_table", "disturbance_sentence",
           "violation_sentence", "two_payload_sentence", "etfe_sentence", "summary"]

CASE_COLUMNS = [("case", "case", "s"), ("variant", "variant", "s"), ("order", "order", "d"),
                ("gain", "gain", ".4f"), ("cutoff", "corner rad/s", ".4g"),
                ("rs_norm", "‖RQ‖∞ exact", ".4f"), ("objective", "‖WS‖₂", ".4f"),
                ("objective_q0", "‖WS‖₂ Q=0", ".4f"), ("distance_to_published", "vs published", ".2%")]
SAMPLED_CASE_COLUMNS = [("case", "case", "s"), ("design", "design", "s"), ("time_base", "time base", "s"),
                        ("order", "order", "d"), ("rs_norm_continuous", "‖RQ‖∞ in s", ".4f"),
                        ("rs_norm_unit_circle", "‖RQ‖∞ on the circle", ".4f"),
                        ("objective_unit_circle", "‖WS‖₂ in z", ".4f"),
                        ("sampled_loop_stable", "sampled loop stable", "")]
DESIGN_COLUMNS = [("method", "method", "s"), ("order", "Q order", "d"), ("weighted_h2", "‖WS‖₂", ".4f"),
                  ("disturbance_h2", "‖W_d PS‖₂", ".4f"),
                  ("ratio_to_pointwise", "÷ pointwise", ".2f"), ("rs_norm_fit_exact", "‖RQ‖∞ exact (fit)", ".4f"),
                  ("rs_norm_data", "‖RQ‖ data cert.", ".4f"), ("noise_ratio", "|u/q|½Nyq ÷ PID", ".3g"),
                  ("iae_ratio", "dist IAE 2 s ÷ PID", ".4f"),
                  ("iae_transient_ratio", "∫|e−final| ÷ PID", ".4f"),
                  ("peak_ratio", "dist peak ÷ PID", ".4f"), ("settling_time", "settle s", ".2f"),
                  ("closed_loop_time_constant", "τ loop s", ".3g"),
                  ("final_deviation", "final rad", ".2e"), ("command_iae_ratio", "cmd IAE ÷ paper", ".4f"),
                  ("status", "status", "s"), ("solve_time", "solve s", ".2f")]


def format_table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    """Fixed-width text table; cols = (key, header, format); a missing or non-finite value is "—"."""
    cells = [[h for _, h, _ in cols]]
    for r in rows:
        line = []
        for k, _, f in cols:
            v = r.get(k)
            line.append("—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, f))
        cells.append(line)
    width = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    lines = ["  ".join(c[i].ljust(width[i]) for i in range(len(cols))) for c in cells]
    lines.insert(1, "  ".join("-" * w for w in width))
    return "\n".join(lines)


def case_table(result: ReproduceResult) -> str:
    """The paper's two LTI cases."""
    return format_table([r.as_dict() for r in result.paper_cases.rows], CASE_COLUMNS)


def sampled_case_table(result: ReproduceResult) -> str:
    """The paper's cases at the controller's period, on the unit circle."""
    return format_table([r.as_dict() for r in result.paper_cases.sampled], SAMPLED_CASE_COLUMNS)


def design_table(designs: Joint3Designs) -> str:
    """The designs for joint 3, verified, and their runs on the robot."""
    return format_table([design_row(r) for r in designs.rows], DESIGN_COLUMNS)


def disturbance_sentence(designs: Joint3Designs) -> str:
    """Fig. 9 in one paragraph: the baseline's settled numbers and the window checks."""
    b = designs.baseline
    metrics = {k: m for k, (_, m) in designs.disturbance.items()}
    given = {k: math.isfinite(m.iae) for k, m in metrics.items()}  # inf: not given
    finite = {k: m for k, m in metrics.items() if m.returns_to_zero and given[k]}
    # not given: those that have not settled return too slowly; those that have settled keep, inside
    # the settling band, a residual (at the encoder's resolution) that still adds to the IAE
    slow = [k for k, m in metrics.items() if m.returns_to_zero and not given[k] and not m.settled]
    residual = [k for k, m in metrics.items() if m.returns_to_zero and not given[k] and m.settled]
    offset = {k: m for k, m in metrics.items() if not m.returns_to_zero}
    worst = max(finite.items(), key=lambda kv: abs(kv[1].iae_half_change))
    s = (f"Step disturbance {designs.torque:g} Nm at {designs.onset:g} s: PID baseline peak {b.peak:.4f} rad "
         f"{b.t_peak:.2f} s after the onset, within {100 * b.band:g} % of its peak after "
         f"{b.settling_time:.1f} s (window {b.window:g} s), IAE {b.iae:.4f} rad·s. Every run lasted until "
         f"it had settled (windows {', '.join(f'{w:g}' for w in designs.windows)} s); largest IAE change between "
         f"half the window and the whole: {100 * abs(worst[1].iae_half_change):.2f} % ({worst[0]}).")
    if slow:
        s += (" Returning to zero too slowly for the longest window (the IAE still grows by 1 % or more over its "
              "second half, so it is not given): " + ", ".join(slow) + ".")
    if residual:
        s += (" Settled, but a residual inside the settling band (at the encoder's resolution) still adds 1 % or "
              "more to the IAE over the longest window's second half, so it is not given: "
              + ", ".join(f"{k} (settled after {metrics[k].settling_time:.2f} s)" for k in residual) + ".")
    if offset:
        s += (" Not returning to zero (a steady offset, so their IAE grows with the window and is not given; "
              "the transient IAE ∫|e − final| dt is): "
              + ", ".join(f"{k} {m.final:+.4f} rad" for k, m in offset.items()) + ".")
    return s


def violation_sentence(violation: Violation) -> str:
    """Fig. 11 and 13 in one paragraph: the limit cycle and the settled run after step 2c."""
    lc, a = violation.diagnosis.limit_cycle, violation.diagnosis.after
    return (f"Fig. 11 limit cycle ({lc.window_s[0]:.2f}–{lc.window_s[1]:.2f} s): "
            f"{lc.deviation.freq_hz:.1f} Hz = {lc.deviation.freq_rad_s:.0f} rad/s "
            f"({lc.deviation.samples_per_period:.1f} samples per period), deviation "
            f"±{1e3 * lc.deviation.half_ptp:.3f} mrad, torque ±{lc.torque.half_ptp:.1f} Nm "
            f"(bang-bang at the limit). Fig. 13: the deviation settles at {1e3 * a.final_rad:.2f} mrad "
            f"(within 2 % after {a.settling_time_s:.2f} s, slow mode τ = {a.slow_time_constant_s:.2f} s, "
            f"window {a.window_s:g} s); the PID alone leaves {1e3 * a.pid_only_offset_rad:.2f} mrad, "
            f"ratio {a.final_rad / a.pid_only_offset_rad:.3f} against 1 − g = {a.one_minus_gain:.3f}. "
            f"Torque chatter (second half, τ − mean): RMS {a.chatter_nm.rms:.3f} Nm, peak-to-peak "
            f"{a.chatter_nm.ptp:.3f} Nm; without encoder quantization RMS "
            f"{a.chatter_no_quantization_nm.rms:.4f} Nm; without Coulomb friction RMS "
            f"{a.chatter_no_coulomb_nm.rms:.3f} Nm (encoder quantum {a.encoder_quantum_rad:.3g} rad).")


def _verdicts(runs: dict) -> str:
    return ", ".join(f"{k} {'stable' if k in runs and runs[k].stable else 'UNSTABLE'}"
                     for k in ("with tool", "without tool"))


def two_payload_sentence(tp: TwoPayload) -> str:
    """The two-payload case in one sentence: each design's norms and its verdict on each robot."""
    return ("Violation case redone, one Q for both payloads (0.2 Nm step disturbance on each robot): " + "; ".join(
        f"{r.design}: ‖R_k Q‖∞ = " + "/".join(f"{v:.3f}" for v in r.certified_norms)
        + (f" (without-tool model {r.norm_without_tool_model:.3f})" if r.norm_without_tool_model is not None else "")
        + ", " + _verdicts(r.runs) for r in tp.rows) + ".")


def etfe_sentence(ident: Identification) -> str:
    """The step ETFE's gap to the H1 data, per joint and variant."""
    parts = []
    for j in (2, 3):
        d = ident.step_gaps[j]
        parts.append(f"joint {j} ({d.band_rad_s[0]:.3g}–{d.band_rad_s[1]:.3g} rad/s): as run {d.as_run:+.1f} dB "
                     f"({d.saturated_samples} samples at the torque limit), without saturation "
                     f"{d.no_saturation:+.1f} dB, joint {j} alone {d.alone:+.1f} dB, alone without saturation "
                     f"{d.alone_no_saturation:+.1f} dB")
    return "Step ETFE minus H1 (median gain gap): " + "; ".join(parts) + "."


def _command_sentence(sc: StepCommand) -> str:
    m_pid, m_2dof = sc.pid[1], sc.two_dof[1]
    return (f"Step command {sc.amplitude:g} rad: IAE PID {m_pid.iae:.4f}, 2-DOF {m_2dof.iae:.4f} rad·s; "
            f"max |difference| {sc.max_abs_difference:.4f} rad")


def summary(result: ReproduceResult, tables: dict[str, str]) -> str:
    """What ``qsynth reproduce`` prints after its progress lines. ``tables``: the rendered
    ``cases``, ``sampled`` and ``designs`` tables."""
    dj, v = result.designs, result.violation.case
    lines = [
        "\nThe paper's two design cases (LTI):\n" + tables["cases"],
        f"\nThe paper's cases at Ts = {result.paper_cases.Ts * 1e6:g} µs: continuous designs run as their Tustin "
        "image against designs in z, all checked on the unit circle with R sampled exactly (true delay):\n"
        + tables["sampled"],
        "\nJoint 3 of the simulated robot, R identified (fit order "
        f"{result.identification.multisine.fits[3].order}); W = W_d = 10/(s+10); the rows above the "
        "'· deployable' ones minimize the paper's ‖W S‖₂ on the fit (its comparison); the '· deployable' rows "
        "minimize ‖W_d P S‖₂ with Q(1) = Q_min(1), certified on the data, with the noise bound |u/q| ≤ 2× the "
        "PID's and no mode slower than the PID loop's; 'dist IAE' is ∫|e| over 2 s after the onset, 'τ loop' "
        "the slowest closed-loop time constant; '‖RQ‖∞ exact (fit)' is each Q's exact norm on the fitted R, '‖RQ‖ data "
        f"cert.' its certificate on the data; |u/q| at 0.5 Nyquist ({dj.noise_frequency:.4g} rad/s) of the PID "
        f"{dj.noise_gain_pid:.4g}; pointwise bound {dj.pointwise:.4g}:\n" + tables["designs"],
        disturbance_sentence(dj),
        f"\nViolation case: ‖RQ‖∞ = {v.before.rs_norm:.3f} ({v.runs['before'][1].verdict}); after 2c "
        f"(gain {v.after.steps.gain:.3f}) ‖RQ‖∞ = {v.after.rs_norm:.3f} ({v.runs['after'][1].verdict})",
        violation_sentence(result.violation),
        two_payload_sentence(result.two_payload),
        etfe_sentence(result.identification),
        _command_sentence(result.command),
    ]
    return "\n".join(lines)
