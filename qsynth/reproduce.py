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
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["run", "joint3_design", "Joint3Design", "PAPER_CUTOFF"]

CONVEX_ORDERS = (2, 4, 8, 16)
FIXED_ORDERS = (2, 4)
QUICK_CONVEX, QUICK_FIXED = (4,), (2,)
#: Filter corner [rad/s] of the paper-algorithm design of joint 3 that the report runs against
#: the PID (Fig. 7–9) and that ``qsynth export`` writes: the paper's case-1 Q_filter.
PAPER_CUTOFF = 100.0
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
    from qsynth.robot.experiments import RobotSetup, identify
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
    from qsynth.lti import freqresp
    from qsynth.paper_cases import paper_cases, sampled_paper_cases
    from qsynth.plots import gain_plot, response_plot
    from qsynth.robot.experiments import RobotSetup, identify, step_command, step_disturbance, violation_case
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
    say("2/5 identification on the robot: Q = 0, joints 2 and 3 together, multisine, 8 × 12 500 pairs")
    ident = identify(setup, realizations=QUICK_ID_REALIZATIONS if quick else ID_REALIZATIONS, sampled=True)
    step_ident = identify(setup, excitation="step", amplitude=0.5, sampled=True)
    results["identification"] = {
        f"joint {j}": {"points": len(ident.data[j]), "band_rad_s": [ident.data[j].omega[0], ident.data[j].omega[-1]],
                       "median_coherence": float(np.median(ident.data[j].coherence)),
                       "fit_order": ident.fits[j].order, "fit_max_rel_error": ident.fits[j].rel_error,
                       "fit_rms_rel_error": ident.fits[j].rms_rel_error, "nominal_plant": str(setup.plant(j))}
        for j in (2, 3)}
    for j in (2, 3):
        fd, fit = ident.data[j], ident.fits[j]
        sfd = step_ident.data[j]
        w = np.logspace(np.log10(fd.omega[0] / 3), np.log10(3 * fd.omega[-1]), 400)
        figs[f"ident_j{j}"] = gain_plot(out / f"identification_joint{j}.png", fd.omega, {
            "R, step ETFE (paper's excitation)": (sfd.omega, sfd.values),
            "R, H1 multisine": (fd.omega, fd.values), f"R fit (order {fit.order})": (w, freqresp(fit.model, w))},
            title=f"Joint {j}: identified R (Q = 0, 12 500 pairs per run)").name

    # 3. designs for joint 3 ---------------------------------------------------------------------
    f3 = setup.sampled_factors(3)  # joint 3 at Ts = 400 µs: R fitted in z, Q designed in z
    problem = qs.DesignProblem(f3, ident.fits[3].model)
    data_problem = qs.DesignProblem(f3, ident.data[3])
    say(f"3/5 designs for joint 3 on the fitted R: paper, convex {QUICK_CONVEX if quick else CONVEX_ORDERS}, "
        f"fixed-order {QUICK_FIXED if quick else FIXED_ORDERS}")
    rows = order_table(problem, convex_orders=QUICK_CONVEX if quick else CONVEX_ORDERS,
                       fixed_orders=QUICK_FIXED if quick else FIXED_ORDERS, paper_cutoffs=(PAPER_CUTOFF, None))
    pointwise = problem.pointwise_bound()

    # 4. simulations ------------------------------------------------------------------------------
    say("4/5 robot: step command (Fig. 8) and step disturbance (Fig. 9) for every design")
    _, baseline_gains = qs.presets.paper_pid_baseline()
    designs = {"PID baseline": (None, baseline_gains)}
    for r in rows:
        d = r["design"]
        r["label"] = r["method"] if r["order"] in ("-", 0) else f"{r['method']} {r['order']}"
        if d.accepted:
            designs[r["label"]] = (d.Q if d.order or abs(d.Q.D[0, 0]) > 0 else None, None)
    dist = step_disturbance(setup, designs)
    base = dist["PID baseline"][1]
    table_rows = []
    for r in rows:
        d = r["design"]
        m = dist[r["label"]][1] if r["label"] in dist else None
        table_rows.append({
            "method": r["label"], "order": d.order, "weighted_h2": d.objective,
            "ratio_to_pointwise": d.objective_grid / pointwise if pointwise > 0 else None,
            "rs_norm": d.rs_norm, "rs_norm_data": data_problem.rs_verified(d.Q).value,
            "iae_ratio": None if m is None else m.iae / base.iae,
            "peak_ratio": None if m is None else m.peak / base.peak,
            "stable_on_robot": None if m is None else m.stable,
            "status": d.status, "solve_time": d.solve_time, "zpk": d.zpk, "steps": d.steps.as_dict()})
    results["designs_joint3"] = {"weight": "W = 10/(s + 10)", "grid": problem.band, "pointwise_bound": pointwise,
                                 "pid_baseline_disturbance": {"iae": base.iae, "peak": base.peak},
                                 "rows": table_rows}
    paper_label = f"paper (cutoff {PAPER_CUTOFF:g})"
    cmd = step_command(setup, {"PID baseline (Kp 0.76, Kv 0.18, Ki 0.1)": (None, baseline_gains),
                               "2-DOF, paper's algorithm, 100 rad/s": (designs[paper_label][0], None)})
    (r_pid, m_pid), (r_2dof, m_2dof) = cmd.values()
    results["step_command"] = {"amplitude_rad": 0.5, "iae_pid": m_pid.iae, "iae_2dof": m_2dof.iae,
                               "max_abs_difference_rad": float(np.max(np.abs(r_pid.q[:, 2] - r_2dof.q[:, 2]))),
                               "final_error_pid": m_pid.final, "final_error_2dof": m_2dof.final}
    t = r_pid.t
    figs["fig08"] = response_plot(out / "fig08_step_command.png", t, {k: v[0].q[:, 2] for k, v in cmd.items()},
                                  reference=r_pid.r[:, 2], ylabel="joint 3 angle [rad]",
                                  title="Fig. 8: step command, joint 3").name
    figs["fig09"] = response_plot(out / "fig09_step_disturbance.png", t,
                                  {k: dist[k][0].q[:, 2] - setup.config[2] for k in ("PID baseline", paper_label)},
                                  ylabel="joint 3 deviation [rad]",
                                  title="Fig. 9: 0.5 Nm step disturbance on joint 3, command 0").name
    w = problem.omega
    Rw = problem.R_response(w)
    dp = [r["design"] for r in rows if r["label"] == paper_label][0]
    figs["fig07"] = gain_plot(out / "fig07_gain_R_Q_RQ.png", w, {
        "|R| (fit)": Rw, "|Q_min S| = |Y N⁻¹|": f3.q_min_response(w), "|Q| paper, 100 rad/s": freqresp(dp.Q, w),
        "|R Q|": Rw * freqresp(dp.Q, w), "|R| data": (ident.data[3].omega, ident.data[3].values)},
        bound=problem.bound, title="Fig. 7: gain of R, Q_min, RQ (joint 3, ‖RQ‖∞ < 1)").name

    say("5/5 the violation case (Fig. 10–13): drives commissioned with a 3 kg tool, tool removed")
    v = violation_case(realizations=2 if quick else 8)
    vw = v.identification.data[3].omega
    Rv = v.identification.data[3].values
    for key, d, title in (("fig10", v.before, "Fig. 10: Q_min·Q_filter, ‖RQ‖∞ > 1"),
                          ("fig12", v.after, "Fig. 12: after step 2c, ‖RQ‖∞ < 1")):
        figs[key] = gain_plot(out / f"{key}_gain_{'violated' if key == 'fig10' else 'restored'}.png", vw,
                              {"|R| data": Rv, "|Q|": freqresp(d.Q, vw), "|R Q|": Rv * freqresp(d.Q, vw)},
                              bound=d.bound, title=title).name
    for key, which, title in (("fig11", "before", "Fig. 11: disturbance response, condition violated"),
                              ("fig13", "after", "Fig. 13: disturbance response after step 2c")):
        runv, mv = v.runs[which]
        figs[key] = response_plot(out / f"{key}_violation_{which}.png", runv.t,
                                  {"joint 3 deviation [rad]": runv.q[:, 2] - v.setup.config[2],
                                   "torque / 30 Nm": runv.torque[:, 2] / 30.0},
                                  ylabel="rad, or torque / limit", title=f"{title}\n{mv.verdict}").name
    results["violation"] = {
        "tool_mass_kg": 3.0, "cutoff_rad_s": v.before.steps.cutoff,
        "rs_norm_before": v.before.rs_norm, "status_before": v.before.status,
        "robot_before": v.runs["before"][1].verdict,
        "gain_2c": v.after.steps.gain, "rs_norm_after": v.after.rs_norm, "status_after": v.after.status,
        "robot_after": v.runs["after"][1].verdict}

    # the table --------------------------------------------------------------------------------
    cols = [("method", "method", "s"), ("order", "Q order", "d"), ("weighted_h2", "‖WS‖₂", ".4f"),
            ("ratio_to_pointwise", "÷ pointwise", ".2f"), ("rs_norm", "‖RQ‖∞ exact", ".4f"),
            ("rs_norm_data", "‖RQ‖ data", ".4f"), ("iae_ratio", "dist IAE ÷ PID", ".4f"),
            ("peak_ratio", "dist peak ÷ PID", ".4f"), ("status", "status", "s"), ("solve_time", "solve s", ".2f")]
    table = _table(table_rows, cols)
    print("\nThe paper's two design cases (LTI):\n" + case_table)
    results["paper_cases_sampled_table"] = sampled_table
    print(f"\nThe paper's cases at Ts = {qs.lti.DEFAULT_TS * 1e6:g} µs: continuous designs run as their Tustin image "
          "against designs in z, all checked on the unit circle with R sampled exactly (true delay):\n" + sampled_table)
    print("\nJoint 3 of the simulated robot, R identified (fit order "
          f"{ident.fits[3].order}); W = 10/(s+10); pointwise bound {pointwise:.4g}:\n" + table)
    vr = results["violation"]
    print(f"\nViolation case: ‖RQ‖∞ = {vr['rs_norm_before']:.3f} ({vr['robot_before']}); after 2c "
          f"(gain {vr['gain_2c']:.3f}) ‖RQ‖∞ = {vr['rs_norm_after']:.3f} ({vr['robot_after']})")
    sc = results["step_command"]
    print(f"Step command 0.5 rad: IAE PID {sc['iae_pid']:.4f}, 2-DOF {sc['iae_2dof']:.4f} rad·s; "
          f"max |difference| {sc['max_abs_difference_rad']:.4f} rad")

    results["table"] = table
    (out / "results.json").write_text(json.dumps(_plain(results), indent=1))
    _write_report(out, case_table, table, results, figs, ident)
    say(f"wrote {out / 'report.md'}, {out / 'results.json'} and {len(figs)} figures")
    return results


