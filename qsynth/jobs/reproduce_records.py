"""The records of the reproduce job (:func:`qsynth.jobs.reproduce.run`): what it computed, as
frozen dataclasses. They hold numbers, designs, frequency data and simulation runs; the text,
the figures, ``report.md`` and ``results.json`` are rendered from them by the application."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.core.plant import PIDGains
from qsynth.jobs.diagnoses import StepEtfeGap, ViolationDiagnosis
from qsynth.jobs.identification_runs import IdentificationResult
from qsynth.jobs.joints import JointsResult
from qsynth.jobs.paper_cases import CaseRow, SampledCaseRow
from qsynth.jobs.responses import ResponseMetrics, SettledMetrics
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.jobs.violation_cases import TwoPayloadResult, ViolationResult
from qsynth.robot.sampled_loop import SimulationResult
from qsynth.synth import Design, DesignProblem

__all__ = ["PaperCases", "Identification", "Joint3Row", "GainPeak", "GainCurves", "Joint3Designs", "StepCommand",
           "Violation", "TwoPayloadRow", "TwoPayload", "ReproduceResult", "BASELINE"]

#: Label of the PID-baseline run (the paper's PID alone, its own gains) in the robot runs.
BASELINE = "PID baseline"


@dataclass(frozen=True, eq=False)
class PaperCases:
    """§5.1: the paper's two LTI cases (``rows``), and the same designs at the controller's
    period ``Ts`` [s] checked on the unit circle (``sampled``)."""

    rows: tuple[CaseRow, ...]
    sampled: tuple[SampledCaseRow, ...]
    Ts: float


@dataclass(frozen=True, eq=False)
class Identification:
    """§5.2 on the robot (Q = 0): the multisine identification of ``realizations`` runs that the
    designs use, the paper's step of ``step_amplitude`` rad beside it, and per joint the gap
    between the two (:class:`~qsynth.jobs.diagnoses.StepEtfeGap`)."""

    realizations: int
    multisine: IdentificationResult
    step: IdentificationResult
    step_gaps: dict[int, StepEtfeGap]
    step_amplitude: float


@dataclass(frozen=True, eq=False)
class Joint3Row:
    """One design for joint 3, verified and run on the robot.

    ``label`` names it in the table; ``robot_q`` is the Q that ran on the robot (None for the
    PID alone and for a rejected design). ``rs_norm_fit_exact``: its exact ‖RQ‖∞ on the fitted R;
    ``rs_norm_data``: its certificate on the data. ``ratio_to_pointwise``: the gridded objective
    ÷ the pointwise bound (output objective only, else None); ``noise_ratio``: its noise gain ÷
    the PID's. ``disturbance`` and ``command``: its step-disturbance and step-command metrics
    (None when it did not run), with ratios to the PID baseline's (``iae_ratio`` only when the
    IAE is given) and to the paper design's command IAE.
    """

    label: str
    design: Design
    robot_q: object
    ratio_to_pointwise: float | None
    noise_ratio: float
    rs_norm_fit_exact: float
    rs_norm_data: float
    disturbance: SettledMetrics | None
    command: ResponseMetrics | None
    iae_ratio: float | None
    peak_ratio: float | None
    iae_transient_ratio: float | None
    command_iae_ratio: float | None


@dataclass(frozen=True)
class GainPeak:
    """Fig. 7, one design: max |RQ| on the grid [and where, rad/s], whether that lies in the
    identified band, and |Q / Q_min| at the lowest grid frequency ``low_rad_s``."""

    design: str
    max_rq_grid: float
    at_rad_s: float
    in_data_band: bool
    q_over_qmin_low: float
    low_rad_s: float


@dataclass(frozen=True, eq=False)
class GainCurves:
    """Fig. 7's grid [rad/s] with R (the fit) and Q_min = Y N⁻¹ on it."""

    omega: np.ndarray
    R: np.ndarray
    q_min: np.ndarray


@dataclass(frozen=True, eq=False)
class Joint3Designs:
    """§5.3: the designs for joint 3 on the identified R and their runs on the robot.

    ``problem``: on the fitted R; ``data_problem``: the same certified on the data. ``pointwise``:
    its pointwise bound; ``noise_frequency`` [rad/s] and ``noise_gain_pid``: where the noise gain
    is read and the PID's value there. The step disturbance: ``torque`` [Nm] at ``onset`` [s],
    runs in ``windows`` [s]; ``disturbance`` and ``commands``: label → (run, metrics) for the PID
    baseline (:data:`BASELINE`, ``baseline_gains``) and every design that ran. ``cutoff``: the
    corner [rad/s] of the paper design the others are compared with; ``paper_label`` its label.
    """

    problem: DesignProblem
    data_problem: DesignProblem
    pointwise: float
    noise_frequency: float
    noise_gain_pid: float
    baseline_gains: PIDGains
    torque: float
    onset: float
    windows: tuple[float, ...]
    cutoff: float
    paper_label: str
    rows: tuple[Joint3Row, ...]
    disturbance: dict[str, tuple[SimulationResult, SettledMetrics]]
    commands: dict[str, tuple[SimulationResult, ResponseMetrics]]
    curves: GainCurves
    peaks: tuple[GainPeak, ...]

    @property
    def baseline(self) -> SettledMetrics:
        """The PID baseline's step-disturbance metrics."""
        return self.disturbance[BASELINE][1]

    @property
    def shown(self) -> tuple[Joint3Row, ...]:
        """The rows whose Q ran on the robot (Fig. 7 draws them)."""
        return tuple(r for r in self.rows if r.robot_q is not None)


@dataclass(frozen=True, eq=False)
class StepCommand:
    """Fig. 8: the step of ``amplitude`` rad at ``onset`` [s] with the PID baseline and with the
    paper design; the largest difference [rad] between their joint-3 angles."""

    amplitude: float
    onset: float
    pid: tuple[SimulationResult, ResponseMetrics]
    two_dof: tuple[SimulationResult, ResponseMetrics]
    max_abs_difference: float

    @property
    def window(self) -> float:
        """The run's length [s] (its last sample time)."""
        return float(self.pid[0].t[-1])


@dataclass(frozen=True, eq=False)
class Violation:
    """Fig. 10–13: the case with a ``tool_mass`` kg tool, and the numbers behind its figures."""

    tool_mass: float
    case: ViolationResult
    diagnosis: ViolationDiagnosis


@dataclass(frozen=True, eq=False)
class TwoPayloadRow:
    """One Q of the two-payload case: its certified norms against each model, for the design on
    the with-tool model alone its norm on the without-tool model, and the step-disturbance
    metrics on each robot it ran on (setup key → metrics)."""

    design: str
    accepted: bool
    certified_norms: tuple[float, ...]
    norm_without_tool_model: float | None
    runs: dict[str, ResponseMetrics]


@dataclass(frozen=True, eq=False)
class TwoPayload:
    """The violation case redone: one Q for the robot with its ``tool_mass`` kg tool and without it."""

    tool_mass: float
    cutoff: float
    case: TwoPayloadResult
    rows: tuple[TwoPayloadRow, ...]


@dataclass(frozen=True, eq=False)
class ReproduceResult:
    """Everything ``qsynth reproduce`` computed (``quick``: the shorter runs)."""

    quick: bool
    setup: RobotSetup
    paper_cases: PaperCases
    identification: Identification
    designs: Joint3Designs
    command: StepCommand
    violation: Violation
    two_payload: TwoPayload
    joints: JointsResult | None = None
