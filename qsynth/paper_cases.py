"""The paper's two LTI design cases, reproduced and compared with the published Q's.

Case 1 (§5.3, Fig. 7): Kv = 0.144, Kp = 0.632; published Q = 0.25/(0.01 s + 1).
Case 2 (§5.3, Fig. 10–13): Kv = 0.338, Kp = 0.3016; published
Q3 = (3.575e-2 s + 1.508e-1)/(1.693e-2 s² + 3.531e-1 s + 3.016e-1).

The paper's R was identified on its robot and is not published; here R comes from a stated
perturbed plant (default: inertia ×1.6, damping ×1.2, 0.6 ms delay, Padé order 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from . import presets
from .deviation import deviation, perturbed_plant
from .factorization import factorize
from .lti import freqresp, log_grid
from .synth import DesignProblem, synthesize

__all__ = ["PUBLISHED_Q_CASE1", "PUBLISHED_Q3", "paper_cases", "CaseRow", "COMPARISON_BAND"]

PUBLISHED_Q_CASE1 = ct.tf([2.500e-1], [1.000e-2, 1.000])
PUBLISHED_Q3 = ct.tf([3.575e-2, 1.508e-1], [1.693e-2, 3.531e-1, 3.016e-1])
#: Band of the comparisons with the published Q's [rad/s].
COMPARISON_BAND = (1e-2, 1e2)


@dataclass(frozen=True)
class CaseRow:
    case: str
    variant: str
    order: int
    qmin_dc: float
    gain: float
    cutoff: float
    rs_norm: float
    objective: float
    objective_q0: float
    distance_to_published: float
    status: str
    zpk: str

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _distance(Q, Qp) -> float:
    """max |Q − Q_pub| / max |Q_pub| over 0.01–100 rad/s."""
    w = log_grid(*COMPARISON_BAND, 2000)
    qp = freqresp(Qp, w)
    return float(np.max(np.abs(freqresp(Q, w) - qp)) / np.max(np.abs(qp)))


def paper_cases(inertia: float = 1.6, damping: float = 1.2, delay: float = 0.6e-3, pade_order: int = 3) -> list[CaseRow]:
    """Design both cases with the paper's algorithm: as published, and with qsynth's defaults."""
    rows = []
    specs = [
        ("case 1", presets.paper_case1, PUBLISHED_Q_CASE1, [("paper corner 100 rad/s", dict(cutoff=100.0)), ("default corner", {})]),
        ("case 2", presets.paper_case2, PUBLISHED_Q3,
         [("paper gain 0.954, corner 20 rad/s", dict(cutoff=20.0, gain=0.954)), ("corner 20 rad/s, gain by 2c", dict(cutoff=20.0)), ("default corner", {})]),
    ]
    for name, preset, published, variants in specs:
        plant, gains = preset()
        f = factorize(plant, gains, tau=presets.TAU, tau_d=presets.TAU_D)
        R = deviation(f, perturbed_plant(plant, inertia, damping, delay), pade_order=pade_order)
        problem = DesignProblem(f, R)
        j0 = problem.objective_exact(0.0)
        qdc = float(abs(f.q_min_response([1e-2])[0]))
        for label, kw in variants:
            d = synthesize(problem, "paper", **kw)
            rows.append(CaseRow(name, label, d.order, qdc, d.steps.gain, d.steps.cutoff, d.rs_norm,
                                d.objective, j0, _distance(d.Q, published), d.status, d.zpk))
    return rows
