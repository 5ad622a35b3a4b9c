"""Fixed-order synthesizer (CasADi + IPOPT)."""

from __future__ import annotations

import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qsynth as qs
from qsynth.core.lti import freqresp, is_stable
from qsynth.synth.convex import synthesize_convex
from qsynth.synth.convex import SOLVE_TIGHTEN as convex_tighten
from qsynth.synth.fixed_order import MAX_ORDER, MIN_DAMPING, FixedOrderNLP, synthesize_fixed_order
from qsynth.synth.fixed_order import START_MARGIN
from qsynth.core.forked import WORKERS_ENV
from qsynth.synth.refine import guard_frequencies
from qsynth.jobs.suite import known_optimum_problem
from qsynth.jobs.suite import reference_problem as _new_reference_problem

#: Agreement of the CasADi (Re, Im) evaluation with the state-space Q (floating point).
NUM_TOL = 1e-8
#: The known optimum: the solvers' own tolerances (Clarabel and IPOPT at 1e-8 on a squared,
#: O(1) objective) leave ~1e-8 relative on J; 1e-6 is the issue's requirement.
KNOWN_OPT_TOL = 1e-6
#: The Design's Q is the minimal realization (SLICOT, tol 1e-9) of the candidate the synthesizer
#: chose; its response moves by ~1e-10 relative (measured 4e-11), so comparisons of a Design's
#: objective with a candidate's allow 1e-9.
REALIZATION_TOL = 1e-9
#: Same objective across BLAS thread counts (the issue's requirement).
DETERMINISM_TOL = 1e-6


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3)
    return qs.DesignProblem(f, R, omega=qs.log_grid(1e-2, 1e4, 200))


_REFERENCE: dict = {}


def reference_problem(name: str):
    """One reference problem per name for the module: the fixed-order designs it memoizes (each
    order's ladder of lower orders) serve every test that designs on it."""
    if name not in _REFERENCE:
        _REFERENCE[name] = _new_reference_problem(name)
    return _REFERENCE[name]


@pytest.fixture(scope="module")
def nlp3(case1):
    return FixedOrderNLP(case1, 3, n_slots=2)


def _section_poles(sec) -> np.ndarray:
    """Roots of one cascade section, the smaller of a real pair as a₀/(larger root) (no
    cancellation when a₀ ≪ a₁²)."""
    if sec.a0 is None:
        return np.array([-sec.a1], complex)
    disc = sec.a1 ** 2 - 4 * sec.a0
    if disc < 0:
        return np.array([-sec.a1 / 2 + 0.5j * np.sqrt(-disc), -sec.a1 / 2 - 0.5j * np.sqrt(-disc)])
    fast = (sec.a1 + np.sqrt(disc)) / 2
    return np.array([-fast, -sec.a0 / fast], complex)


#: Rounding of exp(log(·)) on the way from the box to the section coefficients (relative).
ROUND_TOL = 1e-12


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3), st.lists(st.floats(-5, 5), min_size=4, max_size=4),
       st.floats(0.0, 1.0))
def test_every_decision_vector_is_a_stable_q(nlp3, logs, num, frac):
    """Poles e^θ and quadratic factors s² + e^α s + e^β: any x in the box is a Hurwitz Q with its
    poles where the parameterization puts them (ω_b = ω_lo/10, ω_t the ceiling): a real pole and
    a complex pair of modulus in [ω_b, ω_t], a real pair in [ω_b²/(2ω_t), 2ω_t] (the box alone;
    the ceiling constraint narrows it); the CasADi (Re, Im) arithmetic equals the state-space
    realization."""
    lo, hi = nlp3.lbx[:3], nlp3.ubx[:3]
    head = lo + (hi - lo) * (np.array(logs) + 3) / 6
    x = np.concatenate([head, num])
    Q = nlp3.q_of(x)
    assert Q.nstates == 3
    bottom, top = nlp3.bottom * (1 - ROUND_TOL), nlp3.top * (1 + ROUND_TOL)
    for sec in nlp3.sections(x):
        p = _section_poles(sec)
        assert np.all(p.real < 0)
        if sec.a0 is None or np.any(p.imag != 0):
            assert np.all((bottom <= np.abs(p)) & (np.abs(p) <= top))
        else:
            assert np.all((bottom**2 / (2 * top) <= np.abs(p)) & (np.abs(p) <= 2 * top))
    w = np.logspace(-2, 5, 40)
    qr, qi = nlp3._q_expr(ca.DM(x), ca.DM(w))
    ref = freqresp(Q, w)
    got = np.array(qr).ravel() + 1j * np.array(qi).ravel()
    assert np.max(np.abs(got - ref)) <= NUM_TOL * max(1.0, np.max(np.abs(ref)))