def _write_report(out: Path, case_table: str, table: str, results: dict, figs: dict, ident) -> None:
    idr = results["identification"]
    sc, vr = results["step_command"], results["violation"]
    md = [
        "# qsynth reproduce",
        "",
        "Shin, Fujiune, Suzuki, Okuma, Yamada: *Trajectory Control of Direct Drive Robot using "
        "Two-Degrees-of-Freedom Compensator*, reproduced on a simulated 3-DOF direct-drive arm. "
        "Every number below was computed by this run. Units: rad, s, Nm, rad/s.",
        "",
        "## 1. The paper's two design cases (LTI)",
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
        "## 2. Identification of R on the robot (§5.2)",
        "",
        "Q = 0; joints 2 and 3 excited together by interleaved periodic multisines (1–40 Hz); "
        "H1 over periods and 8 realizations of 12 500 pairs; the paper's 0.5 rad step shown too.",
        "",
    ]
    for j in (2, 3):
        d = idr[f"joint {j}"]
        md.append(f"- joint {j}: nominal {d['nominal_plant']}; {d['points']} lines "
                  f"{d['band_rad_s'][0]:.3g}–{d['band_rad_s'][1]:.3g} rad/s, median coherence "
                  f"{d['median_coherence']:.3f}; fit order {d['fit_order']}, max rel. error {d['fit_max_rel_error']:.3f}")
    md += ["", f"![R joint 2]({figs['ident_j2']}) ![R joint 3]({figs['ident_j3']})", "",
           "## 3. Designs for joint 3, verified, and their disturbance rejection on the robot", "",
           f"Designed in z at Ts = {results['paper_cases_sampled']['Ts'] * 1e6:g} µs on the sampled factors; "
           "‖RQ‖∞ exact on the unit circle on the z-fitted R and on the raw data; disturbance: 0.5 Nm step "
           "on joint 3, IAE and peak of the deviation as ratios to the PID baseline "
           "(Kp 0.76, Kv 0.18, Ki 0.1).", "", "```", table, "```", "",
           f"![Fig. 7]({figs['fig07']})", "",
           "## 4. Step command and step disturbance (Fig. 8, 9)", "",
           f"Step command 0.5 rad on joint 3: IAE PID {sc['iae_pid']:.4f}, 2-DOF {sc['iae_2dof']:.4f} rad·s; "
           f"largest difference between the two responses {sc['max_abs_difference_rad']:.4f} rad "
           f"(final errors {sc['final_error_pid']:.4f} and {sc['final_error_2dof']:.4f} rad: gravity and "
           "friction, which the disturbance observer removes).", "",
           f"![Fig. 8]({figs['fig08']}) ![Fig. 9]({figs['fig09']})", "",
           "## 5. The stability condition violated, and restored by step 2c (Fig. 10–13)", "",
           f"Drives commissioned with a {vr['tool_mass_kg']:g} kg tool, run without it; corner "
           f"{vr['cutoff_rad_s']:g} rad/s. Before: ‖RQ‖∞ = {vr['rs_norm_before']:.3f} — robot: "
           f"{vr['robot_before']}. After 2c (gain {vr['gain_2c']:.3f}): ‖RQ‖∞ = {vr['rs_norm_after']:.3f} — "
           f"robot: {vr['robot_after']}.", "",
           f"![Fig. 10]({figs['fig10']}) ![Fig. 11]({figs['fig11']})", "",
           f"![Fig. 12]({figs['fig12']}) ![Fig. 13]({figs['fig13']})", ""]
    (out / "report.md").write_text("\n".join(md))
