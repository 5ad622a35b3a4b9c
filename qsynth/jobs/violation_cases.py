"""The stability condition violated by the robot's own physics (Fig. 10–13), and the case
redone with one Q for the robot with its tool and without it."""

from __future__ import annotations

from dataclasses import dataclass, replace

from qsynth.jobs.identification_runs import IdentificationResult, identify, stated_outside
from qsynth.jobs.responses import ResponseMetrics, step_disturbance
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.models.deviation_model import DeviationModel
from qsynth.robot.params import paper_robot
from qsynth.robot.sampled_loop import SimulationResult
from qsynth.synth import Design, DesignProblem, synthesize

__all__ = ["ViolationResult", "violation_case", "TwoPayloadResult", "two_payload_case"]

@dataclass(frozen=True, eq=False)
class ViolationResult:
    """Fig. 10–13: the condition violated, the loop unstable; step 2c, the loop stable."""

    setup: RobotSetup
    identification: IdentificationResult
    before: Design  # violated
    after: Design  # step 2c
    runs: dict[str, tuple[SimulationResult, ResponseMetrics]]  # "before"/"after" -> (run, metrics)
    #: the problem's model of R (data, fit and the stated bound outside the band): the |R| the
    #: certificates' ‖RQ‖∞ is taken against (:meth:`~qsynth.models.deviation_model.DeviationModel.envelope`)
    model: DeviationModel


def violation_case(
    tool_mass: float = 3.0,
    cutoff: float = 1000.0,
    torque: float = 0.2,
    n_samples: int = 12_500,
    seed: int = 0,
    realizations: int = 8,
) -> ViolationResult:
    """The stability condition violated by the robot's own physics.

    The drives (and so the nominal plant every design uses) were commissioned with a
    ``tool_mass`` kg tool at the tip; the tool has since been taken off, so joint 3 is
    ``M33(no tool)/M33(tool)`` as heavy as its nominal plant (0.23 for 3 kg). Add the
    sampled controller's delay, and a disturbance observer with a fast corner (``cutoff``
    rad/s; the paper's "100 Hz" read literally is 628 rad/s) breaks ‖RQ‖∞ < 1 with
    Q = Q_min·Q_filter. R is identified on the robot as it is (Q = 0); the designs use that
    frequency data. The step-disturbance run then goes unstable; the paper's step 2c lowers
    the gain of Q_min until the condition holds, and the run is stable again.
    """
    params = replace(paper_robot(), calibration_payload=float(tool_mass), payload_mass=0.0)
    setup = RobotSetup(params=params)
    ident = identify(setup, seed=seed, realizations=realizations)
    # the paper's problem (no noise bound) on the data, with the bound the experiments state outside them
    problem = DesignProblem(setup.factors(3), ident.data[3], noise_factor=None, r_outside=stated_outside(ident.data[3]))
    before = synthesize(problem, "paper", cutoff=cutoff, gain=1.0)
    after = synthesize(problem, "paper", cutoff=cutoff)
    runs = step_disturbance(setup, {"before": (before.Q, None), "after": (after.Q, None)}, torque=torque,
                            n_samples=n_samples)
    return ViolationResult(setup, ident, before, after, runs, problem.models[0])


@dataclass(frozen=True, eq=False)
class TwoPayloadResult:
    """The violation case redone: one Q for the robot with its tool and without it."""

    setups: dict  #: "with tool" / "without tool" -> RobotSetup (drives commissioned with the tool)
    identifications: dict  #: the same keys -> IdentificationResult (Q = 0, each as it is)
    single: Design  #: the paper's algorithm on the with-tool model only (the robot as commissioned)
    designs: dict  #: label -> Design on the model set {with tool, without tool}
    runs: dict  #: (label, setup key) -> (run, metrics) of the step disturbance


def two_payload_case(
    tool_mass: float = 3.0,
    cutoff: float = 1000.0,
    torque: float = 0.2,
    n_samples: int = 12_500,
    seed: int = 0,
    realizations: int = 8,
    methods=(("paper", {"cutoff": 1000.0}), ("convex", {"order": 16})),
) -> TwoPayloadResult:
    """One Q for payloads ``tool_mass`` and 0 kg together: the drives were commissioned with the
    tool (as in :func:`violation_case`); R is identified on the robot with the tool on and with
    it off, and every design keeps ‖R_k Q‖∞ ≤ bound for both (the paper's algorithm: step 2c
    against the worse). Each design, and the paper's design for the with-tool model alone, then
    runs the step disturbance on both robots."""
    base = replace(paper_robot(), calibration_payload=float(tool_mass))
    setups = {"with tool": RobotSetup(params=replace(base, payload_mass=float(tool_mass))),
              "without tool": RobotSetup(params=replace(base, payload_mass=0.0))}
    idents = {k: identify(s, seed=seed, realizations=realizations) for k, s in setups.items()}
    f3 = setups["without tool"].factors(3)  # the nominal plant is the commissioned one: same factors for both
    models = [idents["with tool"].data[3], idents["without tool"].data[3]]
    outside = max(stated_outside(m) for m in models)
    single = synthesize(DesignProblem(f3, models[0], noise_factor=None, r_outside=outside), "paper", cutoff=cutoff)
    problem = DesignProblem(f3, models, r_outside=outside)
    designs = {}
    for method, kw in methods:
        kw = dict(kw)
        if method == "paper":
            kw.setdefault("cutoff", cutoff)
        label = f"{method} {kw.get('order', '')}".strip() + " (both payloads)"
        designs[label] = synthesize(problem, method, **kw)
    runs = {}
    for key, setup in setups.items():
        todo = {label: (d.Q, None) for label, d in designs.items() if d.accepted}
        todo["paper, with-tool model only"] = (single.Q, None)
        for label, rm in step_disturbance(setup, todo, torque=torque, n_samples=n_samples).items():
            runs[(label, key)] = rm
    return TwoPayloadResult(setups, idents, single, designs, runs)
