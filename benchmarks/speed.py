"""Speed in one run: the main job, the robot simulation, the start-up, and the fixed-order
synthesizer against the convex program of order 16.

    uv run python benchmarks/speed.py                       # every section
    uv run python benchmarks/speed.py --sections fixed-order --orders 4 --problems paper-case

Sections (``--sections``, default all):

* "reproduce": ``qsynth reproduce`` into a temporary folder, its wall time and the time of each
  of its stages (from its own progress lines);
* "simulation": simulated seconds of the 3-DOF arm per wall second (5 s of step disturbance on
  joint 3 with the paper's PID and with a 2-DOF Q): the first run in the process (building the
  loop: compiling it, or loading it from the cache folder), runs as the jobs make them (the
  controllers built each run) and the simulation alone (the loop built once);
* "startup": ``qsynth --help`` ÷ ``python -c pass`` (medians of 5);
* "fixed-order": below.

Problems:

* "robot": joint 3 of the simulated robot at Ts = 400 µs, R identified (Q = 0, 8 realizations)
  and fitted in z, as the reproduce job builds it;
* "paper-case": paper case 1 with the perturbed plant J×1.6, B×1.2, 0.6 ms delay (Padé 3);
* "deployable": the deployable loop of joint 3 (:func:`qsynth.jobs.reproduce_designs.deployable_problem`:
  input-disturbance objective, observer DC, noise and settling bounds, certified on the data of
  the whole-axis identification, which each child runs before its clock starts).

Every design runs in a fresh interpreter (no NLP structure, memo or import carried over from
another design), and its time is that of the one ``synthesize`` call: the problem is built and
the modules imported before the clock starts. On a shared machine the times follow its load
(its speed varied 2× within minutes here), so each order is measured in ``--repeat`` triples,
the convex reference, the fixed-order design with its default workers (its starts screened and
polished on forked workers, one per core: :mod:`qsynth.core.forked`) and the same design in
one process (``QSYNTH_WORKERS=1``), one after the other, and the ratios are taken triple by
triple: the median of the ratios is the figure, their range shows the spread. A fixed-order
design of order n includes its whole ladder (orders 1 … n − 1) and its default starts, among
them the convex Q of order 16 itself. Prints, per problem and order, the median convex-16 and
fixed-order times, the median ratios to convex 16 with their ranges (on the workers and in one
process), and the objectives (‖WS‖₂ on the grid; the same in every run, as the designs are
deterministic and the workers change no number).

The column "bound ÷" is the one-process ratio divided by the number of workers: the design's
work spread perfectly over the cores, with nothing left in sequence. No schedule of the same
computations on that many cores can take less, so where it exceeds a target, the target cannot
be met on this machine without changing what the design computes (IPOPT's path, and with it the
local optimum it may end in).
"""

from __future__ import annotations

import argparse

