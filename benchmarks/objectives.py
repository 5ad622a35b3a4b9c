"""Objectives, integral action and noise gain of every synthesizer, in one table.

Run: ``uv run python benchmarks/objectives.py`` (``--quick``: convex order 8 and fixed order 2
only; ``--ts 400e-6``: the same in z with R sampled exactly, as ``qsynth design`` does by default).

Cases: the paper's case 1 (Kp 0.632, Kv 0.144, Ki = 0), the paper's PID baseline (Kp 0.76,
Kv 0.18, Ki 0.1) and an axis J/Kt 0.05, B/Kt 0.2 with Kp 2, Ki 1, Kv 0.3; R from J×1.6,
B×1.2, 0.6 ms delay (Padé 3). Each row: the objective the design minimized, ‖W S‖₂ and
‖W_d P S‖₂ (exact), ‖RQ‖∞ (exact), Q(0), the constant-disturbance gain |P S(0)|, and
|u/q| = |C_Q| at 0.5 × Nyquist (Ts = 400 µs) against the PID's, all with the problem's
defaults (DC condition "auto", noise factor 2) unless the row says otherwise.
"""

from __future__ import annotations

import argparse
import time
import warnings


def cases():
    import qsynth as qs

    yield "case 1 (Ki=0)", qs.presets.paper_case1()
    yield "PID baseline (Ki=0.1)", qs.presets.paper_pid_baseline()
    yield "axis J.05 B.2 (Ki=1)", (qs.JointPlant(1.0, 0.05, 0.2), qs.PIDGains(Kp=2.0, Ki=1.0, Kv=0.3, tau_d=1e-3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="convex order 8 and fixed order 2 only")
    ap.add_argument("--ts", type=float, default=None,
                    help="design in z at this sampling period [s] with R sampled exactly (default: continuous, Padé 3)")
    args = ap.parse_args()
    import qsynth as qs

    methods = [("paper", {}), ("convex", {"order": 8}), ("fixed-order", {"order": 2})]
    if not args.quick:
        methods += [("convex", {"order": 16}), ("fixed-order", {"order": 3})]
    print(f"{'case':<22} {'objective':<18} {'method':<15} {'status':<9} {'J':>9} {'‖WS‖₂':>8} {'‖WdPS‖₂':>9} "
          f"{'‖RQ‖∞':>7} {'Q(0)':>10} {'|PS(0)|':>9} {'|u/q|':>8} {'PID':>7} {'s':>5}")
    for name, (plant, gains) in cases():
        if args.ts is None:
            f = qs.factorize(plant, gains, tau=qs.presets.TAU)
            R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3)
        else:
            f = qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=args.ts)
            R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3))
        for obj in ("output", "input-disturbance", ("sum", 10.0)):
            p = qs.DesignProblem(f, R, objective=obj)
            for m, kw in methods:
                t = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    d = qs.synthesize(p, m, **kw)
                label = m + (f" {kw['order']}" if "order" in kw else "")
                print(f"{name:<22} {p.objective_label:<18} {label:<15} {d.status:<9} {d.objective:9.4g} "
                      f"{d.output_norm:8.4g} {d.disturbance_norm:9.4g} {d.rs_norm:7.4f} {d.q_dc:10.3g} "
                      f"{d.dc_disturbance_gain:9.2g} {d.noise_gain:8.4g} {d.noise_gain_nominal:7.4g} "
                      f"{time.perf_counter() - t:5.1f}")


if __name__ == "__main__":
    main()