def test_a_real_pair_may_sit_below_the_complex_floor(nlp3):
    """The floor ω_lo/10 holds for complex pairs and the single real pole, not for a real pair:
    at the corner a₁ = 2ω_t, a₀ = ω_b² of the box its slow root is ω_b²/(2ω_t) to rounding."""
    x = np.concatenate([nlp3.ubx[:1], nlp3.lbx[1:3], np.ones(4)])
    slow = np.min(np.abs(_section_poles(nlp3.sections(x)[0])))
    assert slow < nlp3.bottom
    assert abs(slow - nlp3.bottom**2 / (2 * nlp3.top)) <= 1e-6 * slow


def test_no_worse_than_convex_of_same_order(case1):
    dc = synthesize_convex(case1, order=3)
    df = synthesize_fixed_order(case1, order=3, starts=[dc.Q], n_random=1)
    assert df.accepted and df.rs_exact and df.rs_norm <= case1.bound
    assert df.order <= 3 and is_stable(df.Q)
    assert df.objective_grid <= dc.objective_grid


def test_rolloff_structure(case1):
    p = qs.DesignProblem(case1.factors, case1.R, omega=case1.omega, rolloff=True)
    d = synthesize_fixed_order(p, order=2, n_random=1)
    assert d.accepted and abs(d.Q.D[0, 0]) == 0


def test_order_4_reaches_convex_order_16():
    """The aim of issue 3 on the paper-case-1 problem (default grid): order ≤ 4 at least as good
    as convex order 16, with every pole of Q at or below the grid's top (measured 0.0782 vs
    0.0859 on the grid)."""
    prob = reference_problem("paper-case")
    d16 = synthesize_convex(prob, order=16)
    d4 = synthesize_fixed_order(prob, order=4)
    assert d4.accepted and d16.accepted
    assert d4.objective_grid <= d16.objective_grid


def test_monotone_in_order_and_never_worse_than_a_start():
    """Order n is never worse than order n − 1 (the ladder start) nor than any start that
    verifies as given, nor than any polished start's final point; a polish that stopped above
    the best candidate (a converged step) stopped above the result."""
    prob = reference_problem("delay-1.2ms")
    prev = np.inf
    for n in (1, 2, 3):
        d = synthesize_fixed_order(prob, order=n)
        assert d.accepted and d.order <= n
        assert d.objective_grid <= prev * (1 + REALIZATION_TOL)
        prev = d.objective_grid
        as_given = [r.objective_as_given for r in d.steps.starts if r.verified_as_given]
        finals = [r.objective_final for r in d.steps.starts if r.objective_final is not None]
        assert d.objective_grid <= min(as_given + finals) * (1 + REALIZATION_TOL)
        for r in d.steps.starts:
            if r.objective_stopped is not None:
                assert r.objective_final is None and "stopped" in r.failure
                assert r.objective_stopped > d.objective_grid
        if n > 1:
            assert d.steps.lower_orders and d.steps.lower_orders[-1] >= d.objective_grid * (1 - REALIZATION_TOL)


def test_poles_stay_below_the_band_top_and_damped():
    """No pole of Q above the grid's top, none below its start/10, no complex pair with
    ζ < MIN_DAMPING, on problems whose optimum pushes poles against the ceiling."""
    for name in ("paper-case", "delay-1.2ms"):
        prob = reference_problem(name)
        for n in (2, 4):
            d = synthesize_fixed_order(prob, order=n)
            p = np.linalg.eigvals(d.Q.A)
            top = prob.omega[-1]
            assert np.all(np.abs(p) <= top * (1 + 1e-6)), (name, n, p)
            assert np.all(np.abs(p) >= prob.omega[0] / 10 * (1 - 1e-6))
            cplx = p[np.abs(p.imag) > 1e-6 * np.abs(p)]
            assert np.all(-cplx.real / np.abs(cplx) >= MIN_DAMPING * (1 - 1e-6)), (name, n, p)


def test_head_of_poles_projects_into_the_feasible_pole_set(nlp3):
    """Any start poles (too fast, too slow, undamped) are moved strictly inside the set the NLP
    allows, and the Q built from that head has its poles there."""
    poles = np.array([-1e7, -3e5 + 2e6j, -3e5 - 2e6j])
    x = np.concatenate([nlp3.head_of_poles(poles), np.ones(nlp3.nx - nlp3.n_log)])
    p = np.linalg.eigvals(nlp3.q_of(x).A)
    assert np.all(np.abs(p) <= nlp3.top * (1 + 1e-9))
    cplx = p[np.abs(p.imag) > 1e-9 * np.abs(p)]
    assert np.all(-cplx.real / np.abs(cplx) >= MIN_DAMPING)


