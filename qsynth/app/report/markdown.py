"""The reproduce job as ``report.md``: section 5 of the paper with the tables, the figures and
their captions, every number taken from the job's records."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qsynth.app.report.figures import FIGURE_ORDER
from qsynth.app.report.text import disturbance_sentence
from qsynth.jobs.reproduce_records import ReproduceResult

__all__ = ["report", "write_report"]


def _cases(result: ReproduceResult, tables: dict[str, str]) -> list[str]:
    return [
        "# qsynth reproduce — section 5 of the paper on the simulated robot",
        "",
        "Shin, Fujiune, Suzuki, Okuma, Yamada: *Trajectory Control of Direct Drive Robot using "
        "Two-Degrees-of-Freedom Compensator*, reproduced on a simulated 3-DOF direct-drive arm "
        "(400 µs sampling, encoder quantization, 30 Nm torque limits, Coulomb friction). "
        "Every number below was computed by this run (`qsynth reproduce`). Units: rad, s, Nm, rad/s.",
        "",
        "## 5.1 Coprime factorization: the paper's two design cases (LTI)",
        "",
        "R from a perturbed plant (J×1.6, B×1.2, 0.6 ms delay; the paper's R is not published). "
        "'vs published' is max |Q − Q_pub| / max |Q_pub| over 0.01–100 rad/s.",
        "",
        "```", tables["cases"], "```",
        "",
        f"At the controller's period Ts = {result.paper_cases.Ts * 1e6:g} µs: each continuous "
        "design run as its Tustin image, against the same method designing in z; everything checked on the "
        "unit circle with R sampled exactly (the true delay, no Padé); the sampled loop's stability is computed "
        "from the loop itself.",
        "",
        "```", tables["sampled"], "```",
        "",
    ]


def _identification(result: ReproduceResult, figs: dict[str, str]) -> list[str]:
    ident = result.identification
    e2, e3 = ident.step_gaps[2], ident.step_gaps[3]
    md = ["## 5.2 Experimental setup: identification of R (Q = 0)",
          "",
          "Q = 0; joints 2 and 3 excited together by interleaved periodic multisines (1–40 Hz, 0.02 rad peak); "
          f"H1 over the periods of 12 500-pair runs; the paper's {ident.step_amplitude:g} rad step is shown beside it.",
          ""]
    for j in (2, 3):
        fd, fit = ident.multisine.data[j], ident.multisine.fits[j]
        md.append(f"- joint {j}: nominal {result.setup.plant(j)}; {len(fd)} lines "
                  f"{fd.omega[0]:.3g}–{fd.omega[-1]:.3g} rad/s, median coherence "
                  f"{float(np.median(fd.coherence)):.3f}; fit order {fit.order}, max rel. error {fit.rel_error:.3f}")
    md += ["",
           f"![R joint 2]({figs['ident_j2']})", "",
           f"*Identification, joint 2* ({figs['ident_j2']}): gain, phase and coherence of R — H1 data (points), "
           f"its stable rational fit (line), the coherent band the fit uses (green) — and the step ETFE "
           f"(grey). The step ETFE lies {e2.as_run:+.1f} dB (median over {e2.band_rad_s[0]:.3g}–"
           f"{e2.band_rad_s[1]:.3g} rad/s) from the H1 data. Cause, measured: the {ident.step_amplitude:g} rad step "
           f"drives the PID's derivative path into the 30 Nm torque limit for {e2.saturated_samples} samples "
           f"({e2.saturated_ms:.1f} ms) at the step; β = D q − N u is formed from the "
           f"*commanded* u, so the torque the limit removed appears in β as if it were plant deviation. "
           f"With the limit switched off the same step gives {e2.no_saturation:+.1f} dB; with joint 3 "
           f"locked (no coupling) it still gives {e2.alone:+.1f} dB, so coupling is not the cause. "
           f"The step ETFE is shown for comparison only; the designs use the H1 data and its fit.", "",
           f"![R joint 3]({figs['ident_j3']})", "",
           f"*Identification, joint 3* ({figs['ident_j3']}): as for joint 2. The step ETFE lies "
           f"{e3.as_run:+.1f} dB from the H1 data ({e3.saturated_samples} samples at the limit); without "
           f"saturation {e3.no_saturation:+.1f} dB, with joint 2 locked and no saturation "
           f"{e3.alone_no_saturation:+.1f} dB: joint 2 receives the same step at the same time, so its "
           f"interaction torque lands in joint 3's estimate (the interleaved multisine lines keep the two "
           f"apart in the H1 data).", ""]
    return md


def _designs(result: ReproduceResult, tables: dict[str, str], figs: dict[str, str]) -> list[str]:
    dj = result.designs
    fit3 = result.identification.multisine.fits[3]
    peaks = dj.peaks
    return [
        "## 5.3 Experimental results", "", "### Designs for joint 3, verified, and their disturbance rejection (table, Fig. 7)", "",
        f"Designed in z at Ts = {result.paper_cases.Ts * 1e6:g} µs on the sampled factors; "
        "‖RQ‖∞ exact on the unit circle on the z-fitted R (discrete Hamiltonian) and on the raw data. Disturbance: "
        f"{dj.torque:g} Nm step on joint 3 at {dj.onset:g} s, command 0; IAE and peak of the deviation as "
        f"ratios to the PID baseline ({dj.baseline_gains}); "
        f"each run lasted until its deviation stayed within 2 % of its peak for the second half of the "
        f"record (windows {', '.join(f'{w:g}' for w in dj.windows)} s; 'settle s' after the onset, "
        "'final rad' the value at the end). IAE is given only for runs that return to zero.", "",
        "```", tables["designs"], "```", "",
        f"![Fig. 7]({figs['fig07']})", "",
        f"*Fig. 7* ({figs['fig07']}): top, |R| — identified data as points (coherence ≥ 0.9, green band "
        f"{fit3.band[0]:.3g}–{fit3.band[1]:.3g} rad/s) and its order-{fit3.order} "
        f"fit, which alone defines R in the grey band outside the data — with Q_min = Y N⁻¹ (the paper's "
        f"Q_minS: what step 2a computes; it makes S = 0 and is improper) and the |Q| of every design in the table. Bottom: |RQ| on "
        f"the fit (lines) and on the data (points) for the same designs, with the bound "
        f"{dj.problem.bound:g}; each legend entry gives the design's exact ‖RQ‖∞ on the fit. Where |RQ| is largest (grid): "
        + "; ".join(f"{p.design} {p.max_rq_grid:.3f} at {p.at_rad_s:.3g} rad/s "
                    f"({'in the data' if p.in_data_band else 'where R is the model only'})"
                    for p in peaks) + ". |Q / Q_min| at "
        f"{peaks[0].low_rad_s:g} rad/s: "
        + "; ".join(f"{p.design} {p.q_over_qmin_low:.3f}" for p in peaks)
        + " (compare the steady offsets of Fig. 9: the designs with |Q / Q_min| = 1 there return to zero).", "",
    ]


def _transient_range(result: ReproduceResult) -> str:
    ratios = [(r.label, r.iae_transient_ratio, r.peak_ratio) for r in result.designs.rows
              if r.iae_transient_ratio is not None and r.label != "PID only (Q = 0)"]
    if not ratios:
        return ""
    best, worst = min(ratios, key=lambda x: x[1]), max(ratios, key=lambda x: x[1])
    return (f" Among the 2-DOF designs the transient IAE ∫|e − final| dt, as a ratio to the PID baseline's, runs "
            f"from {best[1]:.4f} ({best[0]}) to {worst[1]:.4f} ({worst[0]}); the peak ratio from "
            f"{min(x[2] for x in ratios):.4f} to {max(x[2] for x in ratios):.4f}.")


def _responses(result: ReproduceResult, figs: dict[str, str]) -> list[str]:
    dj, sc = result.designs, result.command
    m_pid, m_2dof = sc.pid[1], sc.two_dof[1]
    return [
        "### Step command and step disturbance (Fig. 8, 9)", "",
        f"![Fig. 8]({figs['fig08']})", "",
        f"*Fig. 8* ({figs['fig08']}): {sc.amplitude:g} rad step command on joint 3 at {sc.onset:g} s; PID baseline "
        f"against the 2-DOF compensator with the paper's algorithm ({dj.cutoff:g} rad/s). IAE PID {m_pid.iae:.4f}, "
        f"2-DOF {m_2dof.iae:.4f} rad·s over {sc.window:.1f} s; largest difference between the two "
        f"{sc.max_abs_difference:.4f} rad (errors at the end {m_pid.final:.4f} and "
        f"{m_2dof.final:.4f} rad: the PID baseline's Ki = 0.1 integrates the gravity and "
        "friction error away slowly; the disturbance observer removes it).", "",
        f"![Fig. 9]({figs['fig09']})", "",
        f"*Fig. 9* ({figs['fig09']}): {dj.torque:g} Nm step disturbance on joint 3 (onset {dj.onset:g} s "
        f"marked), command 0, every design of the table. Top left: the first 3 s; top right: the same, "
        f"magnified to the 2-DOF designs [mrad]; bottom: each whole record on a log time axis, ○ where it settles. "
        f"{disturbance_sentence(dj)}" + _transient_range(result), "",
    ]


def _violation_gains(result: ReproduceResult, figs: dict[str, str]) -> list[str]:
    v, lc = result.violation.case, result.violation.diagnosis.limit_cycle
    vw = v.identification.data[3].omega
    return [
        "### The stability condition violated, and restored by step 2c (Fig. 10–13)", "",
        f"Drives commissioned with a {result.violation.tool_mass:g} kg tool, run without it; R identified on the "
        f"robot as it is ({vw[0]:.3g}–{vw[-1]:.3g} rad/s; the designs "
        f"use these data with their stable fit and the certificate's bounds outside the band); Q_filter corner "
        f"{v.before.steps.cutoff:g} rad/s.", "",
        f"![Fig. 10]({figs['fig10']})", "",
        f"*Fig. 10* ({figs['fig10']}): |R| data, |Q| and |RQ| for Q = Q_min·Q_filter at gain 1: "
        f"‖RQ‖ = {v.before.rs_norm:.3f} ({v.before.status}) against the |R| the certificate takes (line): the "
        "data with their coherence radius and fit in the band, the stated bound outside it (above the band "
        f"|R| ≤ {v.model.r_outside:.3g}, below it {v.model.r_below:.3g}).", "",
        f"![Fig. 11]({figs['fig11']})", "",
        f"*Fig. 11* ({figs['fig11']}): 0.2 Nm step disturbance with that Q; deviation [mrad] and torque [Nm] "
        f"on separate axes, and a zoom on the last five periods. Robot: {v.runs['before'][1].verdict}. The limit "
        f"cycle runs at {lc.deviation.freq_hz:.1f} Hz ({lc.deviation.freq_rad_s:.0f} rad/s, "
        f"{lc.deviation.samples_per_period:.1f} samples per period) with deviation "
        f"±{1e3 * lc.deviation.half_ptp:.3f} mrad and the torque switching between ±"
        f"{lc.torque.half_ptp:.0f} Nm (measured over {lc.window_s[0]:.2f}–{lc.window_s[1]:.2f} s). "
        f"Its frequency lies above the identified band (up to {vw[-1]:.3g} rad/s, marked in "
        "Fig. 10 and 12): the data flags the violation (a sufficient condition), it cannot show the "
        "frequency at which the loop oscillates.", "",
        f"![Fig. 12]({figs['fig12']})", "",
        f"*Fig. 12* ({figs['fig12']}): after step 2c the gain of Q_min is {v.after.steps.gain:.3f} and "
        f"‖RQ‖ = {v.after.rs_norm:.3f} ({v.after.status}) against the same |R|.", "",
    ]


def _violation_after(result: ReproduceResult, figs: dict[str, str]) -> list[str]:
    v, va = result.violation.case, result.violation.diagnosis.after
    return [
        f"![Fig. 13]({figs['fig13']})", "",
        f"*Fig. 13* ({figs['fig13']}): the same disturbance after step 2c, {va.window_s:g} s. Robot: "
        f"{v.runs['after'][1].verdict}. The deviation, still rising at 2 s, settles: "
        f"{1e3 * va.final_rad:.2f} mrad, within 2 % after {va.settling_time_s:.2f} s, approached "
        f"with a slow mode of τ = {va.slow_time_constant_s:.2f} s. It does not return to zero because "
        f"step 2c lowered the gain of Q_min: the PID alone (Q = 0) leaves {1e3 * va.pid_only_offset_rad:.2f} "
        f"mrad, and the design leaves {va.final_rad / va.pid_only_offset_rad:.3f} of it, close to "
        f"1 − g = {va.one_minus_gain:.3f}. The torque chatter (RMS {va.chatter_nm.rms:.3f} Nm, "
        f"peak-to-peak {va.chatter_nm.ptp:.3f} Nm in the second half) is encoder quantization "
        f"(quantum {va.encoder_quantum_rad:.3g} rad) through the controller's high-frequency gain: with "
        f"quantization off its RMS is {va.chatter_no_quantization_nm.rms:.4f} Nm, with the "
        f"{va.coulomb_nm:g} Nm Coulomb friction off it is {va.chatter_no_coulomb_nm.rms:.3f} Nm "
        "(about the same: friction is not the cause). It is a small quantization limit cycle: "
        f"{va.chatter_torque.freq_hz:.0f} Hz, deviation ±{1e6 * va.chatter_deviation.half_ptp:.1f} µrad "
        f"over the last second, against an encoder quantum of {1e6 * va.encoder_quantum_rad:.1f} µrad; the "
        "±0.3 Nm bursts of the earlier 2 s figure are this chatter (they vanish with quantization off).", "",
    ]


def _robot_cell(runs: dict, key: str) -> str:
    if key not in runs:
        return "—"
    m = runs[key]
    return f"{'stable' if m.stable else 'UNSTABLE'}, IAE {m.iae:.4g} rad·s, peak {1e3 * m.peak:.3g} mrad"


def _two_payload(result: ReproduceResult) -> list[str]:
    return [
        "### The violation case redone: one Q for both payloads", "",
        "R identified (Q = 0) on the robot with its tool and without it; each design below keeps "
        "‖R_k Q‖∞ ≤ 0.95 for both models (the paper's algorithm: step 2c against the worse), and runs the "
        "0.2 Nm step disturbance on both robots; the paper's design for the with-tool model alone is shown "
        "against the model it did not see.", "",
        "| design | ‖R_k Q‖∞ (with tool / without) | with tool | without tool |", "|---|---|---|---|",
        *[f"| {r.design} | " + " / ".join(f"{v:.3f}" for v in r.certified_norms)
          + (f" (without-tool model: {r.norm_without_tool_model:.3f})" if r.norm_without_tool_model is not None else "")
          + " | " + " | ".join(_robot_cell(r.runs, k) for k in ("with tool", "without tool")) + " |"
          for r in result.two_payload.rows], "",
    ]


def report(result: ReproduceResult, tables: dict[str, str], figs: dict[str, str]) -> str:
    """The text of ``report.md``. ``tables``: the rendered ``cases``, ``sampled`` and ``designs``
    tables; ``figs``: figure key → file name in the report's folder."""
    md = (_cases(result, tables) + _identification(result, figs) + _designs(result, tables, figs)
          + _responses(result, figs) + _violation_gains(result, figs) + _violation_after(result, figs)
          + _two_payload(result) + ["## Figures", ""])
    md += [f"- {k}: {figs[k]}" for k in sorted(figs, key=lambda k: FIGURE_ORDER.index(k) if k in FIGURE_ORDER
                                                 else len(FIGURE_ORDER))]
    md.append("")
    return "\n".join(md)


def write_report(path: Path, result: ReproduceResult, tables: dict[str, str], figs: dict[str, str]) -> Path:
    """Write ``report.md`` to ``path``."""
    path = Path(path)
    path.write_text(report(result, tables, figs))
    return path
