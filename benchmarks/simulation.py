"""Speed of the closed-loop simulation: one CasADi graph vs Python loop vs solve_ivp.

Run: ``uv run python benchmarks/simulation.py``. Times the three methods in ONE process on
the same 5 s problem (12 500 samples at 400 µs):

- robot: the Table-1 arm (``paper_robot()``), joint 1 locked, encoder quantization and
  torque saturation on;
- controllers: the paper's case-1 2-DOF compensator on joints 2 and 3 (Kv = 0.144,
  Kp = 0.632, Ki = 0, Q = 0.25/(0.01 s + 1), per-unit plant J/Kt = 0.0375, B/Kt = 0.158),
  from ``qsynth.controller.twodof``; a plain discrete PID if that module is missing;
- start: arm stretched out horizontally at rest (the controllers' zero state matches q = 0);
  references: +0.2 rad steps on joints 2 and 3 at t = 1 s; a 1 Nm step disturbance on
  joint 3 at t = 3 s.

Writes ``benchmarks/out/simulation.csv`` and ``benchmarks/out/simulation.png``.
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    return ap.parse_args(argv)


if __name__ == "__main__":
    _parse_args()

import csv  # noqa: E402
import os  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from qsynth.robot import N_SAMPLES, TS, ClosedLoop, DiscretePID, paper_robot  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"
REPEAT_GRAPH = 7  # the graph run is short: take the median of several
REPEAT_LOOP = 1  # the Python loops take seconds: one run each


def controllers():
    """Case-1 2-DOF controllers for joints 2 and 3 (fallback: the PID baseline)."""
    try:
        import control as ct

        import qsynth as qs
        from qsynth.controller.twodof import TwoDOFController

        plant, gains = qs.presets.paper_case1()
        f = qs.factorize(plant, gains, tau=qs.presets.TAU, tau_d=qs.presets.TAU_D)
        Q = ct.tf([0.25], [0.01, 1.0])
        make = lambda: TwoDOFController.from_factors(f, Q=Q, Ts=TS)  # noqa: E731
        return {2: make(), 3: make()}, "2-DOF case 1 (qsynth.controller.twodof)"
    except Exception as exc:  # the controller module is a colleague's: degrade visibly
        print(f"qsynth.controller.twodof unavailable ({exc!r}); using DiscretePID", file=sys.stderr)
        make = lambda: DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18)  # noqa: E731
        return {2: make(), 3: make()}, "discrete PID baseline"


def problem(n):
    t = np.arange(n) * TS
    r = np.zeros((n, 3))
    r[t >= 1.0, 1:] = 0.2
    td = np.zeros((n, 3))
    td[t >= 3.0, 2] = 1.0
    x0 = np.zeros(6)
    return r, td, x0


def main() -> int:
    robot = paper_robot()
    ctrl, label = controllers()
    t0 = time.perf_counter()
    loop = ClosedLoop(robot, ctrl, n_samples=N_SAMPLES, quantize=True, saturate=True)
    build = time.perf_counter() - t0
    r, td, x0 = problem(N_SAMPLES)
    sim_time = N_SAMPLES * TS

    runs = {}
    walls = {}
    for method, rep in (("graph", REPEAT_GRAPH), ("loop", REPEAT_LOOP), ("solve_ivp", REPEAT_LOOP)):
        ws = []
        for _ in range(rep):
            res = loop.run(r, td, x0, method=method)
            ws.append(res.wall_time)
        runs[method] = res
        walls[method] = statistics.median(ws)

    g = runs["graph"]
    rows = []
    for m in ("graph", "loop", "solve_ivp"):
        res = runs[m]
        n = min(len(res.q), len(g.q))
        rows.append({
            "method": m,
            "wall_s": walls[m],
            "realtime_factor": sim_time / walls[m],
            "graph_speedup": walls[m] / walls["graph"],
            "max_dq_vs_graph_rad": float(np.max(np.abs(res.q[:n] - g.q[:n]))),
            "stable": res.stable,
        })

    print(f"closed loop: {label}; {N_SAMPLES} samples x {TS * 1e6:.0f} us = {sim_time:g} s, "
          f"quantization and saturation on; {os.cpu_count()} CPUs")
    print(f"graph build + JIT compile (once per structure): {build:.2f} s "
          f"(jit={loop.jit}, substeps={loop.substeps})")
    print(f"{'method':<10} {'wall [s]':>10} {'sim/wall':>10} {'x graph':>9} {'max|dq| vs graph':>18}")
    for row in rows:
        print(f"{row['method']:<10} {row['wall_s']:>10.4f} {row['realtime_factor']:>10.1f} "
              f"{row['graph_speedup']:>9.1f} {row['max_dq_vs_graph_rad']:>18.2e}")
    print(f"graph vs loop: {walls['loop'] / walls['graph']:.0f}x faster; graph vs solve_ivp: "
          f"{walls['solve_ivp'] / walls['graph']:.0f}x faster; graph runs "
          f"{sim_time / walls['graph']:.0f}x faster than real time")
    print("(quantization on: a one-quantum flip of an encoder reading between evaluators "
          "makes the methods differ by more than round-off; see tests for 1e-9 / 1e-6.)")

    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "simulation.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    fig, ax = plt.subplots(figsize=(6, 3.5))
    names = [row["method"] for row in rows]
    vals = [row["wall_s"] for row in rows]
    bars = ax.bar(names, vals, color=["tab:green", "tab:blue", "tab:orange"])
    ax.axhline(sim_time, color="k", ls="--", lw=1, label=f"real time ({sim_time:g} s)")
    ax.axhline(sim_time / 100, color="grey", ls=":", lw=1, label="100x real time")
    ax.set_yscale("log")
    ax.set_ylabel("wall time [s]")
    ax.set_title(f"5 s closed loop ({label})", fontsize=9)
    for b, row in zip(bars, rows):
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() * 1.15,
                f"{row['wall_s']:.3g} s\n{row['realtime_factor']:.2g}x RT", ha="center",
                fontsize=8)
    ax.set_ylim(min(vals) / 5, max(vals + [sim_time]) * 5)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(OUT / "simulation.png", dpi=120)
    print(f"wrote {OUT / 'simulation.csv'} and {OUT / 'simulation.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
