"""Rigid-body dynamics of the 3-DOF direct-drive arm, from one Lagrangian in CasADi symbols.

Kinematics (link frames, see :mod:`qsynth.robot.params`)::

    R1 = Rz(q1)                 p1 = 0
    R2 = Rz(q1) Ry(−q2)         p2 = (0, 0, h)                      h = shoulder height
    R3 = Rz(q1) Ry(−q2 − q3)    p3 = p2 + R2 (L2, 0, 0)

Every component c of link i has centre p_c = p_i + R_i o_c, velocity v_c = (∂p_c/∂q) q̇ and
body angular velocity ω_i = vee(R_iᵀ Ṙ_i), Ṙ_i = Σ_j (∂R_i/∂q_j) q̇_j. Then

    T(q, q̇) = Σ_c ½ m_c v_cᵀ v_c + ½ ω_iᵀ I_c ω_i = ½ q̇ᵀ M(q) q̇
    V(q)    = Σ_c m_c g z_c − V(q_down)           (zero with the arm hanging straight down)
    M(q)    = ∂²T/∂q̇²                             (casadi.hessian)
    c(q,q̇)  = (∂/∂q ∂T/∂q̇) q̇ − ∂T/∂q = C(q, q̇) q̇  (d/dt ∂T/∂q̇ minus its M q̈ part)
    g(q)    = ∂V/∂q
    M q̈ + c + g = τ_m + τ_d − B q̇ − F_c tanh(q̇ / v_eps)

All derivatives come from casadi's automatic differentiation; nothing is typed term by term.
Actuation τ_m = sat(Kt u) with |τ_m,j| ≤ τ_max,j (Table 1). Encoder: q_meas = round(q/Δ)·Δ.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from qsynth.core.defaults import sampling_period
from qsynth.core.errors import ModelError
from qsynth.robot.params import Component, RobotParams

__all__ = [
    "ModelError",
    "RobotModel",
    "robot_model",
    "drive_constants",
    "command_limits",
    "nominal_joint_plant",
    "quantize",
]



def _rz(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _ry(a):
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def _vee(S):
    """Axial vector of a skew-symmetric 3x3 matrix."""
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


def _check_joint(joint: int) -> int:
    if joint not in (1, 2, 3):
        raise ModelError(f"joint = {joint!r} must be 1, 2 or 3 (the paper's numbering)")
    return joint - 1


def _check_locked(locked) -> tuple[int, ...]:
    locked = tuple(sorted(set(int(j) for j in locked)))
    for j in locked:
        _check_joint(j)
    if len(locked) == 3:
        raise ModelError(f"locked = {locked!r} locks every joint; at least one must move")
    return locked


@dataclass(frozen=True)
class _Symbolic:
    """The Lagrangian's pieces as SX expressions in q, q̇ (one build per RobotParams)."""

    q: ca.SX
    qd: ca.SX
    T: ca.SX
    V: ca.SX
    M: ca.SX
    c: ca.SX
    g: ca.SX


def _lagrangian(params: RobotParams, payload: float) -> _Symbolic:
    q = ca.SX.sym("q", 3)
    qd = ca.SX.sym("qd", 3)
    R1 = _rz(q[0])
    R2 = R1 @ _ry(-q[1])
    R3 = R1 @ _ry(-(q[1] + q[2]))
    p1 = ca.SX.zeros(3, 1)
    p2 = ca.vertcat(0, 0, params.shoulder_height)
    p3 = p2 + R2 @ ca.vertcat(params.joints[1].length, 0, 0)
    tip = Component("payload", payload, (params.joints[2].length, 0.0, 0.0), (0.0, 0.0, 0.0))
    links = (
        (R1, p1, params.link1),
        (R2, p2, params.link2),
        # a symbolic payload (qsynth.robot.batch) is always present; a numeric one when positive
        (R3, p3, params.link3 + ((tip,) if not isinstance(payload, (int, float)) or payload > 0 else ())),
    )
    T = 0
    V = 0
    for R, p, comps in links:
        Rdot = ca.reshape(ca.jtimes(ca.vec(R), q, qd), 3, 3)
        omega = _vee(R.T @ Rdot)  # body-frame angular velocity
        for comp in comps:
            pc = p + R @ ca.DM(comp.offset)
            vc = ca.jtimes(pc, q, qd)  # (∂p_c/∂q) q̇, forward-mode AD
            T += 0.5 * comp.mass * ca.dot(vc, vc)
            T += 0.5 * ca.dot(omega, ca.DM(comp.inertia) * omega)
            V += comp.mass * params.gravity * pc[2]
    # Reference of V: the arm hanging straight down (q2 = −π/2, q3 = 0), its minimum.
    q_down = ca.DM([0.0, -math.pi / 2, 0.0])
    V = V - ca.substitute(V, q, q_down)
    M = ca.hessian(T, qd)[0]
    dT_dqd = ca.gradient(T, qd)
    # (∂/∂q ∂T/∂q̇) q̇ as one forward-mode directional derivative (jtimes) rather than a
    # full 3x3 Jacobian times q̇: same value, fewer operations in the graph.
    c = ca.jtimes(dT_dqd, q, qd) - ca.gradient(T, q)
    g = ca.gradient(V, q)
    return _Symbolic(q, qd, T, V, M, c, g)


