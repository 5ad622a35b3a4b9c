"""The robot model's figures (issue 4): mass matrix, energy, evaluator agreement, identification.

    uv run python benchmarks/robot_checks.py

Each figure is asserted by a test (test_robot_model, test_simulate, test_experiments); this
script prints the measured values. It takes the scenarios and the independent reference R from
those test modules, so the printed number is the one the test checks.
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    return ap.parse_args(argv)


if __name__ == "__main__":
    _parse_args()

import itertools  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_experiments import exact_sampled_r  # noqa: E402
from test_simulate import X_DOWN, _pids, _scenario  # noqa: E402

from qsynth.robot import ClosedLoop, paper_robot, robot_model  # noqa: E402
from qsynth.jobs.experiments import RobotSetup, identify  # noqa: E402


def mass_matrix() -> None:
    grid = list(itertools.product(np.linspace(-math.pi, math.pi, 5),
                                  np.linspace(-math.pi, math.pi, 7),
                                  np.linspace(-math.pi, math.pi, 7)))
    for payload in (0.0, 2.0):
        m = robot_model(paper_robot(payload))
        asym, eig_min, cond = 0.0, np.inf, 0.0
        for q in grid:
            M = np.array(m.mass_matrix(np.array(q)))
            asym = max(asym, np.max(np.abs(M - M.T)) / np.max(np.abs(M)))
            e = np.linalg.eigvalsh(M)
            eig_min, cond = min(eig_min, e.min()), max(cond, e.max() / e.min())
        print(f"M(q), payload {payload} kg, {len(grid)} configurations: max rel. asymmetry "
              f"{asym:.1e}, smallest eigenvalue {eig_min:.4f} kg·m², largest condition {cond:.1f}")


def energy() -> None:
    m = robot_model(paper_robot())
    f, zero = m.ode(locked=(), friction=False), np.zeros(3)
    x0 = np.array([0.0, 0.3, -1.0, 1.5, 0.5, -2.0])
    sol = solve_ivp(lambda t, x: np.array(f(x, zero, zero)).ravel(), (0.0, 5.0), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=np.linspace(0, 5, 501))
    E = np.array([float(m.energy(x)) for x in sol.y.T])
    print(f"energy, free 3-D swing over 5 s (friction and control off, DOP853 1e-12): "
          f"max|E − E0|/E0 = {np.max(np.abs(E - E[0])) / E[0]:.1e}")


def evaluators() -> None:
    loop = ClosedLoop(paper_robot(), _pids(), quantize=False)
    r, td = _scenario(loop.n_samples)
    runs = {k: loop.run(r, td, X_DOWN, method=k) for k in ("graph", "loop", "solve_ivp")}
    g = runs["graph"]
    for k in ("loop", "solve_ivp"):
        print(f"5 s closed loop ({loop.n_samples} samples, quantization off): "
              f"max|q_graph − q_{k}| = {np.max(np.abs(g.q - runs[k].q)):.1e} rad")


def identification() -> None:
    p0 = paper_robot()
    setup = RobotSetup(params=replace(p0, gravity=0.0,
                                      joints=tuple(replace(j, coulomb=0.0) for j in p0.joints)))
    fd = identify(setup, joints=(3,)).data[3]
    ok = fd.coherence > 0.9
    truth = exact_sampled_r(setup, fd.omega[ok])
    est = fd.values[ok]
    mag = np.max(np.abs(np.abs(est) / np.abs(truth) - 1))
    ph = np.max(np.degrees(np.abs(np.angle(est / truth))))
    print(f"identification, joint 3 linear (gravity, Coulomb off; joint 2 locked), {ok.sum()} of "
          f"{ok.size} lines coherent > 0.9, {fd.omega[ok].min():.1f}–{fd.omega[ok].max():.1f} rad/s: "
          f"max magnitude error {100 * mag:.2f} %, max phase error {ph:.2f}°")


def main() -> None:
    mass_matrix()
    energy()
    evaluators()
    identification()


if __name__ == "__main__":
    main()
