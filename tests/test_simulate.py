"""The sampled-data closed loop: one CasADi graph against its Python and solve_ivp references; the
controllers' steps with their coefficients as inputs; the stability bounds."""

import dataclasses
import math

import numpy as np
import pytest

from qsynth.robot import (
    DiscretePID,
    ParametricController,
    RobotLoop,
    SimulationError,
    StabilityBounds,
    joint_step,
    paper_robot,
    quantize,
    robot_model,
    simulate,
)
from qsynth.robot.bounds import first_violation, violation
from qsynth.robot.loop_graph import have_compiler

#: Issue 4: graph vs solve_ivp on a 5 s run, quantization off [rad].
IVP_AGREEMENT = 1e-6
#: Graph vs Python loop: same arithmetic, different evaluator (JIT vs VM) [rad].
LOOP_AGREEMENT = 1e-9

#: Arm hanging straight down at rest (a gravity equilibrium).
X_DOWN = np.array([0.0, -math.pi / 2, 0.0, 0.0, 0.0, 0.0])


def _scenario(n):
    """Steps of 0.2 rad on joints 2 and 3 at t = 0 and a 0.5 Nm disturbance on joint 3 at
    half time."""
    r = {2: -math.pi / 2 + 0.2, 3: 0.2}
    td = np.zeros((n, 3))
    td[n // 2:, 2] = 0.5
    return r, td


def _pids():
    # The paper's PID baseline (per unit, qsynth.core.presets) on both moving joints.
    return {2: DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18), 3: DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18)}


@pytest.fixture(scope="module")
def robot():
    return paper_robot()


@pytest.fixture(scope="module")
def runs_unquantized(robot):
    loop = RobotLoop(robot, _pids(), quantize=False)
    r, td = _scenario(loop.n_samples)
    return {m: loop.run(r, td, X_DOWN, method=m) for m in ("graph", "loop", "solve_ivp")}


def test_graph_matches_solve_ivp_over_5s(runs_unquantized):
    g, ivp = runs_unquantized["graph"], runs_unquantized["solve_ivp"]
    assert g.stable and ivp.stable
    assert g.duration == pytest.approx(5.0)
    assert np.max(np.abs(g.q - ivp.q)) < IVP_AGREEMENT
    # the run is not trivial: both joints moved, joint 2 saturated during the step
    assert np.ptp(g.q[:, 1]) > 0.05 and np.ptp(g.q[:, 2]) > 0.1
    assert np.max(np.abs(g.torque[:, 1])) == robot_model(paper_robot()).params.joints[1].tau_max


def test_graph_matches_python_loop(runs_unquantized):
    g, lp = runs_unquantized["graph"], runs_unquantized["loop"]
    for name in ("q", "q_meas", "qd", "u", "torque", "xi", "beta"):
        a, b = getattr(g, name), getattr(lp, name)
        assert a.shape == b.shape
        assert np.max(np.abs(a - b)) <= LOOP_AGREEMENT, name


def test_graph_matches_python_loop_with_quantization(robot):
    loop = RobotLoop(robot, _pids(), n_samples=2500, quantize=True)
    r, td = _scenario(loop.n_samples)
    g = loop.run(r, td, X_DOWN)
    lp = loop.run(r, td, X_DOWN, method="loop")
    assert np.max(np.abs(g.q - lp.q)) <= LOOP_AGREEMENT
    assert np.array_equal(g.q_meas, quantize(g.q, robot))
    assert np.array_equal(g.u, lp.u)


def test_timing_one_sample_delay_and_zoh(runs_unquantized, robot):
    g = runs_unquantized["graph"]
    kt = robot_model(robot).kt
    tmax = np.asarray(robot.tau_max)
    assert np.all(g.torque[0] == 0.0)  # nothing computed before t_0
    expected = np.clip(kt * g.u[:-1], -tmax, tmax)  # applied during [t_k+1, t_k+2)
    assert np.allclose(g.torque[1:], expected, rtol=0, atol=1e-12)
    assert np.all(g.q[:, 0] == 0.0) and np.all(g.u[:, 0] == 0.0)  # joint 1 locked
    assert g.controlled == (2, 3)
    assert np.allclose(np.diff(g.t), 400e-6)


def test_unstable_loop_detected_with_its_time(robot):
    """Positive feedback (negative gains) on joint 3: it runs away and is flagged."""
    bad = {2: DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18), 3: DiscretePID(Kp=-5.0, Kv=-0.05)}
    loop = RobotLoop(robot, bad, n_samples=12_500)
    r = {2: -math.pi / 2, 3: 0.01}
    g = loop.run(r, None, X_DOWN)
    lp = loop.run(r, None, X_DOWN, method="loop")
    for res in (g, lp):
        assert not res.stable
        assert 0.0 < res.unstable_at < 5.0
        assert len(res.t) == round(res.unstable_at / res.Ts)  # data stop before detection
        assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.qd))
        assert "unstable at t" in res.message
    assert g.unstable_at == lp.unstable_at
    # the last kept sample is within the bounds, the next one (detected) was not
    vmax = 2.0 * np.asarray(robot.speed_max)
    assert np.all(np.abs(g.q[-1] - X_DOWN[:3]) <= 2 * math.pi)
    assert np.all(np.abs(g.qd[-1]) <= vmax)


