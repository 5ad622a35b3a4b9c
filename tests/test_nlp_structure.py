"""The fixed-order NLP's assembled derivatives and its one row per constraint frequency.

The gradient, the Jacobian and the Hessian of the Lagrangian that IPOPT gets are assembled from
per-frequency derivatives (qsynth.synth.fixed_order_structure); here they are checked against
CasADi's own differentiation of the NLP's f and g, and the constraint rows against the problem's
|RQ|/bound and |Q|/q_hf evaluated independently; the working set of rows IPOPT sees is drawn from
those rows, and a solution must hold on all of them.
"""

import casadi as ca
import numpy as np
import pytest

import qsynth as qs

from qsynth.core.lti import freqresp
import qsynth.synth.fixed_order_nlp as fn
from qsynth.synth.fixed_order_nlp import SOLVE_TIGHTEN, FixedOrderNLP
from qsynth.synth.fixed_order_structure import NLPStructure


def _point(s, rng):
    return np.concatenate([rng.uniform(1, 3, s.n_log), rng.normal(size=s.nx - s.n_log)])


@pytest.mark.parametrize("order, rolloff, has_dc, has_settle, slow", [
    (1, False, False, False, 0), (4, False, True, False, 0), (3, True, False, True, 0), (4, False, True, True, 0),
    (4, False, True, True, 2), (3, True, False, False, 1)])
def test_assembled_derivatives_are_casadis_own(order, rolloff, has_dc, has_settle, slow):
    pairs = [0, 2, -1, 5, 6, -1]  # some objective points share a constraint frequency, some do not
    s = NLPStructure(order, rolloff, 6, 9, {}, has_dc, has_settle, pairs, slow)
    x, p = ca.MX.sym("x", s.nx), ca.MX.sym("p", s.np)
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", s.ng)
    f, g = s.functions(x, p)
    ref = ca.Function("ref", [x, p, lf, lg], [ca.gradient(f, x), ca.jacobian(g, x),
                                              ca.triu(ca.hessian(lf * f + ca.dot(lg, g), x)[0])])
    rng = np.random.default_rng(order + 10 * has_dc + 100 * has_settle)
    for _ in range(3):
        xv, pv = _point(s, rng), rng.uniform(0.5, 2.0, s.np)
        for k, c in enumerate(pairs):  # a pair is one frequency (the constraint grid holds the objective's)
            if c >= 0:
                pv[5 * 6 + c] = pv[k]
        lfv, lgv = float(rng.uniform(0.5, 2)), rng.uniform(0, 1, s.ng)
        gf, jg, hl = (ca.DM(v).full() for v in ref(xv, pv, lfv, lgv))
        f_ref, g_ref = (ca.DM(v).full() for v in s.functions(xv, pv))
        f_ipopt, grad = s.derivatives["grad_f"](xv, pv)
        g_ipopt, jac = s.derivatives["jac_g"](xv, pv)
        # what IPOPT evaluates (compiled where a C compiler is found) is the reference graph's f and g
        # (the same operations in the same order: equal to the last bit on this machine; to rounding asserted)
        for mine, theirs in ((f_ipopt, f_ref), (g_ipopt, g_ref), (s.objective(xv, pv), f_ref)):
            np.testing.assert_allclose(ca.DM(mine).full(), theirs, rtol=1e-13, atol=1e-300)
        hess = s.derivatives["hess_lag"](xv, pv, lfv, lgv)
        for mine, theirs in ((grad, gf), (jac, jg), (hess, hl)):
            mine = ca.DM(mine).full()
            np.testing.assert_allclose(mine, theirs, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(theirs).max()))


@pytest.fixture(scope="module")
def problem(case1, perturbed):
    """Case 1 with R of the shared perturbed plant (Padé 3) on 200 frequencies."""
    _, _, f = case1
    return qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=3), omega=qs.log_grid(1e-2, 1e4, 200))


