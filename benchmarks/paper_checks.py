"""The foundation's figures (issue 2): the paper's numbers, identities and norm agreement.

    uv run python benchmarks/paper_checks.py

Each figure here is also asserted by a test in tests/ (test_factorization, test_norms,
test_paper_algorithm); this script prints the measured values.
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    return ap.parse_args(argv)


if __name__ == "__main__":
    _parse_args()

import control as ct  # noqa: E402
import numpy as np  # noqa: E402

import qsynth as qs  # noqa: E402
from qsynth.core.lti import freqresp, grid_h2, grid_hinf, h2_norm, hinf_norm, log_grid  # noqa: E402
from qsynth.jobs.paper_cases import COMPARISON_BAND, PUBLISHED_Q3, PUBLISHED_Q_CASE1  # noqa: E402


def rel_dist(Q, Qp):
    w = log_grid(*COMPARISON_BAND, 2000)
    qp = freqresp(Qp, w)
    return np.max(np.abs(freqresp(Q, w) - qp)) / np.max(np.abs(qp))


def main() -> None:
    pert = dict(inertia=1.6, damping=1.2, delay=0.6e-3)
    W = log_grid(1e-3, 1e5, 2000)
    for name, preset in (("case 1", qs.presets.paper_case1), ("case 2", qs.presets.paper_case2)):
        plant, gains = preset()
        f = qs.factorize(plant, gains)
        S0, Sref = f.sensitivity(0.0), ct.feedback(1, plant.tf * gains.tf)
        print(f"{name}: {gains}")
        print(f"  Bezout residual max|XN + YD − U| on 1e-3…1e5 rad/s: {f.bezout_residual(W):.2e}")
        print(f"  max|S + T − 1| (Q = 0.25): {np.max(np.abs(freqresp(f.sensitivity(0.25) + f.complementary(0.25), W) - 1)):.2e}")
        print(f"  max|S(Q=0) − 1/(1 + P C)|: {np.max(np.abs(freqresp(S0, W) - freqresp(Sref, W))):.2e}")
        print(f"  |Q_min(j0.01)| = |Y N⁻¹| = {abs(f.q_min_response([0.01])[0]):.7f}")
        problem = qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, **pert), pade_order=3))
        if name == "case 1":
            d = qs.synthesize(problem, "paper", cutoff=100.0)
            print(f"  paper's algorithm, corner 100 rad/s: {d.zpk}")
            print(f"  max|Q − 0.25/(0.01 s + 1)| / 0.25 over 0.01–100 rad/s: {rel_dist(d.Q, PUBLISHED_Q_CASE1):.2%}")
        else:
            d = qs.synthesize(problem, "paper", cutoff=20.0, gain=0.954)
            print(f"  paper's algorithm, gain 0.954, corner 20 rad/s: {d.zpk}")
            print(f"  max|Q − Q3| / max|Q3| over 0.01–100 rad/s: {rel_dist(d.Q, PUBLISHED_Q3):.3%}")
    wn, z = 30.0, 0.2
    G = ct.tf([wn**2], [1.0, 2 * z * wn, wn**2])
    hc, h2c = 1 / (2 * z * np.sqrt(1 - z**2)), np.sqrt(wn / (4 * z))
    w = log_grid(1e-3, 1e6, 20000)
    v = freqresp(G, w)
    print(f"second-order system ω_n = {wn:g}, ζ = {z:g} (closed forms ‖G‖∞ = {hc:.10g}, ‖G‖₂ = {h2c:.10g}):")
    print(f"  H∞ exact rel. error {abs(hinf_norm(G).value - hc) / hc:.1e}; 20 000-point grid {abs(grid_hinf(v, w).value - hc) / hc:.1e}")
    print(f"  H2 exact rel. error {abs(h2_norm(G) - h2c) / h2c:.1e}; 20 000-point grid {abs(grid_h2(v, w) - h2c) / h2c:.1e}")
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    prob = qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, **pert), pade_order=3),
                            omega=log_grid(1e-3, 1e5, 8000))
    Q = PUBLISHED_Q_CASE1
    e, g = prob.objective_exact(Q), prob.objective_grid(Q)
    rs = prob.rs_verified(Q)
    print("case 1, Q = 0.25/(0.01 s + 1), 8000-point grid 1e-3…1e5 rad/s:")
    print(f"  ‖W S‖₂ exact {e:.6f}, grid {g:.6f}: rel. difference {abs(e - g) / e:.1e} (the tail above 1e5 rad/s)")
    print(f"  ‖R Q‖∞ exact {rs.value:.8f}, grid {rs.grid_value:.8f}: rel. difference {abs(rs.value - rs.grid_value) / rs.value:.1e}")


if __name__ == "__main__":
    main()
