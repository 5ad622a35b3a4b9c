"""The DC-preserving scaling of a Q that breaks a bound: the largest g on the line impose_dc(g·Q)
that meets both bounds, found in a few verifications, is feasible and cannot be raised."""

import pytest

import qsynth as qs
from qsynth.synth import DesignProblem, synthesize
from qsynth.synth.loop_maps import dc_gain
from qsynth.synth.refine import SCALE_SAFETY, _dc_scale_to_bound, _ratio, scale_q


@pytest.fixture(scope="module")
def observer_case(case1, perturbed):
    """Case 1 (PD, no integrator) with the observer's DC condition and the noise bound."""
    plant, gains, f = case1
    R = qs.deviation(f, perturbed, pade_order=3)
    problem = DesignProblem(f, R, objective="input-disturbance", dc="observer")
    d = synthesize(problem, "convex", order=6)
    assert d.accepted
    return problem, d.Q


@pytest.mark.parametrize("blow_up", [1.02, 1.5, 4.0])
def test_scaling_is_feasible_and_maximal(observer_case, blow_up):
    problem, Q = observer_case
    # a Q that breaks a bound: the design's Q moved away from its DC part
    bad = problem.impose_dc(scale_q(Q, blow_up))
    assert _ratio(problem, bad) > 1.0
    Qs, g = _dc_scale_to_bound(problem, bad)
    assert 0.0 < g < 1.0
    assert _ratio(problem, Qs) <= 1.0 - SCALE_SAFETY
    # maximal: a g 1e-4 larger (relative) breaks the bound, so at most that much gain is lost
    raised = problem.impose_dc(scale_q(bad, g * (1 + 1e-4)))
    assert _ratio(problem, raised) > 1.0 - SCALE_SAFETY
    # the scaled Q keeps the DC condition
    assert abs(dc_gain(Qs) - problem.dc_target) <= 1e-9 * max(1.0, abs(problem.dc_target))


def test_the_dc_part_alone_may_break_a_bound(monkeypatch):
    """On the robot's deployable loop the DC part alone (g = 0) was 0.22 % above the bound while
    g = 0.5 met it; the scaling gave up (g = 0) and refinement went on without end. Along a line
    whose ratio is the convex v(g) = a (g − 0.55)² + 0.9985 with v(0) = 1.0022 and v(1) > 1, the
    largest feasible g is 0.55 + √(0.0015/a)."""
    import control as ct

    import qsynth.synth.refine as refine

    a = (1.0022 - 0.9985) / 0.55 ** 2

    class Line:
        dc_target = 1.0

        @staticmethod
        def impose_dc(Q):
            return Q

    monkeypatch.setattr(refine, "_ratio", lambda problem, Q: a * (float(Q.D[0, 0]) - 0.55) ** 2 + 0.9985)
    Qs, g = refine._dc_scale_to_bound(Line(), ct.ss([], [], [], [[1.0]]))
    want = 0.55 + ((1 - SCALE_SAFETY - 0.9985) / a) ** 0.5
    assert g == pytest.approx(want, rel=1e-5)
    assert refine._ratio(Line(), Qs) <= 1.0 - SCALE_SAFETY


def test_a_solvers_own_line_is_searched_instead_of_the_plain_scaling(monkeypatch):
    """A solver whose Q meets more conditions than the problem's DC condition (the fixed-order
    slow-mode condition) hands refinement its own line g ↦ Q(g) (``info["line"]``); the scaling
    searches that line even without a DC condition and returns a point of it. Here Q(g) has
    D = 0.5 + 0.5 g (Q(1) = Q, D = 1) and the ratio is |D|/0.9 (homogeneous, as the norms are):
    the largest feasible g has D = 0.9 (1 − safety), g = 0.8, where the plain scaling g·Q has g = 0.9."""
    import control as ct

    import qsynth.synth.refine as refine

    class NoDC:
        dc_target = None

    monkeypatch.setattr(refine, "_ratio", lambda problem, Q: abs(float(Q.D[0, 0])) / 0.9)
    line = lambda g: ct.ss([], [], [], [[0.5 + 0.5 * g]])  # noqa: E731
    Q = line(1.0)
    Qs, g = refine._scale_to_bound(NoDC(), Q, refine._ratio(NoDC(), Q), line)
    assert float(Qs.D[0, 0]) == pytest.approx(0.5 + 0.5 * g, rel=1e-12)  # a point of the line
    assert g == pytest.approx((0.9 * (1 - SCALE_SAFETY) - 0.5) / 0.5, rel=1e-5)
    assert refine._ratio(NoDC(), Qs) <= 1.0 - SCALE_SAFETY
    _, g_plain = refine._scale_to_bound(NoDC(), Q, refine._ratio(NoDC(), Q))  # without the line: g·Q
    assert g_plain == pytest.approx(0.9 * (1 - SCALE_SAFETY), rel=1e-6) and abs(g_plain - g) > 0.05


@pytest.mark.parametrize("case", ["rises-towards-1", "flat-minimum-next-to-1", "probe-feasible"])
def test_the_probe_next_to_1_decides_without_a_line_search(monkeypatch, case):
    """Where the DC part (g = 0) and Q (g = 1) both break a bound, one verification at
    g = 1 − LINE_XTOL decides without the golden-section search: where v does not fall towards
    g < 1 the convex v is above the target on the whole line (g = 0, found in three
    verifications); where the probe meets the target the search climbs from it to the same
    largest feasible g a dense scan of the line finds."""
    import control as ct
    import numpy as np

    import qsynth.synth.refine as refine

    target = 1.0 - SCALE_SAFETY
    v = {"rises-towards-1": lambda g: 1.05 - 0.01 * g,          # falls to 1.04 at g = 1: no feasible g
         "flat-minimum-next-to-1": lambda g: 400 * (g - 0.9995) ** 2 + 1.001,  # lowest 1.001 > target
         "probe-feasible": lambda g: 400 * (g - 0.995) ** 2 + target - 0.004}[case]
    calls = []

    class Line:
        dc_target = 1.0

        @staticmethod
        def impose_dc(Q):
            return Q

    def ratio(problem, Q):
        calls.append(float(Q.D[0, 0]))
        return v(float(Q.D[0, 0]))

    monkeypatch.setattr(refine, "_ratio", ratio)
    Qs, g = refine._dc_scale_to_bound(Line(), ct.ss([], [], [], [[1.0]]))
    if case == "probe-feasible":
        dense = np.linspace(0.0, 1.0, 2_000_001)
        want = dense[v(dense) <= target].max()
        assert g == pytest.approx(want, abs=2e-6)
        assert v(g) <= target
    else:
        assert g == 0.0 and len(calls) == 3