def test_diverging_unsaturated_loop_never_crashes(robot):
    """A violently unstable discrete loop without saturation overflows to inf/NaN inside the
    graph; the result is flagged, truncated and finite."""
    wild = {3: DiscretePID(Kp=1e4, Kv=1e3)}
    loop = RobotLoop(robot, wild, n_samples=12_500, saturate=False)
    g = loop.run({3: 0.1}, None, X_DOWN)
    assert not g.stable and g.unstable_at < 0.5
    for name in ("q", "qd", "u", "torque"):
        assert np.all(np.isfinite(getattr(g, name)))


def test_result_is_immutable(runs_unquantized):
    g = runs_unquantized["graph"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.stable = False
    with pytest.raises(ValueError):
        g.q[0, 0] = 1.0


def test_graph_is_compiled_once_per_structure(robot):
    a = RobotLoop(robot, _pids(), n_samples=100, jit=False)
    b = RobotLoop(robot, _pids(), n_samples=100, jit=False)  # new, equal controllers
    assert a._graph is b._graph
    c = RobotLoop(robot, _pids(), n_samples=100, saturate=False, jit=False)
    assert c._graph is not a._graph


def test_simulate_convenience(robot):
    res = simulate(robot, {3: DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18)}, {3: 0.1},
                   x0=X_DOWN, n_samples=500, jit=False)
    assert res.stable and res.q.shape == (500, 3)
    assert res.method == "graph" and res.n_requested == 500


def test_two_dof_controller_in_the_graph(robot):
    """The colleague's 2-DOF controller (qsynth.controller.twodof) runs in the graph exactly as in
    the Python loop; its xi and beta come through."""
    import qsynth as qs
    from qsynth.controller import twodof as ctl
    from qsynth.robot import nominal_joint_plant

    kt, J, B = nominal_joint_plant(robot, 3)
    plant = qs.JointPlant(Kt=1.0, J=J / kt, B=B / kt)
    gains = qs.PIDGains(Kp=0.632, Ki=0.0, Kv=0.144, tau_d=1e-3)
    factors = qs.factorize(plant, gains, tau=2e-3, tau_d=1e-3)
    c = ctl.TwoDOFController.from_factors(factors, Q=0.0)
    loop = RobotLoop(robot, {3: c}, n_samples=2500, quantize=False)
    x0 = np.zeros(6)
    x0[1] = -math.pi / 2  # link 2 hanging down, link 3 aligned: joint 3 starts at q3 = 0
    g = loop.run({3: 0.1}, None, x0)
    lp = loop.run({3: 0.1}, None, x0, method="loop")
    assert g.stable
    for name in ("q", "u", "xi", "beta"):
        assert np.max(np.abs(getattr(g, name) - getattr(lp, name))) <= LOOP_AGREEMENT, name
    assert np.max(np.abs(g.xi[:, 2])) > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(r=np.zeros((10, 3))), "shape"),
        (dict(r={3: [np.nan] * 100}), "non-finite"),
        (dict(tau_d={4: 1.0}), "joint 4"),
        (dict(x0=np.r_[0, -1.0, 0, 0.5, 0, 0]), "locked joint 1"),
        (dict(x0=np.zeros(5)), "x0"),
        (dict(method="euler"), "method"),
    ],
)
def test_bad_run_input_is_named(robot, kwargs, match):
    loop = RobotLoop(robot, {3: DiscretePID(Kp=1.0)}, n_samples=100, jit=False)
    with pytest.raises(SimulationError, match=match):
        loop.run(**kwargs)


def test_bad_structure_is_named(robot):
    with pytest.raises(SimulationError, match="joint 0"):
        RobotLoop(robot, {0: DiscretePID(Kp=1.0)})
    with pytest.raises(SimulationError, match="sampling periods"):
        RobotLoop(robot, {2: DiscretePID(Kp=1.0), 3: DiscretePID(Kp=1.0, Ts=1e-3)})
    with pytest.raises(SimulationError, match="n_samples"):
        RobotLoop(robot, {3: DiscretePID(Kp=1.0)}, n_samples=0)
    with pytest.raises(SimulationError, match="Ts"):
        DiscretePID(Kp=1.0, Ts=-1.0)


# --- the controllers' steps with their coefficients as inputs ------------------------------------------


def _two_dof(robot, Q):
    import qsynth as qs
    from qsynth.controller import twodof as ctl
    from qsynth.robot import nominal_joint_plant

    kt, J, B = nominal_joint_plant(robot, 3)
    plant = qs.JointPlant(Kt=1.0, J=J / kt, B=B / kt)
    gains = qs.PIDGains(Kp=0.632, Ki=0.0, Kv=0.144, tau_d=1e-3)
    return ctl.TwoDOFController.from_factors(qs.factorize(plant, gains, tau=2e-3, tau_d=1e-3), Q=Q)


