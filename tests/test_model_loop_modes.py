"""The slowest mode of the loop on the plant an exact R describes: the roots of 1 + R Q.

Checked against the loop built without that formula: the lumped controller
(``TwoDOFController.as_statespace``) closed around the sampled perturbed plant (its own
``control.c2d`` and z-delays) by ``control.interconnect``, whose slowest pole is compared.
"""

import control as ct
import numpy as np
import pytest

from qsynth.controller.twodof import TwoDOFController
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.models.plant_deviation import deviation, perturbed_plant
from qsynth.synth import synthesize
from qsynth.synth.modes import model_loop_time_constant, time_constant
from qsynth.synth.problem import DesignProblem

# perturbations of joint 3 (J factor, B factor, delay in samples, mode)
PLANTS = {
    "lighter, 2 samples, 1500 rad/s mode": (0.85, 1.1, 2, (1500.0, 0.03)),
    "heavier, no delay": (1.3, 0.9, 0, None),
}


@pytest.fixture(scope="module")
def setup():
    return RobotSetup()


def sampled_plant(true, n_delay: int, Ts: float) -> ct.StateSpace:
    """The plant the controller sees, without qsynth's sampling: ``control.c2d`` (zero-order hold)
    of the continuous plant times z^-(n_delay + 1) (its delay and the one-sample computation delay)."""
    return ct.ss(ct.c2d(ct.ss(true.tf), Ts, "zoh") * ct.tf([1.0], [1.0] + [0.0] * (n_delay + 1), Ts))


def lumped_loop(K, Pd, Ts: float) -> ct.StateSpace:
    """[r, d] -> [q, u] of the lumped controller K ([r, q] -> [u, xi, beta]) around Pd (input u + d),
    by ``control.interconnect`` (not qsynth's loop assembly)."""
    P = ct.ss(Pd.A, Pd.B, Pd.C, Pd.D, Ts, inputs=["v"], outputs=["q"])
    Kn = ct.ss(K.A, K.B, K.C[:1], K.D[:1], Ts, inputs=["r", "q"], outputs=["u"])
    return ct.interconnect([P, Kn, ct.summing_junction(["u", "d"], "v", dt=Ts)], inplist=["r", "d"],
                           outlist=["q", "u"])


def _true_loop_tau(setup, true, n_delay, Q) -> float:
    Ts = setup.Ts
    K = TwoDOFController.from_factors(setup.sampled_factors(3), Q).as_statespace()
    L = lumped_loop(K, sampled_plant(true, n_delay, Ts), Ts)
    return max(time_constant(z, Ts) for z in np.linalg.eigvals(L.A))


@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("method, opts", [("convex", {"order": 8}), ("hinf", {})])
def test_slowest_mode_of_the_loop_on_the_perturbed_plant(setup, name, method, opts):
    J, B, n_delay, mode = PLANTS[name]
    f = setup.sampled_factors(3)
    true = perturbed_plant(setup.plant(3), J, B, n_delay * setup.Ts, resonance=mode)
    problem = DesignProblem(f, deviation(f, true), objective="input-disturbance", dc="observer", settle="pid")
    d = synthesize(problem, method, **opts)
    assert d.accepted and d.order > 0
    tau = _true_loop_tau(setup, true, n_delay, d.Q)
    assert model_loop_time_constant(problem.models[0].model, d.Q) == pytest.approx(tau, rel=1e-6)


def test_without_q_it_is_the_pid_loop_on_that_plant(setup):
    J, B, n_delay, mode = PLANTS["heavier, no delay"]
    f = setup.sampled_factors(3)
    true = perturbed_plant(setup.plant(3), J, B, n_delay * setup.Ts, resonance=mode)
    R = deviation(f, true)
    Q0 = ct.ss([], [], [], [[0.0]], setup.Ts)
    # Q = 0: the modes are R's poles, the PID's own loop on P̃
    assert model_loop_time_constant(R, Q0) == pytest.approx(_true_loop_tau(setup, true, n_delay, Q0), rel=1e-6)
