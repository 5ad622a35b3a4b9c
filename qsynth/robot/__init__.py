"""The simulated 3-DOF direct-drive arm of the paper (Table 1) and its closed loop.

- :mod:`.params`: every physical number (:class:`RobotParams`, :func:`paper_robot`).
- :mod:`.model`: Lagrangian dynamics in CasADi (:class:`RobotModel`), derived drive
  constants and the nominal per-joint plant (:func:`nominal_joint_plant`).
- :mod:`.experiments`: the paper's experiments (identification, step command, step
  disturbance, the violation case).
- :mod:`.simulate`: the sampled-data closed loop as one CasADi graph (:class:`ClosedLoop`,
  :func:`simulate`) with Python-loop and solve_ivp references.
"""

from .model import (
    ModelError,
    RobotModel,
    drive_constants,
    nominal_joint_plant,
    quantize,
    robot_model,
)
from .experiments import (
    HANGING,
    IdentificationResult,
    OffsetController,
    ResponseMetrics,
    RobotSetup,
    ViolationResult,
    identify,
    response_metrics,
    step_command,
    step_disturbance,
    violation_case,
)
from .params import GRAVITY, NOMINAL_CONFIG, Component, JointParams, RobotParams, paper_robot
from .simulate import (
    N_SAMPLES,
    TS,
    ClosedLoop,
    DiscretePID,
    SimulationError,
    SimulationResult,
    StabilityBounds,
    simulate,
)

__all__ = [
    "HANGING",
    "IdentificationResult",
    "OffsetController",
    "ResponseMetrics",
    "RobotSetup",
    "ViolationResult",
    "identify",
    "response_metrics",
    "step_command",
    "step_disturbance",
    "violation_case",
    "GRAVITY",
    "NOMINAL_CONFIG",
    "N_SAMPLES",
    "TS",
    "ClosedLoop",
    "Component",
    "DiscretePID",
    "JointParams",
    "ModelError",
    "RobotModel",
    "RobotParams",
    "SimulationError",
    "SimulationResult",
    "StabilityBounds",
    "drive_constants",
    "nominal_joint_plant",
    "paper_robot",
    "quantize",
    "robot_model",
    "simulate",
]
