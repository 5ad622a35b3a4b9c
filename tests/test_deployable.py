"""The deployable problem (‖W_d P S‖₂, the observer's integral action, the noise bound, a settling
bound): an accepted design meets every statement of its certificate, checked here by routes of
its own — R from the sampled true plant by python-control, a grid 20× denser than the design's,
the poles of Q from its realization."""

from __future__ import annotations

import json
import subprocess
import sys

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import DEFAULT_TS

TS = DEFAULT_TS
#: A plant no other test designs for: J×1.3, B×0.9, 0.8 ms (two samples) of delay.
HELD_OUT = dict(inertia=1.3, damping=0.9, delay=0.8e-3)


def _own_r(plant, f, w):
    """R = (D P̃ − N)/(Y + X P̃) with P̃ the true plant sampled by python-control (ZOH, the delay
    as whole samples, one sample of computation delay), on the unit circle at ω [rad/s]."""
    pp = qs.perturbed_plant(plant, **HELD_OUT)
    z = np.exp(1j * w * TS)
    Pd = ct.c2d(ct.tf(pp.tf), TS, "zoh")
    P = Pd(z) * z ** -(round(HELD_OUT["delay"] / TS) + 1)
    N, D, X, Y = (np.asarray(g(z)).ravel() for g in (f.N, f.D, f.X, f.Y))
    return (D * P - N) / (Y + X * P)


@pytest.fixture(scope="module")
def case():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=TS)
    R = qs.deviation(f, qs.perturbed_plant(plant, **HELD_OUT))
    problem = qs.DesignProblem(f, R, objective="input-disturbance", dc="observer", settle="pid")
    return plant, f, problem


