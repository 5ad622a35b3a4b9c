"""The exported C controller against the Python controller, design by design and seed by seed (issue 13).

Run: ``uv run python benchmarks/float32_designs.py`` (``--help`` lists the options and runs nothing).

For each design, for each test-vector seed (1e5 closed-loop samples from
:func:`qsynth.codegen.vectors.make_test_vectors`, seed 0 = the vectors of ``tests/test_export.py``), it
exports the controller, compiles the double and the float32 variant with ``cc -std=c99 -O2``,
runs both on the vectors and prints

- the double variant's largest absolute error on u, ξ, β (issue 13: ≤ 1e-9);
- the float32 variant's largest error relative to the signal's largest magnitude (issue 13: ≤ 1e-4),
  once with its state kept and accumulated in float (``state float``) and once in double
  (``state double``, the mixed precision :data:`qsynth.codegen.c_export.F32_STATE_REAL` selects);
- the Python step (the lumped delta realization) against the block formula it is read off
  (β = D q − N u, ξ = r − Q β, u = Y⁻¹(ξ − X q), every block its own state space), in double, absolute.

Designs (``--designs``): the paper's case 1, R from J×1.6, B×1.2, 0.6 ms, Q by the paper's algorithm
(corner 100 rad/s: the test's design), by the convex and by the fixed-order synthesis (default
options); and the joint-3 design of ``qsynth reproduce`` (identification on the simulated robot).

``--realization modal`` exports the coefficients of the modal candidate in
``benchmarks/modal_realization.py`` instead of the library's (same layout and input-output map).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


DESIGNS = ("paper", "convex", "fixed-order", "reproduce")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="test-vector seeds (default 0 1 2)")
    p.add_argument("--samples", type=int, default=100_000, help="samples per record (default 1e5, the issue's)")
    p.add_argument("--designs", nargs="+", choices=DESIGNS, default=list(DESIGNS),
                   help="designs to run (default all: " + ", ".join(DESIGNS) + ")")
    p.add_argument("--cc", default=None, help="C compiler (default: cc on PATH)")
    p.add_argument("--realization", choices=("library", "modal"), default="library",
                   help="coefficients exported: the library's step (default) or the modal candidate of "
                        "benchmarks/modal_realization.py (same layout and input-output map)")
    a = p.parse_args(argv)
    if a.samples < 1:
        p.error(f"--samples must be at least 1, got {a.samples}")
    return a


def designs(which):
    import qsynth as qs

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, tau=qs.presets.TAU, tau_d=qs.presets.TAU_D)
    R = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3), pade_order=3)
    problem = qs.DesignProblem(f, R)
    out = []
    for key, label, method, opts in (("paper", "case 1, paper, corner 100 rad/s (the test's)", "paper", {"cutoff": 100.0}),
                                     ("convex", "case 1, convex", "convex", {}),
                                     ("fixed-order", "case 1, fixed-order", "fixed-order", {})):
        if key in which:
            d = qs.synthesize(problem, method=method, **opts)
            out.append((label, qs.TwoDOFController.from_factors(f, d.Q), d))
    if "reproduce" in which:
        from qsynth.app.export_cmd import reproduce_design

        ctrl, d, _ = reproduce_design()
        out.append(("reproduce joint 3 (paper's algorithm)", ctrl, d))
    return out


def modal(ctrl, which="modal"):
    """``ctrl`` with the step's coefficients replaced by the modal candidate's (benchmarks/modal_realization.py)."""
    import dataclasses

    import casadi as ca

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import modal_realization

    num = getattr(modal_realization, which + "_delta")(ctrl.blocks, ctrl.nx)
    return dataclasses.replace(ctrl, _num=num, _dm={k: ca.DM(v) for k, v in num.items()})


def block_formula(ctrl, r, q):
    """The block structure run as written, every block its own state space (numpy, double): the
    tests' reference, ``tests/test_controller.py::_block_formula``."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_controller import _block_formula

    return _block_formula(ctrl, r, q)


def main(argv=None) -> int:
    args = parse_args(argv)
    cc = args.cc or shutil.which("cc")
    if not cc:
        print("float32_designs: no C compiler ('cc') on PATH; give one with --cc", file=sys.stderr)
        return 2
    import qsynth.codegen.c_export as ex
    from qsynth.codegen.driver import compile_command
    from qsynth.codegen.vectors import make_test_vectors

    print(f"realization: {args.realization}; {args.samples} samples per record; float32: max |y - y_python| / max |y_python|; double: max |y - y_python|")
    worst = {"float": np.zeros(3), "double": np.zeros(3), "f64": np.zeros(3), "blocks": np.zeros(3)}
    with tempfile.TemporaryDirectory(prefix="qsynth_f32d_") as tmp:
        tmp = Path(tmp)
        for di, (label, ctrl, design) in enumerate(designs(args.designs)):
            if args.realization != "library":
                ctrl = modal(ctrl, args.realization)
            print(f"\n{label}: NX = {ctrl.nx}")
            for seed in args.seeds:
                vec = make_test_vectors(ctrl, args.samples, seed)
                ref = np.column_stack([vec["u"], vec["xi"], vec["beta"]])
                scale = np.max(np.abs(ref), axis=0)
                d = tmp / f"d{di}s{seed}"
                d.mkdir()
                vpath = d / "v.csv"
                np.savetxt(vpath, np.column_stack([np.arange(ref.shape[0]), vec["r"], vec["q"], ref]), delimiter=",",
                           header="k,r,q,u,xi,beta", comments="", fmt=["%d"] + ["%.17g"] * 5)
                parts = [f"  seed {seed}:"]
                for state in ("float", "double"):
                    ex.F32_STATE_REAL = state
                    res = ex.export_c(ctrl, d / f"code_{state}", design=design, n_vectors=10)
                    runs = ((True,) if state == "float" else (True, False))
                    for f32 in runs:
                        exe = d / f"drv_{state}_{int(f32)}"
                        subprocess.run(compile_command(res, exe, f32=f32, cc=cc), check=True, capture_output=True)
                        out = d / f"o_{state}_{int(f32)}.csv"
                        subprocess.run([str(exe), str(vpath), "-o", str(out)], check=True, capture_output=True)
                        y = np.loadtxt(out, delimiter=",", skiprows=1)[:, 1:]
                        e = np.max(np.abs(y - ref), axis=0)
                        if f32:
                            e = e / scale
                            worst[state] = np.maximum(worst[state], e)
                            parts.append(f"float32 state {state:<6} rel u {e[0]:.2e} xi {e[1]:.2e} beta {e[2]:.2e};")
                        else:
                            worst["f64"] = np.maximum(worst["f64"], e)
                            parts.append(f"double abs u {e[0]:.2e} xi {e[1]:.2e} beta {e[2]:.2e};")
                ex.F32_STATE_REAL = "double"
                e = np.max(np.abs(block_formula(ctrl, vec["r"], vec["q"]) - ref), axis=0)
                worst["blocks"] = np.maximum(worst["blocks"], e)
                parts.append(f"Python step vs block formula abs u {e[0]:.2e} xi {e[1]:.2e} beta {e[2]:.2e}")
                print(parts[0] + "\n    " + "\n    ".join(parts[1:]), flush=True)
    print("\nworst over designs and seeds:")
    for k, what in (("float", "float32, state in float (rel)"), ("double", "float32, state in double (rel)"),
                    ("f64", "double (abs)"), ("blocks", "Python step vs block formula (abs)")):
        e = worst[k]
        print(f"  {what:<38} u {e[0]:.2e}  xi {e[1]:.2e}  beta {e[2]:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
