"""The reproduce job's joint-3 step (§5.3): every synthesizer on the identified R, each design
verified on the fit and on the data, run on the robot (step disturbance until settled, step
command), and the gains of Fig. 7 read on the design grid."""

from __future__ import annotations

from typing import Callable

import numpy as np

from qsynth.core.lti import freqresp
from qsynth.core.presets import paper_pid_baseline
from qsynth.jobs.identification_runs import IdentificationResult, stated_outside
from qsynth.jobs.pool import Pool
from qsynth.jobs.reproduce_records import BASELINE, GainCurves, GainPeak, Joint3Designs, Joint3Row, StepCommand
from qsynth.jobs.responses import DIST_WINDOWS, settled_disturbance, step_command
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.models.deviation_model import deviation_model
from qsynth.synth import DesignProblem, synthesize
from qsynth.synth.compare import order_table

__all__ = ["deployable_problem", "robot_q", "CONVEX_ORDERS", "FIXED_ORDERS", "DIST_CONVEX", "DIST_FIXED", "QUICK_CONVEX", "QUICK_FIXED", "SLOW_CONVEX", "SLOW_FIXED",
           "PAPER_CUTOFF", "DIST_TORQUE", "DIST_ONSET", "COMMAND_STEP", "COMMAND_ONSET", "joint3_designs", "step_command_record"]

CONVEX_ORDERS = (2, 4, 8, 16)
#: Orders of the deployable designs (objective "input-disturbance", dc "observer", data, noise, settling):
#: the convex order is the one of least disturbance IAE on the robot among 8, 12, 16 and 32
#: (``benchmarks/deployable.py`` designs and runs them all).
DIST_CONVEX, DIST_FIXED = 12, 4
#: Orders of the deployable designs with ``slow_mode`` (Q(p) = Q_min(p) at the PID loop's slowest
#: pole, docs/deployable.md), which settle sooner: convex 16 and fixed order 4 (the full run only).
SLOW_CONVEX, SLOW_FIXED = 16, 4
FIXED_ORDERS = (2, 4)
QUICK_CONVEX, QUICK_FIXED = (4,), (2,)
#: Filter corner [rad/s] of the paper-algorithm design of joint 3 that the report runs against
#: the PID (Fig. 7–9) and that ``qsynth export`` writes: the paper's case-1 Q_filter.
PAPER_CUTOFF = 100.0
#: Step disturbance of Fig. 9: torque [Nm] on joint 3 and its onset [s].
DIST_TORQUE, DIST_ONSET = 0.5, 0.1
#: Step command of Fig. 8: its size [rad] on joint 3 and its time [s].
COMMAND_STEP, COMMAND_ONSET = 0.5, 0.1


def deployable_problem(f3, ident: IdentificationResult) -> DesignProblem:
    """The loop a drive would run: ‖W_d P S‖₂ with the observer's integral action (Q(1) = Q_min(1)),
    certified on the data (H1 points with their coherence radius, and the fit), the noise bound
    |u/q| ≤ 2 |u/q|_PID above its corner and no mode of Q slower than the PID loop's slowest."""
    return DesignProblem(f3, deviation_model(ident.data[3], f3.Ts, fit=ident.fits[3].model),
                         objective="input-disturbance", dc="observer", settle="pid",
                         r_outside=stated_outside(ident.data[3], ident.fits[3].model))


def _table_task(problem: DesignProblem, convex: tuple, fixed: tuple, paper: tuple, include_pid: bool) -> list[tuple]:
    """(label, design, output objective) of one part of the paper's comparison (a worker's task)."""
    rows = order_table(problem, convex_orders=convex, fixed_orders=fixed, paper_cutoffs=paper, include_pid=include_pid)
    return [(r["method"] if r["order"] in ("-", 0) else f"{r['method']} {r['order']}", r["design"], True) for r in rows]


def _synth_task(problem: DesignProblem, method: str, opts: dict, label: str) -> list[tuple]:
    """(label, design, output objective) of one deployable design (a worker's task)."""
    return [(label, synthesize(problem, method, **opts), False)]


