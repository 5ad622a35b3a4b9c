"""Frequency-data certificates against the truth (issue 10): no accepted design may break the
true ‖RQ‖∞ bound.

Runs the paper's algorithm, convex 8/16 and fixed order 2/4 on every case of
:func:`qsynth.jobs.frf_cases.frf_cases` (modes between data points, modes above the data's
band, smooth data that stop below Nyquist, noisy H1-like data, one continuous case). Each case's
R is given to the problem as frequency data only, with the bound on |R| outside the data's band a
user who knows the plant would state (the true |R| there, 5 % up: without one no certificate on
data that stop short of the axis is accepted); the true rational R is used afterwards to
compute each design's true ‖RQ‖∞ (the larger of the Hamiltonian value and a 20 000-point grid
over the whole axis). Prints one row per design — accepted or not, the certified norm, the true
norm, the objective — and the count of accepted designs whose true norm exceeds the bound,
which must be 0. ``--csv FILE`` writes the rows.

    uv run python benchmarks/frf_certificates.py
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

METHODS = (("paper", {}), ("convex", {"order": 8}), ("convex", {"order": 16}), ("fixed-order", {"order": 2}),
           ("fixed-order", {"order": 4}))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--csv", help="write one row per design to this CSV file")
    ap.add_argument("--cases", nargs="*", help="only these cases (default: all)")
    args = ap.parse_args(argv)
    import qsynth as qs
    from qsynth.synth import synthesize
    from qsynth.jobs.frf_cases import frf_cases, true_rs_norm

    rows, bad, accepted, total = [], 0, 0, 0
    for case in frf_cases():
        if args.cases and case.name not in args.cases:
            continue
        prob = qs.DesignProblem(case.factors, case.data, r_outside=stated_outside_bound(case))
        m = prob.models[0]
        unres = ", ".join(f"{u.frequency:.1f}" for u in m.unresolved) or "none"
        print(f"{case.name}: {case.description}\n  fit order {m.order}, max rel. error {m.fit_error:.3g}; stated |R| outside "
              f"the band {m.r_outside:.3g}; unresolved peaks near: {unres}; true ‖R‖∞ "
              f"{qs.hinf_norm(case.true_R).value:.4g}", flush=True)
        for method, kw in METHODS:
            t = time.perf_counter()
            d = synthesize(prob, method, **kw)
            true = true_rs_norm(case, d.Q)
            total += 1
            accepted += d.accepted
            wrong = d.accepted and true > prob.bound * (1 + 1e-9)
            bad += wrong
            label = f"{method}{kw.get('order', '')}"
            print(f"  {label:<13} {d.status:<10} {'ACCEPTED' if d.accepted else 'not accepted':<13} certified "
                  f"{d.rs_norm:.4f}  true {true:.4f}  J {d.objective:.4g}  {time.perf_counter() - t:5.1f} s"
                  f"{'  <-- accepted but truly violated' if wrong else ''}", flush=True)
            rows.append(dict(case=case.name, design=label, status=d.status, accepted=d.accepted, certified=d.rs_norm,
                             true=true, objective=d.objective, bound=prob.bound))
    print(f"\n{total} designs, {accepted} accepted; accepted with a true ‖RQ‖∞ above the bound: {bad}")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 1 if bad else 0


def stated_outside_bound(case) -> float:
    """What a user who knows the plant would state about |R| outside the data's band: the true
    |R| there, on a dense grid (down to 1e-4 rad/s, up to π/Ts or 10⁷ rad/s), 5 % up."""
    import numpy as np

    from qsynth.core.lti import freqresp

    lo, hi = float(case.data.omega[0]), float(case.data.omega[-1])
    Ts = getattr(case.factors, "Ts", None)
    top = np.pi / Ts if Ts is not None else 1e7
    w = np.concatenate([np.geomspace(1e-4, lo, 4000), np.geomspace(hi, top, 20000)])
    return 1.05 * float(np.max(np.abs(freqresp(case.true_R, w))))


if __name__ == "__main__":
    sys.exit(main())
