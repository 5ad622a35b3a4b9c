"""The simulated arm as the paper's experiments use it: robot, working configuration, PID gains
of joints 2 and 3, their factorizations, and the 2-DOF controllers that run on it.

The arm works about the hanging configuration q = (0, −π/2, 0) (link 2 down, link 3 in line):
gravity torques are zero there at rest and the equilibrium is stable, so the paper's soft PID
gains can hold it. The drives were commissioned at ``RobotParams.calibration_config`` (link 2
horizontal, link 3 down), so at the working configuration joint 2 is heavier than its nominal
plant, gravity adds a stiffness to both joints and the joints couple: that is the plant
deviation R the experiments identify. Every controller reads angles relative to the start
(an encoder zeroed at power-up), see :class:`OffsetController`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import casadi as ca
import control as ct
import numpy as np

from qsynth.controller.twodof import TwoDOFController
from qsynth.core.lti import is_discrete
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.core.presets import TAU, TS, paper_case1
from qsynth.factors.continuous import factorize
from qsynth.factors.coprime import CoprimeFactors
from qsynth.robot.model import command_limits, nominal_joint_plant
from qsynth.robot.params import RobotParams, paper_robot
from qsynth.robot.sampled_loop import ClosedLoop

__all__ = ["HANGING", "JOINTS", "OffsetController", "RobotSetup"]

#: Working configuration of the experiments [rad]: link 2 hanging down, link 3 in line.
HANGING: tuple[float, float, float] = (0.0, -math.pi / 2, 0.0)
#: The joints the paper moves (§5.2).
JOINTS = (2, 3)


def _q_key(Q):
    """A key that determines Q's controller (its numbers exactly), or None for a Q of another kind
    (not memoized)."""
    if Q is None or isinstance(Q, (int, float)):
        return ("number", None if Q is None else float(Q))
    if isinstance(Q, ct.StateSpace):
        mats = tuple(np.asarray(m, float) for m in (Q.A, Q.B, Q.C, Q.D))
        return ("ss", Q.dt, *((m.shape, m.tobytes()) for m in mats))
    if isinstance(Q, ct.TransferFunction):
        polys = tuple(np.asarray(c, float).tobytes() for rows in (Q.num, Q.den) for row in rows for c in row)
        return ("tf", Q.dt, Q.ninputs, Q.noutputs, polys)
    return None


class OffsetController:
    """A controller that reads ``q − q0`` and ``r − q0``: its encoder is zeroed at the start.

    Implements the simulation's controller contract around any inner controller.
    """

    def __init__(self, inner, q0: float):
        self.inner = inner
        self.q0 = float(q0)
        self.nx = inner.nx
        self.Ts = inner.Ts

    def initial_state(self) -> np.ndarray:
        return self.inner.initial_state()

    def step(self, x, r, q):
        return self.inner.step(x, r - self.q0, q - self.q0)

    def casadi_function(self) -> ca.Function:
        if getattr(self, "_function", None) is None:
            self._function = self._offset_function()
        return self._function

    def _offset_function(self) -> ca.Function:
        f = self.inner.casadi_function()
        x = ca.SX.sym("x", self.nx)
        r = ca.SX.sym("r")
        q = ca.SX.sym("q")
        out = f(x, r - self.q0, q - self.q0)
        return ca.Function("ctrl_offset", [x, r, q], list(out), ["x", "r", "q"], ["x_next", "u", "xi", "beta"])


@dataclass(frozen=True, eq=False)
class RobotSetup:
    """Robot, working configuration and PID gains of joints 2 and 3 (the paper's case 1)."""

    params: RobotParams = field(default_factory=paper_robot)
    config: tuple[float, float, float] = HANGING
    gains: tuple[PIDGains, PIDGains] = field(default_factory=lambda: (paper_case1()[1],) * 2)
    tau: float = TAU
    Ts: float = TS

    def plant(self, joint: int) -> JointPlant:
        """The commissioned (nominal) plant of ``joint``: derived from the model (not typed in)
        at the calibration configuration with the calibration payload, i.e. the plant the
        drives were tuned on — whatever the robot carries now."""
        commissioned = replace(self.params, payload_mass=self.params.calibration_payload)
        return JointPlant(*nominal_joint_plant(commissioned, joint))

    def joint_gains(self, joint: int) -> PIDGains:
        return self.gains[JOINTS.index(joint)]

    @cached_property
    def _factors(self) -> dict:
        return {j: factorize(self.plant(j), self.joint_gains(j), tau=self.tau) for j in JOINTS}

    def factors(self, joint: int) -> CoprimeFactors:
        return self._factors[joint]

    @cached_property
    def _sampled_factors(self) -> dict:
        return {j: factorize(self.plant(j), self.joint_gains(j), tau=self.tau, Ts=self.Ts) for j in JOINTS}

    def sampled_factors(self, joint: int) -> CoprimeFactors:
        """Discrete factors of ``joint`` at ``Ts`` (z⁻¹ ZOH plant, Tustin PID)."""
        return self._sampled_factors[joint]

    def controller(self, joint: int, Q=None, gains: PIDGains | None = None, *,
                   sampled: bool = False, saturated: bool = False) -> OffsetController:
        """The discrete 2-DOF controller of ``joint`` (Q = None: the PID alone, ξ = r).

        A discrete Q (dt = Ts), or ``sampled=True``, runs on the sampled factors as designed
        (then β/ξ with Q = 0 is the discrete R of those factors); a continuous Q on the
        continuous factors, discretized as :meth:`TwoDOFController.from_factors` does.
        ``saturated=True``: the controller is limited to the joint's drive saturation
        (:func:`~qsynth.robot.model.command_limits`), its observer conditioned on the applied command.
        """
        key = _q_key(Q)
        if key is not None:
            key = (joint, key, gains, bool(sampled), bool(saturated))
            if key in self._controllers:  # the same design again: the same (immutable) controller
                return self._controllers[key]
        ctrl = self._controller(joint, Q, gains, sampled)
        if saturated:
            ctrl = OffsetController(ctrl.inner.with_limit(float(command_limits(self.params)[joint - 1])), ctrl.q0)
        if key is not None:
            self._controllers[key] = ctrl
        return ctrl

    @cached_property
    def _controllers(self) -> dict:
        """The controllers made so far, by design (:func:`_q_key`, gains, switches)."""
        return {}

    def _controller(self, joint: int, Q, gains: PIDGains | None, sampled: bool) -> OffsetController:
        if sampled or (Q is not None and is_discrete(Q)):
            f = (self.sampled_factors(joint) if gains is None
                 else factorize(self.plant(joint), gains, tau=self.tau, Ts=self.Ts))
            return OffsetController(TwoDOFController.from_factors(f, Q), self.config[joint - 1])
        f = self.factors(joint) if gains is None else factorize(self.plant(joint), gains, tau=self.tau)
        return OffsetController(TwoDOFController.from_factors(f, Q, Ts=self.Ts), self.config[joint - 1])

    def x0(self) -> np.ndarray:
        return np.r_[np.asarray(self.config, float), np.zeros(3)]

    def loop(self, controllers: dict, n_samples: int) -> ClosedLoop:
        return ClosedLoop(self.params, controllers, n_samples=n_samples)