def test_known_optimum_in_closed_form():
    """Y N⁻¹ ≡ c, R ≡ r: the optimum is the constant Q* = bound/r (suite module docstring). The
    convex program works at bound·(1 − SOLVE_TIGHTEN), so that is the closed form it must reach."""
    ko = known_optimum_problem()
    _, b = ko.problem.objective_terms()
    d = synthesize_convex(ko.problem, order=4)
    rho = ko.problem.bound * (1 - convex_tighten)
    j_star = (2.0 - rho) * np.sqrt(np.sum(np.abs(b) ** 2))
    assert d.accepted
    assert abs(d.objective_grid - j_star) <= KNOWN_OPT_TOL * j_star, (d.objective_grid, j_star)
    # Q itself is pinned only where the objective weighs it (|b_k| ~ ω at low frequency, so
    # Q(j0.01) is free within the constraint): compare it with Q* where |b| is within 10 % of its peak
    _, b = ko.problem.objective_terms()
    # — and only to first order: J within 1e-6 of J* pins the weighted mean of |Q − Q*| to
    # about √(2·1e-6)·(c − ρ) ≈ 1.5e-3, so pointwise 1 % is the consistent check.
    heavy = np.abs(b) >= 0.1 * np.abs(b).max()
    assert np.max(np.abs(freqresp(d.Q, ko.problem.omega[heavy]) - rho)) <= 1e-2 * rho


def test_known_optimum_fixed_order_is_feasible_and_close():
    """The fixed-order synthesizer on the same problem: here |Q| = bound at every frequency at
    once (the constraint is active on the whole axis, so IPOPT's constraint qualification
    fails) and it keeps its best feasible start, which lies within START_MARGIN of the bound:
    J ≤ J*·(1 + START_MARGIN·ρ/(c − ρ)) by the closed form, and never below J*."""
    ko = known_optimum_problem()
    d = synthesize_fixed_order(ko.problem, order=2)
    rho = ko.problem.bound
    assert d.accepted and d.rs_norm <= rho
    assert d.objective_grid >= ko.objective_grid * (1 - 1e-12)
    assert d.objective_grid <= ko.objective_grid * (1 + START_MARGIN * rho / (2.0 - rho))


@pytest.mark.slow  # two fresh interpreters, end to end; .ci/run also reruns this module at 1 and 2 threads
def test_deterministic_across_blas_threads():
    """The same problem gives the same objective to 1e-6 relative with 1 and 2 BLAS threads,
    each in a fresh process, and on two workers."""
    code = ("from qsynth.jobs.suite import reference_problem;"
            "from qsynth.synth.fixed_order import synthesize_fixed_order;"
            "d = synthesize_fixed_order(reference_problem('paper-case2'), order=2);"
            "print(repr(d.objective_grid))")
    vals = []
    # in one process at 1 and 2 threads, and on two forked workers (one thread each)
    for threads, workers in (("1", "1"), ("2", "1"), ("2", "2")):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads, WORKERS_ENV: workers}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        vals.append(float(out.stdout.strip().splitlines()[-1]))
    assert max(abs(v - vals[0]) for v in vals) <= DETERMINISM_TOL * abs(vals[0]), vals


@pytest.mark.parametrize("kw", [{"order": 0}, {"order": 1.5}, {"order": MAX_ORDER + 1}, {"n_random": -1}, {"max_refinements": -1}])
def test_bad_options_raise(case1, kw):
    with pytest.raises(qs.DesignError):
        synthesize_fixed_order(case1, **kw)


def test_guard_frequencies_only_for_rational_R(case1):
    g = guard_frequencies(case1)
    assert g.size > 0 and g.max() > case1.omega[-1] and g.min() < case1.omega[0]


class _AllAtOnce:
    """Workers that run every task queued ahead at once (each polish queued ahead told only what
    its order's other starts found), start every task of a batch before any finishes (each polish
    told only what the screening found) and hand the results back last first: the schedule most
    unlike one worker's, run in this process."""

    workers = 3
    board = None

    def __init__(self, workers=None, board=0):
        self.done = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def ahead(self, key, task, then=None, priority=0.0):
        self.done[key] = task.local()
        if then is not None:
            then(self.done[key])

    def run(self, count, task_for, on_result=None):
        tasks = [task_for(k) for k in range(count)]
        values = [self.done.pop(t.ahead) if t.ahead in self.done else t.local() for t in tasks]
        for k in reversed(range(count)):
            on_result(k, values[k])
        return values


