"""``qsynth reproduce``: the main job, on the built-in robot, with no arguments.

1. The paper's two LTI design cases (published Q's against the algorithm's).
2. Identification (§5.2): Q = 0, joints 2 and 3 moving together, 12 500 (ξ, β) pairs per run.
3. Designs for joint 3 on the identified R (its stable rational fit, so ‖RQ‖∞ is exact; the
   raw frequency data is checked too): PID only, the paper's algorithm, the convex program
   and the fixed-order synthesizer, each verified.
4. Simulations on the robot: step command (Fig. 8), step disturbance (Fig. 9) for every
   design, and the violation case (Fig. 10–13).
5. One table, figures, ``report.md`` and ``results.json`` in the output folder.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["run", "joint3_design", "Joint3Design", "PAPER_CUTOFF"]

CONVEX_ORDERS = (2, 4, 8, 16)
#: Orders of the designs on the disturbance path (objective "input-disturbance", dc "observer").
DIST_CONVEX, DIST_FIXED = 16, 4
FIXED_ORDERS = (2, 4)
QUICK_CONVEX, QUICK_FIXED = (4,), (2,)
#: Filter corner [rad/s] of the paper-algorithm design of joint 3 that the report runs against
#: the PID (Fig. 7–9) and that ``qsynth export`` writes: the paper's case-1 Q_filter.
PAPER_CUTOFF = 100.0
#: Step disturbance of Fig. 9: torque [Nm] on joint 3 and its onset [s].
DIST_TORQUE, DIST_ONSET = 0.5, 0.1
#: Identification runs of 12 500 pairs (``--quick``: fewer).
ID_REALIZATIONS, QUICK_ID_REALIZATIONS = 8, 2


@dataclass(frozen=True, eq=False)
class Joint3Design:
    """The joint-3 design of the report: robot setup, identification, problem, the paper's Q."""

    setup: object
    ident: object
    problem: object
    design: object
    cutoff: float
    realizations: int


def joint3_design(quick: bool = False, setup=None, ident=None) -> Joint3Design:
    """Identify R on the robot (Q = 0, the sampled factors' controller, R fitted in z) and design
    joint 3 at 400 µs by the paper's algorithm at :data:`PAPER_CUTOFF`: the same steps and
    settings as :func:`run` (its "paper (cutoff 100)" row)."""
    import qsynth as qs
    from qsynth.jobs.experiments import RobotSetup, identify
    from qsynth.synth.paper import synthesize_paper

    n_real = QUICK_ID_REALIZATIONS if quick else ID_REALIZATIONS
    setup = RobotSetup() if setup is None else setup
    ident = identify(setup, realizations=n_real, sampled=True) if ident is None else ident
    problem = qs.DesignProblem(setup.sampled_factors(3), ident.fits[3].model)
    return Joint3Design(setup, ident, problem, synthesize_paper(problem, cutoff=PAPER_CUTOFF), PAPER_CUTOFF, n_real)


class _Progress:
    def __init__(self):
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        print(f"[{time.perf_counter() - self.t0:6.1f} s] {msg}", flush=True)


def _table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    """Fixed-width text table; cols = (key, header, format)."""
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


