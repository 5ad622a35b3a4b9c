"""Input validation and honest results: bad values in library calls are qsynth's named errors with
one sentence naming the value; a non-finite objective is never a success; a design no better than
Q = 0 says so; identify writes its outputs as one set; nothing lands in the working directory."""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.synth.compiled import CompiledProblem
from qsynth.app.cli import main
from qsynth.core.errors import DataError, DesignError, QsynthError

ROOT = Path(__file__).resolve().parents[1]
TS = 400e-6


@pytest.fixture(scope="module")
def discrete():
    plant, gains = qs.presets.paper_case1()
    fd = qs.factorize(plant, gains, Ts=TS)
    R = qs.deviation(fd, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3))
    return fd, R, qs.DesignProblem(fd, R)


def _with(R, key, i, j, value):
    M = {k: np.array(getattr(R, k), float) for k in "ABCD"}
    M[key][i, j] = value
    return ct.ss(M["A"], M["B"], M["C"], M["D"], R.dt)


# --- NaN, inf and strings in library calls ---------------------------------------------------------

@pytest.mark.parametrize("key,value,needle", [
    ("A", np.nan, r"R has A\[0, 0\] = nan"), ("C", np.nan, r"R has C\[0, 0\] = nan"),
    ("D", np.inf, r"R has D\[0, 0\] = inf"),
])
def test_nan_in_r_is_a_data_error(discrete, key, value, needle):
    fd, R, _ = discrete
    with pytest.raises(DataError, match=needle):
        qs.DesignProblem(fd, _with(R, key, 0, 0, value))


@pytest.mark.parametrize("Q,needle", [
    (float("nan"), "Q is the static gain nan"),
    (np.inf, "Q is the static gain inf"),
    ("abc", "got 'abc'"),
    (None, "got None"),
    (ct.ss([[0.5]], [[1.0]], [[np.nan]], [[0.0]], TS), r"Q has C\[0, 0\] = nan"),  # SLICOT never returned on it
    (ct.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]], TS), r"Q has A\[0, 0\] = nan"),
    (ct.tf([np.nan], [1.0, 0.5], TS), "numerator coefficient nan"),
])
def test_bad_q_in_verify_is_a_data_error(discrete, Q, needle):
    _, _, problem = discrete
    with pytest.raises(DataError, match=needle):
        qs.verify(problem, Q)


@pytest.mark.parametrize("args,needle", [
    (([1.0, 2.0], ["a", "b"]), "the value 'a' at index 0"),
    ((["x", "y"], [1.0, 2.0]), "the frequency 'x' at index 0"),
    (([1.0, 2.0], [1.0, 2.0], ["a", "b"]), "the coherence 'a' at index 0"),
    (([1.0, 2.0], [{}, {}]), "the value {} at index 0"),
    (([1.0, 2.0], [1.0, 2.0], [np.nan, 1.0]), r"coherence nan at ω = 1 rad/s \(index 0\)"),
    (([1.0, 2.0], [1.0, np.nan]), "non-finite value"),
])
def test_frequency_data_names_the_bad_entry(args, needle):
    with pytest.raises(DataError, match=needle):
        qs.FrequencyData(*args)


@pytest.mark.parametrize("kw,error,needle", [
    ({"omega": ["a", "b"]}, DataError, "the design grid must be numbers"),
    ({"omega": [1.0, np.nan]}, DataError, "the design grid: entry 1 is nan"),
    ({"extra_omega": (np.nan,)}, DataError, "extra constraint frequencies: entry 0 is nan"),
    ({"q_hf_bound": "2"}, DesignError, "high-frequency bound on |Q| = '2'"),
])
def test_design_problem_options_named(discrete, kw, error, needle):
    fd, R, _ = discrete
    with pytest.raises(error) as exc:
        qs.DesignProblem(fd, R, **kw)
    assert needle in str(exc.value)


def test_records_with_strings_and_nan():
    x = np.ones(64)
    with pytest.raises(DataError, match="record xi holds 'a' at index 3, not a number"):
        qs.estimate_deviation(["1", "2", "3", "a"] + [1.0] * 60, x, TS)
    with pytest.raises(DataError, match=r"record beta has a non-finite value nan at index 5"):
        qs.estimate_deviation(x, np.r_[np.ones(5), np.nan, np.ones(58)], TS)


def test_csv_with_a_string_names_line_and_column(tmp_path):
    from qsynth.core.data_files import read_frequency_data

    p = tmp_path / "R.csv"
    p.write_text("omega_rad_s,re,im\n1,0.1,0\n2,abc,0\n")
    with pytest.raises(DataError, match=r"line 3: column 're' holds 'abc', not a number"):
        read_frequency_data(p)


