"""The arm's equations of motion as the closed-loop graph runs them: payload and friction as symbols.

The same kinetic and potential energy as :func:`qsynth.robot.model._lagrangian` (the world-frame
derivation, which the drives' calibration, the nominal plants and the reference integrators use),
written in link frames so that automatic differentiation leaves about a seventh of the operations
(tests/test_robot_model.py compares T, V, M, c and g of the two):

- each link's components are lumped into one rigid body, with numbers computed once: mass m_i,
  first moment h_i = Σ m_c o_c and inertia about the link origin I_i = Σ I_c + m_c (|o_c|² E − o_c o_cᵀ)
  (parallel-axis theorem); the payload, a point mass at the tip of link 3, enters them as a symbol;
- velocities are carried from link to link in link frames, ``ω_i = A_iᵀ ω_{i−1} + a_i q̇_i`` and
  ``v_i = A_iᵀ w_i`` with ``w_i = v_{i−1} + ω_{i−1} × r_i`` (A_i the joint's rotation, r_i the link
  origin in the frame before); ``|v_i|² = |w_i|²`` is taken before the rotation, so that no
  cos² + sin² is left for the derivatives to expand::

      T = Σ_i ½ m_i |w_i|² + v_i · (ω_i × h_i) + ½ ω_iᵀ I_i ω_i
      V = g Σ_i (m_i z_i + (R_i h_i)_z)            (z_i height of the link origin)

- M, c and g follow by casadi's automatic differentiation as in :mod:`.model`; friction is scaled by
  a symbol f: ``τ_f = (f B) q̇ + (f F_c) tanh(q̇ / v_eps)`` (with f = 1 the operations of
  :meth:`RobotModel.ode`).

Nothing depends on q1 (turning the arm about the vertical axis changes neither energy): the link
frames never carry Rz(q1).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import casadi as ca

from qsynth.robot.model import _check_locked, drive_constants
from qsynth.robot.params import Component, RobotParams

__all__ = ["arm_ode", "rk4"]

_EY = ca.DM([0.0, 1.0, 0.0])
_EZ = ca.DM([0.0, 0.0, 1.0])


def _ry_back(a):
    """Ry(−a) from cos a and sin a (two transcendental calls per angle, shared by every use)."""
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(c, 0, -s), ca.horzcat(0, 1, 0), ca.horzcat(s, 0, c))


def _lumped(components) -> tuple:
    """Mass, first moment (3×1) and inertia about the link origin (3×3) of ``components``."""
    m, h, inertia = 0, ca.SX.zeros(3, 1), ca.SX.zeros(3, 3)
    for c in components:
        o = ca.DM(c.offset)
        m = m + c.mass
        h = h + c.mass * o
        inertia = inertia + ca.diag(ca.DM(c.inertia)) + c.mass * (float(ca.dot(o, o)) * ca.DM.eye(3) - o @ o.T)
    return m, h, inertia


def link_lagrangian(params: RobotParams, payload) -> tuple:
    """``(q, q̇, T, V)`` in link frames with ``payload`` kg (a number or a symbol) at the tip.

    V is zero with the arm hanging straight down, as in :func:`qsynth.robot.model._lagrangian`.
    """
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    tip = Component("payload", payload, (params.joints[2].length, 0.0, 0.0), (0.0, 0.0, 0.0))
    a2, a3 = _ry_back(q[1]), _ry_back(q[2])
    origin2 = ca.DM([0.0, 0.0, params.shoulder_height])  # in frame 1
    origin3 = ca.DM([params.joints[1].length, 0.0, 0.0])  # in frame 2
    w1 = _EZ * qd[0]  # Rz(q1) turns about z
    u2 = ca.cross(w1, origin2)  # velocity of origin 2, frame 1 (origin 1 is fixed)
    w2 = a2.T @ w1 - _EY * qd[1]  # Ry(−q2) turns about y by −q̇2
    u3 = a2.T @ u2 + ca.cross(w2, origin3)  # velocity of origin 3, frame 2
    w3 = a3.T @ w2 - _EY * qd[2]
    links = ((params.link1, w1, ca.SX.zeros(3, 1), ca.SX.zeros(3, 1)),
             (params.link2, w2, a2.T @ u2, u2),
             (params.link3 + (tip,), w3, a3.T @ u3, u3))
    T = 0
    for components, w, v, u in links:
        m, h, inertia = _lumped(components)
        T += 0.5 * m * ca.dot(u, u) + ca.dot(v, ca.cross(w, h)) + 0.5 * ca.dot(w, inertia @ w)
    # heights: the third row of Rz(q1) is (0, 0, 1), so R_i's third row is that of the Ry's
    r2, r3 = a2, a2 @ a3
    z3 = params.shoulder_height + (r2 @ origin3)[2]
    V = 0
    for components, rot, z in ((params.link1, ca.DM.eye(3), 0.0), (params.link2, r2, params.shoulder_height),
                               (params.link3 + (tip,), r3, z3)):
        m, h, _ = _lumped(components)
        V += params.gravity * (m * z + (rot @ h)[2])
    V = V - ca.substitute(V, q, ca.DM([0.0, -math.pi / 2, 0.0]))
    return q, qd, T, V


@functools.lru_cache(maxsize=16)
def _arm_ode(params: RobotParams, locked: tuple[int, ...]) -> ca.Function:
    m, fs = ca.SX.sym("payload"), ca.SX.sym("friction")
    q, qd, T, V = link_lagrangian(params, m)
    M = ca.hessian(T, qd)[0]
    c = ca.jtimes(ca.gradient(T, qd), q, qd) - ca.gradient(T, q)
    g = ca.gradient(V, q)
    tau_m, tau_d = ca.SX.sym("tau_m", 3), ca.SX.sym("tau_d", 3)
    _, viscous = drive_constants(params)
    tau = tau_m + tau_d - c - g
    tau = tau - (fs * ca.DM(viscous)) * qd - (fs * ca.DM(params.coulomb)) * ca.tanh(qd / params.v_eps)
    free = [j for j in range(3) if j + 1 not in locked]
    fixed = [j for j in range(3) if j + 1 in locked]
    if fixed:  # a locked joint's speed is 0 by definition (see RobotModel.ode)
        tau, M = ca.substitute([tau, M], [ca.vertcat(*[qd[j] for j in fixed])], [ca.SX.zeros(len(fixed), 1)])
    qdd = ca.SX.zeros(3, 1)
    qdd[free] = ca.solve(M[free, free], tau[free])
    x = ca.vertcat(q, qd)
    return ca.Function("arm", [x, tau_m, tau_d, m, fs], [ca.vertcat(qd, qdd)],
                       ["x", "tau_m", "tau_d", "payload", "friction"], ["xdot"], {"cse": True})


def arm_ode(params: RobotParams, locked=()) -> ca.Function:
    """``f(x[6], tau_m[3], tau_d[3], payload, friction) -> ẋ[6]``, the joints ``locked`` at rest.

    ``params.payload_mass`` is not used (the payload is the input); the drives keep the Kt and B of
    their calibration (:func:`qsynth.robot.model.drive_constants`), the friction input scales B and
    the Coulomb friction of every joint. A locked joint has q̈ = 0 and must start at rest.
    """
    return _arm_ode(replace(params, payload_mass=0.0), _check_locked(locked))


def rk4(f: ca.Function, x, inputs: tuple, h, substeps: int):
    """``substeps`` classical RK4 steps of ``h / substeps`` of ``ẋ = f(x, *inputs)``, inputs held.

    ``h`` may be a number or a symbol. With a number the operations are those of casadi's
    ``integrator('rk')`` that :meth:`qsynth.robot.model.RobotModel.step` builds; with h = 0 the
    state is returned unchanged (x + 0·k).
    """
    hh = h / substeps
    for _ in range(substeps):
        k1 = f(x, *inputs)
        k2 = f(x + hh / 2 * k1, *inputs)
        k3 = f(x + hh / 2 * k2, *inputs)
        k4 = f(x + hh * k3, *inputs)
        x = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
