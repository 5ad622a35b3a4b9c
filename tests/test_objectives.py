"""Objectives (output, input-disturbance, sum), integral action (the DC condition on Q), the
noise bound on the controller's high-frequency gain, and the preconditions on R, Padé orders
and identified fits."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.app.cli import main
from qsynth.core.errors import DataError, DesignError, UnstableError
from qsynth.core.limits import FIT_ERROR_MAX, PADE_MAX
from qsynth.factors.loop import closed_loop
from qsynth.core.lti import freqresp, h2_norm, log_grid
from qsynth.core.defaults import DEFAULT_TS
from qsynth.synth.status import Status
from qsynth.core.defaults import DEFAULT_NOISE_FACTOR, NOISE_CORNER_FRACTION
from qsynth.synth.loop_maps import disturbance_sensitivity, noise_gain

#: Floating-point identities (combining rows, the same norm two ways): rounding only.
NUM_TOL = 1e-10
#: The issue's requirement on the constant-disturbance gain |P S(0)| with integral action.
DC_GAIN_TOL = 1e-9
#: Relative slack of "each objective's optimum is best on its own objective": the convex
#: program stops at ~1e-8 relative accuracy and works at bound·(1 − 1e-6).
OPT_TOL = 1e-5
#: Gridded against exact H2 on a wide dense grid (1e-4 … 1e6 rad/s, 4000 points): the
#: trapezoid rule and the two tails outside the grid, measured below 1e-4.
QUADRATURE_TOL = 1e-3

HALF_NYQUIST = 0.5 * np.pi / DEFAULT_TS


def _setup(plant, gains, inertia=1.6, damping=1.2, delay=0.6e-3, pade=3):
    f = qs.factorize(plant, gains, tau=qs.presets.TAU)
    pert = qs.perturbed_plant(plant, inertia, damping, delay)
    return f, qs.deviation(f, pert, pade_order=pade), pert.rational(pade)


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    return _setup(plant, gains)


#: The two integrating PIDs of the issue: the paper's PID baseline, and an axis of its own.
KI_CASES = {
    "paper-pid-baseline": qs.presets.paper_pid_baseline,
    "axis-J0.05-B0.2": lambda: (qs.JointPlant(1.0, 0.05, 0.2), qs.PIDGains(Kp=2.0, Ki=1.0, Kv=0.3, tau_d=1e-3)),
}


@pytest.fixture(scope="module", params=sorted(KI_CASES))
def ki_case(request):
    plant, gains = KI_CASES[request.param]()
    return _setup(plant, gains)


_PROBLEMS: dict = {}


def _problem(f, R, **kw) -> qs.DesignProblem:
    """One DesignProblem per (factors, R, options) for the module: the fixed-order designs it
    memoizes (order 3's ladder starts from order 2) serve every test that asks for the same one.
    The cache holds f and R, so their ids stay theirs."""
    key = (id(f), id(R), tuple(sorted(kw.items())))
    if key not in _PROBLEMS:
        _PROBLEMS[key] = (f, R, qs.DesignProblem(f, R, **kw))
    return _PROBLEMS[key][2]


def _ps_dc(f, Q) -> float:
    """|P S(0)| = |N(0)(Y(0) − N(0) Q(0))/U(0)| from python-control's DC gains of each factor
    (independent of the state-space evaluation the Design uses)."""
    Qs = ct.ss([], [], [], [[float(Q)]]) if np.isscalar(Q) else ct.ss(Q)
    n0, y0, u0, q0 = (float(np.real(ct.dcgain(g))) for g in (f.N, f.Y, f.U, Qs))
    return abs(n0 * (y0 - n0 * q0) / u0)


# ------------------------------------------------------------------------------ objectives
def test_default_objective_is_the_papers(case1):
    f, R, _ = case1
    p = qs.DesignProblem(f, R)
    Q = ct.ss(ct.tf([0.2], [0.01, 1.0]))
    assert p.objective == "output" and p.objective_name.startswith("output")
    assert abs(p.objective_exact(Q) - h2_norm(p.weight * f.sensitivity(Q))) <= NUM_TOL * p.objective_exact(Q)


@pytest.mark.parametrize("alpha", [0.3, 4.0])
def test_sum_rows_combine_exactly(case1, alpha):
    """One combined row per frequency is exactly the stacked pair of rows (module docstring)."""
    f, R, _ = case1
    out = qs.DesignProblem(f, R, objective="output")
    dis = qs.DesignProblem(f, R, objective="input-disturbance")
    both = qs.DesignProblem(f, R, objective=("sum", alpha))
    for Q in (ct.ss(ct.tf([0.2], [0.01, 1.0])), ct.ss(ct.tf([-1.0, 3.0], [1.0, 30.0]))):
        g2 = out.objective_grid(Q) ** 2 + alpha * dis.objective_grid(Q) ** 2
        assert abs(both.objective_grid(Q) ** 2 - g2) <= NUM_TOL * g2
        e2 = out.objective_exact(Q) ** 2 + alpha * dis.objective_exact(Q) ** 2
        assert abs(both.objective_exact(Q) ** 2 - e2) <= NUM_TOL * e2


def test_disturbance_objective_exact_matches_grid(case1):
    f, R, _ = case1
    p = qs.DesignProblem(f, R, objective="input-disturbance", omega=log_grid(1e-4, 1e6, 4000))
    Q = ct.ss(ct.tf([0.2], [0.01, 1.0]))
    exact = p.objective_exact(Q)
    assert exact == pytest.approx(h2_norm(p.disturbance_weight * disturbance_sensitivity(f, Q)), rel=NUM_TOL)
    assert abs(p.objective_grid(Q) - exact) <= QUADRATURE_TOL * exact


def test_each_objective_is_best_on_its_own(case1):
    """Both designs are verified feasible for ‖RQ‖∞ ≤ bound (and the same |Q| bound) on the same
    basis, so the other's Q is feasible for each gridded program, and each convex optimum is at
    least as good as the other's Q on its own objective. The optimum is the solver's Q before the
    polish scaling of refine.py (``scale`` < 1 removes a violation below 1e-3), so it is compared
    unscaled."""
    from qsynth.synth.refine import scale_q

    f, R, _ = case1
    probs = {o: qs.DesignProblem(f, R, objective=o) for o in ("output", "input-disturbance")}
    designs = {o: qs.synthesize(p, "convex", order=8) for o, p in probs.items()}
    for o, d in designs.items():
        assert d.status == Status.OPTIMAL, d.message
        assert o in d.objective_name
        other = designs["output" if o != "output" else "input-disturbance"]
        optimum = scale_q(d.Q, 1.0 / d.steps.refinement.scale)
        assert probs[o].objective_grid(optimum) <= probs[o].objective_grid(other.Q) * (1 + OPT_TOL)
        assert d.objective_grid >= probs[o].pointwise_bound()
    assert designs["input-disturbance"].disturbance_norm < designs["output"].disturbance_norm
    assert designs["output"].output_norm < designs["input-disturbance"].output_norm


@pytest.mark.parametrize("bad", ["foo", ("sum", -1.0), ("sum", float("nan")), ("mean", 1.0), 3])
def test_bad_objective_is_named(case1, bad):
    f, R, _ = case1
    with pytest.raises(DesignError, match="objective"):
        qs.DesignProblem(f, R, objective=bad)


# ------------------------------------------------------------------------- integral action
def test_dc_mode_follows_the_integrator(case1, ki_case):
    assert qs.DesignProblem(case1[0], case1[1]).dc_mode == "free"
    assert qs.DesignProblem(ki_case[0], ki_case[1]).dc_mode == "zero"
    plant, gains = qs.presets.paper_pid_baseline()
    g = qs.factorize_general(plant.tf, gains.tf)
    assert qs.DesignProblem(g, qs.deviation(g, qs.perturbed_plant(plant, 1.2))).dc_mode == "zero"  # Y(0) ≈ 0


@pytest.mark.parametrize("method,opts", [("paper", {}), ("convex", {"order": 4}), ("convex", {"order": 8}),
                                         ("fixed-order", {"order": 2}), ("fixed-order", {"order": 3})])
@pytest.mark.parametrize("objective", ["output", "input-disturbance"])
def test_integral_action_is_kept(ki_case, method, opts, objective):
    """Ki > 0: every design rejects a constant torque disturbance (|P S(0)| ≤ 1e-9) and the
    loop with the true plant is stable."""
    f, R, true_plant = ki_case
    p = _problem(f, R, objective=objective)
    d = qs.synthesize(p, method, **opts)
    assert d.accepted, d.message
    assert _ps_dc(f, d.Q) <= DC_GAIN_TOL
    assert d.dc_disturbance_gain <= DC_GAIN_TOL and d.dc_mode == "zero"
    assert closed_loop(f, d.Q, true_plant).stable


def test_without_the_condition_the_integral_action_is_lost(ki_case):
    """The check above can fail: with dc="free" the convex Q has Q(0) ≠ 0 (the objective
    cannot see DC), and a constant disturbance leaves a steady error."""
    f, R, _ = ki_case
    d = qs.synthesize(qs.DesignProblem(f, R, dc="free"), "convex", order=8)
    assert d.accepted
    assert _ps_dc(f, d.Q) > 1e-3


@pytest.mark.parametrize("method,opts", [("convex", {"order": 8}), ("fixed-order", {"order": 2})])
def test_observer_gives_integral_action_without_ki(case1, method, opts):
    """Ki = 0 and dc="observer": Q(0) = Q_min(0) = Y(0)/N(0), so P S(0) = 0."""
    f, R, true_plant = case1
    p = qs.DesignProblem(f, R, dc="observer")
    q0 = float(np.real(ct.dcgain(f.Y) / ct.dcgain(f.N)))
    d = qs.synthesize(p, method, **opts)
    assert d.accepted, d.message
    assert abs(d.q_dc - q0) <= DC_GAIN_TOL * abs(q0)
    free = qs.synthesize(qs.DesignProblem(f, R, dc="free"), method, **opts)
    assert _ps_dc(f, d.Q) <= DC_GAIN_TOL * _ps_dc(f, 0.0)
    assert _ps_dc(f, free.Q) > 1e3 * _ps_dc(f, d.Q)
    assert closed_loop(f, d.Q, true_plant).stable


def test_bad_dc_mode_is_named(case1):
    with pytest.raises(DesignError, match="dc = 'keep'"):
        qs.DesignProblem(case1[0], case1[1], dc="keep")


# ----------------------------------------------------------------------------------- noise
def test_noise_gain_of_q0_is_the_pid(case1):
    f, _, _ = case1
    plant, gains = qs.presets.paper_case1()
    w = log_grid(1e-1, 1e5, 50)
    c = np.abs(freqresp(gains.tf, w))
    assert np.max(np.abs(noise_gain(f, 0.0, w) - c) / c) <= NUM_TOL


def test_noise_bound_is_on_by_default(case1):
    f, R, _ = case1
    p = qs.DesignProblem(f, R)
    assert p.noise_factor == DEFAULT_NOISE_FACTOR
    assert p.q_hf_frequency == pytest.approx(NOISE_CORNER_FRACTION * p.omega[-1])
    assert p.q_hf_frequency < HALF_NYQUIST and p.q_hf_bound > 0
    off = qs.DesignProblem(f, R, noise_factor=None)
    assert off.q_hf_bound is None
    with pytest.raises(DesignError, match="noise factor"):
        qs.DesignProblem(f, R, noise_factor=1.0)


def test_noise_rule_implies_the_gain_bound(case1):
    """|Q| ≤ ρ_k(ω) ⇒ |C_Q| ≤ k |C0|: for Q(jω) = ρ_k(ω) e^{jφ} at every phase φ."""
    f, R, _ = case1
    p = qs.DesignProblem(f, R)
    k = 2.0
    w = log_grid(1e2, 1e6, 200)
    rho = p.noise_rho(k, w)
    X, Y, N, D = (freqresp(g, w) for g in (f.X, f.Y, f.N, f.D))
    c0 = np.abs(X / Y)
    for phi in np.linspace(0, 2 * np.pi, 17):
        q = rho * np.exp(1j * phi)
        assert np.all(np.abs((X + D * q) / (Y - N * q)) <= k * c0 * (1 + NUM_TOL))


@pytest.mark.parametrize("method,opts", [("convex", {"order": 8}), ("fixed-order", {"order": 3})])
def test_designs_keep_the_noise_gain(ki_case, method, opts):
    """With the default bound, |u/q| at 0.5 × Nyquist stays within the factor of the PID's;
    without it the convex Q does not (so the check can fail)."""
    f, R, _ = ki_case
    # the default problem (objective "output", test_default_objective_is_the_papers), the module's
    # own copy: its fixed-order design of order 3 is the one test_integral_action_is_kept checks
    p = _problem(f, R, objective="output")
    assert p.objective == qs.DesignProblem(f, R).objective and p.q_hf_bound == qs.DesignProblem(f, R).q_hf_bound
    d = qs.synthesize(p, method, **opts)
    pid = float(noise_gain(f, 0.0, [HALF_NYQUIST])[0])
    assert d.noise_gain_nominal == pytest.approx(pid, rel=NUM_TOL)
    assert d.noise_gain <= DEFAULT_NOISE_FACTOR * pid * (1 + NUM_TOL)
    assert d.noise_gain == pytest.approx(float(noise_gain(f, d.Q, [HALF_NYQUIST])[0]), rel=NUM_TOL)


def test_without_the_noise_bound_the_gain_grows(ki_case):
    f, R, _ = ki_case
    d = qs.synthesize(qs.DesignProblem(f, R, noise_factor=None), "convex", order=8)
    assert d.noise_gain > 10 * d.noise_gain_nominal


# ---------------------------------------------------------------------------- preconditions
def test_unstable_R_is_named():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    with pytest.raises(UnstableError, match="pole at 2"):
        qs.DesignProblem(f, ct.ss(ct.tf([1.0], [1.0, -2.0])))


def test_pade_limit():
    """Refused above PADE_MAX; at PADE_MAX the rational R is still within 1 % of the exact-delay
    R on 1e-2 … 1e4 rad/s (measured 1.5e-3; limits.py)."""
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    pert = qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3)
    with pytest.raises(DataError, match=f"Padé order {PADE_MAX + 1} is above {PADE_MAX}"):
        qs.deviation(f, pert, pade_order=PADE_MAX + 1)
    w = log_grid(1e-2, 1e4, 2000)
    exact = qs.deviation(f, pert, omega=w).values
    R = qs.deviation(f, pert, pade_order=PADE_MAX)
    assert np.max(np.abs(freqresp(R, w) - exact) / np.abs(exact)) < 1e-2


def run(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_cli_pade_50_is_refused(capsys):
    code, out, err = run(["design", "--pade", "50"], capsys)
    assert code == 2 and err.count("\n") == 1 and f"above {PADE_MAX}" in err


def test_cli_design_reports_objective_dc_and_noise(capsys):
    code, out, err = run(["design", "--method", "convex", "--order", "4", "--kp", "0.76", "--kv", "0.18", "--ki", "0.1",
                          "--objective", "input-disturbance", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["objective"] == "input-disturbance" and doc["dc_mode"] == "zero"
    assert doc["dc_disturbance_gain"] <= DC_GAIN_TOL
    assert doc["noise_gain_half_nyquist"] <= DEFAULT_NOISE_FACTOR * doc["noise_gain_half_nyquist_pid"] * (1 + NUM_TOL)
    assert doc["objective_value"] == pytest.approx(doc["disturbance_h2"])
    code, out, err = run(["design", "--noise-factor", "off", "--objective", "sum:2", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["q_hf_bound"] is None and doc["objective"] == "sum:2"
    code, out, err = run(["design"], capsys)
    assert code == 0 and "0.5 × Nyquist" in out and "|P S(0)|" in out
    code, out, err = run(["design", "--objective", "sum:-1"], capsys)
    assert code == 2 and "sum:ALPHA" in err


def _record(tmp_path):
    from qsynth.models.excitation import multisine

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2))
    Ts = 400e-6
    xi = multisine(12500, Ts, (0.5, 300.0), amplitude=0.05, seed=1)
    beta = ct.forced_response(ct.sample_system(R, Ts, method="tustin"), U=xi).outputs
    rec = tmp_path / "rec.csv"
    np.savetxt(rec, np.column_stack([xi, beta]), delimiter=",", header="xi,beta", comments="")
    return rec, xi, beta, Ts


def test_identify_refuses_a_poor_fit(tmp_path, capsys):
    from qsynth.models.deviation_estimate import estimate_deviation
    from qsynth.models.rational_fit import fit_rational

    rec, xi, beta, Ts = _record(tmp_path)
    fd = estimate_deviation(xi, beta, Ts)
    assert fit_rational(fd, 1, min_coherence=0.9).rel_error > FIT_ERROR_MAX  # the case is a poor fit
    assert fit_rational(fd, 4, min_coherence=0.9).rel_error <= FIT_ERROR_MAX
    code, out, err = run(["identify", str(rec), "--out", str(tmp_path), "--fit-order", "1"], capsys)
    assert code == 2 and err.count("\n") == 1 and "relative error" in err and "--accept-fit" in err
    assert not (tmp_path / "R_model.json").exists()
    code, out, err = run(["identify", str(rec), "--out", str(tmp_path), "--fit-order", "1", "--accept-fit"], capsys)
    assert code == 0, err
    assert (tmp_path / "R_model.json").exists() and "--accept-fit" in out
    code, out, err = run(["identify", str(rec), "--out", str(tmp_path / "good"), "--fit-order", "4"], capsys)
    assert code == 0 and "coherent points" in out
