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

from qsynth.core import presets
from qsynth.core.lti import freqresp, log_grid
from qsynth.factors.continuous import factorize
from qsynth.models.plant_deviation import deviation, perturbed_plant
from qsynth.synth import DesignProblem, synthesize

__all__ = ["PUBLISHED_Q_CASE1", "PUBLISHED_Q3", "paper_cases", "CaseRow", "COMPARISON_BAND", "sampled_paper_cases", "SampledCaseRow"]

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
        problem = DesignProblem(f, R, noise_factor=None)  # the paper's problem: no noise bound
        j0 = problem.objective_exact(0.0)
        qdc = float(abs(f.q_min_response([1e-2])[0]))
        for label, kw in variants:
            d = synthesize(problem, "paper", **kw)
            rows.append(CaseRow(name, label, d.order, qdc, d.steps.gain, d.steps.cutoff, d.rs_norm,
                                d.objective, j0, _distance(d.Q, published), d.status, d.zpk))
    return rows


@dataclass(frozen=True)
class SampledCaseRow:
    """One Q of a paper case evaluated on the discrete problem at Ts (exact sampled R)."""

    case: str
    design: str
    time_base: str
    order: int
    rs_norm_continuous: float | None
    rs_norm_unit_circle: float
    objective_unit_circle: float
    sampled_loop_stable: bool
    status: str

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def sampled_paper_cases(Ts: float | None = None, inertia: float = 1.6, damping: float = 1.2, delay: float = 0.6e-3,
                        pade_order: int = 3) -> list[SampledCaseRow]:
    """The paper's cases at the controller's period, continuous and discrete designs side by side.

    For each case: the published (continuous) Q and qsynth's continuous paper design, each run
    as its Tustin image at Ts, and qsynth's discrete paper design (designed in z), all
    evaluated on the discrete problem — R of the perturbed plant sampled exactly with its true
    delay, ‖RQ‖∞ exact on the unit circle, ‖WS‖₂ in z — with the sampled loop's stability
    computed from the loop itself (:func:`qsynth.factors.loop.closed_loop` on the exact sampled plant).
    """
    from qsynth.core.lti import DEFAULT_TS
    from qsynth.factors.loop import closed_loop
    from qsynth.synth import verify

    Ts = DEFAULT_TS if Ts is None else Ts
    rows = []
    for name, preset, published, kw in (("case 1", presets.paper_case1, PUBLISHED_Q_CASE1, dict(cutoff=100.0)),
                                        ("case 2", presets.paper_case2, PUBLISHED_Q3, dict(cutoff=20.0, gain=0.954))):
        plant, gains = preset()
        pert = perturbed_plant(plant, inertia, damping, delay)
        fc = factorize(plant, gains, tau=presets.TAU, tau_d=presets.TAU_D)
        fd = factorize(plant, gains, tau=presets.TAU, tau_d=presets.TAU_D, Ts=Ts)
        pc = DesignProblem(fc, deviation(fc, pert, pade_order=pade_order))
        pd = DesignProblem(fd, deviation(fd, pert))
        methods = (("paper, same corner", "paper", kw), ("convex 8", "convex", {"order": 8}),
                   ("fixed-order 2", "fixed-order", {"order": 2}))
        candidates = [("published Q", ct.ss(published))]
        # the paper's algorithm on the paper's problem (no noise bound); the others with it
        pc0, pd0 = (DesignProblem(p.factors, p.R, noise_factor=None) for p in (pc, pd))
        candidates += [(label, synthesize(pc0 if m == "paper" else pc, m, **opts).Q) for label, m, opts in methods]
        for label, Qc in candidates:
            Qz = pd.axis.realize(Qc)
            v = verify(pd, Qz, label)
            rows.append(SampledCaseRow(name, label, "continuous, run as its Tustin image", v.order,
                                       float(verify(pc, ct.ss(Qc)).rs_norm), float(v.rs_norm), float(v.objective),
                                       bool(closed_loop(fd, Qz, pert).stable), v.status))
        for label, m, opts in methods:
            d = synthesize(pd0 if m == "paper" else pd, m, **opts)
            rows.append(SampledCaseRow(name, label, f"designed in z (Ts = {Ts:g} s)", d.order, None, float(d.rs_norm),
                                       float(d.objective), bool(closed_loop(fd, d.Q, pert).stable), d.status))
    return rows