METHODS = [("paper", {}), ("convex", {"order": 8}), ("hinf", {}),
           pytest.param("fixed-order", {"order": 2}, marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def designs(case):
    return {}


def _design(case, designs, method, opts):
    key = (method, tuple(opts.items()))
    if key not in designs:
        designs[key] = qs.synthesize(case[2], method, **opts)
    return designs[key]


@pytest.mark.parametrize("method,opts", METHODS)
def test_an_accepted_design_meets_every_statement_by_an_independent_route(case, designs, method, opts):
    plant, f, problem = case
    d = _design(case, designs, method, opts)
    assert d.accepted, d.message
    assert all(s.holds for s in d.certificate.statements)
    # robust stability on a grid 20× denser than the design's, with R of our own
    w = np.linspace(1e-2, np.pi / TS, 20 * problem.omega.size * 10)
    q = np.asarray(d.Q(np.exp(1j * w * TS))).ravel()
    assert np.max(np.abs(_own_r(plant, f, w) * q)) <= problem.bound * (1 + 1e-6)
    # the noise bound on the whole band above its corner
    hf = w >= problem.q_hf_frequency
    assert np.max(np.abs(q[hf])) <= problem.q_hf_bound * (1 + 1e-6)
    # every pole of Q inside the settling radius e^(−Ts/τ)
    rho = np.exp(-TS / problem.settle_time)
    assert np.max(np.abs(np.linalg.eigvals(d.Q.A))) <= rho * (1 + 1e-9)
    # the observer's integral action: Q(1) = Q_min(1)
    assert abs(complex(d.Q(1.0)) - problem.dc_target) <= 1e-6 * max(1.0, abs(problem.dc_target))
    # the slowest closed-loop mode is reported and no faster than Q's own slowest
    c = d.certificate
    assert c.closed_loop_time_constant >= c.q_time_constant * (1 - 1e-6)


@pytest.mark.parametrize("dc,noise_bound", [("observer", True), ("free", False)])
def test_a_statement_that_fails_makes_the_design_not_accepted(case, dc, noise_bound):
    """The paper's algorithm at a corner far above what the noise bound allows: as published
    (noise_bound=False) its roll-off fails; meeting the noise bound by its gain (step 2c) breaks
    Q(1) = Q_min(1) under the observer's DC condition. Either way a statement fails, the design
    is not accepted and the certificate names the statement."""
    plant, f, problem = case
    p = qs.DesignProblem(f, problem.R, objective="input-disturbance", dc=dc, settle="pid")
    d = qs.synthesize(p, "paper", cutoff=1e9, noise_bound=noise_bound)
    failing = [s.name for s in d.certificate.statements if not s.holds]
    assert failing and not d.accepted
    assert all(any(r.startswith(name) or name in r for r in d.certificate.reasons) for name in failing
               if name != "robust stability")


_FAILS = {"robust stability": "exceeds", "DC": "breaks", "objective": "not a design", "settling": "slower than"}


@pytest.mark.parametrize("opts", [{}, {"gain": 50.0, "noise_bound": False}])
def test_every_statement_says_what_it_found(case, opts):
    """A statement's text agrees with whether it holds (results.json and design files carry every
    statement, not only the failing ones): a holding one never reads as a failure, a failing one
    says how it fails. The paper's design as the algorithm makes it holds everything; at gain 50
    robust stability and the roll-off fail."""
    plant, f, problem = case
    d = qs.synthesize(problem, "paper", **opts)
    by = {s.name: s for s in d.certificate.statements}
    assert {"robust stability", "DC", "objective", "roll-off", "settling"} <= set(by)
    for name, word in _FAILS.items():
        assert (word in by[name].text) == (not by[name].holds), (name, by[name].holds, by[name].text)
    rs = by["robust stability"]
    assert ("is within the bound" in rs.text) == rs.holds
    if not opts:
        assert all(s.holds for s in by.values()), [s.text for s in by.values() if not s.holds]
    else:
        assert not rs.holds and not by["roll-off"].holds


def test_design_command_exit_status_follows_the_certificate():
    """``qsynth design --cutoff 1e9``: exit 0 exactly when the certificate is accepted, and then
    every statement holds; otherwise exit 1 and NOT accepted."""
    proc = subprocess.run([sys.executable, "-m", "qsynth.app.cli", "design", "--cutoff", "1e9", "--json"],
                          capture_output=True, text=True, timeout=600, check=False)
    doc = json.loads(proc.stdout)
    cert = doc["certificate"]
    assert (proc.returncode == 0) == cert["accepted"]
    if cert["accepted"]:
        assert all(s["holds"] for s in cert["statements"])
    else:
        assert proc.returncode == 1 and cert["reasons"]


def test_the_default_design_problem_of_the_command_line_is_the_deployable_one():
    from qsynth.app.options import options_from_args
    from qsynth.app.parser import build_parser

    opts = options_from_args(build_parser().parse_args(["design", "--method", "convex"]))
    assert opts.objective == "input-disturbance" and opts.dc_mode == "observer" and opts.settle == "pid"
    assert opts.noise_factor == 2.0
    paper = options_from_args(build_parser().parse_args(["design"]))
    assert paper.method == "paper" and paper.dc_mode == "auto" and paper.settle == "pid"


def _lti_settling(f, Q, horizon: float = 8.0) -> tuple[float, float]:
    """(time to stay within 2 % of the peak [s], peak) of the step input-disturbance response
    N (Y − N Q) U⁻¹ of the nominal loop, by python-control's step response."""
    from qsynth.synth.loop_maps import disturbance_sensitivity

    G = ct.minreal(disturbance_sensitivity(f, Q), tol=1e-9, verbose=False)
    t, y = ct.step_response(G, np.arange(0.0, horizon, TS))
    y = np.ravel(y)
    peak = float(np.max(np.abs(y)))
    return float(t[np.nonzero(np.abs(y) > 0.02 * peak)[0][-1]]), peak


def test_slow_mode_takes_the_loops_slowest_pole_out_of_the_disturbance_response(case):
    """``slow_mode``: Q(p) = Q_min(p) at the nominal loop's slowest pole p, which every Q keeps;
    its residue in N (Y − N Q) U⁻¹ is N(p)² (Q_min(p) − Q(p)) Res U⁻¹(p). Checked by routes of
    our own: the loop's poles from U⁻¹'s eigenvalues, Q and Y/N evaluated by python-control at p,
    the step response's settling. Without the condition the design keeps a few % of that mode
    and settles later; with it the response settles sooner and every statement still holds."""
    plant, f, problem = case
    free = qs.synthesize(problem, "convex", order=16)
    slow = qs.synthesize(problem, "convex", order=16, slow_mode=True)
    assert free.accepted and slow.accepted, slow.message
    poles = np.linalg.eigvals(ct.ss(ct.minreal(ct.ss(f.Uinv), tol=1e-9, verbose=False)).A)
    p = poles[np.argmax(np.abs(poles))]  # on the unit circle: the slowest pole is the largest |z|
    assert slow.steps.slow_mode_tau == pytest.approx(-TS / np.log(abs(p)), rel=1e-9)
    qmin = complex(f.Y(p)) / complex(f.N(p))
    gap = lambda d: abs(1 - complex(d.Q(p)) / qmin)  # noqa: E731
    assert gap(slow) == pytest.approx(slow.steps.slow_mode_residual, rel=1e-6, abs=1e-12)
    assert gap(slow) <= 0.1 * gap(free)
    t_free, _ = _lti_settling(f, free.Q)
    t_slow, _ = _lti_settling(f, slow.Q)
    assert t_slow < t_free - 0.5, (t_slow, t_free)
    assert all(s.holds for s in slow.certificate.statements)
    assert free.steps.slow_mode_tau is None and free.steps.slow_mode_residual is None


def test_slow_mode_that_the_basis_cannot_meet_is_infeasible_and_says_so(case):
    plant, f, problem = case
    d = qs.synthesize(problem, "convex", order=8, slow_mode=True)
    assert d.status == "infeasible" and not d.accepted
    assert "slow-mode condition" in d.message


def test_fixed_order_slow_mode_meets_the_condition_by_our_own_evaluation_and_settles_sooner(case, designs):
    """``slow_mode`` on the fixed-order NLP: Q(p) = Q_min(p) at the loop's slowest pole (two
    equality rows through Q evaluated at p's prototype point; refinement's last scaling runs along
    a line that keeps it). Checked as for the convex method: p from U⁻¹'s eigenvalues, Q and Y/N
    by python-control at p, the step response's settling against the same order without it, and
    every statement of the certificate."""
    plant, f, problem = case
    free = _design(case, designs, "fixed-order", {"order": 2})
    slow = _design(case, designs, "fixed-order", {"order": 2, "slow_mode": True})
    assert free.accepted and slow.accepted, slow.message
    poles = np.linalg.eigvals(ct.ss(ct.minreal(ct.ss(f.Uinv), tol=1e-9, verbose=False)).A)
    p = poles[np.argmax(np.abs(poles))]
    assert slow.steps.slow_mode_tau == pytest.approx(-TS / np.log(abs(p)), rel=1e-9)
    qmin = complex(f.Y(p)) / complex(f.N(p))
    gap = abs(1 - complex(slow.Q(p)) / qmin)
    assert gap == pytest.approx(slow.steps.slow_mode_residual, rel=1e-6, abs=1e-12)
    assert gap <= 1e-8
    t_free, _ = _lti_settling(f, free.Q)
    t_slow, _ = _lti_settling(f, slow.Q)
    assert t_slow < t_free - 0.2, (t_slow, t_free)
    assert all(s.holds for s in slow.certificate.statements)
    assert free.steps.slow_mode_residual is None
