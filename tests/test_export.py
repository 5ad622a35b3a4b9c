"""C export of the discrete 2-DOF controller (issue 13): the generated C code, compiled with the
system's compiler, against the Python controller.

Figures: ``uv run pytest tests/test_export.py -s -k figures`` prints the measured errors.
"""

import json
import os
import re
import shutil
import subprocess

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.controller.twodof import BLOCK_ORDER
from qsynth.codegen.c_export import export_c
from qsynth.codegen.driver import compile_command, run_driver
from qsynth.codegen.vectors import make_test_vectors
from qsynth.controller.coefficients import coefficient_layout, coefficient_vector, parametric_step, write_coefficients
from qsynth.core.errors import ExportError

#: Samples compared (issue 13): 1e5 = 40 s at 400 µs.
N_SAMPLES = 100_000
#: Double: the C code evaluates the same expression graph as CasADi/numpy with another operation
#: order; rounding differences of ~1e-16 relative, accumulated through the controller's slowest
#: mode (the observer's integrator) over 1e5 samples, stay far below this (issue 13's spec).
F64_ABS_TOL = 1e-9
#: Float: relative to the signal's largest magnitude over the record (max |y_python|), not
#: pointwise (a pointwise relative error is unbounded at every zero crossing) and not to the RMS
#: (β carries a DC part from the load; the max is the scale an engineer reads a plot against).
#: float32 resolves 2⁻²⁴ ≈ 6e-8 of a value; 1e-4 allows the coefficient rounding to be amplified
#: ~1600× by the slow modes (issue 13's spec).
F32_REL_TOL = 1e-4
#: Where ξ's and β's float32 error came from, and why the step is the lumped realization: with
#: Q(0) = Y(0)/N(0) the observer's integral action is a pole at z = 1 formed by the loop
#: β → Q → ξ → Y⁻¹ → u → N → β, so in the block-structured step every float32 rounding in that loop
#: was summed (ξ 3.8e-4, β 8.2e-4 on these vectors; ``benchmarks/float32_budget.py``). The step
#: now runs the lumped controller with that pole its own state and the other states in
#: Gramian-balanced coordinates, F = A − I stored, and the float32 variant keeps the state and its
#: accumulation in double (``benchmarks/float32_designs.py``: four designs, three seeds; README).
@pytest.fixture(scope="module")
def cc():
    path = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not path:
        pytest.skip("no C compiler found ('cc', 'gcc', 'clang' not on PATH and $CC unset): cannot build the export")
    return path


@pytest.fixture(scope="module")
def designs(case1, perturbed):
    """Two paper-algorithm designs of case 1 with the same block orders (corners 100 and 50 rad/s)."""
    _, _, f = case1
    R = qs.deviation(f, perturbed, pade_order=3)
    problem = qs.DesignProblem(f, R, noise_factor=None)  # the paper's problem: Q(1) = Q_min(1), an integrator
    d_a = qs.synthesize(problem, method="paper", cutoff=100.0)
    d_b = qs.synthesize(problem, method="paper", cutoff=50.0)
    a = qs.TwoDOFController.from_factors(f, d_a.Q)
    b = qs.TwoDOFController.from_factors(f, d_b.Q)
    assert d_a.accepted and d_b.accepted
    assert {k: a.blocks[k].n for k in BLOCK_ORDER} == {k: b.blocks[k].n for k in BLOCK_ORDER}
    return (a, d_a), (b, d_b)


@pytest.fixture(scope="module")
def exported(designs, tmp_path_factory):
    (ctrl, design), _ = designs
    out = tmp_path_factory.mktemp("export")
    res = export_c(ctrl, out / "code", design=design, description="paper case 1, R from J×1.6, B×1.2, 0.6 ms",
                   n_vectors=N_SAMPLES)
    return res


def _build(cc, res, f32: bool):
    exe = res.directory.parent / ("driver32" if f32 else "driver64")
    cmd = compile_command(res, exe, f32=f32, cc=cc)
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return exe, p.stderr


@pytest.fixture(scope="module")
def drivers(cc, exported):
    return {f32: _build(cc, exported, f32) for f32 in (False, True)}


def _c_outputs(exe, vectors, tmp_path, *args):
    out = tmp_path / f"out_{exe.name}.csv"
    report = run_driver(exe, vectors, "-o", out, *args)
    y = np.loadtxt(out, delimiter=",", skiprows=1)
    return report, y[:, 1:]


def _reference(vectors):
    d = np.loadtxt(vectors, delimiter=",", skiprows=1)
    return d[:, 3:6]


def _errors(y, ref):
    abs_err = np.max(np.abs(y - ref), axis=0)
    return abs_err, abs_err / np.max(np.abs(ref), axis=0)


