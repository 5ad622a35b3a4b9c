"""Designs for a plant the tests never use, checked by routes that do not go through qsynth.

    uv run python benchmarks/independent_check.py
    uv run python benchmarks/independent_check.py --inertia 1.3 --damping 0.8 --delay-samples 1

The true plant is joint 3 of the robot with its inertia and viscous damping scaled, a delay of
whole samples and a lightly damped mode (default: J×0.75, B×1.25, 3 samples = 1.2 ms, 900 rad/s
with ζ 0.05). qsynth designs Q on the deployable problem of that plant (the disturbance-path
objective, the observer's integral action, the noise bound, the settling constraint; R exact and
rational) by convex 16, fixed order 3, ``hinf``, and with ``slow_mode`` convex 16 and fixed
order 3 and 4. Each design is then checked without qsynth's frequency responses, sampling or
loop assembly:

* the sampled plant: ``control.c2d`` (zero-order hold) of the continuous plant times
  z^-(delay + 1) (the delay and the controller's one-sample computation delay);
* R = (D P - N)/(Y + X P) on 200 000 points of the unit circle up to Nyquist, every response
  evaluated as C (zI - A)^-1 B + D by batched linear solves (a transfer function's polynomials
  lose every digit near z = 1 at these orders); printed: its largest relative difference from
  qsynth's R, and sup |R Q| on those points against the certificate's exact norm;
* the loop: the controller as a state-space system (``TwoDOFController.as_statespace``) closed
  around the sampled true plant with ``control.interconnect``; its largest pole modulus and
  slowest time constant, beside that of the roots of 1 + RQ
  (:func:`qsynth.synth.modes.model_loop_time_constant`) and the certificate's, the nominal loop's;
* a 0.2 Nm input step simulated on that linear loop for 3 s (``control.forced_response``):
  IAE and peak against the PID's, and the settling time of the project's tables (last time
  |e - final| exceeds 2 % of the peak), also with their floor of two encoder quanta;
* |u/q| of the controller above half the Nyquist frequency against the PID's (bound: 2).
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--inertia", type=float, default=0.75, help="J of the true plant ÷ the nominal J")
    ap.add_argument("--damping", type=float, default=1.25, help="B of the true plant ÷ the nominal B")
    ap.add_argument("--delay-samples", type=int, default=3, help="delay of the true plant [samples of 400 µs]")
    ap.add_argument("--mode", type=float, nargs=2, default=(900.0, 0.05), metavar=("RAD_S", "ZETA"),
                    help="lightly damped mode of the true plant: frequency [rad/s] and damping ratio")
    ap.add_argument("--points", type=int, default=200_000, help="points of the dense unit-circle grid")
    args = ap.parse_args(argv)
    if not (args.inertia > 0 and args.damping > 0 and args.delay_samples >= 0 and args.points >= 1000
            and args.mode[0] > 0 and 0 < args.mode[1] < 1):
        ap.error(f"need --inertia > 0, --damping > 0, --delay-samples ≥ 0, --points ≥ 1000, a mode frequency > 0 "
                 f"and 0 < ζ < 1 (got {args.inertia}, {args.damping}, {args.delay_samples}, {args.points}, "
                 f"{tuple(args.mode)})")
    return args


ENCODER_FLOOR = 2 * 9.6e-6  #: two encoder quanta of joint 3 [rad], the tables' settling floor
STEP = 0.2  #: input-disturbance step [Nm]
WINDOW = 3.0  #: simulated time after the step [s]


def _response(G, z):
    """G(z) as C (zI - A)^-1 B + D, by batched solves (independent of qsynth's evaluation)."""
    import control as ct
    import numpy as np

    G = ct.ss(G)
    A, B, C, D = (np.asarray(M, float) for M in (G.A, G.B, G.C, G.D))
    n = A.shape[0]
    if n == 0:
        return np.full(z.shape, D[0, 0], complex)
    out = np.empty(z.shape, complex)
    for k in range(0, z.size, 20_000):
        zz = z[k:k + 20_000]
        x = np.linalg.solve(zz[:, None, None] * np.eye(n) - A, np.broadcast_to(B[:, :1].astype(complex), (zz.size, n, 1)))
        out[k:k + 20_000] = (C[:1] @ x)[:, 0, 0] + D[0, 0]
    return out


def _settle(t, e, floor=0.0):
    import numpy as np

    out = np.flatnonzero(np.abs(e - e[-1]) > max(0.02 * np.max(np.abs(e)), floor))
    return float(t[out[-1]]) if out.size else 0.0


def main(argv=None) -> int:
    args = _parse_args(argv)
    import sys
    import time
    from pathlib import Path

    import control as ct
    import numpy as np

    # the test module's own sampled plant and loop (not qsynth's), so the script checks what it tests
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_model_loop_modes import lumped_loop, sampled_plant

    from qsynth.controller.twodof import TwoDOFController
    from qsynth.core.lti import freqresp  # qsynth's R, only to compare the own R with
    from qsynth.jobs.robot_setup import RobotSetup
    from qsynth.models.plant_deviation import deviation, perturbed_plant
    from qsynth.synth import synthesize
    from qsynth.synth.modes import model_loop_time_constant, time_constant
    from qsynth.synth.problem import DesignProblem

    setup = RobotSetup()
    Ts, f = setup.Ts, setup.sampled_factors(3)
    true = perturbed_plant(setup.plant(3), args.inertia, args.damping, args.delay_samples * Ts,
                           resonance=tuple(args.mode))
    R = deviation(f, true)
    problem = DesignProblem(f, R, objective="input-disturbance", dc="observer", settle="pid")
    Pd = sampled_plant(true, args.delay_samples, Ts)
    w = np.linspace(0.0, np.pi / Ts, args.points + 1)[1:-1]
    z = np.exp(1j * w * Ts)
    N, D, X, Y, P = (_response(g, z) for g in (f.N, f.D, f.X, f.Y, Pd))
    r_own = (D * P - N) / (Y + X * P)
    r_diff = float(np.max(np.abs(r_own - freqresp(R, w)) / np.abs(r_own)))
    print(f"true plant: {true.label}; R of order {R.nstates}; own R against qsynth's on {w.size} points: "
          f"largest relative difference {r_diff:.2e}")
    K0 = TwoDOFController.from_factors(f, ct.ss([], [], [], [[0.0]], Ts)).as_statespace()
    L0 = lumped_loop(K0, Pd, Ts)
    n = int(round(WINDOW / Ts))
    t = np.arange(n) * Ts
    e0 = ct.forced_response(L0[0, 1], T=t, U=STEP * np.ones(n)).outputs
    iae0, pk0 = float(np.sum(np.abs(e0)) * Ts), float(np.max(np.abs(e0)))
    hi = w > 0.5 * np.pi / Ts
    uq0 = np.abs(_response(K0[0, 1], z[hi]))
    tau0 = max(time_constant(p, Ts) for p in np.linalg.eigvals(L0.A))
    print(f"PID on the true plant: slowest mode τ {tau0:.4f} s, {STEP} Nm step peak {pk0 * 1e6:.0f} µrad, "
          f"settles {_settle(t, e0, ENCODER_FLOOR):.3f} s")
    head = (f"{'design':<22} {'status':<9} {'time s':>6} {'cert ‖RQ‖':>10} {'own sup|RQ|':>11} {'max|pole|':>9} "
            f"{'τ own s':>7} {'τ 1+RQ s':>8} {'τ nom s':>7} {'IAE÷PID':>8} {'peak÷PID':>8} {'settle s':>8} {'floor s':>7} "
            f"{'|u/q|÷PID':>9}")
    print(head)
    designs = (("convex", dict(order=16)), ("fixed-order", dict(order=3)), ("hinf", {}),
               ("convex", dict(order=16, slow_mode=True)), ("fixed-order", dict(order=3, slow_mode=True)),
               ("fixed-order", dict(order=4, slow_mode=True)))
    for method, opts in designs:
        t0 = time.perf_counter()
        d = synthesize(problem, method, **opts)
        dt = time.perf_counter() - t0
        label = f"{method} {d.order}" + (" slow_mode" if opts.get("slow_mode") else "")
        rq = float(np.max(np.abs(r_own * _response(d.Q, z))))
        K = TwoDOFController.from_factors(f, d.Q).as_statespace()
        L = lumped_loop(K, Pd, Ts)
        rho = float(np.max(np.abs(np.linalg.eigvals(L.A))))
        e = ct.forced_response(L[0, 1], T=t, U=STEP * np.ones(n)).outputs
        uq = float(np.max(np.abs(_response(K[0, 1], z[hi])) / uq0))
        tau = max(time_constant(p, Ts) for p in np.linalg.eigvals(L.A))
        print(f"{label:<22} {str(d.status):<9} {dt:6.1f} {d.rs_norm:10.6f} {rq:11.6f} {rho:9.6f} {tau:7.4f} "
              f"{model_loop_time_constant(R, d.Q):8.4f} {d.closed_loop_time_constant:7.4f} "
              f"{np.sum(np.abs(e)) * Ts / iae0:8.4f} {np.max(np.abs(e)) / pk0:8.4f} "
              f"{_settle(t, e):8.3f} {_settle(t, e, ENCODER_FLOOR):7.3f} {uq:9.5f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
