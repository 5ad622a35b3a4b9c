"""Command line: ``qsynth reproduce | design | identify | export | campaign``.

Every failure a user can cause ends with one line ``qsynth: error: …``. Exit status: 0 when
the job succeeded (for ``design``: the design is usable), 1 when a design was computed but is
not usable (a status other than optimal/feasible, or the loop with the true plant is
unstable) or a solver failed, 2 for bad input, 130 when interrupted (Ctrl-C), 143 when terminated
(SIGTERM).

This module imports only the standard library and :mod:`qsynth.core.errors` /
:mod:`qsynth.core.limits`: ``--help`` and argument checks must not pay for python-control, SciPy,
cvxpy, CasADi or matplotlib, which the subcommands import when they run.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import textwrap
import warnings
from pathlib import Path

from qsynth.core.defaults import DEFAULT_NOISE_FACTOR
from qsynth.core.errors import QsynthError, SolverFailure, UsageError
from qsynth.core.limits import (
    DEFAULT_TS,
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
    check_delay_samples,
    sampling_period,
)

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_NOT_USABLE", "EXIT_USAGE", "EXIT_INTERRUPTED", "EXIT_TERMINATED"]

EXIT_OK = 0
EXIT_NOT_USABLE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

EXIT_EPILOG = textwrap.fill(  # the help keeps line breaks (RawDescriptionHelpFormatter)
    "exit status: 0 success (design: a usable design), 1 design not usable (a status other than "
    "optimal, feasible or trivial, the verified ‖RQ‖∞ above the bound, or unstable with the true "
    "plant) or a solver failure, 2 bad input, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).", width=88)



def _fmt(v: float) -> str:
    return f"{v:g}"


def _number(name, allow_zero: bool, hint: str = ""):
    need = "non-negative" if allow_zero else "positive"

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
            raise argparse.ArgumentTypeError(f"{name} must be {need}{hint}, got {text!r}")
        return v

    return parse


def _positive(name, hint=""):
    return _number(name, allow_zero=False, hint=hint)


def _nonnegative(name, hint=""):
    return _number(name, allow_zero=True, hint=hint)


def _sampling_period(text):
    v = _positive("Ts")(text)
    v = sampling_period(v, argparse.ArgumentTypeError)
    lo, hi = TS_RANGE
    if not lo <= v <= hi:
        raise argparse.ArgumentTypeError(
            f"Ts = {_fmt(v)} s is outside the range of controller sampling periods qsynth accepts, "
            f"{_fmt(lo)}–{_fmt(hi)} s (the paper samples at {_fmt(DEFAULT_TS)} s)")
    return v


def _fraction(name):
    def parse(text):
        v = _nonnegative(name)(text)
        if not v < 1:
            raise argparse.ArgumentTypeError(f"{name} must lie in [0, 1), got {text!r}")
        return v

    return parse


def _count(name, low=1, high=None, why=""):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            try:  # 1e6 or 1000.0: a whole number written as a float
                f = float(text)
            except ValueError:
                f = math.nan
            if not (math.isfinite(f) and f.is_integer()):
                raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
            v = int(f)
        if v < low:
            raise argparse.ArgumentTypeError(f"{name} must be at least {low}, got {v}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"{name} must be at most {high}{why}, got {v}")
        return v

    return parse


def _pade_order(text):
    v = _count("Padé order")(text)
    if v > PADE_MAX:
        raise argparse.ArgumentTypeError(
            f"Padé order {v} is above {PADE_MAX}: beyond it the loop realization of R loses accuracy to rounding "
            "(measured: 2 % error at order 16, 21 % at 25) while the Padé model itself is already exact to rounding")
    return v


def _objective(text):
    """``output``, ``input-disturbance`` or ``sum:ALPHA`` (checked fully by DesignProblem)."""
    if text in ("output", "input-disturbance"):
        return text
    if text.startswith("sum:"):
        try:
            alpha = float(text[4:])
        except ValueError:
            alpha = float("nan")
        if math.isfinite(alpha) and alpha >= 0:
            return ("sum", alpha)
    raise argparse.ArgumentTypeError(
        f"objective must be 'output', 'input-disturbance' or 'sum:ALPHA' with ALPHA ≥ 0, got {text!r}")


def _noise_factor(text):
    if text.lower() in ("off", "none"):
        return None
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"noise factor must be a number above 1 or 'off', got {text!r}") from None
    if not (math.isfinite(v) and v > 1):
        raise argparse.ArgumentTypeError(f"noise factor must be a number above 1 or 'off', got {text!r}")
    return v


def _order(text):
    """Q order: an integer in the union of the methods' ranges; the method's own range is
    checked once the method is known (:func:`_check_args`)."""
    lo = min(r[0] for r in ORDER_RANGES.values())
    hi = max(r[1] for r in ORDER_RANGES.values())
    ranges = ", ".join(f"{m} {a}–{b}" for m, (a, b) in ORDER_RANGES.items())
    v = _count("order", low=lo)(text)
    if v > hi:
        raise argparse.ArgumentTypeError(f"order must be at most {hi} ({ranges}), got {v}")
    return v


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Shows the default of every option that does not state it in its help text."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is argparse.SUPPRESS or "default" in text or action.option_strings == []:
            return text
        if isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction)):
            return text
        d = action.default
        shown = "none" if d is None else (_fmt(d) if isinstance(d, float) else str(d))
        return f"{text} (default: {shown})" if text else f"(default: {shown})"


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, exit 2, as for every other bad input
        self.exit(EXIT_USAGE, f"qsynth: error: {message}\n")


_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def _join_negative_values(argv):
    """``--delay -1e-3`` → ``--delay=-1e-3``: argparse reads a value that starts with '-' and is
    not a plain integer or decimal as an option ("expected one argument"); joined, it reaches
    the option's type check, which says what is wrong with it."""
    out = []
    for tok in argv:
        if out and _NEGATIVE_NUMBER.match(tok) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def _wrap(text: str) -> str:
    """Paragraphs (one per line) filled to the terminal-friendly width the help uses."""
    return "\n".join(textwrap.fill(par, width=88) for par in text.split("\n"))


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="qsynth",
        description=_wrap("Design the free parameter Q of a PID-extended 2-DOF compensator with robust "
                          "stability ‖RQ‖∞ < 1 (Shin et al.), verify it exactly, and prove it on a simulated robot."),
        epilog=EXIT_EPILOG,
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    r = sub.add_parser("reproduce", help="the main job: the paper's cases, all synthesizers, the robot experiments",
                       description=_wrap("Reproduce the paper end to end and write a report folder "
                                         "(figures, report.md, results.json)."), epilog=EXIT_EPILOG)
    r.add_argument("--out", type=Path, default=Path("qsynth-report"),
                   help="output folder, created if missing; its parent must exist (default: ./qsynth-report/)")
    r.add_argument("--quick", action="store_true", help="fewer orders and shorter runs (for smoke tests)")

    (clo, chi), (flo, fhi) = ORDER_RANGES["convex"], ORDER_RANGES["fixed-order"]
    d = sub.add_parser("design", help="design Q for your own axis",
                       description=_wrap("Design Q for a joint P = Kt/((J s + B) s) (or any transfer function) and "
                                         "PID gains; R from a perturbation of the plant, a frequency-data CSV or a "
                                         "fitted model. Q is designed in z at --ts against R sampled exactly and "
                                         "certified on the unit circle (--continuous: designed in s, its coefficients "
                                         "at --ts the Tustin image).\nPrints Q as zeros/poles/gain and its coefficients "
                                         "at --ts as second-order sections and as a direct form."),
                       epilog=EXIT_EPILOG)
    g = d.add_argument_group("plant (units: Kt per unit command, J kg m², B N m s/rad)")
    g.add_argument("--kt", type=_positive("Kt"), default=1.0, help="torque constant (default 1: per-unit)")
    g.add_argument("--J", dest="J", type=_positive("J"), default=0.0375, help="inertia (default 0.0375, the paper's)")
    g.add_argument("--B", dest="B", type=_nonnegative("B"), default=0.158,
                   help="viscous damping, > 0 (a frictionless joint: a small B such as 1e-3) (default 0.158)")
    g.add_argument("--plant-tf", metavar="NUM;DEN", help="instead of Kt, J, B: plant numerator and denominator "
                   f"coefficients, e.g. '1;0.0375,0.158,0', at most {PLANT_ORDER_MAX} poles; needs --continuous "
                   "(default: none, use Kt, J, B)")
    g = d.add_argument_group("PID gains (the paper's case 1 by default)")
    g.add_argument("--kp", type=_positive("Kp"), default=0.632, help="proportional gain")
    g.add_argument("--ki", type=_nonnegative("Ki"), default=0.0, help="integral gain")
    g.add_argument("--kv", type=_nonnegative("Kv"), default=0.144, help="derivative (velocity) gain")
    g.add_argument("--tau-d", type=_nonnegative("tau_d"), default=1e-3, help="derivative filter [s] (default 1e-3)")
    g.add_argument("--tau", type=_positive("tau"), default=2e-3, help="factor time constant [s] (default 2e-3)")
    g = d.add_argument_group("plant deviation R")
    g.add_argument("--inertia", type=_positive("inertia factor"), default=None,
                   help="true J / nominal J (default 1.6; not with --plant-tf)")
    g.add_argument("--damping", type=_positive("damping factor"), default=None,
                   help="true B / nominal B (default 1.2; not with --plant-tf)")
    g.add_argument("--delay", type=_nonnegative("delay", " (the true plant's dead time in seconds)"), default=0.6e-3,
                   help=f"true plant delay [s]; a design in z samples it exactly, at most {DELAY_SAMPLES_MAX} whole "
                   "samples of --ts (default 0.6e-3)")
    g.add_argument("--pade", type=_pade_order, default=3,
                   help=f"with --continuous: Padé order of the delay for exact verification, 1–{PADE_MAX} "
                   "(default 3); the discrete design samples the delay exactly and needs none")
    g.add_argument("--r-data", type=Path, action="append",
                   help="CSV of R frequency data (omega_rad_s,re,im[,coherence[,averages]]), e.g. from identify; give it "
                        "several times (and with --r-model) for a model set: Q then meets the bound for every R "
                        "(default: none, R from --inertia/--damping/--delay)")
    g.add_argument("--r-model", type=Path, action="append",
                   help="JSON model of R written by 'qsynth identify'; repeatable like --r-data, at most "
                   f"{MODELS_MAX} models in all (default: none)")
    g = d.add_argument_group("design")
    g.add_argument("--method", choices=["paper", "convex", "fixed-order"], default="paper", help="synthesizer")
    g.add_argument("--order", type=_order,
                   help=f"order of Q: convex {clo}–{chi} (default 8), fixed-order {flo}–{fhi} (default 2); "
                   "the paper's method picks its own")
    g.add_argument("--cutoff", type=_positive("cutoff"), help="paper: filter corner [rad/s] (default: highest feasible)")
    g.add_argument("--gain", type=_positive("gain"), help="paper: fix the gain factor of step 2c (default: computed)")
    g.add_argument("--margin", type=_fraction("margin"), default=0.05, help="‖RQ‖∞ ≤ 1 − margin (default 0.05)")
    g.add_argument("--ts", type=_sampling_period, default=DEFAULT_TS,
                   help=f"controller sampling period [s], {_fmt(TS_RANGE[0])}–{_fmt(TS_RANGE[1])} and with π/Ts above "
                   "the loop bandwidth: Q is designed in z at this period and certified on the unit circle "
                   f"(default {DEFAULT_TS:g})")
    g.add_argument("--continuous", action="store_true",
                   help="design Q in continuous time instead (the paper's published Q's are continuous); its "
                   "coefficients at --ts are then the Tustin image, not certified on the unit circle")
    g.add_argument("--objective", type=_objective, default="output", metavar="{output,input-disturbance,sum:ALPHA}",
                   help="output: ‖W S‖₂ (paper eq. 11); input-disturbance: ‖W_d P S‖₂ (torque disturbance to "
                   "angle, Fig. 9); sum:ALPHA: (‖W S‖₂² + ALPHA ‖W_d P S‖₂²)^½ (default output)")
    g.add_argument("--dc", choices=["auto", "zero", "observer", "free"], default="auto",
                   help="DC condition on Q: auto keeps the PID's integral action (Q(0) = 0 when Ki > 0); "
                   "observer asks the DOB for it when Ki = 0 (Q(0) = Q_min(0)); free imposes nothing (default auto)")
    g.add_argument("--noise-factor", type=_noise_factor, default=DEFAULT_NOISE_FACTOR, metavar="K|off",
                   help="bound |u/q| = |C_Q| ≤ K |C_PID| above --noise-corner through |Q|; off: no bound (default 2)")
    g.add_argument("--noise-corner", type=_positive("noise corner"), default=None,
                   help="where the noise bound starts [rad/s] (default: 0.3 × the design grid's top)")
    d.add_argument("--json", action="store_true", help="print the result as JSON")
    d.add_argument("--bode", type=Path, metavar="PNG",
                   help="write a gain plot of R, Q and RQ; the folder must exist (default: none)")

    i = sub.add_parser("identify", help="estimate R from a CSV of recorded (xi, beta) pairs",
                       description=_wrap("Estimate the plant deviation R = beta/xi (recorded with Q = 0) as "
                                         "frequency data with coherence (H1, Welch) and as a stable rational model."),
                       epilog=EXIT_EPILOG)
    i.add_argument("record", type=Path, help="CSV with columns xi and beta, one sample a row (at most "
                   f"{RECORD_SAMPLES_MAX} rows)")
    i.add_argument("--ts", type=_sampling_period, default=DEFAULT_TS,
                   help=f"sampling period [s], {_fmt(TS_RANGE[0])}–{_fmt(TS_RANGE[1])} (default {DEFAULT_TS:g})")
    i.add_argument("--excitation", choices=["broadband", "step"], default="broadband",
                   help="broadband: H1 with Welch averaging; step: ETFE of the increments (a bin per two samples: "
                   "records of at most 40000 samples)")
    i.add_argument("--nperseg", type=_count("nperseg", low=8, high=NPERSEG_MAX, why=" (nperseg/2 + 1 frequency bins)"),
                   help=f"Welch segment length, 8–{NPERSEG_MAX} (default: n/4 rounded down to a power of 2, at most "
                   f"{NPERSEG_MAX})")
    i.add_argument("--fit-order", type=_count("fit order", high=FIT_ORDER_MAX), default=4,
                   help=f"order of the rational fit, 1–{FIT_ORDER_MAX} (default 4)")
    i.add_argument("--min-coherence", type=_fraction("min-coherence"), default=0.9,
                   help="fit only where coherence exceeds this (default 0.9)")
    i.add_argument("--continuous", action="store_true",
                   help="fit R in s (for 'design --continuous'); by default R is fitted in z at --ts, valid to Nyquist")
    i.add_argument("--out", type=Path, default=Path("."),
                   help="folder for R.csv and R_model.json, created if missing; its parent must exist (default .)")
    i.add_argument("--accept-fit", action="store_true",
                   help=f"write the rational model even when its max relative error against the coherent data "
                   f"exceeds {FIT_ERROR_MAX:g}")

    c = sub.add_parser("campaign", help="Monte-Carlo campaign: one Q of joint 3 on N random robots",
                       description=_wrap("Draw N robots (pose q2, q3, payload 0–3 kg at the tool, friction scale, plant "
                                         "delay; the ranges are printed), design Q of joint 3 against the nominal robot's "
                                         "R, and evaluate it on each: the exact ‖RQ‖∞ of the sample's sampled R and two "
                                         "nonlinear runs on the robot (step disturbance, step command). Writes "
                                         "DIR/campaign.csv (one row a sample), DIR/campaign.json and DIR/worst.png.\n"
                                         "Each finished task's rows are appended to DIR/campaign.csv at once "
                                         "(DIR/campaign_roundK.csv with --redesign), and ordered by sample index when "
                                         "the run ends; a stopped run (Ctrl-C, SIGTERM, a crash) continues with "
                                         "--resume and ends with the same file."),
                       epilog=EXIT_EPILOG)
    c.add_argument("--n", type=_count("--n"), required=True, help="number of samples, at least 1 (required, no default)")
    c.add_argument("--out", type=Path, required=True,
                   help="output folder, created if missing; its parent must exist (required, no default)")
    c.add_argument("--seed", type=_count("--seed", low=0), default=0, help="seed of numpy's default_rng (default 0)")
    c.add_argument("--redesign", action="store_true",
                   help="add the worst sample's R to the design's models and design again, at most 3 rounds")
    c.add_argument("--models", choices=["nominal", "corners"], default="nominal",
                   help="the first design's model set: the nominal robot's R, or also the R of the four corners of "
                        "the payload and q3 ranges at the largest delay (default nominal)")
    c.add_argument("--method", choices=["paper", "convex", "fixed-order"], default="paper", help="synthesizer")
    c.add_argument("--order", type=_order, help="order of Q for convex / fixed-order (default: the method's)")
    c.add_argument("--cutoff", type=_positive("cutoff"),
                   help="paper: filter corner [rad/s] (default: highest feasible)")
    c.add_argument("--workers", type=_count("--workers"), default=2,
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

    # export (issue 13): the code lives in qsynth/export.py
    x = sub.add_parser("export", help="C99 code of the discrete 2-DOF controller, with test vectors",
                       description="Write C99 code (double and float) of the controller's per-sample step, "
                       "test vectors from the Python controller and a C test driver. Without --design: the "
                       "joint-3 design of 'qsynth reproduce' (identification on the robot, the paper's algorithm).",
                       epilog=EXIT_EPILOG)
    x.add_argument("--c", dest="c", type=Path, required=True, metavar="DIR",
                   help="output folder for the C code, created if missing; its parent must exist (required, no default)")
    x.add_argument("--design", type=Path, metavar="JSON", help="a design written by 'qsynth design --json'")
    x.add_argument("--name", default="qsynth_ctrl", help="C prefix of files and symbols (default qsynth_ctrl)")
    x.add_argument("--vectors", type=_count("vectors", high=VECTORS_MAX), default=None,
                   help=f"samples of test vectors, 1–{VECTORS_MAX} (default 10000)")
    x.add_argument("--quick", action="store_true", help="without --design: a shorter identification (smoke tests)")
    return p


def _input_file(option: str, path: Path | None) -> None:
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{option} {str(path)!r} is a directory, not a file")
    if not path.exists():
        raise UsageError(f"{option} {str(path)!r} does not exist")


def _output_file(option: str, path: Path | None) -> None:
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{option} {str(path)!r} is a directory; name a file in it, e.g. {str(path / 'bode.png')!r}")
    parent = path.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise UsageError(f"{option} {str(path)!r}: its folder {str(parent)!r} {what}; create the folder first")


def _output_dir(option: str, path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {str(path)!r} is a file, not a folder; name a new or existing folder")
    if not path.exists() and not path.parent.is_dir():
        raise UsageError(f"{option} {str(path)!r}: its parent folder {str(path.parent)!r} does not exist")


def _plant_tf_poles(text: str) -> int | None:
    """Number of poles of ``--plant-tf 'num;den'`` (the denominator's degree after leading zeros),
    None when the text does not parse (the design command then says why)."""
    try:
        den = [float(x) for x in text.split(";")[1].split(",")]
    except (IndexError, ValueError):
        return None
    while den and den[0] == 0:
        den.pop(0)
    return max(len(den) - 1, 0)


def _check_args(args) -> None:
    """Checks that need no numerics, before any heavy import."""
    if args.command == "reproduce":
        _output_dir("--out", args.out)
    elif args.command == "identify":
        _input_file("record", args.record)
        _output_dir("--out", args.out)
    elif args.command == "campaign":
        _output_dir("--out", args.out)
        from qsynth.jobs.campaign_files import check_out  # standard library only

        check_out(args.out, resume=args.resume, force=args.force)
        if args.cluster is not None and args.scheduler is not None:  # argparse's group already refuses it
            raise UsageError("give --cluster or --scheduler, not both")
        if args.method == "paper" and args.order is not None:
            raise UsageError("--order applies to the convex and fixed-order methods; the paper's algorithm picks its own")
        if args.method != "paper" and args.cutoff is not None:
            raise UsageError(f"--cutoff applies to the paper's method, not '{args.method}'")
        if args.order is not None:
            lo, hi = ORDER_RANGES[args.method]
            if not lo <= args.order <= hi:
                raise UsageError(f"--order {args.order} is outside the {args.method} range {lo}–{hi}")
    elif args.command == "export":
        _output_dir("--c", args.c)
        _input_file("--design", args.design)
    elif args.command == "design":
        for p in args.r_data or ():
            _input_file("--r-data", p)
        for p in args.r_model or ():
            _input_file("--r-model", p)
        _output_file("--bode", args.bode)
        n_models = len(args.r_data or ()) + len(args.r_model or ())
        if n_models > MODELS_MAX:
            raise UsageError(f"{n_models} models of R (--r-data/--r-model) are above the {MODELS_MAX} a design checks")
        if args.plant_tf:
            poles = _plant_tf_poles(args.plant_tf)
            if poles is not None and poles > PLANT_ORDER_MAX:
                raise UsageError(f"--plant-tf has {poles} poles, above the {PLANT_ORDER_MAX} qsynth designs for")
        if not (args.r_data or args.r_model) and not getattr(args, "continuous", False):
            check_delay_samples(args.delay, args.ts, UsageError, "--delay")
        if args.B == 0 and not args.plant_tf:
            raise UsageError(
                "--B 0 (a frictionless joint) is not supported: the PID factorization (paper eq. 15) needs B > 0 "
                "for N = Kt/(J s + B) to be stable, and the general factorization of the double integrator "
                "Kt/(J s²) fails its Bezout check numerically; give a small damping instead, e.g. --B 1e-3")
        if args.method == "paper":
            if args.order is not None:
                raise UsageError("--order applies to the convex and fixed-order methods; the paper's algorithm "
                               "picks its own")
        else:
            if args.cutoff is not None or args.gain is not None:
                raise UsageError(f"--cutoff/--gain apply to the paper's method, not '{args.method}'")
            if args.order is not None:
                lo, hi = ORDER_RANGES[args.method]
                if not lo <= args.order <= hi:
                    raise UsageError(f"--order {args.order} is outside the {args.method} range {lo}–{hi}")


_SYSTEM_REPR = re.compile(r"<(TransferFunction|StateSpace|LinearIOSystem|NonlinearIOSystem)>:?\s*(sys\[\d+\]|\S+)?")
_NUMPY_SCALAR = re.compile(r"np\.(float|int|complex|bool_)\d*\(([^()]*)\)")


def _one_line(exc: BaseException) -> str:
    """The first line of an error's message, with library object reprs made readable: a
    python-control system printed as ``<TransferFunction>: sys[29]`` becomes "a transfer
    function", ``np.float64(nan)`` becomes ``nan``."""
    text = str(exc).strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    line = _SYSTEM_REPR.sub(lambda m: "a transfer function" if m.group(1) == "TransferFunction" else "a system", line)
    return _NUMPY_SCALAR.sub(r"\2", line)


class _Interrupts:
    """Ctrl-C (and SIGTERM, handled the same way) that ends the run even inside CasADi/IPOPT.

    CasADi's IPOPT interface polls for signals between iterations and, on KeyboardInterrupt,
    stops IPOPT, prints a warning and *returns* (the exception does not reach Python), so the
    synthesizer would go on with its next start. Here the first SIGINT therefore (1) raises
    KeyboardInterrupt as usual, (2) silences file descriptor 2 so that native libraries do not
    print their own interruption notices, and (3) arms a 50 ms interval timer whose handler raises
    KeyboardInterrupt again, so the exception lands as soon as Python code runs again.
    cvxpy's solver (Clarabel) does not poll: the interrupt lands when the current solve returns.
    SIGTERM takes the same path (``signum`` tells which signal came first), so the code that
    cleans up on KeyboardInterrupt (a campaign's workers) runs for both.
    """

    def __init__(self):
        self.hit = False
        self.signum = None
        self._saved_fd = None
        self._old = {}
        self._timer = hasattr(signal, "setitimer") and hasattr(signal, "SIGALRM")

    def __enter__(self):
        try:
            self._old[signal.SIGINT] = signal.signal(signal.SIGINT, self._on_sigint)
            self._old[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._on_sigint)
            if self._timer:
                self._old[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._on_alarm)
        except ValueError:  # not the main thread: leave Python's default handling
            self._old.clear()
        return self

    def _on_sigint(self, signum, frame):
        if not self.hit:
            self.hit = True
            self.signum = signum
            try:
                sys.stderr.flush()
                self._saved_fd = os.dup(2)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                os.close(devnull)
            except OSError:  # pragma: no cover - no usable fd 2
                self._saved_fd = None
            if self._timer:
                signal.setitimer(signal.ITIMER_REAL, 0.05, 0.05)
        raise KeyboardInterrupt

    def _on_alarm(self, signum, frame):
        if self.hit:
            raise KeyboardInterrupt

    def restore(self):
        """Stop the timer, give fd 2 back, reinstate the previous handlers (idempotent)."""
        while True:  # the timer may fire once more while this runs
            try:
                if self._timer:
                    signal.setitimer(signal.ITIMER_REAL, 0, 0)
                for sig, handler in self._old.items():
                    signal.signal(sig, handler)
                self._old.clear()
                if self._saved_fd is not None:
                    sys.stderr.flush()
                    os.dup2(self._saved_fd, 2)
                    os.close(self._saved_fd)
                    self._saved_fd = None
                return
            except KeyboardInterrupt:
                continue

    def __exit__(self, *exc):
        self.restore()
        return False

    def outcome(self) -> tuple[int, str]:
        """Exit status and line of the signal that stopped the run."""
        if self.signum == signal.SIGTERM:
            return EXIT_TERMINATED, "qsynth: terminated"
        return EXIT_INTERRUPTED, "qsynth: interrupted"


def _warning_sentence(caught) -> str | None:
    """One sentence for the warnings that numerical libraries raised during a command."""
    if not caught:
        return None
    first = caught[0]
    text = str(first.message).strip().splitlines()[0] if str(first.message).strip() else ""
    more = f" and {len(caught) - 1} more" if len(caught) > 1 else ""
    return (f"qsynth: note: a numerical library warned during this run ({first.category.__name__}: {text}{more}); "
            "the printed verification (‖RQ‖∞ and the closed-loop poles) is computed independently of it")


def _run(args) -> int:
    _check_args(args)
    if args.command == "reproduce":
        from qsynth.app.report import reproduce_command

        reproduce_command(args.out, quick=args.quick)
        return EXIT_OK
    if args.command == "design":
        from qsynth.app.commands import design_command

        out = design_command(args)
        return EXIT_OK if out.get("usable", True) else EXIT_NOT_USABLE
    if args.command == "campaign":
        from qsynth.jobs.engines import (  # standard library only
            EngineError,
            make_engine,
        )

        try:
            engine = make_engine(args.cluster, args.scheduler, args.workers)
        except EngineError as exc:
            raise UsageError(str(exc)) from None
        from qsynth.app.campaign_cmd import campaign_command

        campaign_command(args, engine)
        return EXIT_OK
    if args.command == "export":
        from qsynth.app.export_cmd import export_command

        export_command(args)
        return EXIT_OK
    from qsynth.app.commands import identify_command

    identify_command(args)
    return EXIT_OK


def main(argv=None) -> int:
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, already printed)
        if exc.code == 0:
            raise
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("qsynth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    interrupts = _Interrupts()
    code, message, caught = EXIT_OK, None, []
    try:
        with interrupts, warnings.catch_warnings(record=True) as caught:  # the filters in force decide
            code = _run(args)
    except KeyboardInterrupt:
        code, message = interrupts.outcome()
    except SolverFailure as exc:
        code, message = EXIT_NOT_USABLE, f"qsynth: error: {_one_line(exc)}"
    except (QsynthError, ValueError, OSError) as exc:
        if interrupts.hit:  # a library turned the interrupt into its own error
            code, message = interrupts.outcome()
        else:
            code, message = EXIT_USAGE, f"qsynth: error: {_one_line(exc)}"
    except Exception as exc:
        if interrupts.hit:
            code, message = interrupts.outcome()
        elif os.environ.get("QSYNTH_TRACEBACK"):
            raise
        else:
            code = EXIT_NOT_USABLE
            message = (f"qsynth: error: internal error ({type(exc).__name__}: {_one_line(exc)}); "
                       "set QSYNTH_TRACEBACK=1 for the traceback")
    finally:
        interrupts.restore()
    if message is not None:
        print(message, file=sys.stderr)
    else:
        note = _warning_sentence(caught)
        if note:
            print(note, file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