# -- the comparison ----------------------------------------------------------------------------------
def test_vectors_come_from_the_python_controller(designs, exported):
    """The CSV is controller.step on its (r, q): rerun the Python controller on the CSV's inputs."""
    (ctrl, _), _ = designs
    d = np.loadtxt(exported.vectors, delimiter=",", skiprows=1, max_rows=3000)
    x = ctrl.initial_state()
    worst = 0.0
    for row in d:
        x, u, xi, beta = ctrl.step(x, row[1], row[2])
        worst = max(worst, float(np.max(np.abs(np.array([u, xi, beta]) - row[3:6]))))
    assert worst == 0.0  # same code, same inputs (written with 17 digits): bit for bit
    assert d.shape[1] == 6 and np.loadtxt(exported.vectors, delimiter=",", skiprows=1).shape[0] == N_SAMPLES


def test_float64_matches_python(drivers, exported, tmp_path):
    exe, _ = drivers[False]
    report, y = _c_outputs(exe, exported.vectors, tmp_path)
    ref = _reference(exported.vectors)
    assert report["samples"] == N_SAMPLES == y.shape[0]
    abs_err, _ = _errors(y, ref)
    assert np.all(abs_err <= F64_ABS_TOL), dict(zip(("u", "xi", "beta"), abs_err))
    for j, k in enumerate(("u", "xi", "beta")):  # the driver's own report agrees
        assert report[k]["max_abs_err"] == pytest.approx(abs_err[j], rel=1e-5, abs=1e-300)


def test_float32_command_within_spec(drivers, exported, tmp_path):
    exe, _ = drivers[True]
    _, y = _c_outputs(exe, exported.vectors, tmp_path)
    _, rel = _errors(y, _reference(exported.vectors))
    assert rel[0] <= F32_REL_TOL, f"u: {rel[0]:.3g}"


def test_float32_internal_signals_within_spec(drivers, exported, tmp_path):
    exe, _ = drivers[True]
    _, y = _c_outputs(exe, exported.vectors, tmp_path)
    _, rel = _errors(y, _reference(exported.vectors))
    assert np.all(rel[1:] <= F32_REL_TOL), f"xi {rel[1]:.3g}, beta {rel[2]:.3g}"


def test_figures(drivers, exported, tmp_path):
    """Print the comparison figures (run with -s)."""
    ref = _reference(exported.vectors)
    lines = []
    for f32 in (False, True):
        _, y = _c_outputs(drivers[f32][0], exported.vectors, tmp_path)
        abs_err, rel = _errors(y, ref)
        lines.append(f"{'float32' if f32 else 'float64'} over {y.shape[0]} samples: " + ", ".join(
            f"{k} max abs {a:.3e} (rel. to max {r:.3e})" for k, a, r in zip(("u", "xi", "beta"), abs_err, rel)))
    print("\n" + "\n".join(lines))
    assert len(lines) == 2


def test_reentrant(drivers, exported):
    """Two states stepped interleaved give bit-for-bit the outputs of two separate runs."""
    for f32 in (False, True):
        report = run_driver(drivers[f32][0], exported.vectors, "-i")
        assert report["interleaved_max_diff"] == 0.0


def test_retuning_at_run_time(designs, exported, drivers, tmp_path):
    """The driver built for design A runs design B from a coefficient file: no recompilation."""
    (a, _), (b, _) = designs
    vec = make_test_vectors(b, 20_000, seed=1)
    path = tmp_path / "b_vectors.csv"
    np.savetxt(path, np.column_stack([np.arange(20_000), vec["r"], vec["q"], vec["u"], vec["xi"], vec["beta"]]),
               delimiter=",", header="k,r,q,u,xi,beta", comments="", fmt=["%d"] + ["%.17g"] * 5)
    ref = _reference(path)
    for f32, real in ((False, "double"), (True, "float")):
        coeffs = write_coefficients(tmp_path / f"b_{real}.txt", b, like=a, real=real)
        _, y = _c_outputs(drivers[f32][0], path, tmp_path, "-p", coeffs)
        abs_err, rel = _errors(y, ref)
        _, y_default = _c_outputs(drivers[f32][0], path, tmp_path)
        _, rel_default = _errors(y_default, ref)
        if f32:
            assert rel[0] <= F32_REL_TOL
        else:
            assert np.all(abs_err <= F64_ABS_TOL)
        assert rel_default[0] > 100 * max(rel[0], F32_REL_TOL if f32 else 0.0)  # A's coefficients do not fit B


def test_incompatible_coefficients_refused(designs, case1):
    (a, _), _ = designs
    _, _, f = case1
    other = qs.TwoDOFController.from_factors(f, ct.tf([0.25], [0.01, 1]))  # Q of order 1
    with pytest.raises(ExportError, match="does not fit the exported layout"):
        coefficient_vector(other, like=a)


