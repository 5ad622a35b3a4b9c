"""The command line's parser: one builder per subcommand (``qsynth reproduce | design | identify |
campaign | export | sil``).

Standard library, :mod:`qsynth.core.defaults` and :mod:`qsynth.core.limits` only: ``--help``
imports no numerics.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from qsynth.app.arguments import (
    Parser,
    count,
    fmt,
    fraction,
    noise_factor,
    nonnegative,
    objective,
    pade_order,
    period,
    positive,
    q_order,
    settle_time,
    wrap,
)
from qsynth.app.exits import EXIT_EPILOG
from qsynth.core.defaults import DEFAULT_MARGIN, DEFAULT_NOISE_FACTOR, DEFAULT_TS
from qsynth.core.limits import (
    DELAY_SAMPLES_MAX,
    FIT_ERROR_MAX,
    FIT_ORDER_MAX,
    MODELS_MAX,
    NPERSEG_MAX,
    ORDER_RANGES,
    PADE_MAX,
    PLANT_ORDER_MAX,
    RECORD_SAMPLES_MAX,
    TS_RANGE,
    VECTORS_MAX,
)

__all__ = ["build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``qsynth``: a subparser per subcommand, in the order the help lists them."""
    p = Parser(
        prog="qsynth",
        description=wrap("Design the free parameter Q of a PID-extended 2-DOF compensator with robust "
                         "stability ‖RQ‖∞ < 1 (Shin et al.), verify it exactly, and prove it on a simulated robot."),
        epilog=EXIT_EPILOG,
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for add in (_reproduce, _design, _identify, _campaign, _export, _sil):
        add(sub)
    return p


def _reproduce(sub) -> None:
    r = sub.add_parser("reproduce", help="the main job: the paper's cases, all synthesizers, the robot experiments",
                       description=wrap("Reproduce the paper end to end and write a report folder "
                                        "(figures, report.md, results.json)."), epilog=EXIT_EPILOG)
    r.add_argument("--out", type=Path, default=Path("qsynth-report"),
                   help="output folder, created if missing; its parent must exist (default: ./qsynth-report/)")
    r.add_argument("--quick", action="store_true", help="fewer orders and shorter runs (for smoke tests)")
    r.add_argument("--workers", type=count("--workers", high=64), default=None,
                   help="worker processes for the independent designs and cases (default: $QSYNTH_WORKERS, else "
                        "one per core); the results do not depend on it")


def _design(sub) -> None:
    d = sub.add_parser("design", help="design Q for your own axis",
                       description=wrap("Design Q for a joint P = Kt/((J s + B) s) (or any transfer function) and "
                                        "PID gains; R from a perturbation of the plant, a frequency-data CSV or a "
                                        "fitted model. Q is designed in z at --ts against R sampled exactly and "
                                        "certified on the unit circle (--continuous: designed in s, its coefficients "
                                        "at --ts the Tustin image).\nPrints Q as zeros/poles/gain and its coefficients "
                                        "at --ts as second-order sections and as a direct form."),
                       epilog=EXIT_EPILOG)
    _design_plant(d)
    _design_gains(d)
    _design_deviation(d)
    _design_synthesis(d)
    d.add_argument("--json", action="store_true", help="print the result as JSON")
    d.add_argument("--bode", type=Path, metavar="PNG",
                   help="write a gain plot of R, Q and RQ; the folder must exist (default: none)")


def _design_plant(d) -> None:
    g = d.add_argument_group("plant (units: Kt per unit command, J kg m², B N m s/rad)")
    g.add_argument("--kt", type=positive("Kt"), default=1.0, help="torque constant (default 1: per-unit)")
    g.add_argument("--J", dest="J", type=positive("J"), default=0.0375, help="inertia (default 0.0375, the paper's)")
    g.add_argument("--B", dest="B", type=nonnegative("B"), default=0.158,
                   help="viscous damping, > 0 (a frictionless joint: a small B such as 1e-3) (default 0.158)")
    g.add_argument("--plant-tf", metavar="NUM;DEN", help="instead of Kt, J, B: plant numerator and denominator "
                   f"coefficients, e.g. '1;0.0375,0.158,0', at most {PLANT_ORDER_MAX} poles; needs --continuous "
                   "(default: none, use Kt, J, B)")


def _design_gains(d) -> None:
    g = d.add_argument_group("PID gains (the paper's case 1 by default)")
    g.add_argument("--kp", type=positive("Kp"), default=0.632, help="proportional gain")
    g.add_argument("--ki", type=nonnegative("Ki"), default=0.0, help="integral gain")
    g.add_argument("--kv", type=nonnegative("Kv"), default=0.144, help="derivative (velocity) gain")
    g.add_argument("--tau-d", type=nonnegative("tau_d"), default=1e-3, help="derivative filter [s] (default 1e-3)")
    g.add_argument("--tau", type=positive("tau"), default=2e-3, help="factor time constant [s] (default 2e-3)")


def _design_deviation(d) -> None:
    g = d.add_argument_group("plant deviation R")
    g.add_argument("--inertia", type=positive("inertia factor"), default=None,
                   help="true J / nominal J (default 1.6; not with --plant-tf)")
    g.add_argument("--damping", type=positive("damping factor"), default=None,
                   help="true B / nominal B (default 1.2; not with --plant-tf)")
    g.add_argument("--delay", type=nonnegative("delay", " (the true plant's dead time in seconds)"), default=0.6e-3,
                   help=f"true plant delay [s]; a design in z samples it exactly, at most {DELAY_SAMPLES_MAX} whole "
                   "samples of --ts (default 0.6e-3)")
    g.add_argument("--pade", type=pade_order, default=3,
                   help=f"with --continuous: Padé order of the delay for exact verification, 1–{PADE_MAX} "
                   "(default 3); the discrete design samples the delay exactly and needs none")
    g.add_argument("--r-data", type=Path, action="append",
                   help="CSV of R frequency data (omega_rad_s,re,im[,coherence[,averages]]), e.g. from identify; give it "
                        "several times (and with --r-model) for a model set: Q then meets the bound for every R "
                        "(default: none, R from --inertia/--damping/--delay)")
    g.add_argument("--r-model", type=Path, action="append",
                   help="JSON model of R written by 'qsynth identify'; repeatable like --r-data, at most "
                   f"{MODELS_MAX} models in all (default: none)")
    g.add_argument("--r-outside", type=nonnegative("r-outside", " (a bound on |R| where the data were not measured)"),
                   default=None, metavar="MAX",
                   help="with --r-data: the bound on |R| you state below and above the data's band, where R was "
                   "not measured; without it a design on data that stop below Nyquist (or start above the "
                   "grid's lowest frequency) is not accepted, and says which |R| it would tolerate there")


def _design_synthesis(d) -> None:
    (clo, chi), (flo, fhi) = ORDER_RANGES["convex"], ORDER_RANGES["fixed-order"]
    g = d.add_argument_group("design")
    g.add_argument("--method", choices=["paper", "convex", "fixed-order", "hinf"], default="paper",
                   help="synthesizer (hinf: H∞ model matching, the performance weight's gain maximized)")
    g.add_argument("--order", type=q_order,
                   help=f"order of Q: convex {clo}–{chi} (default 8), fixed-order {flo}–{fhi} (default 2); "
                   "the paper's and the H∞ method pick their own")
    g.add_argument("--cutoff", type=positive("cutoff"), help="paper: filter corner [rad/s] (default: highest feasible)")
    g.add_argument("--gain", type=positive("gain"), help="paper: fix the gain factor of step 2c (default: computed)")
    g.add_argument("--slow-mode", action="store_true",
                   help="convex, fixed-order: also require Q(p) = Q_min(p) at the PID loop's slowest pole p, which takes that "
                   "mode out of the disturbance response (faster settling, a larger peak; docs/deployable.md)")
    g.add_argument("--margin", type=fraction("margin"), default=DEFAULT_MARGIN,
                   help=f"‖RQ‖∞ ≤ 1 − margin (default {DEFAULT_MARGIN:g})")
    g.add_argument("--ts", type=period, default=DEFAULT_TS,
                   help=f"controller sampling period [s], {fmt(TS_RANGE[0])}–{fmt(TS_RANGE[1])} and with π/Ts above "
                   "the loop bandwidth: Q is designed in z at this period and certified on the unit circle "
                   f"(default {DEFAULT_TS:g})")
    g.add_argument("--continuous", action="store_true",
                   help="design Q in continuous time instead (the paper's published Q's are continuous); its "
                   "coefficients at --ts are then the Tustin image, not certified on the unit circle")
    g.add_argument("--objective", type=objective, default="input-disturbance",
                   metavar="{output,input-disturbance,sum:ALPHA}",
                   help="input-disturbance: ‖W_d P S‖₂ (torque disturbance to angle, the loop a drive runs); "
                   "output: ‖W S‖₂ (the paper's eq. 11); sum:ALPHA: (‖W S‖₂² + ALPHA ‖W_d P S‖₂²)^½ "
                   "(default input-disturbance)")
    g.add_argument("--dc", choices=["auto", "zero", "observer", "free"], default=None,
                   help="DC condition on Q: auto keeps the PID's integral action (Q(0) = 0 when Ki > 0); "
                   "observer asks the DOB for it when Ki = 0 (Q(0) = Q_min(0)); free imposes nothing "
                   "(default: observer when Ki = 0 for convex, fixed-order and hinf; auto otherwise and for the "
                   "paper's algorithm, whose single gain cannot hold a DC condition)")
    g.add_argument("--settle", type=settle_time, default="pid", metavar="pid|off|SECONDS",
                   help="settling constraint: no mode of Q slower than the PID loop's slowest (pid), than "
                   "SECONDS, or none (off) (default pid)")
    g.add_argument("--noise-factor", type=noise_factor, default=DEFAULT_NOISE_FACTOR, metavar="K|off",
                   help="bound |u/q| = |C_Q| ≤ K |C_PID| above --noise-corner through |Q|; off: no bound (default 2)")
    g.add_argument("--noise-corner", type=positive("noise corner"), default=None,
                   help="where the noise bound starts [rad/s] (default: 0.3 × the design grid's top)")


def _identify(sub) -> None:
    i = sub.add_parser("identify", help="estimate R from a CSV of recorded (xi, beta) pairs",
                       description=wrap("Estimate the plant deviation R = beta/xi (recorded with Q = 0) as "
                                        "frequency data with coherence (H1, Welch) and as a stable rational model. "
                                        "Record over the whole axis the loop runs on, (0, π/Ts]: e.g. a periodic "
                                        "multisine with lines up to about 0.9 × Nyquist, its amplitude falling where "
                                        "the PID's derivative path rises so the torque stays within its limit, in one "
                                        "record or a sequence of bands. A design on data that stop below Nyquist "
                                        "is accepted only under a bound on |R| above them that you state "
                                        "('qsynth design --r-outside')."),
                       epilog=EXIT_EPILOG)
    i.add_argument("record", type=Path, help="CSV with columns xi and beta, one sample a row (at most "
                   f"{RECORD_SAMPLES_MAX} rows)")
    i.add_argument("--ts", type=period, default=DEFAULT_TS,
                   help=f"sampling period [s], {fmt(TS_RANGE[0])}–{fmt(TS_RANGE[1])} (default {DEFAULT_TS:g})")
    i.add_argument("--excitation", choices=["broadband", "step"], default="broadband",
                   help="broadband: H1 with Welch averaging; step: ETFE of the increments (a bin per two samples: "
                   "records of at most 40000 samples)")
    i.add_argument("--nperseg", type=count("nperseg", low=8, high=NPERSEG_MAX, why=" (nperseg/2 + 1 frequency bins)"),
                   help=f"Welch segment length, 8–{NPERSEG_MAX} (default: n/4 rounded down to a power of 2, at most "
                   f"{NPERSEG_MAX})")
    i.add_argument("--fit-order", type=count("fit order", high=FIT_ORDER_MAX), default=4,
                   help=f"order of the rational fit, 1–{FIT_ORDER_MAX} (default 4)")
    i.add_argument("--min-coherence", type=fraction("min-coherence"), default=0.9,
                   help="fit only where coherence exceeds this (default 0.9)")
    i.add_argument("--continuous", action="store_true",
                   help="fit R in s (for 'design --continuous'); by default R is fitted in z at --ts, valid to Nyquist")
    i.add_argument("--out", type=Path, default=Path("."),
                   help="folder for R.csv and R_model.json, created if missing; its parent must exist (default .)")
    i.add_argument("--accept-fit", action="store_true",
                   help=f"write the rational model even when its max relative error against the coherent data "
                   f"exceeds {FIT_ERROR_MAX:g}")


def _campaign(sub) -> None:
    c = sub.add_parser("campaign", help="Monte-Carlo campaign: one Q of joint 3 on N random robots",
                       description=wrap("Draw N robots (pose q2, q3, payload 0–3 kg at the tool, friction scale, plant "
                                        "delay; the ranges are printed), design Q of joint 3 against the nominal robot's "
                                        "R, and evaluate it on each: the exact ‖RQ‖∞ of the sample's sampled R and two "
                                        "nonlinear runs on the robot (step disturbance, step command). Writes "
                                        "DIR/campaign.csv (one row a sample), DIR/campaign.json and DIR/worst.png.\n"
                                        "Each finished task's rows are appended to DIR/campaign.csv at once "
                                        "(DIR/campaign_roundK.csv with --redesign), and ordered by sample index when "
                                        "the run ends; a stopped run (Ctrl-C, SIGTERM, a crash) continues with "
                                        "--resume and ends with the same file."),
                       epilog=EXIT_EPILOG)
    c.add_argument("--n", type=count("--n"), required=True, help="number of samples, at least 1 (required, no default)")
    c.add_argument("--out", type=Path, required=True,
                   help="output folder, created if missing; its parent must exist (required, no default)")
    c.add_argument("--seed", type=count("--seed", low=0), default=0, help="seed of numpy's default_rng (default 0)")
    c.add_argument("--redesign", action="store_true",
                   help="add the worst sample's R to the design's models and design again, at most 3 rounds")
    c.add_argument("--models", choices=["nominal", "corners"], default="nominal",
                   help="the first design's model set: the nominal robot's R, or also the R of the four corners of "
                        "the payload and q3 ranges at the largest delay (default nominal)")
    c.add_argument("--method", choices=["paper", "convex", "fixed-order"], default="paper", help="synthesizer")
    c.add_argument("--order", type=q_order, help="order of Q for convex / fixed-order (default: the method's)")
    c.add_argument("--cutoff", type=positive("cutoff"),
                   help="paper: filter corner [rad/s] (default: highest feasible)")
    c.add_argument("--workers", type=count("--workers"), default=2,
                   help="worker processes of the process pool or the LocalCluster (default 2)")
    eng = c.add_mutually_exclusive_group()
    eng.add_argument("--cluster", choices=["local", "serial"],
                     help="local: a dask.distributed LocalCluster (optional extra 'dask'); serial: this process "
                     "(default: a local process pool)")
    eng.add_argument("--scheduler", metavar="ADDRESS", help="a running dask scheduler, e.g. tcp://host:8786 "
                     "(default: none)")
    again = c.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the stopped run in --out: its recorded rows are kept and only the missing "
                            "samples are evaluated (the options must be the run's; the engine may differ)")
    again.add_argument("--force", action="store_true",
                       help="replace the campaign an --out already holds (its campaign files are removed first; "
                            "without --force or --resume such an --out is refused)")


