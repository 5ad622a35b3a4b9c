"""The paper's experiments on the simulated robot (§5.2–5.3)."""

from dataclasses import replace

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.jobs.experiments import RobotSetup, identify, step_disturbance, violation_case
from qsynth.robot.model import robot_model
from qsynth.robot.params import paper_robot

#: Issue 4: the estimate within 5 % in magnitude and 5° in phase where coherence > 0.9.
ID_MAG_TOL, ID_PHASE_TOL_DEG = 0.05, 5.0


@pytest.fixture(scope="module")
def linear_robot():
    """Gravity and Coulomb friction off, joint 2 locked: joint 3 is a linear plant."""
    p0 = paper_robot()
    return RobotSetup(params=replace(p0, gravity=0.0, joints=tuple(replace(j, coulomb=0.0) for j in p0.joints)))


def exact_sampled_r(setup, omega):
    """R of the sampled loop, computed independently of the simulator and the estimator:
    the discrete controller (r, q) → β closed around ZOH(P̃)·z⁻¹ (one sample of computation)."""
    m = robot_model(setup.params)
    Kt, B = float(m.kt[2]), float(m.viscous[2])
    J = float(np.array(m.mass_matrix(setup.config))[2, 2])
    Ts = setup.Ts
    C = setup.controller(3).inner.as_statespace()
    G = ct.ss(ct.sample_system(ct.tf([Kt], [J, B, 0.0]), Ts, "zoh") * ct.tf([1.0], [1.0, 0.0], Ts))
    Cs = ct.ss(C.A, C.B, C.C, C.D, Ts, inputs=["r", "q"], outputs=["u", "xi", "beta"], name="C")
    Gs = ct.ss(G.A, G.B, G.C, G.D, Ts, inputs="u", outputs="q", name="G")
    loop = ct.interconnect([Cs, Gs], inplist=["r"], outlist=["beta"], check_unused=False)
    return np.array([complex(loop(np.exp(1j * w * Ts))) for w in omega])


def test_identification_recovers_a_known_r(linear_robot):
    ident = identify(linear_robot, joints=(3,))
    fd = ident.data[3]
    coherent = fd.coherence > 0.9
    assert coherent.sum() >= 10
    truth = exact_sampled_r(linear_robot, fd.omega[coherent])
    est = fd.values[coherent]
    assert np.max(np.abs(np.abs(est) / np.abs(truth) - 1)) < ID_MAG_TOL
    assert np.max(np.degrees(np.abs(np.angle(est / truth)))) < ID_PHASE_TOL_DEG
    assert qs.lti.is_stable(ident.fits[3].model)


def test_identification_of_the_full_robot_gives_coherent_data_and_a_stable_fit():
    ident = identify(RobotSetup())
    for j in (2, 3):
        fd, fit = ident.data[j], ident.fits[j]
        assert len(ident.xi(j)) == 12500  # the paper's 12 500 pairs per run
        assert np.mean(fd.coherence > 0.9) > 0.8
        assert qs.lti.is_stable(fit.model) and fit.rel_error < 0.2


@pytest.fixture(scope="module")
def robot_designs():
    setup = RobotSetup()
    ident = identify(setup)
    problem = qs.DesignProblem(setup.factors(3), ident.fits[3].model, noise_factor=None)  # the paper's problem
    return setup, ident, qs.synthesize(problem, "paper", cutoff=100.0)


def test_step_disturbance_2dof_beats_pid(robot_designs):
    setup, _, design = robot_designs
    _, gb = qs.presets.paper_pid_baseline()
    out = step_disturbance(setup, {"pid": (None, gb), "2dof": (design.Q, None)})
    pid, two = out["pid"][1], out["2dof"][1]
    assert pid.stable and two.stable
    ratio = two.ratio_to(pid)
    assert ratio.iae < 0.2 and ratio.peak < 0.5


def test_violation_case_goes_unstable_and_step_2c_restores_it():
    v = violation_case()
    assert v.before.status == qs.Status.VIOLATED and v.before.rs_norm > 1.0
    assert v.after.accepted and v.after.rs_norm <= v.after.bound and v.after.steps.gain < 1.0
    before, after = v.runs["before"][1], v.runs["after"][1]
    assert not before.stable and before.unstable_at is not None
    assert after.stable
    # Figs. 10 and 12 draw |R| as the certificate takes it: its peak times |Q| is the ‖RQ‖ of their titles
    # (a dense grid from below; the certificate's exact routes from above)
    w = np.geomspace(1.0, np.pi / v.setup.Ts, 20_000)
    for d in (v.before, v.after):
        drawn = float(np.max(v.model.envelope(w) * np.abs(qs.lti.freqresp(d.Q, w))))
        assert d.rs_norm * (1 - 1e-3) <= drawn <= d.rs_norm * (1 + 1e-9)


@pytest.mark.slow
def test_one_q_for_both_payloads_is_stable_with_and_without_the_tool():
    from qsynth.jobs.experiments import two_payload_case

    r = two_payload_case(realizations=2, n_samples=5000)
    for label, d in r.designs.items():
        assert d.accepted and len(d.certificate.models) == 2
        assert all(m.norm <= d.bound * (1 + 1e-9) for m in d.certificate.models)
        for key in ("with tool", "without tool"):
            assert r.runs[(label, key)][1].stable, (label, key)
    # the design for the commissioned robot alone, certified on its own data under the bound the
    # experiment states outside them (which limits its gain, so it also holds the robot without
    # its tool: the contrast the paper draws needs no stated bound, which a certificate now refuses)
    assert r.single.accepted and len(r.single.certificate.models) == 1