def _designs(problem: DesignProblem, f3, ident: IdentificationResult, quick: bool, say: Callable,
             pool: Pool | None = None, after_submit: Callable | None = None) -> list[tuple]:
    """(label, design, output objective) of every design: the paper's comparison (the output
    objective, on the fit), then the deployable problem (:func:`deployable_problem`) by every
    synthesizer, H∞ model matching included. Independent designs run on ``pool``'s workers
    (the fixed-order orders of one problem together: each starts from the one below); the
    rows come back in this order whatever the workers. ``after_submit()`` runs once every
    design is submitted, before the first result is awaited (to queue other work behind them)."""
    convex, fixed = (QUICK_CONVEX, QUICK_FIXED) if quick else (CONVEX_ORDERS, FIXED_ORDERS)
    say(f"3/5 designs for joint 3 on the fitted R (the paper's objective): paper, convex {convex}, fixed-order {fixed}")
    n_convex, n_fixed = (QUICK_CONVEX[-1], QUICK_FIXED[-1]) if quick else (DIST_CONVEX, DIST_FIXED)
    deploy = deployable_problem(f3, ident)
    slow = () if quick else (("fixed-order", {"order": SLOW_FIXED, "slow_mode": True},
                              f"fixed-order · deployable slow {SLOW_FIXED}"),
                             ("convex", {"order": SLOW_CONVEX, "slow_mode": True}, f"convex · deployable slow {SLOW_CONVEX}"))
    say(f"3/5 deployable designs for joint 3 (‖W_d P S‖₂, dc = observer, certified on the data, noise bound, "
        f"settling): paper, convex {n_convex}, fixed-order {n_fixed}, H∞"
        + ("" if quick else f"; with slow_mode convex {SLOW_CONVEX}, fixed-order {SLOW_FIXED}"))
    pool = Pool(1) if pool is None else pool
    # the longest tasks first, so that they start first
    deploy_tasks = {label: pool.submit(_synth_task, deploy, m, opts, label) for m, opts, label in (
        ("fixed-order", {"order": n_fixed}, f"fixed-order · deployable {n_fixed}"), *slow[:1],
        ("convex", {"order": n_convex}, f"convex · deployable {n_convex}"), *slow[1:],
        ("hinf", {}, "hinf · deployable"),
        ("paper", {}, "paper · deployable"))}
    fixed_task = pool.submit(_table_task, problem, (), fixed, (), False)
    table_task = pool.submit(_table_task, problem, convex, (), (PAPER_CUTOFF, None), True)
    if after_submit is not None:
        after_submit()
    out = table_task.result() + fixed_task.result()
    order = ("paper", "convex", "fixed-order", "hinf")  # the rows: by method, slow_mode after each
    for label in sorted(deploy_tasks, key=lambda k: (order.index(k.split(" ")[0]), " slow " in k)):
        out += deploy_tasks[label].result()
    return out


def robot_q(d):
    """The Q a design runs with on the robot (None: Q = 0, the PID alone)."""
    return d.Q if d.order or abs(d.Q.D[0, 0]) > 0 else None


def _row(label: str, d, output: bool, problem: DesignProblem, data_problem: DesignProblem, pointwise: float,
         dist: dict, commands: dict, paper_label: str) -> Joint3Row:
    base = dist[BASELINE][1]
    m = dist[label][1] if label in dist else None
    c = commands[label][1] if label in commands else None
    return Joint3Row(
        label=label, design=d, robot_q=robot_q(d) if label in dist else None,
        # ÷ the pointwise bound of the output objective only: the disturbance path's is ~0 (Q_min meets it)
        ratio_to_pointwise=d.objective_grid / pointwise if pointwise > 0 and output else None,
        noise_ratio=d.noise_gain / d.noise_gain_nominal,
        rs_norm_fit_exact=problem.rs_verified(d.Q).value, rs_norm_data=data_problem.rs_verified(d.Q).value,
        disturbance=m, command=c,
        iae_ratio=None if m is None or not np.isfinite(m.iae_fixed) else m.iae_fixed / base.iae_fixed,
        peak_ratio=None if m is None else m.peak / base.peak,
        iae_transient_ratio=None if m is None else m.iae_transient / base.iae_transient,
        command_iae_ratio=None if c is None else c.iae / commands[paper_label][1].iae)


