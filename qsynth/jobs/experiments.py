"""The paper's experiments (§5.2–5.3) on the simulated robot, by name: the job layer above the
robot package (:mod:`qsynth.robot`, which imports nothing else from qsynth) and the synthesizers.

Each name is defined in the module of its concept:

- :mod:`qsynth.jobs.robot_setup` — the robot, its working configuration (link 2 hanging), the PID
  gains, the factorizations and the 2-DOF controllers (:class:`RobotSetup`, :class:`OffsetController`).
- :mod:`qsynth.jobs.identification_runs` — :func:`identify`: Q = 0, joints 2 and 3 moving together,
  12 500 (ξ, β) pairs per joint; R as frequency data with coherence and as a stable rational fit (§5.2).
- :mod:`qsynth.jobs.responses` — :func:`step_command` (Fig. 8), :func:`step_disturbance` (Fig. 9),
  their metrics, and :func:`settled_disturbance` (runs until the metrics do not depend on the window).
- :mod:`qsynth.jobs.violation_cases` — :func:`violation_case` (Fig. 10–13: Q_min·Q_filter breaks
  ‖RQ‖∞ < 1, the loop goes unstable, step 2c restores it) and :func:`two_payload_case`.
- :mod:`qsynth.jobs.diagnoses` — the measured numbers behind the figures (:func:`oscillation`,
  :func:`violation_diagnosis`, :func:`step_etfe_diagnosis`).
"""

from qsynth.jobs.diagnoses import (
    Chatter,
    LimitCycle,
    Oscillation,
    RestoredRun,
    StepEtfeGap,
    ViolationDiagnosis,
    oscillation,
    step_etfe_diagnosis,
    violation_diagnosis,
)
from qsynth.jobs.identification_runs import ID_PERIOD, IdentificationResult, identify
from qsynth.jobs.responses import (
    DIST_WINDOWS,
    IAE_STEADY,
    LIMIT_CYCLE_FRACTION,
    LIMIT_CYCLE_WINDOW,
    SETTLE_BAND,
    ResponseMetrics,
    ResponseRatio,
    SettledMetrics,
    response_metrics,
    settled_disturbance,
    settled_metrics,
    step_command,
    step_disturbance,
)
from qsynth.jobs.robot_setup import HANGING, JOINTS, OffsetController, RobotSetup
from qsynth.jobs.violation_cases import TwoPayloadResult, ViolationResult, two_payload_case, violation_case

__all__ = [
    "HANGING",
    "JOINTS",
    "RobotSetup",
    "OffsetController",
    "ID_PERIOD",
    "IdentificationResult",
    "identify",
    "LIMIT_CYCLE_FRACTION",
    "LIMIT_CYCLE_WINDOW",
    "ResponseMetrics",
    "ResponseRatio",
    "response_metrics",
    "step_command",
    "step_disturbance",
    "DIST_WINDOWS",
    "SETTLE_BAND",
    "IAE_STEADY",
    "SettledMetrics",
    "settled_metrics",
    "settled_disturbance",
    "ViolationResult",
    "violation_case",
    "TwoPayloadResult",
    "two_payload_case",
    "Oscillation",
    "oscillation",
    "Chatter",
    "LimitCycle",
    "RestoredRun",
    "ViolationDiagnosis",
    "violation_diagnosis",
    "StepEtfeGap",
    "step_etfe_diagnosis",
]