PROBLEMS = ("robot", "paper-case", "deployable")
SECTIONS = ("reproduce", "simulation", "startup", "fixed-order")


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS,
                    help="what to measure (default: every section)")
    ap.add_argument("--orders", nargs="+", type=int, default=[2, 4, 6], help="fixed orders (default 2 4 6)")
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=PROBLEMS,
                    help="which problems to run (default: all)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="pairs (convex 16, fixed order) per order; the median ratio counts (default 3)")
    ap.add_argument("--one", nargs=4, metavar=("PROBLEM", "METHOD", "ORDER", "FIT"), help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def _problem(name: str, fit_path: str):
    """The design problem ``name`` (the robot's R from the pickled fit in ``fit_path``)."""
    if name == "paper-case":
        from qsynth.jobs.suite import reference_problem

        return reference_problem("paper-case")
    if name == "deployable":
        from qsynth.jobs.identification_runs import identify, whole_axis_band
        from qsynth.jobs.reproduce import ID_REALIZATIONS
        from qsynth.jobs.reproduce_designs import deployable_problem
        from qsynth.jobs.robot_setup import RobotSetup

        setup = RobotSetup()
        ident = identify(setup, realizations=ID_REALIZATIONS, sampled=True, band_hz=whole_axis_band(setup.Ts))
        return deployable_problem(setup.sampled_factors(3), ident)
    import pickle

    import control as ct

    from qsynth.jobs.robot_setup import RobotSetup
    from qsynth.synth.problem import DesignProblem

    with open(fit_path, "rb") as fh:
        A, B, C, D, dt = pickle.load(fh)
    return DesignProblem(RobotSetup().sampled_factors(3), ct.ss(A, B, C, D, dt))


def _one(problem: str, method: str, order: int, fit_path: str) -> None:
    """Child: time one design and print its time and objective as JSON."""
    import json
    import time

    import casadi  # noqa: F401 - imported before the clock starts, like every module below
    import cvxpy  # noqa: F401

    import qsynth.synth.convex  # noqa: F401
    import qsynth.synth.fixed_order  # noqa: F401
    from qsynth.synth import synthesize

    p = _problem(problem, fit_path)
    t0 = time.perf_counter()
    d = synthesize(p, method, order=order)
    t = time.perf_counter() - t0
    print(json.dumps({"time": t, "objective": float(d.objective), "status": str(d.status)}))


def _run(problem: str, method: str, order: int, fit_path: str, workers: int | None = None) -> dict:
    """One design in a fresh interpreter (``workers``: its ``QSYNTH_WORKERS``; None: the default)."""
    import json
    import os
    import subprocess
    import sys

    from qsynth.core.forked import WORKERS_ENV

    env = dict(os.environ) if workers is None else {**os.environ, WORKERS_ENV: str(workers)}
    proc = subprocess.run([sys.executable, __file__, "--one", problem, method, str(order), fit_path],
                          capture_output=True, text=True, check=False, env=env)
    if proc.returncode != 0:
        raise SystemExit(f"speed.py: error: {method} {order} on {problem} failed:\n{proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _robot_fit(path: str) -> None:
    """Identify the robot's joint 3 as the reproduce job does and pickle the fit's matrices."""
    import pickle

    from qsynth.jobs.experiments import identify
    from qsynth.jobs.reproduce import ID_REALIZATIONS
    from qsynth.jobs.robot_setup import RobotSetup

    fit = identify(RobotSetup(), realizations=ID_REALIZATIONS, sampled=True).fits[3].model
    with open(path, "wb") as fh:
        pickle.dump((fit.A, fit.B, fit.C, fit.D, fit.dt), fh)


def _reproduce() -> None:
    """``qsynth reproduce`` in a temporary folder: wall time and the seconds of each stage."""
    import re
    import subprocess
    import sys
    import tempfile
    import time
    from pathlib import Path

    exe = Path(sys.executable).with_name("qsynth")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "qsynth.app.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd + ["reproduce", "--out", tmp], capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"speed.py: error: qsynth reproduce exited {proc.returncode}:\n{proc.stderr.strip()[-2000:]}")
    marks = [(float(m.group(1)), m.group(2)) for m in re.finditer(r"^\[\s*([0-9.]+) s\] (.*)$", proc.stdout, re.M)]
    print(f"reproduce: {wall:.1f} s wall")
    for (t, msg), nxt in zip(marks, [m[0] for m in marks[1:]] + [wall]):
        print(f"  {nxt - t:7.1f} s  {msg[:100]}")


def _simulation() -> None:
    """Simulated seconds per wall second of the arm (joint-3 step disturbance, two structures).

    Three figures per structure: the first run in this process (it builds the loop's graph and
    compiles it, or loads the library an earlier process compiled from qsynth's cache folder), then
    the shortest of five runs as the jobs make them (the controllers built for each run), and the
    shortest of five runs of the simulation alone (the loop built once, :meth:`RobotLoop.run`)."""
    import math
    import time

    import control as ct
    import numpy as np

    from qsynth.core.cache import jit_directory
    from qsynth.core.presets import paper_pid_baseline
    from qsynth.jobs.responses import controllers_for, step_disturbance
    from qsynth.jobs.robot_setup import RobotSetup

    setup = RobotSetup()
    _, pid = paper_pid_baseline()
    n = int(round(5.0 / setup.Ts))
    simulated = n * setup.Ts
    q = 0.25 * np.ones(1)  # a static Q on the 2-DOF structure
    designs = {"PID": (None, pid), "2-DOF, Q static": (ct.ss([], [], [], q.reshape(1, 1), setup.Ts), None)}

    def shortest(f) -> float:  # the shortest of five: the machine's load only ever adds time
        best = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            f()
            best = min(best, time.perf_counter() - t0)
        return best

    for label, d in designs.items():
        before = set(jit_directory().glob("loop_*"))
        t0 = time.perf_counter()
        step_disturbance(setup, {label: d}, n_samples=n)
        first = time.perf_counter() - t0
        how = "compiled now" if set(jit_directory().glob("loop_*")) - before else "library loaded from the cache folder"
        jobs = shortest(lambda: step_disturbance(setup, {label: d}, n_samples=n))
        loop = setup.loop(controllers_for(setup, *d), n)
        d3 = np.zeros(n)
        d3[int(round(0.1 / setup.Ts)):] = 0.5
        alone = shortest(lambda: loop.run(r={2: setup.config[1], 3: setup.config[2]}, tau_d={3: d3}, x0=setup.x0()))
        print(f"simulation, {label}, {simulated:.0f} s simulated: first run {first:.3f} s ({how}); "
              f"controllers built each run {jobs:.4f} s = {simulated / jobs:.0f}× real time; "
              f"simulation alone {alone:.4f} s = {simulated / alone:.0f}× real time (shortest of 5)")
    import os

    print("load average " + " ".join(f"{v:.2f}" for v in os.getloadavg()))


def _startup() -> None:
    import statistics
    import subprocess
    import sys
    import time
    from pathlib import Path

    exe = Path(sys.executable).with_name("qsynth")
    cmds = {"python -c pass": [sys.executable, "-c", "pass"],
            "qsynth --help": ([str(exe)] if exe.exists() else [sys.executable, "-m", "qsynth.app.cli"]) + ["--help"]}
    times = {k: [] for k in cmds}
    for _ in range(5):
        for k, c in cmds.items():
            t0 = time.perf_counter()
            subprocess.run(c, capture_output=True, check=True)
            times[k].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"startup: qsynth --help {med['qsynth --help']:.3f} s, python -c pass {med['python -c pass']:.3f} s: "
          f"{med['qsynth --help'] / med['python -c pass']:.2f}×")


def _fixed_order(args) -> None:
    import os
    import tempfile

    import numpy as np
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        fit = str(Path(tmp) / "robot_fit.pkl")
        if "robot" in args.problems:
            print("identifying the robot's joint 3 ...", flush=True)
            _robot_fit(fit)
        from qsynth.core.forked import forking

        workers = forking()
        for problem in args.problems:
            load = " ".join(f"{v:.2f}" for v in os.getloadavg())
            print(f"\n{problem}: {args.repeat} triples (convex 16, fixed order on {workers} worker(s), fixed order "
                  f"in one process) per order, medians; load average {load}", flush=True)
            print(f"{'order':>7} {'convex16 s':>10} {'fixed s':>8} {'÷ convex16':>11} {'range':>13} "
                  f"{'1 process ÷':>12} {'range':>13} {'bound ÷':>8} {'convex16 objective':>19} "
                  f"{'fixed objective':>16}  status")
            for n in args.orders:
                runs = [(_run(problem, "convex", 16, fit), _run(problem, "fixed-order", n, fit),
                         _run(problem, "fixed-order", n, fit, workers=1)) for _ in range(args.repeat)]
                ratios = [f["time"] / c["time"] for c, f, _ in runs]
                alone = [f1["time"] / c["time"] for c, _, f1 in runs]
                tc = float(np.median([c["time"] for c, _, _ in runs]))
                tf = float(np.median([f["time"] for _, f, _ in runs]))
                c, f, _ = runs[0]
                objectives = {r[k]["objective"] for r in runs for k in (1, 2)}
                if len(objectives) > 1:
                    print(f"speed.py: note: fixed order {n} on {problem} gave different objectives in its runs: "
                          + ", ".join(f"{o:.9g}" for o in sorted(objectives)), flush=True)
                print(f"{n:>7} {tc:10.2f} {tf:8.2f} {float(np.median(ratios)):11.2f} "
                      f"{min(ratios):6.2f}–{max(ratios):<6.2f} {float(np.median(alone)):12.2f} "
                      f"{min(alone):6.2f}–{max(alone):<6.2f} {float(np.median(alone)) / workers:8.2f} "
                      f"{c['objective']:19.9g} {f['objective']:16.9g}  "
                      f"{f['status']}", flush=True)


def main(argv=None) -> None:
    args = _parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("speed.py: error: --repeat must be at least 1")
    if args.one:
        problem, method, order, fit = args.one
        _one(problem, method, int(order), fit)
        return
    for section in args.sections:
        {"reproduce": _reproduce, "simulation": _simulation, "startup": _startup,
         "fixed-order": lambda: _fixed_order(args)}[section]()


if __name__ == "__main__":
    main()