def test_one_row_per_frequency_is_the_tighter_bound(problem):
    """Every constraint row is max(|RQ|/bound, |Q|/q_hf)² at its frequency: below the noise corner
    |RQ|/bound alone, above it the tighter of the two (the feasible set of both rows), on the grid
    and in the refinement slots."""
    # a noise bound between the smallest and the largest |R|/bound above its corner: each row wins somewhere
    corner = 300.0
    r_over = np.abs(problem.R_response(problem.omega[problem.omega >= corner])) / problem.bound
    pb = qs.DesignProblem(problem.factors, problem.R, omega=problem.omega, q_hf_frequency=corner,
                          q_hf_bound=float(1 / np.median(r_over)))
    nlp = FixedOrderNLP(pb, 3, 16)
    extra = np.geomspace(pb.omega[0], pb.omega[-1], 7) * 1.013
    s = nlp.structure(nlp._extra(extra)[1])
    rng = np.random.default_rng(0)
    head = nlp.head_of_poles([-30.0, -200.0 + 300j, -200.0 - 300j])
    x = np.concatenate([head, rng.normal(size=nlp.nx - nlp.n_log) * 20])
    _, g = s.functions(x, nlp.parameters(extra))
    w = np.concatenate([nlp.wc, extra])
    rows = np.array(g).ravel()[: w.size]
    q = freqresp(nlp.q_of(x), w)
    want = np.abs(pb.R_response(w) * q) / pb.bound
    hf = pb.hf_mask(w)
    noise = np.abs(q) / pb.q_hf_bound
    want[hf] = np.maximum(want[hf], noise[hf])
    np.testing.assert_allclose(np.sqrt(rows) * (1 - SOLVE_TIGHTEN), want, rtol=1e-9, atol=1e-12)
    assert (noise[hf] > want[hf] * (1 - 1e-12)).any() and (noise[hf] < want[hf]).any(), \
        "the points must include some where each bound is the tighter one"


def test_working_set_rows_are_the_structures_rows(problem):
    """The rows the working set picks from (``FixedOrderNLP.rows`` and ``ratios``) are the rows of
    the full structure, sorted in ω: c|Q| is the square root of the structure's row."""
    nlp = FixedOrderNLP(problem, 3, 16)
    extra = np.geomspace(problem.omega[0], problem.omega[-1], 5) * 1.007
    rng = np.random.default_rng(1)
    x = np.concatenate([nlp.head_of_poles([-30.0, -200.0 + 300j, -200.0 - 300j]), rng.normal(size=nlp.nx - nlp.n_log)])
    s = nlp.structure(nlp._extra(extra)[1])
    _, g = s.functions(x, nlp.parameters(extra))
    w_all = np.concatenate([nlp.wc, extra])
    full = np.sqrt(np.array(g).ravel()[: w_all.size])[np.argsort(w_all, kind="stable")]
    w, c = nlp.rows(extra)
    np.testing.assert_array_equal(w, np.sort(w_all))
    np.testing.assert_allclose(nlp.ratios(x, w, c), full, rtol=1e-9, atol=1e-14)
    keep = nlp.working_set(nlp.ratios(x, w, c))
    assert keep[:: fn.ROWS_EVERY].all()