class RobotModel:
    """CasADi functions of one :class:`RobotParams` (build with :func:`robot_model`).

    Attributes
    ----------
    params : RobotParams
    kt, viscous : numpy.ndarray (3,)
        Drive scaling Kt [Nm/unit] and viscous coefficient B [Nm s/rad] per joint, derived
        by :func:`drive_constants`.
    mass_matrix : casadi.Function
        ``M(q[3]) -> M[3x3]``.
    coriolis : casadi.Function
        ``c(q[3], qd[3]) -> C(q, q̇) q̇ [3]``.
    gravity : casadi.Function
        ``g(q[3]) -> ∂V/∂q [3]``.
    energy : casadi.Function
        ``E(x[6]) -> T + V`` [J], V = 0 with the arm hanging down.
    """

    def __init__(self, params: RobotParams):
        if not isinstance(params, RobotParams):
            raise ModelError(f"params = {params!r} must be a RobotParams")
        self.params = params
        s = _lagrangian(params, params.payload_mass)
        self._s = s
        x = ca.vertcat(s.q, s.qd)
        self.mass_matrix = ca.Function("M", [s.q], [s.M], ["q"], ["M"])
        self.coriolis = ca.Function("c", [s.q, s.qd], [s.c], ["q", "qd"], ["c"])
        self.gravity = ca.Function("g", [s.q], [s.g], ["q"], ["g"])
        self.kinetic = ca.Function("T", [x], [s.T], ["x"], ["T"])
        self.potential = ca.Function("V", [s.q], [s.V], ["q"], ["V"])
        self.energy = ca.Function("E", [x], [s.T + s.V], ["x"], ["E"])
        kt, b = drive_constants(params)
        self.kt = kt
        self.viscous = b
        self._ode_cache: dict = {}
        self._step_cache: dict = {}

    # --- dynamics ---------------------------------------------------------------------

    def ode(self, locked=(), friction: bool = True) -> ca.Function:
        """ODE right-hand side ``f(x[6], tau_m[3], tau_d[3]) -> ẋ[6]``, ``x = [q; q̇]``.

        ``q̈_F = M_FF⁻¹ (τ_m + τ_d − B q̇ − F_c tanh(q̇/v_eps) − c − g)_F`` on the free joints
        F; a locked joint (held by its brake / a rigid servo) has q̈ = 0, and its velocity
        stays at its initial value, which a caller must set to 0. The reaction torque on a
        locked joint is not computed. ``friction=False`` drops both friction terms.
        """
        key = (_check_locked(locked), bool(friction))
        if key in self._ode_cache:
            return self._ode_cache[key]
        locked, friction = key
        s = self._s
        tau_m = ca.SX.sym("tau_m", 3)
        tau_d = ca.SX.sym("tau_d", 3)
        tau = tau_m + tau_d - s.c - s.g
        if friction:
            coul = ca.DM(self.params.coulomb)
            tau = tau - ca.DM(self.viscous) * s.qd - coul * ca.tanh(s.qd / self.params.v_eps)
        free = [j for j in range(3) if j + 1 not in locked]
        fixed = [j for j in range(3) if j + 1 in locked]
        M = s.M
        if fixed:
            # A locked joint's speed is 0 by definition: substituting it prunes the
            # centrifugal/Coriolis terms it would carry (about 1/3 fewer operations).
            qd_fixed = ca.vertcat(*[s.qd[j] for j in fixed])
            zero = ca.SX.zeros(len(fixed), 1)
            tau, M = ca.substitute([tau, M], [qd_fixed], [zero])
        qdd = ca.SX.zeros(3, 1)
        qdd[free] = ca.solve(M[free, free], tau[free])
        x = ca.vertcat(s.q, s.qd)
        f = ca.Function("f", [x, tau_m, tau_d], [ca.vertcat(s.qd, qdd)],
                        ["x", "tau_m", "tau_d"], ["xdot"])
        self._ode_cache[key] = f
        return f

    def step(self, Ts: float, substeps: int = 2, locked=(), friction: bool = True) -> ca.Function:
        """One sample of the plant: ``F(x[6], tau_m[3], tau_d[3]) -> x(t + Ts)[6]``.

        Fixed-step classical RK4 with ``substeps`` steps of Ts/substeps, the inputs held
        constant (zero-order hold). Built with casadi's ``integrator('rk')`` (library RK4)
        and expanded to an SX function so it can sit inside a ``mapaccum`` graph.
        """
        Ts = sampling_period(Ts, ModelError)
        if int(substeps) != substeps or substeps < 1:
            raise ModelError(f"substeps = {substeps!r} must be a positive integer")
        key = (float(Ts), int(substeps), _check_locked(locked), bool(friction))
        if key in self._step_cache:
            return self._step_cache[key]
        f = self.ode(locked, friction)
        x = ca.SX.sym("x", 6)
        p = ca.SX.sym("p", 6)
        dae = {"x": x, "p": p, "ode": f(x, p[:3], p[3:])}
        integ = ca.integrator("rk4", "rk", dae, 0.0, float(Ts),
                              {"number_of_finite_elements": int(substeps), "simplify": True})
        tau_m = ca.SX.sym("tau_m", 3)
        tau_d = ca.SX.sym("tau_d", 3)
        xf = integ.expand()(x0=x, p=ca.vertcat(tau_m, tau_d))["xf"]
        F = ca.Function("plant_step", [x, tau_m, tau_d], [xf], ["x", "tau_m", "tau_d"], ["xf"])
        self._step_cache[key] = F
        return F

    def actuator(self, u, saturate: bool = True):
        """Motor torque ``τ_m = sat(Kt u)``, ``|τ_m,j| ≤ τ_max,j``; works on SX/MX/DM/numpy.

        ``u`` has three entries (joints 1..3) in units of the command.
        """
        kt = ca.DM(self.kt)
        tau = kt * u
        if saturate:
            tmax = ca.DM(self.params.tau_max)
            tau = ca.fmin(ca.fmax(tau, -tmax), tmax)
        return tau

    def quantize(self, q):
        """Encoder reading ``round(q/Δ)·Δ`` of three angles (SX/MX/DM); ties round up.

        ``floor(q/Δ + ½)`` rather than a banker's round so numpy (:func:`quantize`) and CasADi
        give the same reading.
        """
        d = ca.DM(self.params.quantum)
        return ca.floor(q / d + 0.5) * d