# -- the sources ---------------------------------------------------------------------------------------
def _controller_sources(res):
    return [p for p in res.files if p.suffix in (".c", ".h") and p.name != "test_driver.c"]


def test_sources_are_freestanding(exported):
    srcs = _controller_sources(exported)
    assert len(srcs) == 8
    own = {p.name for p in srcs}
    for p in srcs:
        text = p.read_text()
        for inc in re.findall(r'#\s*include\s*[<"]([^>"]+)[>"]', text):
            assert inc == "math.h" or inc in own, f"{p.name} includes {inc}"
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        for word in ("malloc", "calloc", "realloc", "free", "printf", "fprintf", "puts", "FILE", "exit"):
            assert not re.search(rf"\b{word}\b", code), f"{p.name} uses {word}"
        for line in code.splitlines():  # file-scope or function-scope static data must be const
            s = line.strip()
            if s.startswith("static ") and "(" not in s.split("=")[0]:
                assert s.startswith("static const"), f"{p.name}: mutable static data: {s}"


def test_compiles_cleanly(cc, drivers):
    """-std=c99 -Wall -Wextra -pedantic: the only warnings are CasADi's unused parameters."""
    for f32 in (False, True):
        stderr = drivers[f32][1]
        warnings = [ln for ln in stderr.splitlines() if "warning:" in ln]
        for w in warnings:
            assert "_casadi.c" in w and "-Wunused-parameter" in w, w


def test_objects_need_no_library(cc, exported, tmp_path):
    """The compiled controller calls nothing outside itself (no libc, not even libm for this graph)."""
    nm = shutil.which("nm")
    if not nm:
        pytest.skip("'nm' not found: cannot list the objects' undefined symbols")
    for nmx in (exported.name, exported.name + "_f32"):
        objs = []
        for src in (f"{nmx}.c", f"{nmx}_casadi.c"):
            o = tmp_path / (src + ".o")
            subprocess.run([cc, "-std=c99", "-O2", "-c", str(exported.directory / src), "-o", str(o)], check=True)
            objs.append(str(o))
        und = subprocess.run([nm, "-u", *objs], capture_output=True, text=True, check=True).stdout.split()
        und = {s for s in und if not s.endswith(":") and s not in ("U",) and not s.endswith(".o")}
        own = {f"{nmx}_casadi_step"}
        assert und <= own, und


def test_header_names_design(exported, designs):
    (ctrl, design), _ = designs
    h = (exported.directory / f"{exported.name}.h").read_text()
    assert f"qsynth {qs.__version__}" in h
    assert f"Ts = {ctrl.Ts:.10g} s" in h
    assert f"method {design.method}, order {design.order}" in h
    assert design.zpk in h
    assert f"||R Q||inf = {design.rs_norm:.4f}" in h and f"bound {design.bound:.3g}" in h
    assert "Q(s): zeros and poles in the s-plane" in h  # the fixture's design is continuous
    h32 = (exported.directory / f"{exported.name}_f32.h").read_text()
    assert "typedef float" in h32 and "typedef double" in h


def test_parametric_step_is_the_controller(designs):
    (ctrl, _), _ = designs
    f = parametric_step(ctrl)
    g = ctrl.casadi_function()
    p = coefficient_vector(ctrl)
    rng = np.random.default_rng(3)
    x = ctrl.initial_state()
    for _ in range(50):
        r, q = rng.standard_normal(2)
        a = [np.asarray(v).ravel() for v in f(x, r, q, p)]
        a[0] = x + a[0]  # the parametric step returns dx; the caller accumulates x + dx
        b = [np.asarray(v).ravel() for v in g(x, r, q)]
        xn, u, xi, beta = ctrl.step(x, r, q)
        for va, vb in zip(a, b):
            np.testing.assert_allclose(va, vb, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(a[1:], [[u], [xi], [beta]], rtol=1e-13, atol=1e-13)
        x = xn


def test_float_coefficients_are_rounded_to_nearest(designs):
    (ctrl, _), _ = designs
    p64, p32 = coefficient_vector(ctrl), coefficient_vector(ctrl, real="float")
    assert np.array_equal(p32, p64.astype(np.float32).astype(float))
    lay = coefficient_layout(ctrl)
    off, rows, cols = lay["F"]
    F = p64[off:off + rows * cols].reshape(rows, cols, order="F")
    assert np.max(np.abs(F[-1, :-1])) == 0.0 and abs(F[-1, -1]) < 1e-12  # the pole at z = 1, its own state


def test_float32_state_is_double(exported):
    """Mixed precision: the float32 variant keeps its state in double (README, float32 export)."""
    h32 = (exported.directory / f"{exported.name}_f32.h").read_text()
    assert f"typedef double {exported.name}_f32_state_real;" in h32 and "MIXED" in h32


# -- errors --------------------------------------------------------------------------------------------
def test_export_errors(designs, tmp_path):
    (ctrl, design), (_, other) = designs
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ExportError, match="not a directory"):
        export_c(ctrl, f, n_vectors=10)
    with pytest.raises(ExportError, match="C identifier"):
        export_c(ctrl, tmp_path / "a", name="my-ctrl", n_vectors=10)
    with pytest.raises(ExportError, match="differs from the controller's Q"):
        export_c(ctrl, tmp_path / "b", design=other, n_vectors=10)
    with pytest.raises(ExportError, match="not accepted"):
        export_c(ctrl, tmp_path / "c", design={"status": "violated", "accepted": False}, n_vectors=10)