@pytest.mark.parametrize("order", [3, 4])
def test_solution_holds_on_every_row_not_only_the_working_set(order):
    """From a start far inside the constraint the working set is only every 4th frequency; the
    optimum presses |RQ| against the bound between them. The solution must hold on every row (with
    one round, no exchange, it broke omitted rows by up to 0.8 % here at orders 2–4)."""
    from qsynth.jobs.suite import reference_problem
    from qsynth.synth.fixed_order_starts import random_starts, start_poles

    pb = reference_problem("paper-case")
    nlp = FixedOrderNLP(pb, order, 16)
    (_, Q0), = random_starts(pb, order, 1, 1)
    x0 = nlp.start_point(Q0, start_poles(Q0, order, nlp.top, nlp.axis))
    x0[nlp.n_log:] *= 0.05
    w, c = nlp.rows(())
    assert nlp.working_set(nlp.ratios(x0, w, c)).sum() == -(-w.size // fn.ROWS_EVERY)
    x, info = nlp.solve(x0)
    assert info["ok"] and info["success"]
    assert np.max(nlp.ratios(x, w, c)) ** 2 <= 1 + 1e-7


@pytest.mark.parametrize("order, rolloff, settle", [(3, False, None), (4, True, 0.2), (5, False, 0.2)])
def test_slow_mode_rows_are_q_at_the_point_evaluated_by_python_control(problem, order, rolloff, settle):
    """The slow-mode rows are (Q(s_p) − q_p)/|q_p| (Re, Im) with Q the realized system of the
    decision vector evaluated by python-control at the complex point s_p; at s = jω the complex
    sections are the frequency response's; and the start's projection meets Q(s_p) = q_p and the
    DC condition by the same route."""
    s_p, q_p = complex(-4.0, 0.8), complex(0.24, 0.05)
    kw = dict(omega=problem.omega, rolloff=rolloff, settle=settle)
    free = FixedOrderNLP(qs.DesignProblem(problem.factors, problem.R, **kw), order, 16, slow_point=(s_p, q_p))
    pb = qs.DesignProblem(problem.factors, problem.R, dc="observer", **kw)
    nlp = FixedOrderNLP(pb, order, 16, slow_point=(s_p, q_p))
    st = free.structure(0)
    rng = np.random.default_rng(order)
    for _ in range(3):
        x = np.concatenate([rng.uniform(nlp.lbx[: nlp.n_log] + 0.5, nlp.ubx[: nlp.n_log] - 0.5),
                            rng.normal(size=nlp.nx - nlp.n_log)])
        _, g = st.functions(x, free.parameters(()))
        want = (complex(free.q_of(x)(s_p)) - q_p) / abs(q_p)  # no DC condition: q_of is the sections' Q
        np.testing.assert_allclose(np.array(g).ravel()[-2:], [want.real, want.imag], rtol=1e-8, atol=1e-10)
        xs, ps = st._mapped_parts["x"], st._mapped_parts["p"]  # the settling shift σ is a parameter
        for v in np.geomspace(1.0, 1e3, 5):
            cols = ca.Function("cols", [xs, ps], [ca.vertcat(*[c for pair in st.q_basis_at(xs, 0.0, v) for c in pair]),
                                                  ca.vertcat(*[c for pair in st.q_basis(xs, v) for c in pair])])
            at_jw, ref = (np.array(c).ravel() for c in cols(x, free.parameters(())))
            np.testing.assert_allclose(at_jw, ref, rtol=1e-12, atol=1e-14)
        xp = nlp.dc_projected(x)
        Qp = nlp.q_of(xp)
        assert complex(Qp(s_p)) == pytest.approx(q_p, rel=1e-9)
        assert nlp.slow_residual(xp) <= 1e-9
        assert complex(Qp(0.0)).real == pytest.approx(pb.dc_target, rel=1e-9)


@pytest.mark.parametrize("order, settle", [(1, None), (4, None), (3, 0.2)])
def test_objective_on_the_grid_is_the_structures_objective(problem, order, settle):
    """``objective_grid`` evaluates √Σ|a − bQ|² from the sections in numpy (no structure is built
    for it); it is the NLP's own objective (J_s √f), with and without the settling shift."""
    pb = problem if settle is None else qs.DesignProblem(problem.factors, problem.R, omega=problem.omega,
                                                         settle=settle)
    nlp = FixedOrderNLP(pb, order, 16)
    s, p = nlp.structure(0), nlp.parameters(())
    rng = np.random.default_rng(order)
    for _ in range(10):
        x = np.concatenate([rng.uniform(nlp.lbx[: nlp.n_log] + 0.5, nlp.ubx[: nlp.n_log] - 0.5),
                            rng.normal(size=nlp.nx - nlp.n_log)])
        ref = np.sqrt(float(s.objective(x, p))) * nlp.js
        assert nlp.objective_grid(x) == pytest.approx(ref, rel=1e-12)


def test_a_full_solve_keeps_its_iteration_budget_in_runs_of_run_iter(problem, monkeypatch):
    """A solve that cannot converge (tolerances IPOPT cannot reach, no acceptable-level exit) stops
    within MAX_CHUNKS · ITER_CHUNK iterations in all (exactly there when it runs out), in IPOPT runs
    of at most RUN_ITER each."""
    from qsynth.synth.fixed_order_starts import random_starts, start_poles
    from qsynth.synth.fixed_order_structure import ITER_CHUNK

    opts = {"tol": 1e-30, "acceptable_iter": 0, "dual_inf_tol": 1e-30, "constr_viol_tol": 1e-30,
            "compl_inf_tol": 1e-30}
    nlp = FixedOrderNLP(problem, 2, 16, opts)
    (_, Q0), = random_starts(problem, 2, 1, 3)
    x0 = nlp.start_point(Q0, start_poles(Q0, 2, nlp.top, nlp.axis))
    runs = []
    real = type(nlp.structure(0)).solver_for

    def spy(self, max_iter):
        runs.append(int(max_iter))
        return real(self, max_iter)

    monkeypatch.setattr(type(nlp.structure(0)), "solver_for", spy)
    x, info = nlp.solve(x0)
    budget = fn.MAX_CHUNKS * ITER_CHUNK
    # IPOPT may also stop early for a reason of its own (a search direction too small); the budget
    # and the run lengths hold either way, and a solve that ran out used the whole budget
    assert runs and max(runs) <= fn.RUN_ITER and sum(runs) <= budget
    assert info["iterations"] <= budget
    if info["ipopt"] == "Maximum_Iterations_Exceeded":
        assert info["iterations"] == budget == sum(runs)
    x_s, info_s = nlp.solve(x0, screen=True)
    assert info_s["iterations"] <= ITER_CHUNK
    if info_s["ipopt"] == "Maximum_Iterations_Exceeded":
        assert info_s["iterations"] == ITER_CHUNK


def test_a_run_of_given_length_is_the_same_nlp(problem):
    """``solver_for(m)`` builds one IPOPT per run length, once: m = ITER_CHUNK is the screening
    solver itself."""
    from qsynth.synth.fixed_order_structure import ITER_CHUNK

    s = FixedOrderNLP(problem, 2, 16).structure(0)
    assert s.solver_for(ITER_CHUNK) is s.solver
    assert s.solver_for(50) is s.solver_for(50)
    assert s.solver_for(50) is not s.solver


def test_r_response_is_cached_read_only_and_shared_with_refined_problems(problem):
    """R_response answers a grid asked for before from the problem's cache: the same values as
    the model's own response, read-only (a caller cannot change what the next one reads), and a
    problem with refinement frequencies added shares the cache (its R is the same)."""
    w = problem.constraint_omega
    direct = freqresp(problem.R, w)
    first = problem.R_response(w)
    np.testing.assert_array_equal(first, direct)
    assert problem.R_response(np.array(w)) is first
    assert not first.flags.writeable
    with pytest.raises(ValueError):
        first[0] = 0.0
    refined = problem.compiled.with_extra_frequencies([123.4])
    assert refined.R_response(w) is first
    np.testing.assert_array_equal(refined.R_response(np.array([123.4])), freqresp(problem.R, np.array([123.4])))


def test_r_response_cache_is_bounded_and_not_pickled(problem, monkeypatch):
    """The cache keeps at most its byte budget (the newest grid always), and a pickled problem
    carries none of it (a campaign ships problems to its workers)."""
    import pickle

    import qsynth.synth.compiled as cm

    refined = problem.compiled.with_extra_frequencies([7.77])
    refined.R_response(refined.constraint_omega)
    assert pickle.loads(pickle.dumps(refined)).response_cache == {}
    monkeypatch.setattr(cm, "_RESPONSE_CACHE_BYTES", 3 * 16 * 100)
    for k in range(5):
        refined.R_response(np.geomspace(1.0, 100.0, 100) * (1 + k * 1e-3))
    assert sum(v.nbytes for v in refined.response_cache.values()) <= 3 * 16 * 100
    newest = np.geomspace(1.0, 100.0, 100) * (1 + 4e-3)
    assert refined.R_response(newest) is refined.response_cache[newest.tobytes()]


def test_the_best_end_of_its_runs_holds_every_row_and_is_kept(problem, monkeypatch):
    """A full solve reports the best run end (at the iteration limit) that holds every row, and the
    refinement step hands back that point when it is better than the solve's last one (a restarted
    run can leave a good point and end at a worse one): never a point worse than either."""
    from qsynth.synth.fixed_order_runs import _step_solver
    from qsynth.synth.fixed_order_starts import random_starts, start_poles

    opts = {"tol": 1e-30, "acceptable_iter": 0, "dual_inf_tol": 1e-30, "constr_viol_tol": 1e-30,
            "compl_inf_tol": 1e-30}  # no run converges: every run ends at its limit
    monkeypatch.setattr(fn, "RUN_ITER", 25)  # many restarts: runs that end inside every row
    nlp = FixedOrderNLP(problem, 2, 16, opts)
    (_, Q0), = random_starts(problem, 2, 1, 3)
    x0 = nlp.start_point(Q0, start_poles(Q0, 2, nlp.top, nlp.axis))
    x, info = nlp.solve(x0)
    w, c = nlp.rows()
    if info["best"] is not None:  # (on this machine several run ends are inside every row)
        J, xb = info["best"]
        assert np.max(nlp.ratios(xb, w, c)) ** 2 <= 1 + fn.ROWS_VIOLATION and nlp.objective_grid(xb) == J
        last_inside = np.max(nlp.ratios(x, w, c)) ** 2 <= 1 + fn.ROWS_VIOLATION
        if info["ipopt"] == "Maximum_Iterations_Exceeded" and last_inside:
            assert J <= nlp.objective_grid(x)  # the last run end is one of the ends
    else:
        J, xb = nlp.objective_grid(x0), x0  # the strictly feasible start stands in for it
    # the refinement step keeps the better point: a solve whose last point is worse than its best
    worse = np.array(xb, float)
    worse[nlp.n_log:] = 0.0  # Q = 0: inside every row, and worse than the start
    assert nlp.objective_grid(worse) > J
    monkeypatch.setattr(nlp, "solve", lambda x0, extra=(), screen=False: (worse, {**info, "best": (J, xb)}))
    state = {"x": worse, "iterations": 0}  # the step starts at the worse point: only "best" can lead to xb
    Q, step_info = _step_solver(nlp, state)(problem)
    assert np.array_equal(state["x"], xb) and not step_info["success"]
    assert problem.objective_grid(Q) == pytest.approx(J, rel=1e-9)


def test_a_polish_stops_only_at_a_converged_step_above_the_best_candidate(problem, monkeypatch):
    """The refinement step stops its polish (``ok`` False, the objective in ``state["stopped"]``)
    when IPOPT converged to a point above the best verified candidate: refinement only adds rows,
    so the polish cannot end below it. It goes on when the solve ran out of iterations (no optimum
    yet: a later step can still end lower) and when the point is not above the candidate."""
    from qsynth.synth.fixed_order_runs import STOP_TOL, _step_solver
    from qsynth.synth.fixed_order_feasible import feasible_scaled
    from qsynth.synth.fixed_order_starts import random_starts, start_poles

    nlp = FixedOrderNLP(problem, 2, 16)
    (_, Q0), = random_starts(problem, 2, 1, 3)
    x0 = feasible_scaled(nlp, nlp.start_point(Q0, start_poles(Q0, 2, nlp.top, nlp.axis)), problem)
    J = nlp.objective_grid(x0)
    converged = {"ok": True, "success": True, "ipopt": "Solve_Succeeded", "iterations": 7, "best": None}
    ran_out = {**converged, "success": False, "ipopt": "Maximum_Iterations_Exceeded"}

    def step(info, best):
        monkeypatch.setattr(nlp, "solve", lambda x, extra=(), screen=False: (np.array(x0), dict(info)))
        state = {"x": np.array(x0), "iterations": 0}
        _, out = _step_solver(nlp, state, best)(problem)
        return state, out

    state, out = step(converged, J * (1 - 10 * STOP_TOL))  # converged above the candidate: stop
    assert not out["ok"] and out["stopped"] and state["stopped"] == J
    for info, best in ((ran_out, J / 2), (converged, J), (converged, np.inf)):
        state, out = step(info, best)
        assert out["ok"] and "stopped" not in state and np.array_equal(state["x"], x0)

