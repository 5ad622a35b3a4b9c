"""``qsynth sil``: the exported C controller run every sample on the simulated robot, against the
Python controller in the same loop (:func:`qsynth.jobs.sil.software_in_the_loop`)."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from qsynth.app.export_cmd import design_file_design, reproduce_design
from qsynth.codegen.staging import target_directory
from qsynth.core.errors import SimulationError
from qsynth.jobs.sil import SilResult, robot_limit, software_in_the_loop

__all__ = ["sil_command", "print_sil"]


def print_sil(res: SilResult, what: str) -> None:
    """The report of one software-in-the-loop run: the setup, one line per C variant."""
    limit = "u not limited" if res.u_max is None else \
        f"u saturated to ±{res.u_max:.6g} (the drive's {res.tau_max:g} Nm)"
    print(f"sil           {what} as joint {res.joint}'s controller, {limit}, {res.n_samples} samples "
          f"({res.n_samples * res.Ts:g} s); command at the limit {res.saturated * 1e3:.1f} ms")
    for v in res.variants:
        label = "C double" if v.real == "double" else "C float32"
        verdict = "within" if v.within else "OUTSIDE"
        print(f"{label:<13} max|Δq| = {v.q_dev:.3g} rad ({verdict} {v.tolerance:g} rad), max|Δu| = {v.u_dev:.3g}, "
              f"{v.step_time * 1e6:.0f} µs per sample of the loop")
    print(f"{'Python':<13} {res.python_step_time * 1e6:.0f} µs per sample of the loop")


def sil_command(args) -> bool:
    """``qsynth sil [--design FILE] [--out DIR] [--quick]``: True when every C variant is within its
    tolerance (exit 0), False otherwise or when a run of the loop is unstable (exit 1, one line)."""
    out = None if args.out is None else target_directory(Path(args.out))
    if args.design is not None:
        ctrl, design, description = design_file_design(args.design)
        what = f"design {args.design}"
    else:
        ctrl, design, description = reproduce_design(quick=args.quick)
        what = "the joint-3 design of qsynth reproduce"
    ctrl = ctrl.with_limit(robot_limit())
    try:
        if out is None:
            with tempfile.TemporaryDirectory(prefix="qsynth_sil_") as tmp:
                res = software_in_the_loop(ctrl, Path(tmp) / "c", design=design, description=description)
        else:
            res = software_in_the_loop(ctrl, out, design=design, description=description)
    except SimulationError as exc:
        print(f"qsynth: error: {exc}", file=sys.stderr)
        return False
    print_sil(res, what)
    if out is not None:
        print(f"wrote         {out} (the export and its two shared libraries)")
    return res.within