def test_csv_with_a_byte_order_mark_is_read(tmp_path):
    from qsynth.core.data_files import read_frequency_data, read_record

    p = tmp_path / "rec.csv"
    p.write_text("xi,beta\n1,2\n3,4\n", encoding="utf-8-sig")
    assert p.read_bytes()[:3] == b"\xef\xbb\xbf"
    xi, beta = read_record(p)
    assert xi.tolist() == [1.0, 3.0] and beta.tolist() == [2.0, 4.0]
    q = tmp_path / "R.csv"
    q.write_text("Omega_rad_s,re,im,coherence\n1,0.1,0,0.99\n2,0.2,0,0.98\n", encoding="utf-8-sig")
    fd = read_frequency_data(q)
    assert fd.omega.tolist() == [1.0, 2.0] and fd.coherence.tolist() == [0.99, 0.98]


def test_all_zero_data_is_degenerate(discrete):
    fd, _, _ = discrete
    w = np.logspace(0, 3, 50)
    zero = qs.FrequencyData(w, np.zeros(50), None, "R.csv")
    with pytest.raises(DataError, match=r"'R.csv' are zero at every point \(degenerate data"):
        qs.DesignProblem(fd, zero)
    with pytest.raises(DataError, match=r"zero at every fitted point \(degenerate data"):
        qs.fit_rational(zero, 4, Ts=TS)
    xi = np.random.default_rng(0).standard_normal(4096)
    with pytest.raises(DataError, match=r"record beta is identically zero \(degenerate data"):
        qs.estimate_deviation(xi, np.zeros(4096), TS)
    with pytest.raises(DataError, match=r"record beta is identically zero \(degenerate data"):
        qs.estimate_deviation_step(xi, np.zeros(4096), TS)


def test_every_library_error_is_a_qsynth_error():
    """The named errors subclass builtins (ValueError), so a caller may catch either."""
    with pytest.raises(ValueError):
        qs.FrequencyData([1.0, 2.0], ["a", "b"])
    assert issubclass(DataError, QsynthError) and issubclass(DataError, ValueError)


# --- a non-finite objective is never a success ---------------------------------------------------

def test_discrete_h2_norm_near_the_unit_circle():
    """python-control's norm returns inf for every pole within 1e-5 of |z| = 1; the Gramian is fine."""
    for p in (0.5, 0.9999, 1 - 1e-6, 1 - 1e-8):
        G = ct.ss(ct.tf([1 - p], [1.0, -p], 1e-3))
        exact = math.sqrt((1 - p) ** 2 / (1 - p * p) / 1e-3)
        assert qs.h2_norm(G) == pytest.approx(exact, rel=1e-6)


def test_margin_0999_convex_objective_is_finite(discrete):
    """``design --margin 0.999 --method convex`` reported ‖W S‖₂ = inf as optimal: its Q has poles
    within 1e-5 of z = 1, and the exact objective agrees with the grid's."""
    fd, R, _ = discrete
    d = qs.synthesize(qs.DesignProblem(fd, R, margin=0.999), "convex")
    assert np.max(np.abs(np.linalg.eigvals(d.Q.A))) > 1 - 1e-5
    assert math.isfinite(d.objective) and math.isfinite(d.output_norm)
    assert d.objective == pytest.approx(d.objective_grid, rel=0.01)


def test_non_finite_objective_is_not_accepted(discrete, monkeypatch):
    """Whatever produces it, an objective that is inf or NaN makes the design a numerical failure."""
    _, _, problem = discrete
    q = 0.5 * problem.q_hf_bound  # a static Q inside the noise bound, so every other statement holds
    good = qs.verify(problem, q)
    assert good.accepted and good.status == qs.Status.FEASIBLE
    for bad in (math.inf, math.nan):
        monkeypatch.setattr(CompiledProblem, "objective_exact", lambda self, Q, v=bad: v)
        cert = qs.verify(problem, q)
        assert cert.status == qs.Status.SOLVER_ERROR and not cert.accepted
        assert any("not a design" in note for note in cert.notes)