def _same_designs(a, b) -> None:
    assert a.objective_grid == b.objective_grid and a.status == b.status
    for x, y in zip((a.Q.A, a.Q.B, a.Q.C, a.Q.D), (b.Q.A, b.Q.B, b.Q.C, b.Q.D)):
        assert np.array_equal(x, y)
    assert repr(a.steps) == repr(b.steps)  # every record, floats to the last digit


def test_any_schedule_of_workers_gives_the_one_worker_design(monkeypatch):
    """Polishes that ran with less knowledge of the others (and so did not stop) are replayed as
    one worker would have run them: the same Q, status and records, stops included."""
    import pickle

    import qsynth.synth.fixed_order_runs as runs

    problem = reference_problem("paper-case")
    one = synthesize_fixed_order(pickle.loads(pickle.dumps(problem)), order=4)
    monkeypatch.setattr(runs, "ForkedWorkers", _AllAtOnce)
    taken = []
    run = _AllAtOnce.run

    def counted(self, count, task_for, on_result=None):  # the tasks that took a result queued ahead
        taken.extend(k for k in range(count) if task_for(k).ahead in self.done)
        return run(self, count, task_for, on_result)

    monkeypatch.setattr(_AllAtOnce, "run", counted)
    scrambled = synthesize_fixed_order(pickle.loads(pickle.dumps(problem)), order=4)
    assert any(r.objective_stopped is not None for r in one.steps.starts)  # a stop to replay
    assert taken  # screenings and polishes queued ahead were used
    _same_designs(one, scrambled)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers are forked on Linux only")
def test_forked_workers_give_the_one_worker_design(monkeypatch):
    """Two forked workers and one process: the same design, number for number."""
    import pickle

    problem = reference_problem("paper-case")
    monkeypatch.setenv(WORKERS_ENV, "1")
    one = synthesize_fixed_order(pickle.loads(pickle.dumps(problem)), order=3)
    monkeypatch.setenv(WORKERS_ENV, "2")
    two = synthesize_fixed_order(pickle.loads(pickle.dumps(problem)), order=3)
    _same_designs(one, two)


def _dies_once(*args):
    """A worker's polish that kills its worker the first time (a crash in native code, out of memory)."""
    import signal

    import qsynth.synth.fixed_order_runs as runs

    flag = os.environ["QSYNTH_TEST_DIE_FLAG"]
    if not os.path.exists(flag):
        open(flag, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    return runs._remote_polish_kept(*args)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers are forked on Linux only")
def test_a_worker_that_dies_mid_design_leaves_the_one_worker_design(monkeypatch, tmp_path):
    """A worker killed during a polish breaks the workers: every task that was running or queued
    ahead on them runs again in the designing process, and the design is the same."""
    import pickle

    import qsynth.synth.fixed_order_runs as runs

    problem = reference_problem("paper-case")
    monkeypatch.setenv(WORKERS_ENV, "1")
    one = synthesize_fixed_order(pickle.loads(pickle.dumps(problem)), order=4)
    flag = tmp_path / "died"
    monkeypatch.setenv("QSYNTH_TEST_DIE_FLAG", str(flag))
    monkeypatch.setattr(runs, "_remote_polish_kept", runs._remote_polish, raising=False)
    monkeypatch.setattr(runs, "_remote_polish", _dies_once)
    monkeypatch.setenv(WORKERS_ENV, "2")
    two = synthesize_fixed_order(pickle.loads(pickle.dumps(problem)), order=4)
    assert flag.exists()  # a worker did die
    _same_designs(one, two)


def test_a_design_runs_its_blas_at_one_thread_and_restores_it(monkeypatch):
    """Inside a design every BLAS runs one thread (its result does not depend on the thread
    settings); after it, the caller's settings are back."""
    from threadpoolctl import threadpool_info

    import qsynth.synth.fixed_order_runs as runs

    seen = []
    screen = runs.screen

    def spy(*args, **kwargs):
        seen.append({i["filepath"]: i["num_threads"] for i in threadpool_info()})
        return screen(*args, **kwargs)

    import qsynth.synth.fixed_order as fo
    from threadpoolctl import threadpool_limits

    monkeypatch.setattr(fo, "screen", spy)
    monkeypatch.setenv(WORKERS_ENV, "1")  # in this process (workers are pinned by core.forked too)
    with threadpool_limits(2):  # the caller's setting (two threads where the library allows them)
        before = {i["filepath"]: i["num_threads"] for i in threadpool_info()}
        synthesize_fixed_order(reference_problem("paper-case"), order=1, ladder=False)
        after = {i["filepath"]: i["num_threads"] for i in threadpool_info()}
    assert seen and all(set(s.values()) == {1} for s in seen)
    assert after == before
