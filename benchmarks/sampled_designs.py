"""Sampled-data designs on held-out plants (issue 9): every synthesizer designs Q in z at 400 µs.

For each held-out perturbation (exact delays 0.6, 1.2 and 2.0 ms, one with inertia ×0.5, one
with a lightly damped mode) and each synthesizer: ‖RQ‖∞ exact on the unit circle against the
exact sampled R, the objective, and the largest |z| of the true sampled loop closed by an
independent route — python-control's ZOH of the perturbed plant on a fine grid (the delay as
whole fine samples), lifted to Ts, with our own interconnection; not through R. The same
continuous designs run as their Tustin images are shown beside them.

    uv run python benchmarks/sampled_designs.py                   # the default noise bound on
    uv run python benchmarks/sampled_designs.py --noise-factor off  # paper eq. 11–12 alone
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

CASES = [
    (dict(inertia=1.6, damping=1.2, delay=0.6e-3), 2),
    (dict(inertia=0.55, damping=2.0, delay=1.2e-3), 1),
    (dict(inertia=0.5, damping=1.0, delay=2.0e-3), 1),
    (dict(inertia=1.3, damping=1.0, delay=1.2e-3, resonance=(300.0, 0.02)), 1),
    (dict(inertia=0.5, damping=1.0, delay=0.6e-3, resonance=(2000.0, 0.01)), 2),
]
METHODS = [("paper", {}), ("convex", {"order": 8}), ("convex", {"order": 16}), ("fixed-order", {"order": 2}),
           ("fixed-order", {"order": 4})]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--noise-factor", default="2", help="the problems' noise bound factor k, or 'off' (default 2)")
    args = ap.parse_args(argv)
    if args.noise_factor == "off":
        nf = None
    else:
        try:
            nf = float(args.noise_factor)
        except ValueError:
            ap.error(f"--noise-factor {args.noise_factor!r} must be a number or 'off'")
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_sampled import lifted_sampled_plant, loop_poles

    import qsynth as qs
    from qsynth.synth import synthesize, verify

    Ts = qs.lti.DEFAULT_TS
    plant, gains = qs.presets.paper_case1()
    fd = qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=Ts)
    fc = qs.factorize(plant, gains, tau=qs.presets.TAU)
    worst = 0.0
    n_bad = n_tustin_bad = n_runs = 0
    for case, K in CASES:
        pp = qs.perturbed_plant(plant, **case)
        pd = qs.DesignProblem(fd, qs.deviation(fd, pp), noise_factor=nf)
        pc = qs.DesignProblem(fc, qs.deviation(fc, pp, pade_order=4), noise_factor=nf)
        Pl = lifted_sampled_plant(pp.tf, Ts, pp.delay, K)
        print(f"\n== {pp.label} (Ts = {Ts * 1e6:g} µs, bound {pd.bound:g})")
        print(f"   {'design':<16} {'in z: ‖RQ‖∞':>12} {'‖WS‖₂':>8} {'loop max|z|':>12} {'status':>9}   "
              f"{'continuous→Tustin: ‖RQ‖∞':>26} {'loop max|z|':>12}")
        for m, kw in METHODS:
            label = m + (f" {kw['order']}" if kw else "")
            d = synthesize(pd, m, **kw)
            zmax = float(np.max(np.abs(loop_poles(fd, d.Q, Pl))))
            dc = synthesize(pc, m, **kw)
            Qt = pd.axis.realize(dc.Q)
            vt = verify(pd, Qt)
            zt = float(np.max(np.abs(loop_poles(fd, Qt, Pl))))
            ok = d.accepted and d.rs_norm <= pd.bound and zmax < 1
            n_runs += 1
            n_tustin_bad += zt >= 1
            n_bad += not ok
            worst = max(worst, zmax)
            print(f"   {label:<16} {d.rs_norm:>12.4f} {d.objective:>8.4f} {zmax:>12.6f} {d.status:>9}   "
                  f"{vt.rs_norm:>26.4f} {zt:>12.6f}{'  UNSTABLE' if zt >= 1 else ''}")
    print(f"\nDesigns in z: {n_bad} not certified or not stable; largest loop |z| {worst:.6f}. "
          f"Continuous designs as Tustin images: {n_tustin_bad} of {n_runs} sampled loops unstable.")
    return 0 if n_bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
