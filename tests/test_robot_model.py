"""The CasADi robot model: mass matrix, energy, power balance, gravity, drives, encoder."""

import dataclasses
import itertools
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qsynth.robot import (
    NOMINAL_CONFIG,
    ModelError,
    drive_constants,
    nominal_joint_plant,
    paper_robot,
    quantize,
    robot_model,
)
from qsynth.robot.dynamics import arm_ode, link_lagrangian
from qsynth.robot.model import _lagrangian

#: Paper's per-unit nominal plant.
J_OVER_KT = 0.0375
B_OVER_KT = 0.158
#: Float round-off on a handful of operations.
ROUNDOFF = 1e-12
#: Issue 4: energy drift allowed over 5 s with friction and control off.
ENERGY_RTOL = 1e-6


@pytest.fixture(scope="module")
def robot():
    return paper_robot()


@pytest.fixture(scope="module")
def model(robot):
    return robot_model(robot)


def _workspace_grid(n=7):
    q1 = np.linspace(-math.pi, math.pi, 5)
    q2 = np.linspace(-math.pi, math.pi, n)
    q3 = np.linspace(-math.pi, math.pi, n)
    return [np.array(c) for c in itertools.product(q1, q2, q3)]


@pytest.mark.parametrize("payload", [0.0, 2.0])
def test_mass_matrix_symmetric_positive_definite_over_workspace(payload):
    m = robot_model(paper_robot(payload))
    for q in _workspace_grid():
        M = np.array(m.mass_matrix(q))
        assert np.max(np.abs(M - M.T)) <= ROUNDOFF * np.max(np.abs(M))
        eig = np.linalg.eigvalsh(M)
        assert eig.min() > 0.0, f"M({q}) has eigenvalues {eig}"


