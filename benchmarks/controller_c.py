"""Nanoseconds per controller step: the exported C code against the Python and CasADi steps.

Run: ``uv run python benchmarks/controller_c.py`` (``--help`` lists the options and runs nothing).

Measured in ONE run on the same controller (default: the joint-3 design of ``qsynth
reproduce``, identified on the simulated robot; ``--case1`` for the paper's case 1 with R from
J×1.6, B×1.2, 0.6 ms, which skips the identification):

- C double and C float: ``test_driver -b N`` of the exported code, compiled with
  ``cc -std=c99 -O2``; the time is taken inside C (``clock_gettime`` around N steps, inputs
  cycled from the test vectors), so process start-up and I/O are not counted;
- Python: ``TwoDOFController.step`` per sample (numpy);
- CasADi per call: ``casadi_function()`` evaluated once per sample from Python;
- CasADi mapaccum: the same function unrolled over all samples in one call (``Function.mapaccum``);
- C via ctypes: the exported step built as a shared library and called once per sample from Python
  (``qsynth.codegen.c_library.CController``, what ``qsynth sil`` runs);
- SIL loop: one sample of ``qsynth sil``'s robot loop (``qsynth.jobs.sil``: the robot's RK4 step,
  joint 2's PID, joint 3's controller in Python or C through ctypes, u saturated at the drive's
  limit), ``--sil-samples`` samples.

Each figure is the best of ``--repeat`` runs (the machine is shared: the minimum is the
least disturbed). Ratios are to the C double step.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Prints a table of ns/step with ratios to the C double step.")
    p.add_argument("--case1", action="store_true", help="paper case 1 instead of the reproduce design (no identification)")
    p.add_argument("--c-steps", type=int, default=1_000_000, help="steps timed inside C (default 1e6)")
    p.add_argument("--python-steps", type=int, default=20_000, help="steps of the Python and per-call CasADi loops (default 2e4)")
    p.add_argument("--map-steps", type=int, default=100_000, help="samples of the mapaccum call (default 1e5)")
    p.add_argument("--sil-samples", type=int, default=2_500,
                   help="samples of each software-in-the-loop run (default 2500 = 1 s)")
    p.add_argument("--repeat", type=int, default=3, help="runs of each measurement; the best is reported (default 3)")
    p.add_argument("--cc", default=None, help="C compiler (default: cc on PATH)")
    a = p.parse_args(argv)
    for k in ("c_steps", "python_steps", "map_steps", "repeat", "sil_samples"):
        if getattr(a, k) < 1:
            p.error(f"--{k.replace('_', '-')} must be at least 1, got {getattr(a, k)}")
    return a


def controller(case1: bool):
    import qsynth as qs

    if case1:
        plant, gains = qs.presets.paper_case1()
        f = qs.factorize(plant, gains, tau=qs.presets.TAU, tau_d=qs.presets.TAU_D)
        R = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3), pade_order=3)
        d = qs.synthesize(qs.DesignProblem(f, R), method="paper", cutoff=100.0)
        return qs.TwoDOFController.from_factors(f, d.Q), d, "paper case 1, corner 100 rad/s"
    from qsynth.app.export_cmd import reproduce_design

    ctrl, d, _ = reproduce_design()
    return ctrl, d, "reproduce joint 3 (paper's algorithm, corner 100 rad/s)"


def sil_rows(ctrl, res, tmp: Path, args, cc, r, q) -> dict:
    """ns per call of the exported step through ctypes, and ns per sample of the SIL robot loop."""
    from qsynth.codegen.c_library import CController, build_library
    from qsynth.jobs.sil import robot_limit, software_in_the_loop

    rows = {}
    for real, nm in (("double", res.name), ("float", res.name + "_f32")):
        lib = build_library(res, tmp / f"lib{nm}.so", f32=real == "float", cc=cc)
        c = CController(lib, nm, res.nx, res.n_coeffs, ctrl.Ts, real)

        def ctypes_loop():
            x = c.initial_state()
            t0 = time.perf_counter_ns()
            for k in range(r.size):
                x, u, xi, beta = c.step(x, r[k], q[k])
            return (time.perf_counter_ns() - t0) / r.size

        rows[f"C {real} via ctypes, per call"] = best(ctypes_loop, args.repeat)
    limited = ctrl.with_limit(robot_limit())
    runs = [software_in_the_loop(limited, tmp / f"sil{i}", n_samples=args.sil_samples, cc=cc)
            for i in range(args.repeat)]
    rows["SIL loop sample, Python controller"] = min(s.python_step_time for s in runs) * 1e9
    for i, real in enumerate(("double", "float")):
        rows[f"SIL loop sample, C {real} (ctypes)"] = min(s.variants[i].step_time for s in runs) * 1e9
    return rows


def best(fn, repeat: int) -> float:
    return min(fn() for _ in range(repeat))


def main(argv=None) -> int:
    args = parse_args(argv)
    cc = args.cc or shutil.which("cc")
    if not cc:
        print("controller_c: no C compiler ('cc') on PATH; give one with --cc", file=sys.stderr)
        return 2
    from qsynth.codegen.c_export import export_c
    from qsynth.codegen.driver import compile_command, run_driver

    ctrl, design, label = controller(args.case1)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="qsynth_bench_") as tmp:
        tmp = Path(tmp)
        res = export_c(ctrl, tmp / "code", design=design, n_vectors=10_000)
        rows = {}
        for f32, key in ((False, "C double (-O2)"), (True, "C float (-O2)")):
            exe = tmp / ("d32" if f32 else "d64")
            subprocess.run(compile_command(res, exe, f32=f32, cc=cc), check=True, capture_output=True)
            rows[key] = best(lambda: run_driver(exe, res.vectors, "-b", args.c_steps)["ns_per_step"], args.repeat)
        n = args.python_steps
        r, q = rng.standard_normal(n) * 0.1, rng.standard_normal(n) * 0.1
        sil = sil_rows(ctrl, res, tmp, args, cc, r, q)

    def python_loop():
        x = ctrl.initial_state()
        t0 = time.perf_counter_ns()
        for k in range(n):
            x, u, xi, beta = ctrl.step(x, r[k], q[k])
        return (time.perf_counter_ns() - t0) / n

    f = ctrl.casadi_function()

    def casadi_loop():
        x = np.zeros(ctrl.nx)
        t0 = time.perf_counter_ns()
        for k in range(n):
            x = f(x, r[k], q[k])[0]
        return (time.perf_counter_ns() - t0) / n

    m = args.map_steps
    F = f.mapaccum("ctrl_acc", m)
    rm, qm = rng.standard_normal(m) * 0.1, rng.standard_normal(m) * 0.1

    def mapaccum_call():
        t0 = time.perf_counter_ns()
        F(np.zeros(ctrl.nx), rm[None, :], qm[None, :])
        return (time.perf_counter_ns() - t0) / m

    rows["Python controller.step"] = best(python_loop, args.repeat)
    rows["CasADi casadi_function() per call"] = best(casadi_loop, args.repeat)
    rows[f"CasADi mapaccum ({m} steps, one call)"] = best(mapaccum_call, args.repeat)
    rows.update(sil)

    base = rows["C double (-O2)"]
    print(f"controller: {label}; NX = {ctrl.nx}, {res.n_coeffs} coefficients; best of {args.repeat}")
    print(f"C: {args.c_steps} steps timed inside C; Python, per-call CasADi and ctypes: {n} steps; "
          f"SIL loop: {args.sil_samples} samples (joint 3's u saturated at the drive's limit)")
    w = max(len(k) for k in rows)
    print(f"{'method':<{w}}  {'ns/step':>12}  {'÷ C double':>11}")
    print(f"{'-' * w}  {'-' * 12}  {'-' * 11}")
    for k, v in rows.items():
        print(f"{k:<{w}}  {v:>12.1f}  {v / base:>11.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