def test_a_lifted_controller_computes_what_its_function_computes(robot):
    """joint_step moves the numbers of casadi_function into p: the same operations, the same results."""
    import control as ct

    rng = np.random.default_rng(0)
    for c in (DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18), _two_dof(robot, ct.tf([0.25], [0.01, 1.0]))):
        step, f = joint_step(c), c.casadi_function()
        assert step.coefficients.size > 3 and step.offset == 0.0
        for _ in range(100):
            x, r, q = rng.standard_normal(c.nx), rng.standard_normal(), rng.standard_normal()
            for a, b in zip(step.function(x, r, q, step.coefficients), f(x, r, q)):
                assert np.array_equal(np.array(a), np.array(b))
    a, b = joint_step(DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18)), joint_step(DiscretePID(Kp=1.5, Ki=0.3, Kv=0.2))
    assert a.key == b.key and not np.array_equal(a.coefficients, b.coefficients)


def test_controllers_of_one_structure_share_the_compiled_graph(robot):
    other = {2: DiscretePID(Kp=1.5, Ki=0.2, Kv=0.3), 3: DiscretePID(Kp=0.5, Ki=0.05, Kv=0.1)}
    a = RobotLoop(robot, _pids(), n_samples=800, jit=False)
    b = RobotLoop(robot, other, n_samples=800, jit=False)
    c = RobotLoop(robot.with_payload(2.0), other, n_samples=800, jit=False)  # the payload is an input too
    assert a._graph is b._graph is c._graph
    r, td = _scenario(800)
    runs = [loop.run(r, td, X_DOWN) for loop in (a, b, c)]
    assert np.max(np.abs(runs[0].q - runs[1].q)) > 1e-3 and np.max(np.abs(runs[1].q - runs[2].q)) > 1e-4
    for loop, g in zip((a, b, c), runs):
        assert np.max(np.abs(g.q - loop.run(r, td, X_DOWN, method="loop").q)) <= LOOP_AGREEMENT


def test_a_parametric_step_runs_like_the_controller_it_comes_from(robot):
    """The controller package's step with the coefficients as an input runs, bit for bit, as the
    controller's own function (both reading angles from 0.3 rad); designs of one size share one graph."""
    import control as ct

    from qsynth.controller.coefficients import coefficient_vector, parametric_step
    from qsynth.jobs.experiments import OffsetController

    designs = [_two_dof(robot, ct.tf([0.25], [0.01, 1.0])), _two_dof(robot, ct.tf([0.4], [0.003, 1.0]))]
    x0 = np.r_[0.0, -math.pi / 2, 0.3, 0.0, 0.0, 0.0]
    loops = []
    for c in designs:
        pc = ParametricController(parametric_step(c), coefficient_vector(c), c.Ts, offset=0.3)
        plain = RobotLoop(robot, {3: OffsetController(c, 0.3)}, n_samples=1500, jit=False).run({3: 0.4}, None, x0)
        loops.append(RobotLoop(robot, {3: pc}, n_samples=1500, jit=False))
        run = loops[-1].run({3: 0.4}, None, x0)
        assert plain.stable and run.stable and np.ptp(run.q[:, 2]) > 0.05
        for name in ("q", "qd", "u", "xi", "beta"):
            assert np.array_equal(getattr(run, name), getattr(plain, name)), name
    assert loops[0]._graph is loops[1]._graph


@pytest.mark.skipif(not have_compiler(), reason="no C compiler for the just-in-time compilation")
def test_the_compiled_graph_rounds_as_the_virtual_machine(robot):
    r, td = _scenario(300)
    runs = [RobotLoop(robot, _pids(), n_samples=300, jit=jit).run(r, td, X_DOWN) for jit in (True, False)]
    for name in ("q", "qd", "u", "torque"):
        assert np.array_equal(getattr(runs[0], name), getattr(runs[1], name)), name


# --- the stability bounds ----------------------------------------------------------------------------------


def test_the_bounds_over_a_trajectory_are_the_bounds_of_each_sample(robot):
    bounds = StabilityBounds()
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = 30
        q = rng.uniform(-1, 1, (n, 3))
        qd = rng.uniform(-1, 1, (n, 3))
        rows = np.hstack([q, qd, rng.standard_normal((n, 2))])
        k = rng.integers(0, n)
        kind = rng.integers(0, 4)
        if kind == 0:
            rows[k, rng.integers(3, 8)] = np.nan
        elif kind == 1:
            q[k, rng.integers(0, 3)] += 2 * bounds.angle
        elif kind == 2:
            qd[k, rng.integers(0, 3)] = 3 * max(robot.speed_max)
        want = next((i for i in range(n) if violation(bounds, robot.speed_max, q[i], qd[i], rows[i], 0.0)), n)
        assert first_violation(bounds, robot.speed_max, q, qd, rows, 0.0) == want
        assert (want < n) == (kind < 3)