def _plain(obj):
    """JSON-safe copy (tuples to lists, numpy scalars to floats, non-finite to None)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def run(out: Path, quick: bool = False) -> dict:
    import qsynth as qs
    from qsynth.app.plots import (
        design_colors,
        disturbance_plot,
        gain_panels,
        identification_plot,
        response_plot,
        violation_plot,
    )
    from qsynth.core.frequency_data import FrequencyData
    from qsynth.core.lti import freqresp
    from qsynth.jobs.experiments import (
        RobotSetup,
        identify,
        settled_disturbance,
        step_command,
        step_etfe_diagnosis,
        two_payload_case,
        violation_case,
        violation_diagnosis,
    )
    from qsynth.jobs.paper_cases import paper_cases, sampled_paper_cases
    from qsynth.models.deviation_model import deviation_model
    from qsynth.synth import synthesize
    from qsynth.synth.compare import order_table

    say = _Progress()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs: dict[str, str] = {}
    results: dict = {"units": "angles rad, time s, torque Nm, frequency rad/s; J/Kt and B/Kt per unit of the command u",
                     "weight": "W = 10/(s + 10); ‖WS‖₂ exact (Gramian)"}

    # 1. the paper's LTI cases ---------------------------------------------------------------
    say("1/5 paper cases 1 and 2 (LTI; R from J×1.6, B×1.2, 0.6 ms delay)")
    cases = [r.as_dict() for r in paper_cases()]
    results["paper_cases"] = cases
    sampled_cases = [r.as_dict() for r in sampled_paper_cases()]
    results["paper_cases_sampled"] = {"Ts": qs.lti.DEFAULT_TS, "rows": sampled_cases}
    sampled_table = _table(sampled_cases, [("case", "case", "s"), ("design", "design", "s"), ("time_base", "time base", "s"),
                                           ("order", "order", "d"), ("rs_norm_continuous", "‖RQ‖∞ in s", ".4f"),
                                           ("rs_norm_unit_circle", "‖RQ‖∞ on the circle", ".4f"),
                                           ("objective_unit_circle", "‖WS‖₂ in z", ".4f"),
                                           ("sampled_loop_stable", "sampled loop stable", "")])
    case_table = _table(cases, [("case", "case", "s"), ("variant", "variant", "s"), ("order", "order", "d"),
                                ("gain", "gain", ".4f"), ("cutoff", "corner rad/s", ".4g"),
                                ("rs_norm", "‖RQ‖∞ exact", ".4f"), ("objective", "‖WS‖₂", ".4f"),
                                ("objective_q0", "‖WS‖₂ Q=0", ".4f"), ("distance_to_published", "vs published", ".2%")])

    # 2. identification -----------------------------------------------------------------------
    setup = RobotSetup()
    say(f"2/5 identification on the robot: Q = 0, joints 2 and 3 together, multisine, "
        f"{QUICK_ID_REALIZATIONS if quick else ID_REALIZATIONS} × 12 500 pairs; the paper's step and its diagnosis")
    ident_runs = QUICK_ID_REALIZATIONS if quick else ID_REALIZATIONS
    ident = identify(setup, realizations=ident_runs, sampled=True)
    step_ident = identify(setup, excitation="step", amplitude=0.5, sampled=True)
    results["identification"] = {
        f"joint {j}": {"points": len(ident.data[j]), "band_rad_s": [ident.data[j].omega[0], ident.data[j].omega[-1]],
                       "median_coherence": float(np.median(ident.data[j].coherence)),
                       "fit_order": ident.fits[j].order, "fit_max_rel_error": ident.fits[j].rel_error,
                       "fit_rms_rel_error": ident.fits[j].rms_rel_error, "nominal_plant": str(setup.plant(j))}
        for j in (2, 3)}
    step_diag = step_etfe_diagnosis(setup, {j: ident.data[j] for j in (2, 3)}, amplitude=0.5)
    results["identification"]["step_etfe"] = {f"joint {j}": step_diag[j] for j in (2, 3)}
    for j in (2, 3):
        fd, fit = ident.data[j], ident.fits[j]
        sfd = step_ident.data[j]
        w = np.logspace(np.log10(fd.omega[0] / 3), np.log10(3 * fd.omega[-1]), 400)
        sd = step_diag[j]
        step_label = (f"step ETFE, 0.5 rad (paper's excitation): median {sd['as run']:+.1f} dB vs H1; "
                      f"{sd['no saturation']:+.1f} dB without the 30 Nm limit")
        figs[f"ident_j{j}"] = identification_plot(
            out / f"identification_joint{j}.png", fd, w, freqresp(fit.model, w),
            step=FrequencyData(sfd.omega, sfd.values, None, step_label),
            fit_label=f"stable rational fit, order {fit.order} (max rel. error {fit.rel_error:.3f})",
            min_coherence=0.9, data_band=fit.band,
            title=f"Joint {j}: identified R (Q = 0; joints 2 and 3 excited together; "
                  f"{ident_runs} × 12 500 pairs)",
            subtitle=f"nominal {setup.plant(j)}; PID {setup.joint_gains(j)} (case 1); "
                     f"H1 multisine 1–40 Hz, 0.02 rad peak").name

    # 3. designs for joint 3 ---------------------------------------------------------------------
    f3 = setup.sampled_factors(3)  # joint 3 at Ts = 400 µs: R fitted in z, Q designed in z
    problem = qs.DesignProblem(f3, ident.fits[3].model)
    # every Q's certificate on the data: the H1 data with their coherence radius and the identified fit
    data_problem = qs.DesignProblem(f3, deviation_model(ident.data[3], f3.Ts, fit=ident.fits[3].model))
    say(f"3/5 designs for joint 3 on the fitted R: paper, convex {QUICK_CONVEX if quick else CONVEX_ORDERS}, "
        f"fixed-order {QUICK_FIXED if quick else FIXED_ORDERS}")
    rows = order_table(problem, convex_orders=QUICK_CONVEX if quick else CONVEX_ORDERS,
                       fixed_orders=QUICK_FIXED if quick else FIXED_ORDERS, paper_cutoffs=(PAPER_CUTOFF, None))
    pointwise = problem.pointwise_bound()
    # the disturbance path (Fig. 9 measures it): ‖W_d P S‖₂ with the DOB's integral action
    # Q(1) = Q_min(1), as the paper's Q has it (issue 10)
    dist_problem = qs.DesignProblem(f3, ident.fits[3].model, objective="input-disturbance", dc="observer")
    say(f"3/5 designs for joint 3 on the disturbance path (‖W_d P S‖₂, dc = observer): convex "
        f"{QUICK_CONVEX[-1] if quick else DIST_CONVEX}, fixed-order {QUICK_FIXED[-1] if quick else DIST_FIXED}")
    # the same, certified on the data (with the fit, the coherence radius and the assumed |R| above
    # the data's band, which stops at 251 rad/s) instead of on the fit alone; like the paper's
    # algorithm these designs carry no noise bound, so the bound on ‖RQ‖ is the only one
    data_dist_problem = qs.DesignProblem(f3, deviation_model(ident.data[3], f3.Ts, fit=ident.fits[3].model),
                                         objective="input-disturbance", dc="observer", noise_factor=None)
    for label, prob in (("disturbance", dist_problem), ("dist., data cert.", data_dist_problem)):
        for method, n in (("convex", QUICK_CONVEX[-1] if quick else DIST_CONVEX),
                          ("fixed-order", QUICK_FIXED[-1] if quick else DIST_FIXED)):
            d = synthesize(prob, method, order=n)
            rows.append({"method": f"{method} · {label}", "order": n, "design": d, "pointwise": prob.pointwise_bound()})

    # 4. simulations ------------------------------------------------------------------------------
    say("4/5 robot: step command (Fig. 8) and step disturbance (Fig. 9) for every design, each run until settled")
    _, baseline_gains = qs.presets.paper_pid_baseline()
    designs = {"PID baseline": (None, baseline_gains)}
    for r in rows:
        d = r["design"]
        r["label"] = r["method"] if r["order"] in ("-", 0) else f"{r['method']} {r['order']}"
        if d.accepted:
            designs[r["label"]] = (d.Q if d.order or abs(d.Q.D[0, 0]) > 0 else None, None)
    dist = settled_disturbance(setup, designs, torque=DIST_TORQUE, t_step=DIST_ONSET)
    base = dist["PID baseline"][1]
    paper_label = f"paper (cutoff {PAPER_CUTOFF:g})"
    commands = step_command(setup, designs)  # the 0.5 rad step of Fig. 8 for every design: tracking kept?
    cmd_ref = commands[paper_label][1]
    table_rows = []
    for r in rows:
        d = r["design"]
        m = dist[r["label"]][1] if r["label"] in dist else None
        c = commands[r["label"]][1] if r["label"] in commands else None
        pw = r.get("pointwise", pointwise)
        table_rows.append({
            "method": r["label"], "order": d.order, "objective_name": d.objective_name,
            "weighted_h2": d.output_norm, "disturbance_h2": d.disturbance_norm,
            # ÷ the pointwise bound of the output objective only: the disturbance path's is ~0 (Q_min meets it)
            "ratio_to_pointwise": d.objective_grid / pw if pw > 0 and "pointwise" not in r else None,
            "noise_ratio": d.noise_gain / d.noise_gain_nominal, "noise_gain": d.noise_gain,
            "command_iae_ratio": None if c is None else c.iae / cmd_ref.iae,
            "q_dc": d.q_dc, "certificate": d.certificate.as_dict(),
            # the design's own verified norm (on the fit, or on the data for the data-certified rows),
            # the exact one on the fitted R (Hamiltonian) and the certificate on the data, for every row
            "rs_norm": d.rs_norm, "rs_norm_fit_exact": problem.rs_verified(d.Q).value,
            "rs_norm_data": data_problem.rs_verified(d.Q).value,
            "iae_ratio": None if m is None or not np.isfinite(m.iae) else m.iae / base.iae,
            "peak_ratio": None if m is None else m.peak / base.peak,
            "iae_transient_ratio": None if m is None else m.iae_transient / base.iae_transient,
            "settling_time": None if m is None else m.settling_time,
            "final_deviation": None if m is None else m.final,
            "dist_window": None if m is None else m.window,
            "stable_on_robot": None if m is None else m.stable,
            "status": d.status, "solve_time": d.solve_time, "zpk": d.zpk, "steps": d.steps.as_dict()})
    results["baseline_gains"] = str(baseline_gains)
    results["designs_joint3"] = {"weight": "W = 10/(s + 10)", "grid": problem.band, "pointwise_bound": pointwise,
                                 "bound": problem.bound, "noise_gain_pid": float(rows[0]["design"].noise_gain_nominal),
                                 "noise_frequency_rad_s": 0.5 * np.pi / f3.Ts,
                                 "pid_baseline_disturbance": _plain(vars(base)),
                                 "disturbance": {k: _plain(vars(m)) for k, (_, m) in dist.items()},
                                 "rows": table_rows}
    plant3 = setup.plant(3)
    gains3 = setup.joint_gains(3)
    who = f"joint 3, nominal {plant3}"
    pid_name = f"PID baseline ({baseline_gains})"
    cmd = {pid_name: commands["PID baseline"],
           f"2-DOF, paper's algorithm, {PAPER_CUTOFF:g} rad/s, PID {gains3}": commands[paper_label]}
    (r_pid, m_pid), (r_2dof, m_2dof) = cmd.values()
    results["step_command"] = {"amplitude_rad": 0.5, "iae_pid": m_pid.iae, "iae_2dof": m_2dof.iae,
                               "max_abs_difference_rad": float(np.max(np.abs(r_pid.q[:, 2] - r_2dof.q[:, 2]))),
                               "final_error_pid": m_pid.final, "final_error_2dof": m_2dof.final,
                               "window_s": float(r_pid.t[-1])}
    t = r_pid.t
    figs["fig08"] = response_plot(out / "fig08_step_command.png", t,
                                  {k: v[0].q[:, 2] - setup.config[2] for k, v in cmd.items()},
                                  reference=r_pid.r[:, 2] - setup.config[2], ylabel="joint 3 angle from start [rad]",
                                  onset=0.1, title="Fig. 8: 0.5 rad step command on joint 3 (joint 2 holds)",
                                  subtitle=who).name
    figs["fig09"] = disturbance_plot(
        out / "fig09_step_disturbance.png",
        {k: (run.t, run.q[:, 2] - setup.config[2], m) for k, (run, m) in dist.items()}, onset=DIST_ONSET,
        title=f"Fig. 9: {DIST_TORQUE:g} Nm step disturbance on joint 3, command 0, every design of the table",
        subtitle=f"{who}; {pid_name}; 2-DOF designs on PID {gains3}").name
    w = problem.omega
    Rw = problem.R_response(w)
    fit3, fd3 = ident.fits[3], ident.data[3]
    coh = fd3.coherence >= 0.9 if fd3.coherence is not None else np.ones(len(fd3), bool)
    # Q_min = Y N⁻¹ on the grid (factors that carry their own response, e.g. sampled ones, give it)
    qmin_w = f3.q_min_response(w) if hasattr(f3, "q_min_response") else freqresp(f3.Y_over_N, w)
    shown = [(r["label"], r["design"]) for r in rows if r["design"].accepted and r["label"] in designs
             and designs[r["label"]][0] is not None]
    cmap = design_colors(len(shown))
    top = {"lines": {f"|R|, fit of order {fit3.order}": (w, Rw),
                     "|Q_min| = |Y N⁻¹|: step 2a (the paper's Q_minS; S = 0; improper)": (w, qmin_w)},
           "points": {"|R| data (H1, coherence ≥ 0.9)": (fd3.omega[coh], fd3.values[coh])},
           "styles": {f"|R|, fit of order {fit3.order}": {"color": "k", "lw": 1.8},
                      "|Q_min| = |Y N⁻¹|: step 2a (the paper's Q_minS; S = 0; improper)": {"color": "0.5", "ls": "--"},
                      "|R| data (H1, coherence ≥ 0.9)": {"color": "k", "ms": 5}},
           "ylabel": "|R|, |Q| [dB]", "legend_loc": "right"}
    bottom = {"lines": {}, "points": {}, "styles": {}, "bound": problem.bound, "ylabel": "|R Q| [dB]",
              "legend_loc": "right"}
    for i, ((label, d), c) in enumerate(zip(shown, cmap)):
        Qw = freqresp(d.Q, w)
        top["lines"][f"|Q| {label}"] = (w, Qw)
        top["styles"][f"|Q| {label}"] = {"color": c, "lw": 1.0}
        key = f"{label}: ‖RQ‖∞ = {problem.rs_verified(d.Q).value:.3f}"  # exact on the fit the lines show
        bottom["lines"][key] = (w, Rw * Qw)
        bottom["styles"][key] = {"color": c, "lw": 1.0}
        # one legend entry for the data points of all designs (matplotlib hides labels "_...")
        pkey = "|R Q| on the R data (points)" if i == 0 else f"_data {label}"
        bottom["points"][pkey] = (fd3.omega[coh], fd3.values[coh] * freqresp(d.Q, fd3.omega[coh]))
        bottom["styles"][pkey] = {"color": c, "ms": 2.5}
    lo3, hi3 = fit3.band
    results["fig07"] = []
    for label, d in shown:
        g = np.abs(Rw * freqresp(d.Q, w))
        wp = float(w[int(np.argmax(g))])
        dc = complex(freqresp(d.Q, w[:1])[0] / qmin_w[0])
        results["fig07"].append({"design": label, "max_rq_grid": float(g.max()), "at_rad_s": wp,
                                 "in_data_band": bool(lo3 <= wp <= hi3), "q_over_qmin_low": abs(dc),
                                 "low_rad_s": float(w[0])})
    figs["fig07"] = gain_panels(
        out / "fig07_gain_R_Q_RQ.png", [top, bottom], data_band=fit3.band, model_band=(w[0], w[-1]), figsize=(12.0, 8.6),
        title="Fig. 7: gain of R, Q_min, Q and RQ for every design of the table (‖RQ‖∞ < 1)",
        subtitle=f"{who}; PID {gains3}; R identified on the robot (Q = 0)").name

    say("5/5 the violation case (Fig. 10–13): drives commissioned with a 3 kg tool, tool removed")
    v = violation_case(realizations=2 if quick else 8)
    vdiag = violation_diagnosis(v)
    vfd = v.identification.data[3]
    vw, Rv = vfd.omega, vfd.values
    vplant = v.setup.plant(3)
    vwho = f"joint 3 without its 3 kg tool, nominal (with tool) {vplant}; PID {v.setup.joint_gains(3)}"
    lc = vdiag["limit_cycle"]
    va = vdiag["after"]
    wv = np.logspace(np.log10(vw[0] / 10), np.log10(vw[-1] * 30), 300)
    lc_mark = {f"Fig. 11 limit cycle, {lc['deviation']['freq_rad_s']:.0f} rad/s": lc["deviation"]["freq_rad_s"]}
    for key, d, title in (("fig10", v.before, f"Fig. 10: Q = Q_min·Q_filter (corner {v.before.steps.cutoff:g} rad/s, "
                                              f"gain 1): ‖RQ‖ = {v.before.rs_norm:.3f} > 1"),
                          ("fig12", v.after, f"Fig. 12: after step 2c (gain of Q_min {v.after.steps.gain:.3f}): "
                                             f"‖RQ‖ = {v.after.rs_norm:.3f} < 1")):
        Qv = freqresp(d.Q, vw)
        figs[key] = gain_panels(
            out / f"{key}_gain_{'violated' if key == 'fig10' else 'restored'}.png",
            [{"points": {"|R| data (H1; no model: the design uses the data)": (vw, Rv), "|R Q| on the data": (vw, Rv * Qv)},
              "lines": {"|Q|": (wv, freqresp(d.Q, wv))}, "bound": d.bound, "legend_loc": "right",
              "styles": {"|R| data (H1; no model: the design uses the data)": {"color": "k", "ms": 5},
                         "|R Q| on the data": {"color": "C3", "ms": 5, "marker": "o"}, "|Q|": {"color": "C0"}}}],
            data_band=(vw[0], vw[-1]), model_band=(wv[0], wv[-1]),
            model_label="grey: no R data and no model (the design checks the data band only)",
            marks=lc_mark, title=title, subtitle=vwho, figsize=(11.0, 5.6)).name
    for key, which, title in (("fig11", "before", "Fig. 11: 0.2 Nm step disturbance, condition violated"),
                              ("fig13", "after", "Fig. 13: 0.2 Nm step disturbance after step 2c")):
        runv, mv = v.runs[which]
        if which == "before":
            z0 = runv.t[-1] - 5.0 / lc["deviation"]["freq_hz"]
            zoom = (z0, runv.t[-1])
            note = (f"limit cycle: {lc['deviation']['freq_hz']:.1f} Hz ({lc['deviation']['freq_rad_s']:.0f} rad/s), "
                    f"deviation ±{1e3 * lc['deviation']['half_ptp']:.3f} mrad, torque ±{lc['torque']['half_ptp']:.0f} Nm")
        else:
            zoom = (runv.t[-1] - 0.02, runv.t[-1])
            note = (f"settled at {1e3 * va['final_rad']:.2f} mrad; chatter {va['chatter_torque']['freq_hz']:.0f} Hz, "
                    f"torque RMS {va['chatter_nm']['rms']:.3f} Nm ({va['chatter_no_quantization_nm']['rms']:.4f} Nm "
                    f"without encoder quantization), deviation ±{1e6 * va['chatter_deviation']['half_ptp']:.1f} µrad")
        figs[key] = violation_plot(out / f"{key}_violation_{which}.png", runv.t, runv.q[:, 2] - v.setup.config[2],
                                   runv.torque[:, 2], tau_max=v.setup.params.tau_max[2], onset=0.1, zoom=zoom,
                                   zoom_note=note, title=f"{title}: {mv.verdict}",
                                   subtitle=f"{vwho}; Q of Fig. {12 if which == 'after' else 10}").name
    results["violation"] = {
        "tool_mass_kg": 3.0, "cutoff_rad_s": v.before.steps.cutoff,
        "rs_norm_before": v.before.rs_norm, "status_before": v.before.status,
        "robot_before": v.runs["before"][1].verdict,
        "gain_2c": v.after.steps.gain, "rs_norm_after": v.after.rs_norm, "status_after": v.after.status,
        "robot_after": v.runs["after"][1].verdict, "data_band_rad_s": [vw[0], vw[-1]],
        "window_s": float(v.runs["after"][0].t[-1]), "diagnosis": vdiag}

    say("5/5 the violation case redone: one Q for the robot with its 3 kg tool and without it (model set of two R's)")
    tp = two_payload_case(realizations=2 if quick else 8)
    tp_rows = []
    for label, d in [("paper, with-tool model only", tp.single), *tp.designs.items()]:
        row = {"design": label, "accepted": d.accepted, "certified_norms": [c.norm for c in d.certificate.models]}
        if d is tp.single:  # its norm against the model it did not see
            other = qs.DesignProblem(tp.setups["without tool"].factors(3), tp.identifications["without tool"].data[3])
            row["norm_without_tool_model"] = other.rs_verified(d.Q).value
        for key in tp.setups:
            if (label, key) in tp.runs:
                _, m = tp.runs[(label, key)]
                row[f"{key}: stable"] = m.stable
                row[f"{key}: IAE"] = m.iae
                row[f"{key}: peak"] = m.peak
        tp_rows.append(row)
    results["two_payload"] = {"tool_mass_kg": 3.0, "cutoff_rad_s": 1000.0, "rows": tp_rows}

    # the table --------------------------------------------------------------------------------
    cols = [("method", "method", "s"), ("order", "Q order", "d"), ("weighted_h2", "‖WS‖₂", ".4f"),
            ("disturbance_h2", "‖W_d PS‖₂", ".4f"),
            ("ratio_to_pointwise", "÷ pointwise", ".2f"), ("rs_norm_fit_exact", "‖RQ‖∞ exact (fit)", ".4f"),
            ("rs_norm_data", "‖RQ‖ data cert.", ".4f"), ("noise_ratio", "|u/q|½Nyq ÷ PID", ".3g"),
            ("iae_ratio", "dist IAE ÷ PID", ".4f"),
            ("iae_transient_ratio", "∫|e−final| ÷ PID", ".4f"),
            ("peak_ratio", "dist peak ÷ PID", ".4f"), ("settling_time", "settle s", ".2f"),
            ("final_deviation", "final rad", ".2e"), ("command_iae_ratio", "cmd IAE ÷ paper", ".4f"),
            ("status", "status", "s"), ("solve_time", "solve s", ".2f")]
    table = _table(table_rows, cols)
    print("\nThe paper's two design cases (LTI):\n" + case_table)
    results["paper_cases_sampled_table"] = sampled_table
    print(f"\nThe paper's cases at Ts = {qs.lti.DEFAULT_TS * 1e6:g} µs: continuous designs run as their Tustin image "
          "against designs in z, all checked on the unit circle with R sampled exactly (true delay):\n" + sampled_table)
    dj3 = results["designs_joint3"]
    print("\nJoint 3 of the simulated robot, R identified (fit order "
          f"{ident.fits[3].order}); W = W_d = 10/(s+10); the '· disturbance' rows minimize ‖W_d P S‖₂ with "
          f"Q(1) = Q_min(1), the '· dist., data cert.' rows the same certified on the data (no noise bound, as the "
          f"paper's algorithm); '‖RQ‖∞ exact (fit)' is each Q's exact norm on the fitted R, '‖RQ‖ data cert.' its certificate on the data; |u/q| at 0.5 Nyquist ({dj3['noise_frequency_rad_s']:.4g} rad/s) of the PID "
          f"{dj3['noise_gain_pid']:.4g}; pointwise bound {pointwise:.4g}:\n" + table)
    print(_disturbance_sentence(results))
    vr = results["violation"]
    print(f"\nViolation case: ‖RQ‖∞ = {vr['rs_norm_before']:.3f} ({vr['robot_before']}); after 2c "
          f"(gain {vr['gain_2c']:.3f}) ‖RQ‖∞ = {vr['rs_norm_after']:.3f} ({vr['robot_after']})")
    print(_violation_sentence(results))
    print("Violation case redone, one Q for both payloads (0.2 Nm step disturbance on each robot): " + "; ".join(
        f"{r['design']}: ‖R_k Q‖∞ = " + "/".join(f"{v:.3f}" for v in r["certified_norms"])
        + (f" (without-tool model {r['norm_without_tool_model']:.3f})" if "norm_without_tool_model" in r else "")
        + ", " + ", ".join(f"{k} {'stable' if r.get(f'{k}: stable') else 'UNSTABLE'}" for k in ("with tool", "without tool"))
        for r in results["two_payload"]["rows"]) + ".")
    print(_etfe_sentence(results))
    sc = results["step_command"]
    print(f"Step command 0.5 rad: IAE PID {sc['iae_pid']:.4f}, 2-DOF {sc['iae_2dof']:.4f} rad·s; "
          f"max |difference| {sc['max_abs_difference_rad']:.4f} rad")

    results["table"] = table
    (out / "results.json").write_text(json.dumps(_plain(results), indent=1))
    _write_report(out, case_table, table, results, figs, ident)
    say(f"wrote {out / 'report.md'}, {out / 'results.json'} and {len(figs)} figures")
    return results


def _disturbance_sentence(results: dict) -> str:
    """Fig. 9 in one paragraph: the baseline's settled numbers and the window checks."""
    from qsynth.jobs.experiments import DIST_WINDOWS

    dj = results["designs_joint3"]
    b = dj["pid_baseline_disturbance"]
    given = {k: m["iae"] is not None and math.isfinite(m["iae"]) for k, m in dj["disturbance"].items()}  # inf is null
    finite = {k: m for k, m in dj["disturbance"].items() if m["returns_to_zero"] and given[k]}
    slow = [k for k, m in dj["disturbance"].items() if m["returns_to_zero"] and not given[k]]
    offset = {k: m for k, m in dj["disturbance"].items() if not m["returns_to_zero"]}
    worst = max(finite.items(), key=lambda kv: abs(kv[1]["iae_half_change"]))
    s = (f"Step disturbance {DIST_TORQUE:g} Nm at {DIST_ONSET:g} s: PID baseline peak {b['peak']:.4f} rad "
         f"{b['t_peak']:.2f} s after the onset, within {100 * b['band']:g} % of its peak after "
         f"{b['settling_time']:.1f} s (window {b['window']:g} s), IAE {b['iae']:.4f} rad·s. Every run lasted until "
         f"it had settled (windows {', '.join(f'{w:g}' for w in DIST_WINDOWS)} s); largest IAE change between "
         f"half the window and the whole: {100 * abs(worst[1]['iae_half_change']):.2f} % ({worst[0]}).")
    if slow:
        s += (" Returning to zero too slowly for the longest window (the IAE still grows by 1 % or more over its "
              "second half, so it is not given): " + ", ".join(slow) + ".")
    if offset:
        s += (" Not returning to zero (a steady offset, so their IAE grows with the window and is not given; "
              "the transient IAE ∫|e − final| dt is): "
              + ", ".join(f"{k} {m['final']:+.4f} rad" for k, m in offset.items()) + ".")
    return s


