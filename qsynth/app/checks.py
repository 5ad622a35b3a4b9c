"""The command line's checks that need no numerics: files and folders named by options, and the
combinations of options the parser cannot refuse by itself.

Each check raises :class:`~qsynth.core.errors.UsageError` (or the campaign files' named error)
with one sentence; :func:`check_args` runs the parsed subcommand's checks. Standard library,
:mod:`qsynth.core.errors` and :mod:`qsynth.core.limits` only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from qsynth.core.errors import UsageError
from qsynth.core.limits import MODELS_MAX, ORDER_RANGES, PLANT_ORDER_MAX, check_delay_samples

__all__ = ["check_args", "input_file", "output_file", "output_dir"]


def input_file(option: str, path: Path | None) -> None:
    """A file to read: it exists and is not a folder (None: the option was not given)."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{option} {str(path)!r} is a directory, not a file")
    if not path.exists():
        raise UsageError(f"{option} {str(path)!r} does not exist")


def output_file(option: str, path: Path | None) -> None:
    """A file to write: not a folder, and its folder exists (None: the option was not given)."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{option} {str(path)!r} is a directory; name a file in it, e.g. {str(path / 'bode.png')!r}")
    parent = path.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise UsageError(f"{option} {str(path)!r}: its folder {str(parent)!r} {what}; create the folder first")


def output_dir(option: str, path: Path) -> None:
    """A folder to write into: an existing folder, or a new one whose parent exists."""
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


def _check_order(method: str, order: int | None) -> None:
    if order is not None:
        lo, hi = ORDER_RANGES[method]
        if not lo <= order <= hi:
            raise UsageError(f"--order {order} is outside the {method} range {lo}–{hi}")


def _check_reproduce(args) -> None:
    output_dir("--out", args.out)


def _check_identify(args) -> None:
    input_file("record", args.record)
    output_dir("--out", args.out)


def _check_campaign(args) -> None:
    output_dir("--out", args.out)
    from qsynth.jobs.campaign_files import check_out  # standard library only

    check_out(args.out, resume=args.resume, force=args.force)
    if args.cluster is not None and args.scheduler is not None:  # argparse's group already refuses it
        raise UsageError("give --cluster or --scheduler, not both")
    if args.method == "paper" and args.order is not None:
        raise UsageError("--order applies to the convex and fixed-order methods; the paper's algorithm picks its own")
    if args.method != "paper" and args.cutoff is not None:
        raise UsageError(f"--cutoff applies to the paper's method, not '{args.method}'")
    if args.method != "paper":
        _check_order(args.method, args.order)


def _check_export(args) -> None:
    output_dir("--c", args.c)
    input_file("--design", args.design)


def _check_sil(args) -> None:
    if args.out is not None:
        output_dir("--out", args.out)
    input_file("--design", args.design)


def _check_design_files(args) -> None:
    for p in args.r_data or ():
        input_file("--r-data", p)
    for p in args.r_model or ():
        input_file("--r-model", p)
    output_file("--bode", args.bode)
    n_models = len(args.r_data or ()) + len(args.r_model or ())
    if n_models > MODELS_MAX:
        raise UsageError(f"{n_models} models of R (--r-data/--r-model) are above the {MODELS_MAX} a design checks")


def _check_design(args) -> None:
    _check_design_files(args)
    if args.plant_tf:
        poles = _plant_tf_poles(args.plant_tf)
        if poles is not None and poles > PLANT_ORDER_MAX:
            raise UsageError(f"--plant-tf has {poles} poles, above the {PLANT_ORDER_MAX} qsynth designs for")
    if not (args.r_data or args.r_model) and not args.continuous:
        check_delay_samples(args.delay, args.ts, UsageError, "--delay")
    if args.B == 0 and not args.plant_tf:
        raise UsageError(
            "--B 0 (a frictionless joint) is not supported: the PID factorization (paper eq. 15) needs B > 0 "
            "for N = Kt/(J s + B) to be stable, and the general factorization of the double integrator "
            "Kt/(J s²) fails its Bezout check numerically; give a small damping instead, e.g. --B 1e-3")
    if getattr(args, "slow_mode", False) and args.method not in ("convex", "fixed-order"):
        raise UsageError(f"--slow-mode applies to the convex and fixed-order methods, not '{args.method}'")
    if args.method in ("paper", "hinf"):
        if args.order is not None:
            who = "the paper's algorithm" if args.method == "paper" else "the H∞ method"
            raise UsageError(f"--order applies to the convex and fixed-order methods; {who} picks its own")
        if args.method == "hinf" and (args.cutoff is not None or args.gain is not None):
            raise UsageError("--cutoff/--gain apply to the paper's method, not 'hinf'")
    else:
        if args.cutoff is not None or args.gain is not None:
            raise UsageError(f"--cutoff/--gain apply to the paper's method, not '{args.method}'")
        _check_order(args.method, args.order)


_CHECKS = {"reproduce": _check_reproduce, "identify": _check_identify, "campaign": _check_campaign,
           "export": _check_export, "design": _check_design, "sil": _check_sil}


def check_args(args: argparse.Namespace) -> None:
    """The checks of the parsed subcommand, before any heavy import."""
    _CHECKS[args.command](args)
