"""The reproduce job: section 5 of the paper on the built-in robot, with no arguments.

1. The paper's two LTI design cases (published Q's against the algorithm's).
2. Identification (§5.2): Q = 0, joints 2 and 3 moving together, 12 500 (ξ, β) pairs per run.
3. Designs for joint 3 on the identified R (its stable rational fit, so ‖RQ‖∞ is exact; the
   raw frequency data is checked too): PID only, the paper's algorithm, the convex program
   and the fixed-order synthesizer, each verified.
4. Simulations on the robot: step command (Fig. 8), step disturbance (Fig. 9) for every
   design, and the violation case (Fig. 10–13) with its two-payload redesign.

:func:`run` returns a :class:`~qsynth.jobs.reproduce_records.ReproduceResult`; the table, the
figures, ``report.md`` and ``results.json`` are rendered from it by :mod:`qsynth.app.report`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from qsynth.jobs.diagnoses import step_etfe_diagnosis, violation_diagnosis
from qsynth.jobs.identification_runs import identify, stated_outside, whole_axis_band
from qsynth.jobs.joints import design_joints
from qsynth.jobs.pool import Pool
from qsynth.jobs.paper_cases import paper_cases, sampled_paper_cases
from qsynth.jobs.reproduce_designs import PAPER_CUTOFF, joint3_designs, step_command_record
from qsynth.jobs.reproduce_records import (
    Identification,
    PaperCases,
    ReproduceResult,
    TwoPayload,
    TwoPayloadRow,
    Violation,
)
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.jobs.violation_cases import two_payload_case, violation_case
from qsynth.synth import DesignProblem
from qsynth.synth.paper import synthesize_paper

__all__ = ["run", "joint3_design", "Joint3Design", "PAPER_CUTOFF", "ID_REALIZATIONS", "QUICK_ID_REALIZATIONS"]

#: Identification runs of 12 500 pairs (``--quick``: fewer).
ID_REALIZATIONS, QUICK_ID_REALIZATIONS = 8, 2
#: The paper's step excitation beside the multisine [rad].
STEP_AMPLITUDE = 0.5
#: The violation case: the tool [kg] the drives were commissioned with, and the corner [rad/s]
#: of the two-payload case's paper design (its default).
TOOL_MASS, TWO_PAYLOAD_CUTOFF = 3.0, 1000.0


@dataclass(frozen=True, eq=False)
class Joint3Design:
    """The joint-3 design of the report: robot setup, identification, problem, the paper's Q."""

    setup: object
    ident: object
    problem: object
    design: object
    cutoff: float
    realizations: int


def joint3_design(quick: bool = False, setup=None, ident=None) -> Joint3Design:
    """Identify R on the robot (Q = 0, the sampled factors' controller, R fitted in z) and design
    joint 3 at 400 µs by the paper's algorithm at :data:`PAPER_CUTOFF`: the same steps and
    settings as :func:`run` (its "paper (cutoff 100)" row)."""
    n_real = QUICK_ID_REALIZATIONS if quick else ID_REALIZATIONS
    setup = RobotSetup() if setup is None else setup
    ident = identify(setup, realizations=n_real, sampled=True, band_hz=whole_axis_band(setup.Ts)) if ident is None else ident
    problem = DesignProblem(setup.sampled_factors(3), ident.fits[3].model, noise_factor=None)  # the paper's problem
    return Joint3Design(setup, ident, problem, synthesize_paper(problem, cutoff=PAPER_CUTOFF), PAPER_CUTOFF, n_real)


def _paper_cases() -> PaperCases:
    from qsynth.core.lti import DEFAULT_TS

    return PaperCases(tuple(paper_cases()), tuple(sampled_paper_cases()), DEFAULT_TS)


def _identification(setup: RobotSetup, quick: bool, say: Callable) -> Identification:
    n_real = QUICK_ID_REALIZATIONS if quick else ID_REALIZATIONS
    say(f"2/5 identification on the robot: Q = 0, joints 2 and 3 together, multisine, "
        f"{n_real} × 12 500 pairs; the paper's step and its diagnosis")
    # the whole axis (1 Hz to 0.9 Nyquist), so the data certificates assume |R| only outside it
    ident = identify(setup, realizations=n_real, sampled=True, band_hz=whole_axis_band(setup.Ts))
    step = identify(setup, excitation="step", amplitude=STEP_AMPLITUDE, sampled=True)
    gaps = step_etfe_diagnosis(setup, {j: ident.data[j] for j in (2, 3)}, amplitude=STEP_AMPLITUDE)
    return Identification(n_real, ident, step, gaps, STEP_AMPLITUDE)


def _violation(quick: bool) -> Violation:
    v = violation_case(tool_mass=TOOL_MASS, realizations=2 if quick else 8)
    return Violation(TOOL_MASS, v, violation_diagnosis(v))


def _two_payload(quick: bool) -> TwoPayload:
    tp = two_payload_case(tool_mass=TOOL_MASS, cutoff=TWO_PAYLOAD_CUTOFF, realizations=2 if quick else 8)
    rows = []
    for label, d in [("paper, with-tool model only", tp.single), *tp.designs.items()]:
        other = None
        if d is tp.single:  # its norm against the model it did not see
            data = tp.identifications["without tool"].data[3]
            without = DesignProblem(tp.setups["without tool"].factors(3), data, r_outside=stated_outside(data))
            other = without.rs_verified(d.Q).value
        runs = {key: tp.runs[(label, key)][1] for key in tp.setups if (label, key) in tp.runs}
        rows.append(TwoPayloadRow(label, d.accepted, tuple(c.norm for c in d.certificate.models), other, runs))
    return TwoPayload(TOOL_MASS, TWO_PAYLOAD_CUTOFF, tp, tuple(rows))


def run(*, quick: bool = False, progress: Callable[[str], None] | None = None,
        workers: int | None = None) -> ReproduceResult:
    """Run the whole job (``quick``: fewer identification runs and designs) and return what it
    computed. ``progress`` receives one line per step as the job reaches it. Its independent
    parts (the paper's cases, the designs, the violation cases, the other joints) run on
    ``workers`` processes (default: :func:`~qsynth.jobs.pool.default_workers`); the robot's runs
    and the report stay in this process. The results do not depend on ``workers``."""
    say = progress if progress is not None else (lambda msg: None)
    with Pool(workers) as pool:
        say("1/5 paper cases 1 and 2 (LTI; R from J×1.6, B×1.2, 0.6 ms delay)")
        cases = pool.submit(_paper_cases)
        setup = RobotSetup()
        ident = _identification(setup, quick, say)
        # submitted before the designs wait: they run while the robot runs the designs
        late = {}

        def more():
            late["joints"] = pool.submit(design_joints, setup, ident.multisine)
            late["violation"] = pool.submit(_violation, quick)
            late["two"] = pool.submit(_two_payload, quick)

        designs = joint3_designs(setup, ident.multisine, quick, say, pool, after_submit=more)
        say("every joint: Q for joints 2, 3 designed on each joint's data, run together")
        joints = late["joints"].result()
        say("5/5 the violation case (Fig. 10–13): drives commissioned with a 3 kg tool, tool removed")
        violation = late["violation"].result()
        say("5/5 the violation case redone: one Q for the robot with its 3 kg tool and without it (model set of two R's)")
        two = late["two"].result()
        return ReproduceResult(quick, setup, cases.result(), ident, designs, step_command_record(designs),
                               violation, two, joints)
