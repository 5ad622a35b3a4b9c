"""Every controlled joint of the robot: R identified, Q designed and certified on the joint's own
data, and all the joints run together on the nonlinear robot (coupling included).

:func:`design_joints` takes the identification of :func:`~qsynth.jobs.identification_runs.identify`
(Q = 0 on every controlled joint at once, each joint's multisine on its own lines) and, per joint,
designs Q by the paper's algorithm on that joint's frequency data (its H1 estimate with the
coherence radius and its rational fit, :func:`~qsynth.models.deviation_model.deviation_model`), so
the certificate ‖R Q‖∞ ≤ bound is the one on the joint's data. The designs then run together,
each joint's command saturated at its drive (:func:`~qsynth.robot.model.command_limits`), against
the PIDs alone in the same scenario: a step command and a step disturbance on every joint at once.

Joint 1 is not designed: :data:`NOT_DESIGNED` says why.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable

import numpy as np

from qsynth.jobs.identification_runs import IdentificationResult, identify, stated_outside
from qsynth.jobs.robot_setup import JOINTS, RobotSetup
from qsynth.models.deviation_model import deviation_model
from qsynth.robot.sampled_loop import N_SAMPLES, SimulationResult
from qsynth.synth import DesignProblem, synthesize

__all__ = ["NOT_DESIGNED", "JOINT_STEP", "JOINT_DIST", "JointDesign", "JointsResult", "design_joints"]

#: The joints of the robot that are not designed, and why.
NOT_DESIGNED = MappingProxyType({
    1: "joint 1 (the base axis) is locked in the robot setup: the paper moves joints 2 and 3 only and "
       "gives no PID gains for joint 1, so there is no nominal controller whose Q could be designed",
})
#: The step command on every joint at once: (onset [s], amplitude [rad]).
JOINT_STEP = (0.1, 0.2)
#: The step disturbance torque on every joint at once: (onset [s], torque [Nm]).
JOINT_DIST = (2.5, 0.5)


@dataclass(frozen=True)
class JointDesign:
    """One joint's design and its run with the other joints' designs.

    Attributes
    ----------
    joint : int
    design : Design
        The paper's algorithm on the joint's data (the certificate is on those data).
    rs_norm_fit : float
        ‖R Q‖∞ on the joint's rational fit alone (exact).
    iae_command, iae_command_pid : float
        ∫|r − q| dt over the step command's window [rad·s], with the designs and with the PIDs alone.
    iae_disturbance, iae_disturbance_pid : float
        ∫|q − q(onset)| dt after the disturbance's onset [rad·s], with the designs and the PIDs alone.
    """

    joint: int
    design: object
    rs_norm_fit: float
    iae_command: float
    iae_command_pid: float
    iae_disturbance: float
    iae_disturbance_pid: float

    @property
    def certified(self) -> bool:
        """The design is accepted on the joint's data (‖R Q‖∞ within the bound there)."""
        return bool(self.design.accepted)


@dataclass(frozen=True)
class JointsResult:
    """:func:`design_joints`' designs and the two runs on the robot (designs, PIDs alone)."""

    rows: tuple
    not_designed: MappingProxyType
    run: SimulationResult
    pid_run: SimulationResult

    @property
    def stable(self) -> bool:
        return bool(self.run.stable and self.pid_run.stable)


def _scenario(setup: RobotSetup, n: int, Ts: float) -> tuple[dict, dict]:
    t = np.arange(n) * Ts
    r = {j: setup.config[j - 1] + JOINT_STEP[1] * (t >= JOINT_STEP[0]) for j in JOINTS}
    d = {j: JOINT_DIST[1] * (t >= JOINT_DIST[0]) for j in JOINTS}
    return r, d


def _iae(run: SimulationResult, r: dict, joint: int) -> tuple[float, float]:
    """(command IAE before the disturbance, disturbance IAE after it) of ``joint`` [rad·s]."""
    k = int(round(JOINT_DIST[0] / run.Ts))
    q = run.q[:, joint - 1]
    e = np.abs(r[joint][:len(q)] - q)
    return float(np.sum(e[:k]) * run.Ts), float(np.sum(np.abs(q[k:] - q[k - 1])) * run.Ts)


def design_joints(setup: RobotSetup | None = None, ident: IdentificationResult | None = None, *,
                  realizations: int = 8, n_samples: int = N_SAMPLES,
                  say: Callable[[str], None] | None = None) -> JointsResult:
    """Identify (unless ``ident`` is given), design and certify Q for every controlled joint on its
    own data, and run them together on the robot (module docstring).

    Parameters
    ----------
    setup : RobotSetup, optional
    ident : IdentificationResult, optional
        A sampled-factor identification of the setup's joints (``identify(setup, sampled=True)``).
    realizations : int
        Identification runs when ``ident`` is not given.
    n_samples : int
        Samples of each robot run (default 5 s).
    say : callable, optional
        Receives one progress line.
    """
    setup = RobotSetup() if setup is None else setup
    if say is not None:
        say(f"every joint: Q for joints {', '.join(map(str, JOINTS))} designed on each joint's data, run together")
    ident = identify(setup, realizations=realizations, sampled=True) if ident is None else ident
    designs = {}
    for j in JOINTS:
        f = setup.sampled_factors(j)
        data = deviation_model(ident.data[j], f.Ts, fit=ident.fits[j].model)
        designs[j] = synthesize(DesignProblem(f, data, r_outside=stated_outside(ident.data[j], ident.fits[j].model)), "paper")
    r, d = _scenario(setup, n_samples, setup.Ts)
    runs = []
    for qs in ({j: designs[j].Q for j in JOINTS}, {j: None for j in JOINTS}):
        ctrls = {j: setup.controller(j, qs[j], sampled=True, saturated=True) for j in JOINTS}
        runs.append(setup.loop(ctrls, n_samples).run(r=r, tau_d=d, x0=setup.x0()))
    rows = []
    for j in JOINTS:
        fit = DesignProblem(setup.sampled_factors(j), ident.fits[j].model).rs_verified(designs[j].Q).value
        (ic, idist), (ic0, idist0) = _iae(runs[0], r, j), _iae(runs[1], r, j)
        rows.append(JointDesign(j, designs[j], float(fit), ic, ic0, idist, idist0))
    return JointsResult(tuple(rows), NOT_DESIGNED, runs[0], runs[1])
