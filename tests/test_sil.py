"""Software in the loop: the exported C controller (double and float32), compiled and called every
sample through ctypes on the simulated robot, against the Python controller in the same loop."""

import numpy as np
import pytest

import qsynth.jobs.sil as sil
from qsynth.app.cli import main
from qsynth.codegen.c_export import export_c
from qsynth.codegen.c_library import CController, build_library, find_compiler
from qsynth.controller.twodof import TwoDOFController
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.robot.model import command_limits

from test_twodof_saturation import observer_q

#: Samples of the fast runs: 0.24 s, past the first command step (0.1 s) and its saturation.
N_FAST = 600


@pytest.fixture(scope="module")
def cc():
    path = find_compiler()
    if not path:
        pytest.skip("no C compiler found ('cc', 'gcc', 'clang' not on PATH and $CC unset): cannot build the export")
    return path


@pytest.fixture(scope="module")
def controller():
    """Joint 3's disturbance observer with integral action, limited to the robot's drive."""
    setup = RobotSetup()
    f3 = setup.sampled_factors(3)
    ctrl = TwoDOFController.from_factors(f3, observer_q(f3))
    return ctrl.with_limit(float(command_limits(setup.params)[2]))


def test_the_c_step_through_ctypes_is_the_python_step(cc, controller, tmp_path):
    res = export_c(controller, tmp_path / "c", n_vectors=10)
    rng = np.random.default_rng(3)
    for real, nm, tol in (("double", res.name, 1e-12), ("float", res.name + "_f32", 1e-4)):
        lib = build_library(res, tmp_path / f"lib{nm}.so", f32=real == "float", cc=cc)
        c = CController(lib, nm, res.nx, res.n_coeffs, controller.Ts, real)
        assert c.nx == controller.nx and np.array_equal(c.initial_state(), controller.initial_state())
        for r, q in ((0.3, 0.1), (50.0, -3.0), (-50.0, 2.0)):  # inside the limit, then saturated both ways
            x = rng.standard_normal(controller.nx) * 1e-2
            a, b = controller.step(x, r, q), c.step(x, r, q)
            np.testing.assert_allclose(b[0], a[0], rtol=tol, atol=tol)
            np.testing.assert_allclose(b[1:], a[1:], rtol=tol, atol=tol)
            limit = controller.u_max if real == "double" else float(np.float32(controller.u_max))  # its own type
            assert abs(b[1]) <= limit


def test_sil_within_tolerance_with_saturation_active(cc, controller, tmp_path):
    res = sil.software_in_the_loop(controller, tmp_path / "sil", n_samples=N_FAST, cc=cc)
    assert res.saturated > 0  # the command reached the drive's limit
    dbl, flt = res.variants
    assert (dbl.real, flt.real) == ("double", "float")
    assert dbl.q_dev <= 1e-9 and flt.q_dev <= 1e-5
    assert 0 < flt.q_dev and flt.u_dev > 0  # float32 differs, so the comparison sees the C code
    assert res.within and res.tau_max == 30.0
    assert (tmp_path / "sil" / "libqsynth_ctrl_f32.so").is_file()


def test_sil_outside_tolerance_is_not_within(cc, controller, tmp_path, monkeypatch):
    monkeypatch.setitem(sil.SIL_TOLERANCE, "float", 1e-12)
    res = sil.software_in_the_loop(controller, tmp_path / "sil", n_samples=N_FAST, cc=cc)
    assert res.variants[0].within and not res.variants[1].within and not res.within


def test_sil_bad_joint_is_refused(controller, tmp_path):
    with pytest.raises(sil.SimulationError, match="joint = 1"):
        sil.software_in_the_loop(controller, tmp_path / "sil", joint=1)


@pytest.mark.parametrize("argv, text", [(["sil", "--out", "FILE"], "is a file, not a folder"),
                                        (["sil", "--design", "missing.json"], "does not exist")])
def test_sil_bad_input_is_one_line_and_exit_2(argv, text, tmp_path, capsys):
    (tmp_path / "FILE").write_text("x")
    argv = [str(tmp_path / a) if a in ("FILE", "missing.json") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("qsynth: error: ") and text in err and err.count("\n") == 1


@pytest.mark.slow
def test_sil_command_on_the_reproduce_design(cc, tmp_path, capsys):
    code = main(["sil", "--out", str(tmp_path / "sil")])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "C double" in out and "C float32" in out and "within 1e-09 rad" in out and "within 1e-05 rad" in out
    assert "u saturated to ±21.618" in out


def test_saturated_export_meets_the_vector_spec(cc, case1, perturbed, tmp_path):
    """The export of a limited controller (case 1, the paper's algorithm at 100 rad/s, u limited to
    70 % of the vectors' peak) against its own test vectors, which reach the limit."""
    import subprocess

    import qsynth as qs
    from qsynth.codegen.driver import compile_command, run_driver
    from qsynth.codegen.vectors import make_test_vectors

    _, _, f = case1
    d = qs.synthesize(qs.DesignProblem(f, qs.deviation(f, perturbed, pade_order=3)), method="paper", cutoff=100.0)
    ctrl = TwoDOFController.from_factors(f, d.Q)
    lim = ctrl.with_limit(0.7 * float(np.max(np.abs(make_test_vectors(ctrl, 4000)["u"]))))
    res = export_c(lim, tmp_path / "c", n_vectors=4000)
    vec = np.loadtxt(res.vectors, delimiter=",", skiprows=1)
    assert np.count_nonzero(np.abs(vec[:, 3]) == lim.u_max) > 0  # the vectors reach the limit
    header = (res.directory / f"{res.name}.h").read_text()
    assert "QSYNTH_CTRL_OFF_U_MAX" in header and f"u saturated to +-u_max = {lim.u_max:.10g}" in header
    for f32, tol in ((False, 1e-9), (True, 1e-4)):
        exe = tmp_path / f"drv{int(f32)}"
        p = subprocess.run(compile_command(res, exe, f32=f32, cc=cc), capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        rep = run_driver(exe, res.vectors)
        for sig in ("u", "xi", "beta"):
            err = rep[sig]["rel_to_max"] if f32 else rep[sig]["max_abs_err"]
            assert err <= tol, (f32, sig, rep[sig])


@pytest.mark.parametrize("value", ["0", "-1", "nan", "x"])
def test_export_u_max_is_checked_at_the_command_line(value, tmp_path, capsys):
    assert main(["export", "--c", str(tmp_path / "c"), "--u-max", value]) == 2
    err = capsys.readouterr().err
    assert "--u-max" in err and err.count("\n") == 1