def _violation_sentence(results: dict) -> str:
    d = results["violation"]["diagnosis"]
    lc, a = d["limit_cycle"], d["after"]
    return (f"Fig. 11 limit cycle ({lc['window_s'][0]:.2f}–{lc['window_s'][1]:.2f} s): "
            f"{lc['deviation']['freq_hz']:.1f} Hz = {lc['deviation']['freq_rad_s']:.0f} rad/s "
            f"({lc['deviation']['samples_per_period']:.1f} samples per period), deviation "
            f"±{1e3 * lc['deviation']['half_ptp']:.3f} mrad, torque ±{lc['torque']['half_ptp']:.1f} Nm "
            f"(bang-bang at the limit). Fig. 13: the deviation settles at {1e3 * a['final_rad']:.2f} mrad "
            f"(within 2 % after {a['settling_time_s']:.2f} s, slow mode τ = {a['slow_time_constant_s']:.2f} s, "
            f"window {a['window_s']:g} s); the PID alone leaves {1e3 * a['pid_only_offset_rad']:.2f} mrad, "
            f"ratio {a['final_rad'] / a['pid_only_offset_rad']:.3f} against 1 − g = {a['one_minus_gain']:.3f}. "
            f"Torque chatter (second half, τ − mean): RMS {a['chatter_nm']['rms']:.3f} Nm, peak-to-peak "
            f"{a['chatter_nm']['ptp']:.3f} Nm; without encoder quantization RMS "
            f"{a['chatter_no_quantization_nm']['rms']:.4f} Nm; without Coulomb friction RMS "
            f"{a['chatter_no_coulomb_nm']['rms']:.3f} Nm (encoder quantum {a['encoder_quantum_rad']:.3g} rad).")


