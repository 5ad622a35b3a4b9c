"""The deployable loop of joint 3: qsynth's designs against an H∞ model-matching design of Q.

Run: ``uv run python benchmarks/deployable.py`` (``--quick``: convex 8 and fixed order 2 only;
the full run designs convex 8, 12, 16 and 32, convex 16 and 32 with ``slow_mode`` (Q(p) = Q_min(p)
at the PID loop's slowest pole, rows "… slow"), fixed order 2, 3 and 4 without and with
``slow_mode``, and H∞).

The robot is identified as ``qsynth reproduce`` does (Q = 0, multisine, 8 runs); every design
solves the same problem: ‖W_d P S‖₂ with the observer's integral action (Q(1) = Q_min(1)),
‖R Q‖∞ ≤ 0.95 certified on the measured data (H1 points with their coherence radius and the
fit), |u/q| ≤ 2 |u/q|_PID above the noise corner and no mode of Q slower than the PID loop's
slowest. The H∞ row (``method="hinf"``: W_p = k (s′+10)/(s′+0.01), k maximized by bisection on
accepted certificates) is the peer an engineer would design by hand with python-control.
Each accepted design runs on the nonlinear robot: a 0.5 Nm step torque on joint 3, IAE over a
fixed 2 s window, peak and settling time (2 % band) against the PID alone. The script prints the
table, then the target: the best accepted fixed-order design of order ≤ 4 and the best accepted
convex design (each without and with ``slow_mode``, by IAE) each beat the H∞ row on IAE, peak and
settling time; and the fixed-order design time (with the lower orders of its ladder, which it
reuses) ÷ the convex-16 time, measured in this one run.
"""

from __future__ import annotations

import argparse
import time
import warnings

#: The convex orders compared (the best accepted one, by IAE, is the convex row of the target).
CONVEX_ORDERS = (8, 12, 16, 32)
#: Convex orders also designed with ``slow_mode`` (Q(p) = Q_min(p) at the PID loop's slowest pole).
SLOW_MODE_ORDERS = (16, 32)


def _designs(problem, quick: bool):
    from qsynth.synth import synthesize

    runs = [("convex", {"order": 8})] if quick else [("convex", {"order": n}) for n in CONVEX_ORDERS]
    runs += [] if quick else [("convex", {"order": n, "slow_mode": True}) for n in SLOW_MODE_ORDERS]
    runs += [("fixed-order", {"order": 2})] if quick else [("fixed-order", {"order": n}) for n in (2, 3, 4)]
    runs += [] if quick else [("fixed-order", {"order": n, "slow_mode": True}) for n in (2, 3, 4)]
    runs += [("hinf", {})]
    out = []
    for method, opts in runs:
        t0 = time.perf_counter()
        d = synthesize(problem, method, **opts)
        label = f"{method} {opts.get('order', d.order)}" + (" slow" if opts.get("slow_mode") else "")
        out.append((label, d, time.perf_counter() - t0))
        print(f"  {out[-1][0]:<16} {d.status:<11} accepted {d.accepted!s:<5} ‖W_d PS‖₂ {d.objective:.4g} "
              f"({out[-1][2]:.1f} s)", flush=True)
    return out


def _best(rows, prefix: str, slow: bool = False):
    ok = [r for r in rows if r["label"].startswith(prefix) and r["label"].endswith(" slow") == slow
          and r["accepted"] and r["noise"] <= 2.0 * (1 + 1e-6)]
    return min(ok, key=lambda r: r["iae"]) if ok else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="convex 8 and fixed order 2 only (no target verdict)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from qsynth.core.presets import paper_pid_baseline
    from qsynth.jobs.identification_runs import identify, whole_axis_band
    from qsynth.jobs.reproduce import ID_REALIZATIONS
    from qsynth.jobs.reproduce_designs import DIST_ONSET, DIST_TORQUE, deployable_problem, robot_q
    from qsynth.jobs.responses import settled_disturbance
    from qsynth.jobs.robot_setup import RobotSetup

    setup = RobotSetup()
    ident = identify(setup, realizations=ID_REALIZATIONS, sampled=True, band_hz=whole_axis_band(RobotSetup().Ts))
    f3 = setup.sampled_factors(3)
    problem = deployable_problem(f3, ident)
    lo, hi = ident.data[3].omega.min(), ident.data[3].omega.max()
    print(f"joint 3, R data {lo:.3g}–{hi:.4g} rad/s (Nyquist {3.14159265 / f3.Ts:.4g}), bound {problem.bound:g}, "
          f"noise bound |Q| ≤ {problem.q_hf_bound:.4g} above {problem.q_hf_frequency:.4g} rad/s, "
          f"settling τ ≤ {problem.settle_time:.4g} s")
    designs = _designs(problem, args.quick)
    _, pid = paper_pid_baseline()
    runs = {"PID": (None, pid)}
    runs.update({label: (robot_q(d), None) for label, d, _ in designs if d.accepted})
    dist = settled_disturbance(setup, runs, torque=DIST_TORQUE, t_step=DIST_ONSET)
    base = dist["PID"][1]
    rows = []
    print(f"\n{'design':<16} {'accepted':<8} {'‖RQ‖ data':>9} {'|u/q| ÷ PID':>11} {'IAE 2 s ÷ PID':>13} "
          f"{'peak ÷ PID':>10} {'settles s':>9} {'τ loop s':>8} {'time s':>7}")
    for label, d, t in designs:
        m = dist[label][1] if label in dist else None
        r = dict(label=label, accepted=d.accepted, rs=d.rs_norm, noise=d.noise_gain / d.noise_gain_nominal, time=t,
                 iae=m.iae_fixed / base.iae_fixed if m else float("nan"), peak=m.peak / base.peak if m else float("nan"),
                 settle=m.settling_time if m else float("nan"), tau=d.certificate.closed_loop_time_constant)
        rows.append(r)
        print(f"{label:<16} {d.accepted!s:<8} {r['rs']:>9.4f} {r['noise']:>11.3g} {r['iae']:>13.4g} {r['peak']:>10.4g} "
              f"{r['settle']:>9.3g} {r['tau']:>8.3g} {t:>7.1f}")
    hinf = next(r for r in rows if r["label"].startswith("hinf"))
    for prefix, slow in (("fixed-order", False), ("fixed-order", True), ("convex", False), ("convex", True)):
        name = prefix + (" with slow_mode" if slow else "")
        b = _best(rows, prefix, slow)
        if b is None or not hinf["accepted"]:
            why = f"no accepted {name} design" if b is None else "the H∞ design is not accepted"
            print(f"target {name}: not decided ({why})")
            continue
        wins = {k: b[k] < hinf[k] for k in ("iae", "peak", "settle")}
        print(f"target {name}: {b['label']} beats hinf on IAE {wins['iae']}, peak {wins['peak']}, settling "
              f"{wins['settle']} -> {'MET' if all(wins.values()) else 'NOT MET'}")
    conv16 = next((r for r in rows if r["label"] == "convex 16"), None)
    ladder = {False: 0.0, True: 0.0}  # a fixed-order design reuses the lower orders run before it: count them
    for r in rows:
        if r["label"].startswith("fixed-order") and conv16:
            slow = r["label"].endswith(" slow")
            ladder[slow] += r["time"]
            print(f"time {r['label']} (with the lower orders of its ladder) ÷ convex 16: "
                  f"{ladder[slow] / conv16['time']:.2f}×")


if __name__ == "__main__":
    main()
