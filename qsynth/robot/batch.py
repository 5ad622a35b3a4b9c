"""The closed loop with the robot's uncertain numbers as inputs: one compiled graph, many robots.

:class:`BatchLoop` is a view of the compiled closed loop of :mod:`qsynth.robot.loop_graph` with the
plant delay switched on; a Monte-Carlo campaign varies the robot's numbers, and here they are the
run's inputs. Per run, the parameter vector is

    p = [payload m (kg), friction scale f, plant delay d (s, 0 ≤ d < Ts), q0 of each controlled joint (rad)]

- payload: a point mass at the tip of link 3 (the drives keep the Kt and B of their calibration,
  :func:`qsynth.robot.model.drive_constants`);
- friction scale: multiplies the viscous B and the Coulomb friction of every joint;
- plant delay: on top of the sample of computation delay, the torque computed at t_{k−1}
  reaches the joint at t_k + d, so during [t_k, t_k + d) the previous command still acts
  (the modified z-transform's split of one sample; exact for 0 ≤ d < Ts). Each part of the
  sample is integrated with ``substeps`` classical RK4 steps; with d = 0 the first part has
  zero length and the run is the one of :class:`~qsynth.robot.sampled_loop.RobotLoop`;
- q0: the working configuration. Each controller reads ``q_meas − q0`` and ``r − q0`` (an
  encoder zeroed at the start, as :class:`qsynth.jobs.experiments.OffsetController` does), and the
  run starts at rest at q0 (joint 1, locked, at 0).

``batch`` runs are evaluated by one call of the compiled graph (``Function.map``).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Mapping

import casadi as ca
import numpy as np

from qsynth.core.errors import SimulationError
from qsynth.robot.bounds import StabilityBounds, first_violation
from qsynth.robot.controllers import Controller, joint_step
from qsynth.robot.loop_graph import LoopStructure, have_compiler, loop_graph
from qsynth.robot.model import _check_joint, _check_locked, _lagrangian, drive_constants
from qsynth.robot.params import RobotParams
from qsynth.robot.sampled_loop import common_period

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
        As :class:`~qsynth.robot.sampled_loop.RobotLoop` (substeps: RK4 steps per part of a sample).
    """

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
        self.Ts = common_period(self.controllers)
        self.nx = {j: int(c.nx) for j, c in self.controllers.items()}
        self.n_samples, self.batch, self.substeps = int(n_samples), int(batch), int(substeps)
        self.quantize, self.saturate, self.bounds = bool(quantize), bool(saturate), bounds
        self.jit = have_compiler() if jit is None else bool(jit)
        self.n_params = len(PARAMETERS) + len(self.controlled)
        self._steps = [joint_step(self.controllers[j]) for j in self.controlled]
        structure = LoopStructure.of(params, dict(zip(self.controlled, self._steps)), self.n_samples, self.Ts,
                                     quantize=self.quantize, saturate=self.saturate, substeps=self.substeps,
                                     delay=True, batch=self.batch, jit=self.jit)
        self._graph = loop_graph(structure, self._steps)
        self.build_time = self._graph.build_time

    def initial_state(self, p: np.ndarray) -> np.ndarray:
        """Graph state at t = 0 of one run with parameters ``p``: at rest at q0, controllers at
        their initial state, no command yet."""
        p = np.asarray(p, float)
        x0 = np.zeros(6)
        for i, j in enumerate(self.controlled):
            x0[j - 1] = p[len(PARAMETERS) + i]
        xcs = [np.asarray(self.controllers[j].initial_state(), float).ravel() for j in self.controlled]
        return np.concatenate([x0, *xcs, np.zeros(2 * len(self.controlled))])

    def _theta(self, p: np.ndarray) -> np.ndarray:
        """The graph's numbers of the runs ``p`` (batch, n_params): the controllers read from q0 (plus
        their own offset) and bring their coefficients."""
        k = len(PARAMETERS)
        offsets = np.array([s.offset for s in self._steps])
        coefficients = np.concatenate([np.zeros(0), *[s.coefficients for s in self._steps]])
        return np.hstack([p[:, :k], p[:, k:] + offsets, np.tile(coefficients, (len(p), 1))])

    def run(self, p, r, tau_d) -> BatchRuns:
        """``batch`` runs: ``p`` (batch, n_params), ``r`` (batch, n, controlled) absolute
        references [rad], ``tau_d`` (batch, n, 3) injected torques [Nm]."""
        t0 = time.perf_counter()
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
        S0 = np.stack([self.initial_state(row) for row in p])
        _, Y = self._graph.evaluate(S0, self._theta(p), r, tau_d)
        ci = np.array(self.controlled) - 1
        q, qd, tq = Y[..., ci], Y[..., 6 + ci], Y[..., 9 + nc + ci]
        q0 = p[:, len(PARAMETERS):][:, None, :]
        speed = np.asarray(self.params.speed_max)[ci]
        first = first_violation(self.bounds, speed, q, qd, np.concatenate([q, qd, tq], axis=2), q0)
        return BatchRuns(q, qd, tq, first == N, first, self.Ts, self.controlled, time.perf_counter() - t0)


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
