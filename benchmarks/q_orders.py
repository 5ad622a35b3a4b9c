"""Compare Q orders: the convex program (orders 1–64), the fixed-order synthesizer (1–6), the
paper's algorithm, PID only and the pointwise (non-causal) bound, on two problems:

* "paper-case": paper case 1 with the perturbed plant J×1.6, B×1.2, 0.6 ms delay (Padé 3);
* "robot": joint 3 of the simulated robot, R identified (Q = 0) and fitted (order 4).

For each: objective against order, exact ‖RQ‖∞, solve time, and the order at which the
convex program first matches the best fixed-order result. Prints a table, writes
``benchmarks/out/q_orders_<problem>.csv`` and ``benchmarks/out/q_orders.png``.

    uv run python benchmarks/q_orders.py            # both problems, all orders
    uv run python benchmarks/q_orders.py --quick    # fewer orders
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="convex 1–16, fixed-order 1–3")
    ap.add_argument("--problems", nargs="+", default=["paper-case", "robot"], choices=["paper-case", "robot"],
                    help="which problems to run (default: both)")
    return ap.parse_args(argv)


if __name__ == "__main__":
    _parse_args()

import csv  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import qsynth as qs  # noqa: E402
from qsynth.synth.compare import crossing_order, format_table, order_table  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"


def paper_case_problem():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    return qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3))


def robot_problem():
    from qsynth.jobs.experiments import RobotSetup, identify

    setup = RobotSetup()
    ident = identify(setup)
    return qs.DesignProblem(setup.factors(3), ident.fits[3].model)


def write_csv(path: Path, rows: list[dict]) -> None:
    keys = ["method", "order", "states", "objective", "objective_grid", "ratio", "rs_norm", "rs_exact", "status",
            "accepted", "solve_time", "refinements"]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def main(argv=None) -> None:
    args = _parse_args(argv)
    convex = (1, 2, 4, 8, 16) if args.quick else (1, 2, 4, 8, 16, 32, 64)
    fixed = (1, 2, 3) if args.quick else (1, 2, 3, 4, 5, 6)
    OUT.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(args.problems), figsize=(6.4 * len(args.problems), 4.4), squeeze=False)
    for ax, name in zip(axes[0], args.problems):
        t0 = time.perf_counter()
        print(f"[{name}] building the problem …", flush=True)
        prob = paper_case_problem() if name == "paper-case" else robot_problem()
        print(f"[{name}] designing: convex {convex}, fixed-order {fixed} …", flush=True)
        rows = order_table(prob, convex_orders=convex, fixed_orders=fixed)
        pb = prob.pointwise_bound()
        print(f"\n{name}: W = 10/(s+10), grid {prob.band}, bound {prob.bound:g}")
        print(format_table(rows, pb))
        for max_fixed in (4, max(fixed)):
            n, best = crossing_order(rows, max_fixed)
            print(f"convex order that first matches the best fixed-order (n ≤ {max_fixed}) objective "
                  f"{best:.5f}: {n if n is not None else f'none up to {max(convex)}'}")
        print(f"[{name}] total {time.perf_counter() - t0:.1f} s\n")
        write_csv(OUT / f"q_orders_{name}.csv", rows)
        cv = [(r["order"], r["objective_grid"]) for r in rows if r["method"] == "convex" and r["accepted"]]
        fx = [(r["order"], r["objective_grid"]) for r in rows if r["method"] == "fixed-order" and r["accepted"]]
        if cv:
            ax.semilogx(*zip(*cv), "o-", label="convex (Laguerre basis)", base=2)
        if fx:
            ax.semilogx(*zip(*fx), "s-", label="fixed-order (IPOPT)", base=2)
        for r in rows:
            if r["method"].startswith("paper") or r["method"].startswith("PID"):
                ax.axhline(r["objective_grid"], ls="--", lw=0.9, label=r["method"], color="C2" if r["method"].startswith("paper") else "C3")
        ax.axhline(pb, color="k", lw=0.9, ls=":", label="pointwise bound")
        ax.set_yscale("log")
        ax.set_xlabel("order of Q")
        ax.set_ylabel("‖W S‖₂ on the grid")
        ax.set_title(name, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "q_orders.png", dpi=120)
    print(f"wrote {OUT / 'q_orders.png'} and CSV files in {OUT}")


if __name__ == "__main__":
    main()
