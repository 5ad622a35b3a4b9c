"""The reproduce job's figures: identification of R for joints 2 and 3 and the paper's Fig. 7–13,
drawn by :mod:`qsynth.app.plots` from the job's records into the output folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qsynth.app.plots import design_colors, disturbance_plot, gain_panels, identification_plot, response_plot, violation_plot
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.lti import freqresp
from qsynth.jobs.reproduce_records import ReproduceResult

__all__ = ["draw_figures", "FIGURE_ORDER"]

#: The figures in the report's order (keys of :func:`draw_figures`).
FIGURE_ORDER = ["ident_j2", "ident_j3"] + [f"fig{k:02d}" for k in range(7, 14)]


def _identification(out: Path, result: ReproduceResult) -> dict[str, str]:
    ident, setup = result.identification, result.setup
    figs = {}
    for j in (2, 3):
        fd, fit = ident.multisine.data[j], ident.multisine.fits[j]
        sfd = ident.step.data[j]
        w = np.logspace(np.log10(fd.omega[0] / 3), np.log10(3 * fd.omega[-1]), 400)
        sd = ident.step_gaps[j]
        step_label = (f"step ETFE, {ident.step_amplitude:g} rad (paper's excitation): median {sd.as_run:+.1f} dB "
                      f"vs H1; {sd.no_saturation:+.1f} dB without the 30 Nm limit")
        figs[f"ident_j{j}"] = identification_plot(
            out / f"identification_joint{j}.png", fd, w, freqresp(fit.model, w),
            step=FrequencyData(sfd.omega, sfd.values, None, step_label),
            fit_label=f"stable rational fit, order {fit.order} (max rel. error {fit.rel_error:.3f})",
            min_coherence=0.9, data_band=fit.band,
            title=f"Joint {j}: identified R (Q = 0; joints 2 and 3 excited together; "
                  f"{ident.realizations} × 12 500 pairs)",
            subtitle=f"nominal {setup.plant(j)}; PID {setup.joint_gains(j)} (case 1); "
                     f"H1 multisine 1–40 Hz, 0.02 rad peak").name
    return figs


def _who(result: ReproduceResult) -> str:
    return f"joint 3, nominal {result.setup.plant(3)}"


def _responses(out: Path, result: ReproduceResult) -> dict[str, str]:
    setup, dj, sc = result.setup, result.designs, result.command
    gains3 = setup.joint_gains(3)
    pid_name = f"PID baseline ({dj.baseline_gains})"
    cmd = {pid_name: sc.pid, f"2-DOF, paper's algorithm, {dj.cutoff:g} rad/s, PID {gains3}": sc.two_dof}
    r_pid = sc.pid[0]
    fig08 = response_plot(out / "fig08_step_command.png", r_pid.t,
                          {k: v[0].q[:, 2] - setup.config[2] for k, v in cmd.items()},
                          reference=r_pid.r[:, 2] - setup.config[2], ylabel="joint 3 angle from start [rad]",
                          onset=sc.onset, title=f"Fig. 8: {sc.amplitude:g} rad step command on joint 3 (joint 2 holds)",
                          subtitle=_who(result)).name
    fig09 = disturbance_plot(
        out / "fig09_step_disturbance.png",
        {k: (run.t, run.q[:, 2] - setup.config[2], m) for k, (run, m) in dj.disturbance.items()}, onset=dj.onset,
        title=f"Fig. 9: {dj.torque:g} Nm step disturbance on joint 3, command 0, every design of the table",
        subtitle=f"{_who(result)}; {pid_name}; 2-DOF designs on PID {gains3}").name
    return {"fig08": fig08, "fig09": fig09}


def _fig07(out: Path, result: ReproduceResult) -> str:
    dj = result.designs
    w, Rw, qmin_w = dj.curves.omega, dj.curves.R, dj.curves.q_min
    fit3, fd3 = result.identification.multisine.fits[3], result.identification.multisine.data[3]
    coh = fd3.coherence >= 0.9 if fd3.coherence is not None else np.ones(len(fd3), bool)
    fit_key, qmin_key = f"|R|, fit of order {fit3.order}", "|Q_min| = |Y N⁻¹|: step 2a (the paper's Q_minS; S = 0; improper)"
    data_key = "|R| data (H1, coherence ≥ 0.9)"
    top = {"lines": {fit_key: (w, Rw), qmin_key: (w, qmin_w)},
           "points": {data_key: (fd3.omega[coh], fd3.values[coh])},
           "styles": {fit_key: {"color": "k", "lw": 1.8}, qmin_key: {"color": "0.5", "ls": "--"},
                      data_key: {"color": "k", "ms": 5}},
           "ylabel": "|R|, |Q| [dB]", "legend_loc": "right"}
    bottom = {"lines": {}, "points": {}, "styles": {}, "bound": dj.problem.bound, "ylabel": "|R Q| [dB]",
              "legend_loc": "right"}
    shown = dj.shown
    for i, (r, c) in enumerate(zip(shown, design_colors(len(shown)))):
        Qw = freqresp(r.design.Q, w)
        top["lines"][f"|Q| {r.label}"] = (w, Qw)
        top["styles"][f"|Q| {r.label}"] = {"color": c, "lw": 1.0}
        key = f"{r.label}: ‖RQ‖∞ on the fit = {r.rs_norm_fit_exact:.3f}"  # exact on the fit the lines show
        bottom["lines"][key] = (w, Rw * Qw)
        bottom["styles"][key] = {"color": c, "lw": 1.0}
        # one legend entry for the data points of all designs (matplotlib hides labels "_...")
        pkey = "|R Q| on the R data (points)" if i == 0 else f"_data {r.label}"
        bottom["points"][pkey] = (fd3.omega[coh], fd3.values[coh] * freqresp(r.design.Q, fd3.omega[coh]))
        bottom["styles"][pkey] = {"color": c, "ms": 2.5}
    return gain_panels(
        out / "fig07_gain_R_Q_RQ.png", [top, bottom], data_band=fit3.band, model_band=(w[0], w[-1]), figsize=(12.0, 8.6),
        title=f"Fig. 7: gain of R, Q_min, Q and RQ for the {len(shown)} designs of the table that ran on the robot "
              f"(bound ‖RQ‖∞ ≤ {dj.problem.bound:g})",
        subtitle=f"{_who(result)}; PID {result.setup.joint_gains(3)}; R identified on the robot (Q = 0)").name


def _violation_who(result: ReproduceResult) -> str:
    v = result.violation.case
    return (f"joint 3 without its {result.violation.tool_mass:g} kg tool, nominal (with tool) {v.setup.plant(3)}; "
            f"PID {v.setup.joint_gains(3)}")


def _violation_gains(out: Path, result: ReproduceResult) -> dict[str, str]:
    v, lc = result.violation.case, result.violation.diagnosis.limit_cycle
    vfd = v.identification.data[3]
    vw, Rv = vfd.omega, vfd.values
    wv = np.logspace(np.log10(vw[0] / 10), np.log10(vw[-1] * 30), 300)
    lc_mark = {f"Fig. 11 limit cycle, {lc.deviation.freq_rad_s:.0f} rad/s": lc.deviation.freq_rad_s}
    data_key = "|R| data (H1)"
    # the |R| the certificate's ‖RQ‖∞ is taken against: the fit, the data enlarged by their coherence
    # radius (and the bend between points) in the band, the stated bound outside it
    env_key, env_rq_key = "|R| the certificate takes (fit, data, stated bound outside)", "|R Q| the certificate bounds"
    wv = np.unique(np.concatenate([wv, vw]))
    env = v.model.envelope(wv)
    figs = {}
    for key, d, title in (("fig10", v.before, f"Fig. 10: Q = Q_min·Q_filter (corner {v.before.steps.cutoff:g} rad/s, "
                                              f"gain 1): ‖RQ‖ = {v.before.rs_norm:.3f} > 1"),
                          ("fig12", v.after, f"Fig. 12: after step 2c (gain of Q_min {v.after.steps.gain:.3f}): "
                                             f"‖RQ‖ = {v.after.rs_norm:.3f} < 1")):
        Qv, Qw = freqresp(d.Q, vw), freqresp(d.Q, wv)
        figs[key] = gain_panels(
            out / f"{key}_gain_{'violated' if key == 'fig10' else 'restored'}.png",
            [{"points": {data_key: (vw, Rv), "|R Q| on the data": (vw, Rv * Qv)},
              "lines": {env_key: (wv, env), "|Q|": (wv, Qw), env_rq_key: (wv, env * np.abs(Qw))},
              "bound": d.bound, "legend_loc": "right",
              "styles": {data_key: {"color": "k", "ms": 5}, env_key: {"color": "k", "lw": 1.0},
                         "|R Q| on the data": {"color": "C3", "ms": 5, "marker": "o"}, "|Q|": {"color": "C0"},
                         env_rq_key: {"color": "C3", "lw": 1.0}}}],
            data_band=(vw[0], vw[-1]), model_band=(wv[0], wv[-1]),
            model_label="grey: no R data; the certificate takes the stated bound on |R| there (line)",
            marks=lc_mark, title=title, subtitle=_violation_who(result), figsize=(11.0, 5.6)).name
    return figs


def _violation_runs(out: Path, result: ReproduceResult) -> dict[str, str]:
    v = result.violation.case
    lc, va = result.violation.diagnosis.limit_cycle, result.violation.diagnosis.after
    figs = {}
    for key, which, title in (("fig11", "before", "Fig. 11: 0.2 Nm step disturbance, condition violated"),
                              ("fig13", "after", "Fig. 13: 0.2 Nm step disturbance after step 2c")):
        runv, mv = v.runs[which]
        if which == "before":
            zoom = (runv.t[-1] - 5.0 / lc.deviation.freq_hz, runv.t[-1])
            note = (f"limit cycle: {lc.deviation.freq_hz:.1f} Hz ({lc.deviation.freq_rad_s:.0f} rad/s), "
                    f"deviation ±{1e3 * lc.deviation.half_ptp:.3f} mrad, torque ±{lc.torque.half_ptp:.0f} Nm")
        else:
            zoom = (runv.t[-1] - 0.02, runv.t[-1])
            note = (f"settled at {1e3 * va.final_rad:.2f} mrad; chatter {va.chatter_torque.freq_hz:.0f} Hz, "
                    f"torque RMS {va.chatter_nm.rms:.3f} Nm ({va.chatter_no_quantization_nm.rms:.4f} Nm "
                    f"without encoder quantization), deviation ±{1e6 * va.chatter_deviation.half_ptp:.1f} µrad")
        figs[key] = violation_plot(out / f"{key}_violation_{which}.png", runv.t, runv.q[:, 2] - v.setup.config[2],
                                   runv.torque[:, 2], tau_max=v.setup.params.tau_max[2], onset=0.1, zoom=zoom,
                                   zoom_note=note, title=f"{title}: {mv.verdict}",
                                   subtitle=f"{_violation_who(result)}; Q of Fig. {12 if which == 'after' else 10}").name
    return figs


def draw_figures(out: Path, result: ReproduceResult) -> dict[str, str]:
    """Draw every figure into ``out``; returns key (:data:`FIGURE_ORDER`) → file name."""
    out = Path(out)
    figs = {**_identification(out, result), **_responses(out, result), "fig07": _fig07(out, result),
            **_violation_gains(out, result), **_violation_runs(out, result)}
    return {k: figs[k] for k in FIGURE_ORDER}

