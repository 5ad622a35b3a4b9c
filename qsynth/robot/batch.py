"""The closed loop with the robot's uncertain parameters as inputs: one compiled graph, many robots.

:class:`~qsynth.robot.sampled_loop.ClosedLoop` bakes the robot (its payload, friction) and the
controllers' working configuration into the graph, so every new robot is a new graph and a new
compilation (seconds). A Monte-Carlo campaign varies exactly those numbers, so here they are
inputs of the graph. Per run, the parameter vector is

    p = [payload m (kg), friction scale f, plant delay d (s, 0 ≤ d < Ts), q0 of each controlled joint (rad)]

- payload: a point mass at the tip of link 3, in the Lagrangian as a symbol (the drives keep
  the Kt and B of their calibration, :func:`qsynth.robot.model.drive_constants`);
- friction scale: multiplies the viscous B and the Coulomb friction of every joint;
- plant delay: on top of the sample of computation delay, the torque computed at t_{k−1}
  reaches the joint at t_k + d, so during [t_k, t_k + d) the previous command still acts
  (the modified z-transform's split of one sample; exact for 0 ≤ d < Ts). Each part of the
  sample is integrated with ``substeps`` classical RK4 steps; with d = 0 the first part has
  zero length and the step is the one of :meth:`RobotModel.step`;
- q0: the working configuration. Each controller reads ``q_meas − q0`` and ``r − q0`` (an
  encoder zeroed at the start, as :class:`qsynth.jobs.experiments.OffsetController` does), and the
  run starts at rest at q0 (joint 1, locked, at 0).

The parameters ride in the accumulated state of ``Function.mapaccum`` (carried unchanged), so
one run is ``(s0, r, τ_d) → (states, outputs)``; ``Function.map`` then evaluates ``batch`` runs
in one call.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from qsynth.core.cache import jit_options
from qsynth.core.defaults import sampling_period
from qsynth.robot.model import _check_joint, _check_locked, _lagrangian, drive_constants
from qsynth.robot.params import RobotParams
from qsynth.robot.sampled_loop import (
    Controller,
    SimulationError,
    StabilityBounds,
    _have_compiler,
)

__all__ = ["BatchLoop", "BatchRuns", "PARAMETERS", "linearized_joint"]

#: Names of the leading entries of a run's parameter vector (then one q0 per controlled joint).
PARAMETERS = ("payload", "friction", "delay")


@dataclass(frozen=True, eq=False)
class BatchRuns:
    """``batch`` runs of ``n`` samples; arrays indexed [run, sample, controlled joint].

    ``q``, ``qd``: angle [rad] and speed [rad/s] at t_k; ``torque``: motor torque applied
    during [t_k, t_k+1) [Nm] (the one that acts after the plant delay); ``stable``: no
    non-finite value, |q − q0| within ``bounds.angle`` and |q̇| within ``bounds.speed_factor``
    × the rated speed over the run; ``first_bad``: index of the first failing sample (n if none).
    """

    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    stable: np.ndarray
    first_bad: np.ndarray
    Ts: float
    controlled: tuple[int, ...]
    wall_time: float


class BatchLoop:
    """Joints ``controllers`` under their controllers, the others locked; parameters as inputs.

    Parameters
    ----------
    params : RobotParams
        The robot without payload (``payload_mass`` is ignored: the payload is an input).
    controllers : mapping {joint: controller}
        Controllers of the simulation contract that read angles relative to q0.
    n_samples : int
        Samples per run.
    batch : int
        Runs evaluated by one call of the compiled graph (``Function.map``).
    quantize, saturate, substeps, bounds, jit :
        As :class:`~qsynth.robot.sampled_loop.ClosedLoop` (substeps: RK4 steps per part of a sample).
    """

    _cache: dict = {}

    def __init__(self, params: RobotParams, controllers: Mapping[int, Controller], n_samples: int, *,
                 batch: int = 1, quantize: bool = True, saturate: bool = True, substeps: int = 2,
                 bounds: StabilityBounds = StabilityBounds(), jit: bool | None = None):
        if not isinstance(params, RobotParams):
            raise SimulationError(f"params = {params!r} must be a RobotParams")
        if not isinstance(controllers, Mapping) or not controllers or any(j not in (1, 2, 3) for j in controllers):
            raise SimulationError(f"controllers = {controllers!r} must map joints 1, 2 or 3 to controllers")
        for name, v in (("n_samples", n_samples), ("batch", batch), ("substeps", substeps)):
            if int(v) != v or v < 1:
                raise SimulationError(f"{name} = {v!r} must be a positive integer")
        self.params = params
        self.controlled = tuple(sorted(controllers))
        self.controllers = {j: controllers[j] for j in self.controlled}
        self.locked = _check_locked(j for j in (1, 2, 3) if j not in controllers)
        Ts = {float(c.Ts) for c in self.controllers.values()}
        if len(Ts) != 1:
            raise SimulationError(f"controllers have different sampling periods {sorted(Ts)}")
        self.Ts = sampling_period(Ts.pop(), SimulationError)
        self.nx = {j: int(c.nx) for j, c in self.controllers.items()}
        self.n_samples, self.batch, self.substeps = int(n_samples), int(batch), int(substeps)
        self.quantize, self.saturate, self.bounds = bool(quantize), bool(saturate), bounds
        self.jit = _have_compiler() if jit is None else bool(jit)
        self.n_params = len(PARAMETERS) + len(self.controlled)
        key = (params, tuple((j, self.controllers[j].casadi_function().serialize()) for j in self.controlled),
               self.n_samples, self.batch, self.substeps, self.quantize, self.saturate, self.Ts, self.jit)
        if key not in BatchLoop._cache:
            BatchLoop._cache[key] = self._build()
        self._graph, self.build_time = BatchLoop._cache[key]

    # --- graph ---------------------------------------------------------------------------

    def _ode(self) -> ca.Function:
        """``f(x[6], tau_m[3], tau_d[3], m, fscale) -> ẋ``, locked joints at rest (q̈ = 0)."""
        m = ca.SX.sym("m")
        fs = ca.SX.sym("f")
        s = _lagrangian(self.params, m)
        tau_m, tau_d = ca.SX.sym("tau_m", 3), ca.SX.sym("tau_d", 3)
        _, viscous = drive_constants(self.params)
        tau = tau_m + tau_d - s.c - s.g
        tau = tau - fs * (ca.DM(viscous) * s.qd + ca.DM(self.params.coulomb) * ca.tanh(s.qd / self.params.v_eps))
        free = [j for j in range(3) if j + 1 not in self.locked]
        fixed = [j for j in range(3) if j + 1 in self.locked]
        M = s.M
        if fixed:
            qd_fixed = ca.vertcat(*[s.qd[j] for j in fixed])
            tau, M = ca.substitute([tau, M], [qd_fixed], [ca.SX.zeros(len(fixed), 1)])
        qdd = ca.SX.zeros(3, 1)
        qdd[free] = ca.solve(M[free, free], tau[free])
        x = ca.vertcat(s.q, s.qd)
        return ca.Function("f", [x, tau_m, tau_d, m, fs], [ca.vertcat(s.qd, qdd)])

    def _rk4(self, f, x, tau_m, tau_d, m, fs, h):
        hh = h / self.substeps
        for _ in range(self.substeps):
            k1 = f(x, tau_m, tau_d, m, fs)
            k2 = f(x + hh / 2 * k1, tau_m, tau_d, m, fs)
            k3 = f(x + hh / 2 * k2, tau_m, tau_d, m, fs)
            k4 = f(x + hh * k3, tau_m, tau_d, m, fs)
            x = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def _actuator(self, u_full):
        kt, _ = drive_constants(self.params)
        tau = ca.DM(kt) * u_full
        if self.saturate:
            tmax = ca.DM(self.params.tau_max)
            tau = ca.fmin(ca.fmax(tau, -tmax), tmax)
        return tau

    def _build(self):
        t0 = time.perf_counter()
        nc, nxc, npar = len(self.controlled), sum(self.nx.values()), self.n_params
        ns = 6 + nxc + 2 * nc + npar
        s = ca.SX.sym("s", ns)
        r = ca.SX.sym("r", nc)
        taud = ca.SX.sym("tau_d", 3)
        x = s[:6]
        u1 = s[6 + nxc:6 + nxc + nc]  # u[k−1]
        u2 = s[6 + nxc + nc:6 + nxc + 2 * nc]  # u[k−2]
        p = s[6 + nxc + 2 * nc:]
        m, fs, d = p[0], p[1], p[2]
        q0 = p[3:]
        q = x[:3]
        d_ = ca.DM(self.params.quantum)
        q_meas = ca.floor(q / d_ + 0.5) * d_ if self.quantize else q
        off = 6
        xc_next, us = [], []
        full1, full2 = [0, 0, 0], [0, 0, 0]
        for i, j in enumerate(self.controlled):
            fc = self.controllers[j].casadi_function()
            xc = s[off:off + self.nx[j]]
            off += self.nx[j]
            xn, u, _, _ = fc(xc, r[i] - q0[i], q_meas[j - 1] - q0[i])
            xc_next.append(xn)
            us.append(u)
            full1[j - 1], full2[j - 1] = u1[i], u2[i]
        tau_new = self._actuator(ca.vertcat(*full1))
        tau_old = self._actuator(ca.vertcat(*full2))
        f = self._ode()
        xa = self._rk4(f, x, tau_old, taud, m, fs, d)
        x_next = self._rk4(f, xa, tau_new, taud, m, fs, self.Ts - d)
        s_next = ca.vertcat(x_next, *xc_next, *us, u1, p)
        ci = [j - 1 for j in self.controlled]
        y = ca.vertcat(q[ci], x[3:][ci], tau_new[ci])
        sample = ca.Function("sample", [s, r, taud], [s_next, y], {"cse": True})
        run = sample.mapaccum("run", self.n_samples)
        many = run.map(self.batch)
        opts = {}
        if self.jit:
            opts = jit_options()  # source and library in qsynth's cache folder, not the working directory
        ins = [ca.MX.sym(f"in{i}", many.size_in(i)) for i in range(many.n_in())]
        graph = ca.Function("batch_loop", ins, many.call(ins), opts)
        return graph, time.perf_counter() - t0

    # --- runs ----------------------------------------------------------------------------

    def initial_state(self, p: np.ndarray) -> np.ndarray:
        """Graph state at t = 0 of one run with parameters ``p``: at rest at q0, controllers at
        their initial state, no command yet."""
        p = np.asarray(p, float)
        x0 = np.zeros(6)
        for i, j in enumerate(self.controlled):
            x0[j - 1] = p[len(PARAMETERS) + i]
        xcs = [np.asarray(self.controllers[j].initial_state(), float).ravel() for j in self.controlled]
        return np.concatenate([x0, *xcs, np.zeros(2 * len(self.controlled)), p])

    def run(self, p, r, tau_d) -> BatchRuns:
        """``batch`` runs: ``p`` (batch, n_params), ``r`` (batch, n, controlled) absolute
        references [rad], ``tau_d`` (batch, n, 3) injected torques [Nm]."""
        B, N, nc = self.batch, self.n_samples, len(self.controlled)
        p = np.asarray(p, float)
        r = np.asarray(r, float)
        tau_d = np.asarray(tau_d, float)
        if p.shape != (B, self.n_params) or r.shape != (B, N, nc) or tau_d.shape != (B, N, 3):
            raise SimulationError(f"shapes p {p.shape}, r {r.shape}, tau_d {tau_d.shape}; expected "
                                  f"({B}, {self.n_params}), ({B}, {N}, {nc}), ({B}, {N}, 3)")
        for name, a in (("p", p), ("r", r), ("tau_d", tau_d)):
            if not np.all(np.isfinite(a)):
                raise SimulationError(f"{name} contains non-finite values")
        if np.any(p[:, 0] < 0) or np.any(p[:, 1] < 0) or np.any((p[:, 2] < 0) | (p[:, 2] >= self.Ts)):
            raise SimulationError(f"parameters {p[:, :3].tolist()!r}: payload and friction scale must be "
                                  f"non-negative and the delay in [0, Ts = {self.Ts:g} s)")
        S0 = np.stack([self.initial_state(row) for row in p], axis=1)
        R = np.concatenate([r[b].T for b in range(B)], axis=1)
        TD = np.concatenate([tau_d[b].T for b in range(B)], axis=1)
        t0 = time.perf_counter()
        _, Y = self._graph(S0, R, TD)
        wall = time.perf_counter() - t0
        Y = np.array(Y).reshape(3 * nc, B, N).transpose(1, 2, 0)  # (batch, n, 3 nc)
        q, qd, tq = Y[..., :nc], Y[..., nc:2 * nc], Y[..., 2 * nc:]
        q0 = p[:, len(PARAMETERS):][:, None, :]
        vmax = self.bounds.speed_factor * np.asarray(self.params.speed_max)[[j - 1 for j in self.controlled]]
        bad = (~np.all(np.isfinite(Y), axis=2) | np.any(np.abs(q - q0) > self.bounds.angle, axis=2)
               | np.any(np.abs(qd) > vmax, axis=2))
        first = np.where(bad.any(axis=1), bad.argmax(axis=1), N)
        return BatchRuns(q, qd, tq, first == N, first, self.Ts, self.controlled, wall)


@functools.lru_cache(maxsize=8)
def _linearization_functions(params: RobotParams):
    m = ca.SX.sym("m")
    s = _lagrangian(params, m)
    dg = ca.jacobian(s.g, s.q)
    return ca.Function("lin", [s.q, m], [s.M, dg])


def linearized_joint(params: RobotParams, joint: int, config, payload: float = 0.0,
                     friction: float = 1.0) -> tuple[float, float, float, float]:
    """``(Kt, J, B, K)`` of ``joint`` linearized at rest at ``config`` with ``payload`` kg at the tip:
    ``P(s) = Kt / (J s² + B s + K)`` with ``J = M_jj(config)``, ``B = friction ×`` the drive's viscous
    coefficient and ``K = ∂g_j/∂q_j(config)`` (the gravity stiffness), the other joints held.

    Left out, as the nonlinear simulation keeps them: coupling through the off-diagonal M, the
    Coulomb friction (its smoothed slope at rest is an artefact of the tanh, not a damping the
    joint has in motion) and the torque limit.
    """
    j = _check_joint(joint)
    cfg = np.asarray(config, dtype=float)
    if cfg.shape != (3,) or not np.all(np.isfinite(cfg)):
        raise SimulationError(f"config = {config!r} must be three finite angles in rad")
    if not (np.isfinite(payload) and payload >= 0 and np.isfinite(friction) and friction >= 0):
        raise SimulationError(f"payload = {payload!r} kg and friction = {friction!r} must be non-negative")
    M, dg = (np.array(a) for a in _linearization_functions(params)(cfg, float(payload)))
    kt, viscous = drive_constants(params)
    return float(kt[j]), float(M[j, j]), float(friction * viscous[j]), float(dg[j, j])
