"""Command line: ``qsynth reproduce | design | identify | export``.

Every failure a user can cause ends with one line ``qsynth: error: …`` and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .errors import QsynthError

__all__ = ["main"]

EXIT_USAGE = 2


class CLIError(QsynthError, ValueError):
    """Bad command-line input."""


def _number(name, allow_zero: bool):
    need = "non-negative" if allow_zero else "positive"

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (np.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
            raise argparse.ArgumentTypeError(f"{name} must be {need}, got {text!r}")
        return v

    return parse


def _positive(name):
    return _number(name, allow_zero=False)


def _nonnegative(name):
    return _number(name, allow_zero=True)


def _order(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"order must be an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"order must be at least 1, got {v}")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for every other bad input
        self.exit(EXIT_USAGE, f"qsynth: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="qsynth",
        description="Design the free parameter Q of a PID-extended 2-DOF compensator with robust "
        "stability ‖R Q‖∞ < 1 (Shin et al.), verify it exactly, and prove it on a simulated robot.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    r = sub.add_parser("reproduce", help="the main job: the paper's cases, all synthesizers, the robot experiments",
                       description="Reproduce the paper end to end and write a report folder "
                       "(figures, report.md, results.json).")
    r.add_argument("--out", type=Path, default=Path("qsynth-report"), help="output folder (default ./qsynth-report/)")
    r.add_argument("--quick", action="store_true", help="fewer orders and shorter runs (for smoke tests)")

    d = sub.add_parser("design", help="design Q for your own axis",
                       description="Design Q for a joint P = Kt/((J s + B) s) (or any transfer function) and "
                       "PID gains; R from a perturbation of the plant, a frequency-data CSV or a fitted model.")
    g = d.add_argument_group("plant (units: Kt per unit command, J kg m², B N m s/rad)")
    g.add_argument("--kt", type=_positive("Kt"), default=1.0, help="torque constant (default 1: per-unit)")
    g.add_argument("--J", dest="J", type=_positive("J"), default=0.0375, help="inertia (default 0.0375, the paper's)")
    g.add_argument("--B", dest="B", type=_nonnegative("B"), default=0.158, help="viscous damping (default 0.158)")
    g.add_argument("--plant-tf", metavar="NUM;DEN", help="instead of Kt, J, B: plant numerator and denominator "
                   "coefficients, e.g. '1;0.0375,0.158,0'")
    g = d.add_argument_group("PID gains (the paper's case 1 by default)")
    g.add_argument("--kp", type=_positive("Kp"), default=0.632)
    g.add_argument("--ki", type=_nonnegative("Ki"), default=0.0)
    g.add_argument("--kv", type=_nonnegative("Kv"), default=0.144)
    g.add_argument("--tau-d", type=_nonnegative("tau_d"), default=1e-3, help="derivative filter [s] (default 1e-3)")
    g.add_argument("--tau", type=_positive("tau"), default=2e-3, help="factor time constant [s] (default 2e-3)")
    g = d.add_argument_group("plant deviation R")
    g.add_argument("--inertia", type=_positive("inertia factor"), default=None, help="true J / nominal J (default 1.6)")
    g.add_argument("--damping", type=_positive("damping factor"), default=None, help="true B / nominal B (default 1.2)")
    g.add_argument("--delay", type=_nonnegative("delay"), default=0.6e-3, help="true plant delay [s] (default 0.6e-3)")
    g.add_argument("--pade", type=_order, default=3, help="Padé order of the delay for exact verification (default 3)")
    g.add_argument("--r-data", type=Path, help="CSV of R frequency data (omega_rad_s,re,im[,coherence]), e.g. from identify")
    g.add_argument("--r-model", type=Path, help="JSON model of R written by 'qsynth identify'")
    g = d.add_argument_group("design")
    g.add_argument("--method", choices=["paper", "convex", "fixed-order"], default="paper")
    g.add_argument("--order", type=_order, help="order of Q (convex, fixed-order)")
    g.add_argument("--cutoff", type=_positive("cutoff"), help="paper: filter corner [rad/s] (default: highest feasible)")
    g.add_argument("--gain", type=_positive("gain"), help="paper: fix the gain factor of step 2c")
    g.add_argument("--margin", type=_nonnegative("margin"), default=0.05, help="‖RQ‖∞ ≤ 1 − margin (default 0.05)")
    g.add_argument("--ts", type=_positive("Ts"), default=400e-6, help="sampling period for the coefficients [s] (default 400e-6)")
    d.add_argument("--json", action="store_true", help="print the result as JSON")
    d.add_argument("--bode", type=Path, metavar="PNG", help="write a gain plot of R, Q and RQ")

    i = sub.add_parser("identify", help="estimate R from a CSV of recorded (xi, beta) pairs",
                       description="Estimate the plant deviation R = beta/xi (recorded with Q = 0) as frequency "
                       "data with coherence (H1, Welch) and as a stable rational model.")
    i.add_argument("record", type=Path, help="CSV with columns xi and beta, one sample a row")
    i.add_argument("--ts", type=_positive("Ts"), default=400e-6, help="sampling period [s] (default 400e-6)")
    i.add_argument("--excitation", choices=["broadband", "step"], default="broadband",
                   help="broadband: H1 with Welch averaging; step: ETFE of the increments")
    i.add_argument("--nperseg", type=_order, help="Welch segment length (default: n/4 rounded to a power of 2)")
    i.add_argument("--fit-order", type=_order, default=4, help="order of the rational fit (default 4)")
    i.add_argument("--min-coherence", type=float, default=0.9, help="fit only where coherence exceeds this (default 0.9)")
    i.add_argument("--out", type=Path, default=Path("."), help="folder for R.csv and R_model.json (default .)")

    # export (issue 13): the code lives in qsynth/export.py
    x = sub.add_parser("export", help="C99 code of the discrete 2-DOF controller, with test vectors",
                       description="Write C99 code (double and float) of the controller's per-sample step, "
                       "test vectors from the Python controller and a C test driver. Without --design: the "
                       "joint-3 design of 'qsynth reproduce' (identification on the robot, the paper's algorithm).")
    x.add_argument("--c", dest="c", type=Path, required=True, metavar="DIR", help="output folder for the C code")
    x.add_argument("--design", type=Path, metavar="JSON", help="a design written by 'qsynth design --json'")
    x.add_argument("--name", default="qsynth_ctrl", help="C prefix of files and symbols (default qsynth_ctrl)")
    x.add_argument("--vectors", type=_order, default=None, help="samples of test vectors (default 10000)")
    x.add_argument("--quick", action="store_true", help="without --design: a shorter identification (smoke tests)")
    return p


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, already printed)
        if exc.code == 0:
            raise
        return EXIT_USAGE
    try:
        if args.command == "reproduce":
            from .reproduce import run

            run(args.out, quick=args.quick)
        elif args.command == "design":
            from .commands import design_command

            design_command(args)
        elif args.command == "identify":
            from .commands import identify_command

            identify_command(args)
        elif args.command == "export":
            from .export import export_command

            export_command(args)
    except (QsynthError, ValueError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"qsynth: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("qsynth: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