def _etfe_sentence(results: dict) -> str:
    e = results["identification"]["step_etfe"]
    parts = []
    for j in (2, 3):
        d = e[f"joint {j}"]
        parts.append(f"joint {j} ({d['band_rad_s'][0]:.3g}–{d['band_rad_s'][1]:.3g} rad/s): as run {d['as run']:+.1f} dB "
                     f"({d['saturated_samples']} samples at the torque limit), without saturation "
                     f"{d['no saturation']:+.1f} dB, joint {j} alone {d['alone']:+.1f} dB, alone without saturation "
                     f"{d['alone, no saturation']:+.1f} dB")
    return "Step ETFE minus H1 (median gain gap): " + "; ".join(parts) + "."


def _write_report(out: Path, case_table: str, table: str, results: dict, figs: dict, ident) -> None:
    from qsynth.jobs.experiments import DIST_WINDOWS

    idr = results["identification"]
    sc, vr = results["step_command"], results["violation"]
    dj = results["designs_joint3"]
    b = dj["pid_baseline_disturbance"]
    e2, e3 = idr["step_etfe"]["joint 2"], idr["step_etfe"]["joint 3"]
    vd = vr["diagnosis"]
    lc, va = vd["limit_cycle"], vd["after"]
    rows = dj["rows"]
    ratios = [(r["method"], r["iae_transient_ratio"], r["peak_ratio"]) for r in rows
              if r["iae_transient_ratio"] is not None and r["method"] != "PID only (Q = 0)"]
    best = min(ratios, key=lambda x: x[1]) if ratios else None
    worst = max(ratios, key=lambda x: x[1]) if ratios else None
    md = [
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
        "```", case_table, "```",
        "",
        f"At the controller's period Ts = {results['paper_cases_sampled']['Ts'] * 1e6:g} µs: each continuous "
        "design run as its Tustin image, against the same method designing in z; everything checked on the "
        "unit circle with R sampled exactly (the true delay, no Padé); the sampled loop's stability is computed "
        "from the loop itself.",
        "",
        "```", results.get("paper_cases_sampled_table", ""), "```",
        "",
        "## 5.2 Experimental setup: identification of R (Q = 0)",
        "",
        "Q = 0; joints 2 and 3 excited together by interleaved periodic multisines (1–40 Hz, 0.02 rad peak); "
        "H1 over the periods of 12 500-pair runs; the paper's 0.5 rad step is shown beside it.",
        "",
    ]
    for j in (2, 3):
        d = idr[f"joint {j}"]
        md.append(f"- joint {j}: nominal {d['nominal_plant']}; {d['points']} lines "
                  f"{d['band_rad_s'][0]:.3g}–{d['band_rad_s'][1]:.3g} rad/s, median coherence "
                  f"{d['median_coherence']:.3f}; fit order {d['fit_order']}, max rel. error {d['fit_max_rel_error']:.3f}")
    md += ["",
           f"![R joint 2]({figs['ident_j2']})", "",
           f"*Identification, joint 2* ({figs['ident_j2']}): gain, phase and coherence of R — H1 data (points), "
           f"its stable rational fit (line), the coherent band the fit uses (green) — and the step ETFE "
           f"(grey). The step ETFE lies {e2['as run']:+.1f} dB (median over {e2['band_rad_s'][0]:.3g}–"
           f"{e2['band_rad_s'][1]:.3g} rad/s) from the H1 data. Cause, measured: the 0.5 rad step drives the "
           f"PID's derivative path into the 30 Nm torque limit for {e2['saturated_samples']} samples "
           f"({e2['saturated_ms']:.1f} ms) at the step; β = D q − N u is formed from the "
           f"*commanded* u, so the torque the limit removed appears in β as if it were plant deviation. "
           f"With the limit switched off the same step gives {e2['no saturation']:+.1f} dB; with joint 3 "
           f"locked (no coupling) it still gives {e2['alone']:+.1f} dB, so coupling is not the cause. "
           f"The step ETFE is shown for comparison only; the designs use the H1 data and its fit.", "",
           f"![R joint 3]({figs['ident_j3']})", "",
           f"*Identification, joint 3* ({figs['ident_j3']}): as for joint 2. The step ETFE lies "
           f"{e3['as run']:+.1f} dB from the H1 data ({e3['saturated_samples']} samples at the limit); without "
           f"saturation {e3['no saturation']:+.1f} dB, with joint 2 locked and no saturation "
           f"{e3['alone, no saturation']:+.1f} dB: joint 2 receives the same step at the same time, so its "
           f"interaction torque lands in joint 3's estimate (the interleaved multisine lines keep the two "
           f"apart in the H1 data).", "",
           "## 5.3 Experimental results", "", "### Designs for joint 3, verified, and their disturbance rejection (table, Fig. 7)", "",
           f"Designed in z at Ts = {results['paper_cases_sampled']['Ts'] * 1e6:g} µs on the sampled factors; "
           "‖RQ‖∞ exact on the unit circle on the z-fitted R (discrete Hamiltonian) and on the raw data. Disturbance: "
           f"{DIST_TORQUE:g} Nm step on joint 3 at {DIST_ONSET:g} s, command 0; IAE and peak of the deviation as "
           f"ratios to the PID baseline ({results['baseline_gains']}); "
           f"each run lasted until its deviation stayed within 2 % of its peak for the second half of the "
           f"record (windows {', '.join(f'{w:g}' for w in DIST_WINDOWS)} s; 'settle s' after the onset, "
           "'final rad' the value at the end). IAE is given only for runs that return to zero.", "",
           "```", table, "```", "",
           f"![Fig. 7]({figs['fig07']})", "",
           f"*Fig. 7* ({figs['fig07']}): top, |R| — identified data as points (coherence ≥ 0.9, green band "
           f"{ident.fits[3].band[0]:.3g}–{ident.fits[3].band[1]:.3g} rad/s) and its order-{ident.fits[3].order} "
           f"fit, which alone defines R in the grey band outside the data — with Q_min = Y N⁻¹ (the paper's "
           f"Q_minS: what step 2a computes; it makes S = 0 and is improper) and the |Q| of every design in the table. Bottom: |RQ| on "
           f"the fit (lines) and on the data (points) for the same designs, with the bound "
           f"{dj['bound']:g}; each legend entry gives the design's exact ‖RQ‖∞ on the fit. Where |RQ| is largest (grid): "
           + "; ".join(f"{p['design']} {p['max_rq_grid']:.3f} at {p['at_rad_s']:.3g} rad/s "
                       f"({'in the data' if p['in_data_band'] else 'where R is the model only'})"
                       for p in results["fig07"]) + ". |Q / Q_min| at "
           f"{results['fig07'][0]['low_rad_s']:g} rad/s: "
           + "; ".join(f"{p['design']} {p['q_over_qmin_low']:.3f}" for p in results["fig07"])
           + " (compare the steady offsets of Fig. 9: the designs with |Q / Q_min| = 1 there return to zero).", "",
           "### Step command and step disturbance (Fig. 8, 9)", "",
           f"![Fig. 8]({figs['fig08']})", "",
           f"*Fig. 8* ({figs['fig08']}): 0.5 rad step command on joint 3 at 0.1 s; PID baseline against the "
           f"2-DOF compensator with the paper's algorithm ({PAPER_CUTOFF:g} rad/s). IAE PID {sc['iae_pid']:.4f}, "
           f"2-DOF {sc['iae_2dof']:.4f} rad·s over {sc['window_s']:.1f} s; largest difference between the two "
           f"{sc['max_abs_difference_rad']:.4f} rad (errors at the end {sc['final_error_pid']:.4f} and "
           f"{sc['final_error_2dof']:.4f} rad: the PID baseline's Ki = 0.1 integrates the gravity and "
           "friction error away slowly; the disturbance observer removes it).", "",
           f"![Fig. 9]({figs['fig09']})", "",
           f"*Fig. 9* ({figs['fig09']}): {DIST_TORQUE:g} Nm step disturbance on joint 3 (onset {DIST_ONSET:g} s "
           f"marked), command 0, every design of the table. Top left: the first 3 s; top right: the same, "
           f"magnified to the 2-DOF designs [mrad]; bottom: each whole record on a log time axis, ○ where it settles. {_disturbance_sentence(results)}"
           + (f" Among the 2-DOF designs the transient IAE ∫|e − final| dt, as a ratio to the PID baseline's, runs "
              f"from {best[1]:.4f} ({best[0]}) to {worst[1]:.4f} ({worst[0]}); the peak ratio from "
              f"{min(x[2] for x in ratios):.4f} to {max(x[2] for x in ratios):.4f}." if best else ""), "",
           "### The stability condition violated, and restored by step 2c (Fig. 10–13)", "",
           f"Drives commissioned with a {vr['tool_mass_kg']:g} kg tool, run without it; R identified on the "
           f"robot as it is ({vr['data_band_rad_s'][0]:.3g}–{vr['data_band_rad_s'][1]:.3g} rad/s; the designs "
           f"use these data with their stable fit and the certificate's bounds outside the band); Q_filter corner "
           f"{vr['cutoff_rad_s']:g} rad/s.", "",
           f"![Fig. 10]({figs['fig10']})", "",
           f"*Fig. 10* ({figs['fig10']}): |R| data, |Q| and |RQ| for Q = Q_min·Q_filter at gain 1: "
           f"‖RQ‖ = {vr['rs_norm_before']:.3f} on the data ({vr['status_before']}).", "",
           f"![Fig. 11]({figs['fig11']})", "",
           f"*Fig. 11* ({figs['fig11']}): 0.2 Nm step disturbance with that Q; deviation [mrad] and torque [Nm] "
           f"on separate axes, and a zoom on the last five periods. Robot: {vr['robot_before']}. The limit "
           f"cycle runs at {lc['deviation']['freq_hz']:.1f} Hz ({lc['deviation']['freq_rad_s']:.0f} rad/s, "
           f"{lc['deviation']['samples_per_period']:.1f} samples per period) with deviation "
           f"±{1e3 * lc['deviation']['half_ptp']:.3f} mrad and the torque switching between ±"
           f"{lc['torque']['half_ptp']:.0f} Nm (measured over {lc['window_s'][0]:.2f}–{lc['window_s'][1]:.2f} s). "
           f"Its frequency lies above the identified band (up to {vr['data_band_rad_s'][1]:.3g} rad/s, marked in "
           "Fig. 10 and 12): the data flags the violation (a sufficient condition), it cannot show the "
           "frequency at which the loop oscillates.", "",
           f"![Fig. 12]({figs['fig12']})", "",
           f"*Fig. 12* ({figs['fig12']}): after step 2c the gain of Q_min is {vr['gain_2c']:.3f} and "
           f"‖RQ‖ = {vr['rs_norm_after']:.3f} on the data ({vr['status_after']}).", "",
           f"![Fig. 13]({figs['fig13']})", "",
           f"*Fig. 13* ({figs['fig13']}): the same disturbance after step 2c, {va['window_s']:g} s. Robot: "
           f"{vr['robot_after']}. The deviation, still rising at 2 s, settles: "
           f"{1e3 * va['final_rad']:.2f} mrad, within 2 % after {va['settling_time_s']:.2f} s, approached "
           f"with a slow mode of τ = {va['slow_time_constant_s']:.2f} s. It does not return to zero because "
           f"step 2c lowered the gain of Q_min: the PID alone (Q = 0) leaves {1e3 * va['pid_only_offset_rad']:.2f} "
           f"mrad, and the design leaves {va['final_rad'] / va['pid_only_offset_rad']:.3f} of it, close to "
           f"1 − g = {va['one_minus_gain']:.3f}. The torque chatter (RMS {va['chatter_nm']['rms']:.3f} Nm, "
           f"peak-to-peak {va['chatter_nm']['ptp']:.3f} Nm in the second half) is encoder quantization "
           f"(quantum {va['encoder_quantum_rad']:.3g} rad) through the controller's high-frequency gain: with "
           f"quantization off its RMS is {va['chatter_no_quantization_nm']['rms']:.4f} Nm, with the "
           f"{va['coulomb_nm']:g} Nm Coulomb friction off it is {va['chatter_no_coulomb_nm']['rms']:.3f} Nm "
           "(about the same: friction is not the cause). It is a small quantization limit cycle: "
           f"{va['chatter_torque']['freq_hz']:.0f} Hz, deviation ±{1e6 * va['chatter_deviation']['half_ptp']:.1f} µrad "
           f"over the last second, against an encoder quantum of {1e6 * va['encoder_quantum_rad']:.1f} µrad; the "
           "±0.3 Nm bursts of the earlier 2 s figure are this chatter (they vanish with quantization off).", "",
           "### The violation case redone: one Q for both payloads", "",
           "R identified (Q = 0) on the robot with its tool and without it; each design below keeps "
           "‖R_k Q‖∞ ≤ 0.95 for both models (the paper's algorithm: step 2c against the worse), and runs the "
           "0.2 Nm step disturbance on both robots; the paper's design for the with-tool model alone is shown "
           "against the model it did not see.", "",
           "| design | ‖R_k Q‖∞ (with tool / without) | with tool | without tool |", "|---|---|---|---|",
           *[f"| {r['design']} | " + " / ".join(f"{v:.3f}" for v in r["certified_norms"])
             + (f" (without-tool model: {r['norm_without_tool_model']:.3f})" if "norm_without_tool_model" in r else "")
             + " | " + " | ".join(
                 (f"{'stable' if r.get(f'{k}: stable') else 'UNSTABLE'}, IAE {r[f'{k}: IAE']:.4g} rad·s, peak "
                  f"{1e3 * r[f'{k}: peak']:.3g} mrad") if f"{k}: stable" in r else "—"
                 for k in ("with tool", "without tool")) + " |"
             for r in results["two_payload"]["rows"]], "",
           "## Figures", ""]
    order = ["ident_j2", "ident_j3"] + [f"fig{k:02d}" for k in range(7, 14)]
    md += [f"- {k}: {figs[k]}" for k in sorted(figs, key=lambda k: order.index(k) if k in order else len(order))]
    md.append("")
    (out / "report.md").write_text("\n".join(md))