@functools.lru_cache(maxsize=32)
def robot_model(params: RobotParams) -> RobotModel:
    """The (cached) :class:`RobotModel` of ``params``."""
    return RobotModel(params)


@functools.lru_cache(maxsize=32)
def _calibration(params: RobotParams) -> tuple[tuple[float, ...], tuple[float, ...]]:
    s = _lagrangian(params, params.calibration_payload)
    M = np.array(ca.Function("M", [s.q], [s.M])(ca.DM(params.calibration_config)))
    kt = tuple(float(M[j, j] / params.joints[j].j_over_kt) for j in range(3))
    b = tuple(params.joints[j].b_over_kt * kt[j] for j in range(3))
    return kt, b


def drive_constants(params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """Drive scaling Kt and viscous damping B per joint, derived from M(q).

    ``Kt_j = M_jj(q_cal) / (J/Kt)_j`` and ``B_j = (B/Kt)_j · Kt_j``, with M evaluated at
    ``params.calibration_config`` with ``params.calibration_payload`` (not the current
    payload: a payload changes the robot, not its drives).

    Returns
    -------
    kt : numpy.ndarray (3,)
        [Nm per unit of u].
    viscous : numpy.ndarray (3,)
        [Nm s/rad].
    """
    kt, b = _calibration(params)
    return np.array(kt), np.array(b)


def command_limits(params: RobotParams) -> np.ndarray:
    """The command at which each drive saturates, ``τ_max / Kt`` per joint [unit of u], (3,).

    A controller limited to it (:meth:`qsynth.controller.twodof.TwoDOFController.with_limit`)
    commands exactly the torque the robot applies."""
    kt, _ = drive_constants(params)
    return np.asarray(params.tau_max, float) / kt


def nominal_joint_plant(params: RobotParams, joint: int, config=None) -> tuple[float, float, float]:
    """``(Kt, J_eff, B)`` of joint ``joint`` linearized at ``config`` (paper eq. 14).

    ``P(s) = Kt / ((J_eff s + B) s)`` with ``J_eff = M_jj(config)`` (the joint's diagonal of
    the mass matrix, its rotor included, with the current payload), Kt and B from
    :func:`drive_constants`. Coupling (off-diagonal M), gravity and Coulomb friction are left
    out: they are the plant deviation R that the 2-DOF structure identifies.

    Parameters
    ----------
    params : RobotParams
    joint : int
        1, 2 or 3 (the paper's numbering).
    config : sequence of 3 floats, optional
        Configuration [rad]; default ``params.calibration_config``.
    """
    j = _check_joint(joint)
    if config is None:
        config = params.calibration_config
    cfg = np.asarray(config, dtype=float)
    if cfg.shape != (3,) or not np.all(np.isfinite(cfg)):
        raise ModelError(f"config = {config!r} must be three finite angles in rad")
    model = robot_model(params)
    M = np.array(model.mass_matrix(cfg))
    return float(model.kt[j]), float(M[j, j]), float(model.viscous[j])


def quantize(q, params: RobotParams) -> np.ndarray:
    """numpy twin of :meth:`RobotModel.quantize`: ``floor(q/Δ + ½)·Δ`` per joint."""
    d = np.asarray(params.quantum)
    return np.floor(np.asarray(q, dtype=float) / d + 0.5) * d
