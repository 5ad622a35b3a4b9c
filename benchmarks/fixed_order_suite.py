"""The fixed-order synthesizer on the reference suite (qsynth.jobs.suite), orders 1–6.

For each problem: the pointwise (non-causal) bound, the convex program at orders 16 and 64,
and the fixed-order synthesizer at orders 1–6 (one ladder: order n starts from order n − 1).
Per order: grid objective ‖WS‖₂, status, IPOPT's return status, time of this order and the
standalone time of a call at that order (the starts and every lower order included), and the
ratios to convex 64 and to the pointwise bound. Then the summary the synthesizer promises:
share of OPTIMAL runs at orders 1–4, monotonicity in n on every problem, median time ratios
to convex 16 (orders ≤ 4 and order 6), and the known optimum.

    uv run python benchmarks/fixed_order_suite.py                 # every problem (robot: +15 s)
    uv run python benchmarks/fixed_order_suite.py --fast          # without the robot problem
    uv run python benchmarks/fixed_order_suite.py --csv out.csv   # also write every row

Determinism: run it twice with OPENBLAS_NUM_THREADS=1 and =2 and ``--compare`` the CSVs.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time


def main(argv=None) -> int:
    class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
        pass

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=Formatter)
    ap.add_argument("--fast", action="store_true", help="leave out the robot problem (identification run)")
    ap.add_argument("--orders", type=int, default=6, help="highest fixed order")
    ap.add_argument("--problems", nargs="*", default=None, help="names of suite problems (default: all)")
    ap.add_argument("--csv", default=None, help="write every row to this CSV")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), default=None,
                    help="compare the objectives of two CSVs written by --csv (relative difference) and exit")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare)

    import numpy as np

    from qsynth.synth.convex import synthesize_convex
    from qsynth.synth.status import Status
    from qsynth.synth.fixed_order import synthesize_fixed_order
    from qsynth.jobs.suite import known_optimum_problem, reference_problems

    rows, summary = [], []
    probs = [p for p in reference_problems(include_slow=not args.fast) if args.problems is None or p.name in args.problems]
    for rp in probs:
        t0 = time.perf_counter()
        prob = rp.build()
        print(f"\n== {rp.name}: {rp.description}  (built in {time.perf_counter() - t0:.1f} s)", flush=True)
        pw = prob.pointwise_bound()
        c16 = synthesize_convex(prob, order=16)
        c64 = synthesize_convex(prob, order=64)
        ref = c64.objective_grid if c64.accepted else np.nan
        print(f"   pointwise bound {pw:.6g}; convex 16 {c16.objective_grid:.6g} ({c16.status}, {c16.solve_time:.2f} s); "
              f"convex 64 {c64.objective_grid:.6g} ({c64.status}, {c64.solve_time:.2f} s)")
        print(f"   {'n':>2} {'‖WS‖₂ grid':>12} {'status':>9} {'IPOPT':>28} {'t_n s':>7} {'t_alone s':>9} "
              f"{'÷cvx64':>7} {'÷pointw':>8} {'best start':<22}")
        cum = 0.0
        prev = np.inf
        for n in range(1, args.orders + 1):
            d = synthesize_fixed_order(prob, order=n)
            cum += d.solve_time
            s = d.steps
            row = {"problem": rp.name, "order": n, "objective_grid": d.objective_grid, "objective": d.objective,
                   "status": d.status, "ipopt": s.ipopt_status, "time": d.solve_time, "standalone_time": cum,
                   "convex16_time": c16.solve_time, "convex16": c16.objective_grid, "convex64": ref, "pointwise": pw,
                   "rs_norm": d.rs_norm, "accepted": d.accepted, "best_start": s.best_start,
                   "monotone": d.objective_grid <= prev * (1 + 1e-9)}
            prev = min(prev, d.objective_grid)
            rows.append(row)
            print(f"   {n:>2} {d.objective_grid:>12.6g} {d.status:>9} {s.ipopt_status[:28]:>28} {d.solve_time:>7.2f} "
                  f"{cum:>9.2f} {d.objective_grid / ref:>7.3f} {d.objective_grid / pw if pw > 0 else np.inf:>8.3f} "
                  f"{s.best_start:<22}", flush=True)

    ko = known_optimum_problem()
    kc = synthesize_convex(ko.problem, order=4)
    kf = synthesize_fixed_order(ko.problem, order=2)
    print("\n== known optimum (Q* = bound/r, J* closed form)")
    from qsynth.synth.convex import SOLVE_TIGHTEN

    _, b = ko.problem.objective_terms()
    rho_t = ko.problem.bound * (1 - SOLVE_TIGHTEN)
    j_tight = (2.0 - rho_t) * float(np.sqrt(np.sum(np.abs(b) ** 2)))
    for name, d in (("convex 4", kc), ("fixed-order 2", kf)):
        print(f"   {name:<14} J = {d.objective_grid:.10g}  J* = {ko.objective_grid:.10g}  "
              f"relative error {abs(d.objective_grid - ko.objective_grid) / ko.objective_grid:.2e}; against J* at "
              f"the solver's bound·(1 − {SOLVE_TIGHTEN:g}): {abs(d.objective_grid - j_tight) / j_tight:.2e}  ({d.status})")
    low = [r for r in rows if r["order"] <= 4]
    opt = sum(r["status"] == Status.OPTIMAL for r in low)
    print("\n== summary")
    print(f"   OPTIMAL at orders 1–4: {opt}/{len(low)} = {100 * opt / max(len(low), 1):.0f} %")
    print(f"   OPTIMAL at orders 1–{args.orders}: {sum(r['status'] == Status.OPTIMAL for r in rows)}/{len(rows)}")
    bad = [f"{r['problem']} n={r['order']}" for r in rows if not r["monotone"]]
    print(f"   monotone in n on every problem: {'yes' if not bad else 'NO: ' + ', '.join(bad)}")
    for label, sel in (("orders ≤ 4", [r for r in rows if r["order"] <= 4]), ("order 6", [r for r in rows if r["order"] == 6])):
        if sel:
            alone = np.median([r["standalone_time"] / r["convex16_time"] for r in sel])
            inc = np.median([r["time"] / r["convex16_time"] for r in sel])
            print(f"   median time ÷ convex 16, {label}: standalone {alone:.2f}×, this order alone {inc:.2f}×")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"   rows written to {args.csv}")
    return 0


def compare(a: str, b: str) -> int:
    """Largest relative difference of the fixed-order objectives of two runs."""
    def load(path):
        try:
            with open(path, newline="") as fh:
                return {(r["problem"], r["order"]): float(r["objective_grid"]) for r in csv.DictReader(fh)}
        except OSError as exc:
            raise SystemExit(f"fixed_order_suite.py: error: cannot read {path!r}: {exc.strerror}") from None
        except (KeyError, ValueError) as exc:
            raise SystemExit(f"fixed_order_suite.py: error: {path!r} is not a CSV written by --csv ({exc})") from None

    A, B = load(a), load(b)
    common = sorted(set(A) & set(B))
    worst = max(((abs(A[k] - B[k]) / max(abs(A[k]), 1e-300), k) for k in common), default=(0.0, None))
    print(f"{len(common)} common rows; largest relative difference of the grid objective {worst[0]:.2e} at {worst[1]}")
    return 0 if worst[0] <= 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
