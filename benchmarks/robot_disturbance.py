"""Joint 3 of the robot at 400 µs: which objective and DC condition beat the paper's Q on the step
disturbance, and what they do to the step command (issue 10).

Identifies R on the robot (Q = 0, sampled factors, 2 multisine realizations), designs joint 3
in z with the paper's algorithm, convex 16 and fixed order 4 for the objectives "output",
"input-disturbance" and ("sum", 1) with the DC condition dc = "observer" (Q(1) = Q_min(1): the
DOB's integral action, as the paper's Q has it) and, for comparison, dc = "free". Prints each
design's status, ‖RQ‖∞, Q(0), both norms and |u/q| at 0.5 Nyquist against the PID; then runs
on the robot the 0.5 Nm step disturbance (2 s) and the 0.5 rad step command (2 s) and prints
disturbance IAE and peak as ratios to the PID baseline, the final deviation, and the command's
IAE as a ratio to the paper's design (tracking within 5 % means a ratio ≤ 1.05).

    uv run python benchmarks/robot_disturbance.py
"""

from __future__ import annotations

import argparse
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dc", nargs="*", default=["observer", "free"], help="DC conditions to try (default: observer free)")
    args = ap.parse_args(argv)
    import qsynth as qs
    from qsynth.jobs.experiments import RobotSetup, identify, step_command, step_disturbance
    from qsynth.synth import synthesize

    setup = RobotSetup()
    ident = identify(setup, realizations=2, sampled=True)
    f3 = setup.sampled_factors(3)
    _, baseline = qs.presets.paper_pid_baseline()
    designs = {"PID baseline": (None, baseline)}
    paper_label = None
    for dc in args.dc:
        for obj in ("output", "input-disturbance", ("sum", 1.0)):
            p = qs.DesignProblem(f3, ident.fits[3].model, dc=dc, objective=obj)
            for m, kw in (("paper", {}), ("convex", {"order": 16}), ("fixed-order", {"order": 4})):
                if m == "paper" and (obj != "output" or dc != args.dc[0]):
                    continue  # the paper's algorithm has one Q whatever the objective
                t = time.perf_counter()
                d = synthesize(p, m, **kw)
                label = f"{m}{kw.get('order', '')} {dc} {p.objective_label}" if m != "paper" else "paper"
                print(f"{label:<36} {d.status:<9} ‖RQ‖∞ {d.rs_norm:.3f}  Q(0) {d.q_dc:.4g}  ‖WS‖₂ {d.output_norm:.4g}  "
                      f"‖W_d PS‖₂ {d.disturbance_norm:.4g}  |u/q| {d.noise_gain:.4g} (PID {d.noise_gain_nominal:.4g})  "
                      f"{time.perf_counter() - t:.1f} s", flush=True)
                if d.accepted:
                    designs[label] = (d.Q, None)
                    if m == "paper":
                        paper_label = label
    dist = step_disturbance(setup, designs, n_samples=5000)
    cmd = step_command(setup, designs, n_samples=5000)
    base = dist["PID baseline"][1]
    ref = cmd[paper_label][1] if paper_label else None
    print()
    for k, (_, m) in dist.items():
        c = cmd[k][1]
        track = f"command IAE ÷ paper {c.iae / ref.iae:.4f}" if ref else ""
        print(f"{k:<36} disturbance IAE ÷ PID {m.iae / base.iae:.4f}  peak ÷ PID {m.peak / base.peak:.4f}  "
              f"final {m.final:+.2e} rad  {'stable' if m.stable and c.stable else 'UNSTABLE'}  {track}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