# -- command line ------------------------------------------------------------------------------------
def test_cli_export_design_json(cc, tmp_path, capsys):
    from qsynth.app.cli import main

    assert main(["design", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    js = tmp_path / "design.json"
    js.write_text(json.dumps(doc))
    out = tmp_path / "c"
    assert main(["export", "--c", str(out), "--design", str(js), "--vectors", "2000"]) == 0
    capsys.readouterr()
    h = (out / "qsynth_ctrl.h").read_text()
    assert f"||R Q||inf = {doc['rs_norm']:.4f}" in h and "recomputed on export" in h
    assert "R = perturbed plant (J x 1.6, B x 1.2, delay 0.6 ms, exact), sampled at Ts = 0.0004 s" in h
    exe = tmp_path / "drv"
    p = subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe), str(out / "test_driver.c"), str(out / "qsynth_ctrl.c"),
                        str(out / "qsynth_ctrl_casadi.c"), "-lm"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rep = run_driver(exe, out / "qsynth_ctrl_vectors.csv")
    assert rep["samples"] == 2000 and max(rep[k]["max_abs_err"] for k in ("u", "xi", "beta")) <= F64_ABS_TOL


@pytest.mark.parametrize("setup,needle", [
    ("missing", "does not exist"),
    ("not json", "is not JSON"),
    ("no controller", "has no 'controller' field"),
    ("dir is file", "is a file, not a folder"),
])
def test_cli_export_errors(tmp_path, capsys, setup, needle):
    from qsynth.app.cli import main

    js = tmp_path / "design.json"
    out = tmp_path / "c"
    if setup == "not json":
        js.write_text("{\"method\": ")
    elif setup == "no controller":
        js.write_text(json.dumps({"method": "paper"}))
    elif setup == "dir is file":
        out.write_text("")
    argv = ["export", "--c", str(out)] + ([] if setup == "dir is file" else ["--design", str(js)])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("qsynth: error:") and needle in err, err


@pytest.mark.slow
def test_cli_export_reproduce_design(cc, tmp_path, capsys):
    """``qsynth export --c DIR``: the joint-3 design of the report (identification on the robot)."""
    from qsynth.app.cli import main
    from qsynth.jobs.reproduce import joint3_design

    out = tmp_path / "c"
    assert main(["export", "--c", str(out)]) == 0
    capsys.readouterr()
    jd = joint3_design()
    h = (out / "qsynth_ctrl.h").read_text()
    assert jd.design.zpk in h and f"||R Q||inf = {jd.design.rs_norm:.4f}" in h
    exe = tmp_path / "drv"
    subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe), str(out / "test_driver.c"), str(out / "qsynth_ctrl.c"),
                    str(out / "qsynth_ctrl_casadi.c"), "-lm"], check=True)
    rep = run_driver(exe, out / "qsynth_ctrl_vectors.csv")
    assert max(rep[k]["max_abs_err"] for k in ("u", "xi", "beta")) <= F64_ABS_TOL


@pytest.mark.slow
def test_float32_within_spec_on_reproduce_design(cc, tmp_path):
    """Issue 13's float32 spec on the design ``qsynth export --c DIR`` exports by default."""
    from qsynth.app.export_cmd import reproduce_design

    ctrl, design, description = reproduce_design()
    res = export_c(ctrl, tmp_path / "code", design=design, description=description, n_vectors=N_SAMPLES)
    ref = _reference(res.vectors)
    abs64, _ = _errors(_c_outputs(_build(cc, res, False)[0], res.vectors, tmp_path)[1], ref)
    _, rel32 = _errors(_c_outputs(_build(cc, res, True)[0], res.vectors, tmp_path)[1], ref)
    assert np.all(abs64 <= F64_ABS_TOL), dict(zip(("u", "xi", "beta"), abs64))
    assert np.all(rel32 <= F32_REL_TOL), dict(zip(("u", "xi", "beta"), rel32))