def _export(sub) -> None:
    x = sub.add_parser("export", help="C99 code of the discrete 2-DOF controller, with test vectors",
                       description="Write C99 code (double and float) of the controller's per-sample step, "
                       "test vectors from the Python controller and a C test driver. Without --design: the "
                       "joint-3 design of 'qsynth reproduce' (identification on the robot, the paper's algorithm).",
                       epilog=EXIT_EPILOG)
    x.add_argument("--c", dest="c", type=Path, required=True, metavar="DIR",
                   help="output folder for the C code, created if missing; its parent must exist (required, no default)")
    x.add_argument("--design", type=Path, metavar="JSON", help="a design written by 'qsynth design --json'")
    x.add_argument("--name", default="qsynth_ctrl", help="C prefix of files and symbols (default qsynth_ctrl)")
    x.add_argument("--vectors", type=count("vectors", high=VECTORS_MAX), default=None,
                   help=f"samples of test vectors, 1–{VECTORS_MAX} (default 10000)")
    x.add_argument("--quick", action="store_true", help="without --design: a shorter identification (smoke tests)")
    x.add_argument("--u-max", dest="u_max", type=positive("--u-max"), metavar="U",
                   help="actuator limit in units of the command u: the step saturates u to ±U and the observer "
                        "sees the saturated command (no wind-up); default: no limit")


def _sil(sub) -> None:
    s = sub.add_parser("sil", help="software in the loop: the exported C controller on the simulated robot",
                       description=wrap("Export the controller's C code, compile it (double and float32), run it "
                                        "every sample as joint 3's controller on the simulated robot (5 s, command "
                                        "steps and a disturbance pulse, u saturated at the drive's 30 Nm) beside the "
                                        "Python controller in the same loop, and print the largest deviations of the "
                                        "joint angles and commands. Without --design: the joint-3 design of 'qsynth "
                                        "reproduce'. Exit 0 when the angles agree within 1e-9 rad (double) and 1e-5 "
                                        "rad (float32), 1 otherwise."), epilog=EXIT_EPILOG)
    s.add_argument("--design", type=Path, metavar="JSON", help="a design written by 'qsynth design --json'")
    s.add_argument("--out", type=Path, metavar="DIR",
                   help="folder to keep the export and the compiled libraries in, created if missing; its parent "
                        "must exist (default: a temporary folder, removed)")
    s.add_argument("--quick", action="store_true", help="without --design: a shorter identification (smoke tests)")
