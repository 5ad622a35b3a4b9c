"""The sampled-data foundation's figures (issue 9): R of the design against β/ξ on the robot,
and the small-gain certificate against the sampled loop closed by an independent route.

    uv run python benchmarks/sampled_checks.py

Each figure is asserted by tests/test_sampled.py; the helpers come from that module, so the
printed number is the one the test checks.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _imports() -> None:
    """The heavy imports, after the arguments are parsed (``--help`` runs nothing)."""
    global ct, np, FrequencyData, freqresp, qs
    global LOOP_CASES, TS, discrete_lowpass, lifted_sampled_plant, loop_poles, robot_identified_r, robot_r_check
    import control as ct
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_sampled import (
        LOOP_CASES,
        TS,
        discrete_lowpass,
        lifted_sampled_plant,
        loop_poles,
        robot_identified_r,
        robot_r_check,
    )

    import qsynth as qs
    from qsynth.core.frequency_data import FrequencyData
    from qsynth.core.lti import freqresp


def robot_r() -> None:
    for c, what in ((1, "design R (z⁻¹ ZOH)"), (0, "model without the computation delay"),
                    (2, "model with two samples of delay")):
        w, mag, phase = robot_r_check(computation_delay=c)
        print(f"R vs β/ξ on the robot, {what}: max {100 * mag.max():.3g} %, {phase.max():.3g}° "
              f"over {w[0]:.4g}–{w[-1]:.5g} rad/s ({w.size} lines)")


def z_fit() -> None:
    w, est, f, true = robot_identified_r()
    R = freqresp(qs.deviation(f, true), w)
    for order in (3, 4, 5, 6):
        fz = qs.fit_rational(FrequencyData(w, est, None, ""), order, Ts=TS)
        fs = qs.fit_rational(FrequencyData(w, est, None, ""), order)
        ez = np.max(np.abs(freqresp(fz.model, w) / R - 1))
        es = np.max(np.abs(freqresp(fs.model, w) / R - 1))
        print(f"rational fit of the robot's β/ξ, order {order}, {w[0]:.4g}–{w[-1]:.5g} rad/s: "
              f"in z {100 * ez:.3g} % off R, in s {100 * es:.3g} % off R")


def sampled_identification() -> None:
    from dataclasses import replace

    from qsynth.jobs.experiments import RobotSetup, identify
    from qsynth.robot.model import nominal_joint_plant
    from qsynth.robot.params import paper_robot

    p0 = paper_robot(payload_mass=3.0)
    setup = RobotSetup(params=replace(p0, gravity=0.0, joints=tuple(replace(j, coulomb=0.0) for j in p0.joints)))
    ident = identify(setup, joints=(3,), sampled=True)
    fd = ident.data[3]
    c = fd.coherence > 0.9
    true = qs.JointPlant(*nominal_joint_plant(setup.params, 3, setup.config))
    truth = freqresp(qs.deviation(setup.sampled_factors(3), true), fd.omega[c])
    est = fd.values[c]
    print(f"identify(sampled=True), quantized linear joint, 3 kg payload: {int(c.sum())} coherent points "
          f"{fd.omega[c][0]:.4g}–{fd.omega[c][-1]:.4g} rad/s, max {100 * np.max(np.abs(np.abs(est) / np.abs(truth) - 1)):.3g} %, "
          f"{np.max(np.degrees(np.abs(np.angle(est / truth)))):.3g}° against the discrete R; z-fit error "
          f"{100 * ident.fits[3].rel_error:.3g} %")


def small_gain() -> None:
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=TS)
    print("small gain vs the sampled loop (independent lifted ZOH, own interconnection):")
    for case, K in LOOP_CASES:
        pp = qs.perturbed_plant(plant, **case)
        R = qs.deviation(f, pp)
        Pl = lifted_sampled_plant(pp.tf, TS, pp.delay, K)
        for wc in (100.0, 1000.0):
            n1 = qs.hinf_norm(R * ct.ss(discrete_lowpass(wc))).value
            row = []
            for target in (0.9, 3.0, 10.0):
                p = loop_poles(f, discrete_lowpass(wc, target / n1), Pl)
                row.append(f"‖RQ‖∞ = {target:g}: max|z| = {np.max(np.abs(p)):.6f}")
            print(f"  {pp.label}, Q corner {wc:g} rad/s: " + "; ".join(row))


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    _imports()
    robot_r()
    z_fit()
    sampled_identification()
    small_gain()
