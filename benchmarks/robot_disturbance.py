"""Joint 3 of the robot at 400 µs: which objective and DC condition beat the paper's Q on the step
disturbance (issue 10).

Identifies R on the robot (Q = 0, sampled factors, 2 multisine realizations), designs joint 3
in z with the paper's algorithm, convex 16 and fixed order 4 for each objective ("output",
"input-disturbance") and DC condition ("free", "observer"), prints each design's status,
‖RQ‖∞, Q(0), objective and |u/q| at 0.5 Nyquist against the PID, then runs the 0.5 Nm step
disturbance on the robot (2 s) and prints IAE and peak as ratios to the PID baseline and the
final deviation.

    uv run python benchmarks/robot_disturbance.py
"""

from __future__ import annotations

import argparse
import sys
import time


def main(argv=None) -> int:
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args(argv)
    import qsynth as qs
    from qsynth.experiments import RobotSetup, identify, step_disturbance
    from qsynth.synth import synthesize

    setup = RobotSetup()
    ident = identify(setup, realizations=2, sampled=True)
    f3 = setup.sampled_factors(3)
    _, baseline = qs.presets.paper_pid_baseline()
    designs = {"PID baseline": (None, baseline)}
    for dc in ("free", "observer"):
        for obj in ("output", "input-disturbance"):
            p = qs.DesignProblem(f3, ident.fits[3].model, dc=dc, objective=obj)
            for m, kw in (("paper", {}), ("convex", {"order": 16}), ("fixed-order", {"order": 4})):
                t = time.perf_counter()
                d = synthesize(p, m, **kw)
                label = f"{m}{kw.get('order', '')} {dc} {obj}"
                print(f"{label:<40} {d.status:<9} ‖RQ‖∞ {d.rs_norm:.3f}  Q(0) {d.q_dc:.4g}  J {d.objective:.4g}  "
                      f"|u/q| {d.noise_gain:.4g} (PID {d.noise_gain_nominal:.4g})  {time.perf_counter() - t:.1f} s",
                      flush=True)
                if d.accepted:
                    designs[label] = (d.Q, None)
    res = step_disturbance(setup, designs)
    base = res["PID baseline"][1]
    print()
    for k, (_, m) in res.items():
        print(f"{k:<40} IAE ÷ PID {m.iae / base.iae:.4f}  peak ÷ PID {m.peak / base.peak:.4f}  "
              f"final {m.final:+.3g} rad  {'stable' if m.stable else 'UNSTABLE'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