def test_energy_conserved_without_friction_and_control(model):
    """Free 3-D swing (all joints free, gravity on), tight DOP853 over 5 s."""
    f = model.ode(locked=(), friction=False)
    zero = np.zeros(3)

    def rhs(t, x):
        return np.array(f(x, zero, zero)).ravel()

    x0 = np.array([0.0, 0.3, -1.0, 1.5, 0.5, -2.0])
    sol = solve_ivp(rhs, (0.0, 5.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=np.linspace(0, 5, 501))
    assert sol.success
    E = np.array([float(model.energy(x)) for x in sol.y.T])
    assert E[0] > 0
    assert np.max(np.abs(E - E[0])) / E[0] < ENERGY_RTOL
    # and the swing is not trivial: the arm really moved through its workspace
    assert np.ptp(sol.y[2]) > 1.0 and np.ptp(sol.y[0]) > 1.0


def test_power_balance_validates_coriolis(model, robot):
    """dE/dt = q̇ᵀ (τ_m + τ_d − friction) at random states: checks c(q, q̇) from AD."""
    x = ca.SX.sym("x", 6)
    tm = ca.SX.sym("tm", 3)
    td = ca.SX.sym("td", 3)
    f = model.ode(locked=())
    xdot = f(x, tm, td)
    dE = ca.jtimes(model.energy(x), x, xdot)
    qd = x[3:]
    fric = ca.DM(model.viscous) * qd + ca.DM(robot.coulomb) * ca.tanh(qd / robot.v_eps)
    power = ca.dot(qd, tm + td - fric)
    check = ca.Function("check", [x, tm, td], [dE, power])
    rng = np.random.default_rng(4)
    for _ in range(50):
        xs = np.r_[rng.uniform(-math.pi, math.pi, 3), rng.uniform(-5, 5, 3)]
        a, b = check(xs, rng.uniform(-30, 30, 3), rng.uniform(-5, 5, 3))
        assert abs(float(a) - float(b)) <= 1e-9 * max(1.0, abs(float(b)))


def test_gravity_matches_statics(model, robot):
    # Hanging straight down: no gravity torque.
    assert np.max(np.abs(np.array(model.gravity([0.3, -math.pi / 2, 0.0])))) < ROUNDOFF
    # Link 3 horizontal: joint 3 carries the moments of link 3's parts (rotor on the axis).
    q = [0.0, -math.pi / 2, math.pi / 2]
    moment = sum(c.mass * c.offset[0] for c in robot.link3)
    assert float(model.gravity(q)[2]) == pytest.approx(moment * robot.gravity, rel=ROUNDOFF)
    # Joint 1 (vertical axis) never feels gravity.
    for q in _workspace_grid(3):
        assert abs(float(model.gravity(q)[0])) < ROUNDOFF


@pytest.mark.parametrize("joint", [2, 3])
def test_nominal_plant_is_papers_per_unit_plant(robot, joint):
    kt, J, B = nominal_joint_plant(robot, joint, NOMINAL_CONFIG)
    assert J / kt == pytest.approx(J_OVER_KT, rel=ROUNDOFF)
    assert B / kt == pytest.approx(B_OVER_KT, rel=ROUNDOFF)


def test_nominal_plant_physics(robot):
    kt3, J3, B3 = nominal_joint_plant(robot, 3)
    # joint 3's inertia includes its rotor and does not depend on the configuration
    rotor = next(c for c in robot.link3 if c.name == "rotor 3")
    assert J3 > rotor.inertia[1]
    assert nominal_joint_plant(robot, 3, (1.0, 0.4, 2.0))[1] == pytest.approx(J3, rel=ROUNDOFF)
    # joint 2's inertia is largest stretched out, smallest folded
    J2 = [nominal_joint_plant(robot, 2, (0, 0, a))[1] for a in (0.0, math.pi / 2, math.pi)]
    assert J2[0] > J2[1] > J2[2]
    # a payload changes the inertia, not the drives
    heavy = robot.with_payload(1.0)
    kt3h, J3h, B3h = nominal_joint_plant(heavy, 3)
    assert (kt3h, B3h) == (kt3, B3)
    assert J3h == pytest.approx(J3 + 1.0 * robot.joints[2].length ** 2, rel=ROUNDOFF)
    kt, b = drive_constants(robot)
    assert kt[2] == kt3 and b[2] == B3


def test_rk4_step_is_classical_rk4(model):
    """casadi integrator('rk') with 2 finite elements == two hand-written RK4 steps."""
    Ts, n = 4e-4, 2
    F = model.step(Ts, n, locked=())
    f = model.ode(locked=())
    x = np.array([0.2, -0.7, 1.1, 0.4, -2.0, 3.0])
    tm, td = np.array([5.0, -10.0, 3.0]), np.array([0.0, 1.0, -0.5])

    def fx(z):
        return np.array(f(z, tm, td)).ravel()

    h = Ts / n
    z = x.copy()
    for _ in range(n):  # the textbook formula, written out as the reference
        k1 = fx(z)
        k2 = fx(z + h / 2 * k1)
        k3 = fx(z + h / 2 * k2)
        k4 = fx(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.max(np.abs(np.array(F(x, tm, td)).ravel() - z)) < 1e-13


def test_locked_joint_does_not_move(model):
    F = model.step(4e-4, 2, locked=(1,))
    x = np.array([0.5, -0.7, 1.1, 0.0, -2.0, 3.0])
    for _ in range(100):
        x = np.array(F(x, [50.0, 3.0, 1.0], [1.0, 0.0, 0.0])).ravel()
    assert x[0] == 0.5 and x[3] == 0.0


def test_actuator_saturates(model, robot):
    u = ca.DM([1e3, -1e3, 0.5])
    tau = np.array(model.actuator(u, saturate=True)).ravel()
    assert tau[0] == robot.joints[0].tau_max and tau[1] == -robot.joints[1].tau_max
    assert tau[2] == pytest.approx(model.kt[2] * 0.5, rel=ROUNDOFF)
    assert np.array(model.actuator(u, saturate=False)).ravel()[0] == pytest.approx(model.kt[0] * 1e3)


def test_quantization(model, robot):
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, (200, 3))
    qq = quantize(q, robot)
    qc = np.array([np.array(model.quantize(ca.DM(x))).ravel() for x in q])
    assert np.array_equal(qq, qc)
    d = np.asarray(robot.quantum)
    assert np.all(np.abs(qq - q) <= d / 2 * (1 + 1e-9))
    assert d[2] == pytest.approx(2 * math.pi / 655_360, rel=ROUNDOFF)
    assert d[0] == pytest.approx(2 * math.pi / 1_024_000, rel=ROUNDOFF)


def test_bad_input_is_named():
    robot = paper_robot()
    with pytest.raises(ModelError, match="joint = 4"):
        nominal_joint_plant(robot, 4)
    with pytest.raises(ModelError, match="config"):
        nominal_joint_plant(robot, 3, (0.0, float("nan"), 0.0))
    with pytest.raises(ModelError, match="locks every joint"):
        robot_model(robot).ode(locked=(1, 2, 3))
    with pytest.raises(ModelError, match="Ts"):
        robot_model(robot).step(-1.0)
    with pytest.raises(ValueError, match="payload_mass"):
        robot.with_payload(-1.0)
    with pytest.raises(ValueError, match="v_eps"):
        dataclasses.replace(robot, v_eps=0.0)


# --- the link-frame form the closed-loop graph runs (qsynth.robot.dynamics) -----------------------------


def _energy_parts(q, qd, T, V):
    M = ca.hessian(T, qd)[0]
    c = ca.jtimes(ca.gradient(T, qd), q, qd) - ca.gradient(T, q)
    return [T, V, M, c, ca.gradient(V, q)]


def test_link_frame_lagrangian_is_the_world_frame_one(robot):
    """T, V, M, c and g of the two derivations agree to round-off, with the payload a symbol."""
    m = ca.SX.sym("m")
    q, qd, T, V = link_lagrangian(robot, m)
    s = _lagrangian(robot, m)
    link = ca.Function("link", [q, qd, m], _energy_parts(q, qd, T, V))
    world = ca.Function("world", [s.q, s.qd, m], [s.T, s.V, s.M, s.c, s.g])
    rng = np.random.default_rng(0)
    pairs = []
    for _ in range(200):
        args = (rng.uniform(-math.pi, math.pi, 3), 3 * rng.standard_normal(3), rng.uniform(0.0, 3.0))
        pairs.append([(np.array(a), np.array(b)) for a, b in zip(link(*args), world(*args))])
    for i, name in enumerate(("T", "V", "M", "c", "g")):
        scale = max(np.max(np.abs(p[i][1])) for p in pairs)
        assert scale > 0.1, name  # not a comparison of zeros
        assert max(np.max(np.abs(p[i][0] - p[i][1])) for p in pairs) <= ROUNDOFF * scale, name


@pytest.mark.parametrize("locked", [(), (1,), (1, 2)])
def test_arm_ode_is_the_model_ode_with_payload_and_friction_as_inputs(robot, locked):
    payload, friction = 1.3, 0.6
    scaled = dataclasses.replace(robot.with_payload(payload), joints=tuple(
        dataclasses.replace(j, coulomb=friction * j.coulomb, b_over_kt=friction * j.b_over_kt) for j in robot.joints))
    f = arm_ode(robot, locked)
    rng = np.random.default_rng(1)
    for fr, ref in ((1.0, robot_model(robot.with_payload(payload)).ode(locked)),
                    (friction, robot_model(scaled).ode(locked)),
                    (0.0, robot_model(robot.with_payload(payload)).ode(locked, friction=False))):
        for _ in range(50):
            x = np.r_[rng.uniform(-math.pi, math.pi, 3), rng.standard_normal(3)]
            x[[j + 2 for j in locked]] = 0.0
            tm, td = 10 * rng.standard_normal(3), rng.standard_normal(3)
            want = np.array(ref(x, tm, td))
            assert np.max(np.abs(np.array(f(x, tm, td, payload, fr)) - want)) <= ROUNDOFF * np.max(np.abs(want))
    world = robot_model(robot).ode(locked)
    world = ca.Function("world", world.sx_in(), world.call(world.sx_in()), {"cse": True})
    assert f.n_instructions() < world.n_instructions() / 4  # the point of the link frames


def test_arm_ode_does_not_depend_on_the_turn_about_the_vertical(robot):
    f = arm_ode(robot)
    x = np.array([0.0, 0.4, -1.1, 0.3, -0.7, 1.2])
    y = [np.array(f(np.r_[q1, x[1:]], [1.0, -2.0, 0.5], [0.1, 0.0, -0.3], 0.8, 1.1)) for q1 in (0.0, 1.0, -2.5)]
    assert np.array_equal(y[0], y[1]) and np.array_equal(y[0], y[2])