def _run(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_a_design_no_better_than_q0_says_so(capsys):
    """At Ts = 0.05 s the paper's algorithm gives ‖W S‖₂ above that of Q = 0: usable (a certified Q),
    and said plainly, in the text and in the JSON."""
    code, out, err = _run(["design", "--ts", "0.05", "--objective", "output"], capsys)
    assert code == 0, err
    assert "this Q is no better than Q = 0" in " ".join(out.split())
    code, out, err = _run(["design", "--ts", "0.05", "--objective", "output", "--json"], capsys)
    doc = json.loads(out)
    assert doc["usable"] and doc["improves_on_q0"] is False
    assert doc["objective_value"] >= doc["objective_value_q0"]
    assert any("no better than Q = 0" in n for n in doc["notes"])
    code, out, err = _run(["design", "--json"], capsys)  # the default design improves on it
    doc = json.loads(out)
    assert doc["improves_on_q0"] is True and not any("no better" in n for n in doc["notes"])


def test_design_help_describes_the_default_design(capsys):
    with pytest.raises(SystemExit):
        main(["design", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "discretized by Tustin" not in text
    assert "designed in z at --ts" in text and "--continuous: designed in s" in text


# --- identify writes one consistent set -----------------------------------------------------------

@pytest.fixture(scope="module")
def record(tmp_path_factory):
    from scipy.signal import lfilter

    rng = np.random.default_rng(1)
    xi = rng.standard_normal(16384)
    beta = lfilter([0.0, 0.05, 0.04], [1.0, -1.2, 0.4], xi)  # a stable R in z
    p = tmp_path_factory.mktemp("rec") / "rec.csv"
    np.savetxt(p, np.column_stack([xi, beta]), delimiter=",", header="xi,beta", comments="")
    return p


def _contents(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_refused_identify_writes_and_changes_nothing(record, tmp_path, capsys, monkeypatch):
    import qsynth.app.identify_cmd as identify_cmd

    out = tmp_path / "out"
    code, _, err = _run(["identify", str(record), "--out", str(out)], capsys)
    assert code == 0, err
    old = _contents(out)
    assert set(old) == {"R.csv", "R_model.json"}
    monkeypatch.setattr(identify_cmd, "FIT_ERROR_MAX", 0.0)  # every fit is now refused
    code, _, err = _run(["identify", str(record), "--out", str(out), "--nperseg", "1024"], capsys)
    assert code == 2 and "nothing was written" in err
    assert _contents(out) == old  # neither file changed, no temporary file left
    fresh = tmp_path / "fresh"
    code, _, err = _run(["identify", str(record), "--out", str(fresh)], capsys)
    assert code == 2 and not fresh.exists()


def test_identify_replaces_the_whole_set(record, tmp_path, capsys):
    out = tmp_path / "out"
    assert _run(["identify", str(record), "--out", str(out)], capsys)[0] == 0
    first = _contents(out)
    assert _run(["identify", str(record), "--out", str(out), "--nperseg", "1024", "--fit-order", "2"], capsys)[0] == 0
    second = _contents(out)
    assert set(second) == {"R.csv", "R_model.json"}
    assert second["R.csv"] != first["R.csv"] and second["R_model.json"] != first["R_model.json"]
    assert json.loads(second["R_model.json"])["order"] == 2
    assert len(second["R.csv"].decode().splitlines()) == 1024 // 2 + 1  # the bins above DC, and the header


def test_write_files_leaves_no_target_when_a_writer_fails(tmp_path):
    from qsynth.core.data_files import write_files

    (tmp_path / "a.txt").write_text("old a")

    def fail(p):
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_files({tmp_path / "a.txt": lambda p: p.write_text("new a"), tmp_path / "b.txt": fail})
    assert _contents(tmp_path) == {"a.txt": b"old a"}


# --- nothing in the working directory --------------------------------------------------------------

NO_FILES = """
import os, sys
from qsynth.robot import ClosedLoop, DiscretePID, paper_robot
loop = ClosedLoop(paper_robot(), {3: DiscretePID(Kp=0.76, Ki=0.1, Kv=0.18)}, n_samples=20, jit=True)
loop.run(r={3: 0.1})
during = sorted(os.listdir("."))
cached = sorted(os.listdir(os.path.join(os.environ["QSYNTH_CACHE_DIR"], "jit")))
import qsynth as qs
plant, gains = qs.presets.paper_case1()
fd = qs.factorize(plant, gains, Ts=400e-6)
R = qs.deviation(fd, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.6e-3))
d = qs.synthesize(qs.DesignProblem(fd, R), "fixed-order", order=1, n_random=0)
print(repr((during, cached, sorted(os.listdir(".")), str(d.status))))
"""


@pytest.mark.slow  # a fresh interpreter that compiles the JIT code into an empty cache, end to end
@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler for the JIT")
def test_jit_and_fixed_order_leave_no_file_in_the_working_directory(tmp_path):
    cwd, cache = tmp_path / "cwd", tmp_path / "cache"
    cwd.mkdir()
    env = {**os.environ, "QSYNTH_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", NO_FILES], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    during, cached, after, status = eval(proc.stdout.strip().splitlines()[-1])
    assert during == [] and after == [] and list(cwd.iterdir()) == []
    assert any(f.endswith(".c") for f in cached) and any(".so" in f or ".dll" in f or ".dylib" in f for f in cached)
    assert status == "optimal"


def test_cache_folder_follows_the_platform_and_the_override(monkeypatch, tmp_path):
    from qsynth.core import cache

    monkeypatch.setenv("QSYNTH_CACHE_DIR", str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"
    assert cache.jit_options()["jit_options"]["directory"].startswith(str(tmp_path / "mine" / "jit"))
    monkeypatch.delenv("QSYNTH_CACHE_DIR")
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert cache.cache_dir() == tmp_path / "xdg" / "qsynth"
        monkeypatch.delenv("XDG_CACHE_HOME")
        assert cache.cache_dir() == Path.home() / ".cache" / "qsynth"
