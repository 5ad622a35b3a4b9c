"""The parametric closed loop (qsynth.robot.batch): one graph, the robot's uncertain numbers as inputs."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qsynth.jobs.experiments import RobotSetup
from qsynth.robot import BatchLoop, ClosedLoop, SimulationError, robot_model
from qsynth.robot.loop_graph import have_compiler

#: d = 0 is the same arithmetic as ClosedLoop up to the order of floating-point operations.
SAME_GRAPH_TOL = 1e-12
#: the RK4 graph against solve_ivp (DOP853, tight) with the delay split of each sample.
IVP_TOL = 1e-6

N = 1000


@pytest.fixture(scope="module")
def setup():
    return RobotSetup()


@pytest.fixture(scope="module")
def inner(setup):
    return {2: setup.controller(2, sampled=True).inner, 3: setup.controller(3, sampled=True).inner}


def _inputs(setup, B, n, pose=None):
    q0 = np.array(setup.config if pose is None else pose)[[1, 2]]
    r = np.tile(q0, (B, n, 1))
    r[:, n // 10:, 1] += 0.3
    td = np.zeros((B, n, 3))
    td[:, n // 2:, 2] = 0.5
    return r, td


def _scaled(params, payload, friction):
    p = params.with_payload(payload)
    return replace(p, joints=tuple(replace(j, coulomb=friction * j.coulomb, b_over_kt=friction * j.b_over_kt)
                                   for j in p.joints))


def test_without_delay_it_is_the_closed_loop_with_the_robot_built_in(setup, inner):
    pose = (0.0, -np.pi / 2 + 0.2, 0.7)
    loop = BatchLoop(setup.params, inner, N)
    r, td = _inputs(setup, 1, N, pose)
    out = loop.run([[2.0, 1.3, 0.0, pose[1], pose[2]]], r, td)
    ref_setup = RobotSetup(params=_scaled(setup.params, 2.0, 1.3), config=pose)
    ctrl = {2: ref_setup.controller(2, sampled=True), 3: ref_setup.controller(3, sampled=True)}
    ref = ClosedLoop(ref_setup.params, ctrl, n_samples=N).run(r={2: r[0, :, 0], 3: r[0, :, 1]},
                                                               tau_d={3: td[0, :, 2]}, x0=ref_setup.x0())
    assert ref.stable and out.stable[0]
    assert np.max(np.abs(ref.q[:, 1:] - out.q[0])) < SAME_GRAPH_TOL
    assert np.max(np.abs(ref.torque[:, 1:] - out.torque[0])) < SAME_GRAPH_TOL
    # the payload changed the motion: the comparison is not between two equal trivial runs
    light = loop.run([[0.0, 1.3, 0.0, pose[1], pose[2]]], r, td)
    assert np.max(np.abs(light.q[0] - out.q[0])) > 1e-3


def test_a_plant_delay_against_solve_ivp_with_the_sample_split(setup, inner):
    """Reference: the controllers' own .step, the torque of u[k−2] on [t_k, t_k + d) and of
    u[k−1] on [t_k + d, t_k+1), each integrated by DOP853 on the robot with the payload built in."""
    n, d, m, fr = 400, 0.25e-3, 1.0, 0.8
    loop = BatchLoop(setup.params, inner, n)
    r, td = _inputs(setup, 1, n)
    out = loop.run([[m, fr, d, setup.config[1], setup.config[2]]], r, td)
    params = _scaled(setup.params, m, fr)
    model = robot_model(params)
    f = model.ode(locked=(1,))
    Ts = setup.Ts
    x = setup.x0()
    xc = {j: np.asarray(inner[j].initial_state(), float) for j in (2, 3)}
    u1, u2 = np.zeros(3), np.zeros(3)
    kt, tmax = model.kt, np.asarray(params.tau_max)
    q_ref = np.zeros((n, 2))
    for k in range(n):
        q_ref[k] = x[1:3]
        qm = np.floor(x[:3] / np.asarray(params.quantum) + 0.5) * np.asarray(params.quantum)
        u = np.zeros(3)
        for i, j in enumerate((2, 3)):
            xn, uj, _, _ = inner[j].step(xc[j], r[0, k, i] - setup.config[j - 1], qm[j - 1] - setup.config[j - 1])
            xc[j], u[j - 1] = np.asarray(xn, float).ravel(), uj
        for h, uu in ((d, u2), (Ts - d, u1)):
            tau = np.clip(kt * uu, -tmax, tmax)
            sol = solve_ivp(lambda t, z: np.array(f(z, tau, td[0, k])).ravel(), (0.0, h), x, method="DOP853",
                            rtol=1e-11, atol=1e-12)
            x = sol.y[:, -1]
        u2, u1 = u1, u
    assert out.stable[0]
    assert np.max(np.abs(q_ref - out.q[0])) < IVP_TOL
    # and the delay matters at this tolerance
    nodelay = loop.run([[m, fr, 0.0, setup.config[1], setup.config[2]]], r, td)
    assert np.max(np.abs(nodelay.q[0] - out.q[0])) > 100 * IVP_TOL


def test_a_batch_gives_each_run_bit_for_bit_what_it_gives_alone(setup, inner):
    n = 500
    P = np.array([[0.0, 1.0, 0.0, setup.config[1], setup.config[2]],
                  [3.0, 0.5, 0.39e-3, setup.config[1] + 0.3, -1.0],
                  [1.2, 1.5, 0.1e-3, setup.config[1] - 0.3, 1.0]])
    r, td = _inputs(setup, 3, n)
    r[1] += [0.3, -1.0]
    r[2] += [-0.3, 1.0]
    many = BatchLoop(setup.params, inner, n, batch=3).run(P, r, td)
    one = BatchLoop(setup.params, inner, n, batch=1)
    for b in range(3):
        alone = one.run(P[b:b + 1], r[b:b + 1], td[b:b + 1])
        assert np.array_equal(alone.q[0], many.q[b]) and np.array_equal(alone.torque[0], many.torque[b])
    assert not np.array_equal(many.q[0], many.q[1])


def test_bad_inputs_are_named(setup, inner):
    loop = BatchLoop(setup.params, inner, 10)
    r, td = _inputs(setup, 1, 10)
    with pytest.raises(SimulationError, match="delay"):
        loop.run([[0.0, 1.0, setup.Ts, 0.0, 0.0]], r, td)
    with pytest.raises(SimulationError, match="shapes"):
        loop.run([[0.0, 1.0, 0.0]], r, td)
    with pytest.raises(SimulationError, match="batch = 0"):
        BatchLoop(setup.params, inner, 10, batch=0)


@pytest.mark.skipif(not have_compiler(), reason="no C compiler: the runs are not spread over threads")
def test_the_number_of_threads_does_not_change_a_batch(setup, inner, monkeypatch):
    n = 300
    P = np.array([[0.0, 1.0, 0.0, setup.config[1], setup.config[2]],
                  [3.0, 0.5, 0.39e-3, setup.config[1], setup.config[2]],
                  [1.2, 1.5, 0.1e-3, setup.config[1], setup.config[2]]])
    r, td = _inputs(setup, 3, n)
    loop = BatchLoop(setup.params, inner, n, batch=3)
    runs = []
    for threads in ("1", "2", "3"):
        monkeypatch.setenv("QSYNTH_THREADS", threads)
        runs.append(loop.run(P, r, td))
    for other in runs[1:]:
        assert np.array_equal(runs[0].q, other.q) and np.array_equal(runs[0].torque, other.torque)
    assert not np.array_equal(runs[0].q[0], runs[0].q[1])