def _curves(problem: DesignProblem, f3) -> GainCurves:
    w = problem.omega
    # Q_min = Y N⁻¹ on the grid (factors that carry their own response, e.g. sampled ones, give it)
    qmin_w = f3.q_min_response(w) if hasattr(f3, "q_min_response") else freqresp(f3.Y_over_N, w)
    return GainCurves(w, problem.R_response(w), qmin_w)


def _peaks(rows, curves: GainCurves, band) -> tuple[GainPeak, ...]:
    """Fig. 7's numbers: where |RQ| is largest on the grid, and |Q / Q_min| at its low end."""
    w, lo, hi = curves.omega, band[0], band[1]
    out = []
    for r in rows:
        g = np.abs(curves.R * freqresp(r.design.Q, w))
        wp = float(w[int(np.argmax(g))])
        dc = complex(freqresp(r.design.Q, w[:1])[0] / curves.q_min[0])
        out.append(GainPeak(r.label, float(g.max()), wp, bool(lo <= wp <= hi), abs(dc), float(w[0])))
    return tuple(out)


def joint3_designs(setup: RobotSetup, ident: IdentificationResult, quick: bool, say: Callable,
                   pool: Pool | None = None, after_submit: Callable | None = None) -> Joint3Designs:
    """Design joint 3 at Ts on the identified R with every synthesizer (on ``pool``'s workers),
    verify each on the fit and on the data, and run each accepted design on the robot (step
    disturbance until settled, step command)."""
    f3 = setup.sampled_factors(3)  # joint 3 at Ts = 400 µs: R fitted in z, Q designed in z
    # the paper's comparison: its objective on the fit, no noise bound (the paper has none)
    problem = DesignProblem(f3, ident.fits[3].model, noise_factor=None)
    # every Q's certificate on the data: the H1 data with their coherence radius and the identified fit
    data_problem = DesignProblem(f3, deviation_model(ident.data[3], f3.Ts, fit=ident.fits[3].model),
                                 r_outside=stated_outside(ident.data[3], ident.fits[3].model))
    designs = _designs(problem, f3, ident, quick, say, pool, after_submit)
    pointwise = problem.pointwise_bound()
    say("4/5 robot: step command (Fig. 8) and step disturbance (Fig. 9) for every design, each run until settled")
    _, baseline_gains = paper_pid_baseline()
    runs = {BASELINE: (None, baseline_gains)}
    runs.update({label: (robot_q(d), None) for label, d, _ in designs if d.accepted})
    dist = settled_disturbance(setup, runs, torque=DIST_TORQUE, t_step=DIST_ONSET)
    paper_label = f"paper (cutoff {PAPER_CUTOFF:g})"
    # the step command of Fig. 8 for every design: tracking kept?
    commands = step_command(setup, runs, amplitude=COMMAND_STEP, t_step=COMMAND_ONSET)
    rows = tuple(_row(label, d, output, problem, data_problem, pointwise, dist, commands, paper_label)
                 for label, d, output in designs)
    curves = _curves(problem, f3)
    shown = [r for r in rows if r.robot_q is not None]
    return Joint3Designs(
        problem=problem, data_problem=data_problem, pointwise=pointwise, noise_frequency=0.5 * np.pi / f3.Ts,
        noise_gain_pid=float(designs[0][1].noise_gain_nominal), baseline_gains=baseline_gains, torque=DIST_TORQUE,
        onset=DIST_ONSET, windows=DIST_WINDOWS, cutoff=PAPER_CUTOFF, paper_label=paper_label, rows=rows,
        disturbance=dist, commands=commands, curves=curves, peaks=_peaks(shown, curves, ident.fits[3].band))


def step_command_record(designs: Joint3Designs) -> StepCommand:
    """Fig. 8 from the designs' command runs: the PID baseline against the paper design."""
    pid, two = designs.commands[BASELINE], designs.commands[designs.paper_label]
    return StepCommand(COMMAND_STEP, COMMAND_ONSET, pid, two,
                       float(np.max(np.abs(pid[0].q[:, 2] - two[0].q[:, 2]))))

