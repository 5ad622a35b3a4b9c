"""Issue 3 table: every synthesizer on paper case 1 with J×1.6, B×1.2 and a 0.6 ms delay
(Padé order 3, so ‖RQ‖∞ is verified exactly).

    uv run python benchmarks/synth_table.py
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    return ap.parse_args(argv)


if __name__ == "__main__":
    _parse_args()

import time  # noqa: E402

import qsynth as qs  # noqa: E402
from qsynth.synth.compare import crossing_order, format_table, order_table  # noqa: E402


def problem():
    plant, gains = qs.presets.paper_case1()
    factors = qs.factorize(plant, gains)
    R = qs.deviation(factors, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3)
    return qs.DesignProblem(factors, R)


def main() -> None:
    prob = problem()
    t0 = time.perf_counter()
    rows = order_table(prob, convex_orders=(1, 2, 4, 8, 16, 32, 64), fixed_orders=(1, 2, 3, 4, 5, 6))
    print(f"paper case 1, perturbed plant J×1.6, B×1.2, delay 0.6 ms (Padé 3); weight W = 10/(s+10); "
          f"grid {prob.band}, bound {prob.bound:g}")
    print(format_table(rows, prob.pointwise_bound()))
    for key in ("objective_grid", "objective"):
        n, best = crossing_order(rows, 4, key)
        print(f"crossing order ({key}): lowest convex order ≤ best fixed-order (n ≤ 4) = {best:.5f}: "
              f"{n if n is not None else 'none up to 64'}")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
