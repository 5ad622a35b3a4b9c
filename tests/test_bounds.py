"""Bounds: every size a user can type or a file can hold ends in one line and exit 2, in bounded
memory (the command runs in a subprocess under an address-space limit), and what is accepted
runs within it."""

import json
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qsynth.core import limits

ROOT = Path(__file__).resolve().parents[1]
#: Address space of the subprocess: far below what each refused input used to take (4.7 GB for
#: ``design --ts 1e-6``, 7 GB for ``export --vectors 1e8``, 10 GB for a 200-state --r-model).
MEMORY_LIMIT = 3 * 2**30


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run_limited(argv, cwd, timeout=180):
    """``qsynth argv`` in a fresh interpreter under :data:`MEMORY_LIMIT` (the timeout only guards
    against a hang)."""
    proc = subprocess.run([sys.executable, "-m", "qsynth.app.cli", *argv], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=_limit_memory)
    return proc.returncode, proc.stdout, proc.stderr


def one_line(code, err):
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("qsynth: error:"), err
    assert "Traceback" not in err and "MemoryError" not in err and "internal error" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bounds")
    n = limits.R_ORDER_MAX + 160  # 200 states
    doc = {"kind": "statespace", "time": "discrete", "dt": 400e-6, "A": (0.5 * np.eye(n)).tolist(),
           "B": [[1.0]] * n, "C": [[1.0] * n], "D": [[0.0]]}
    (d / "R200.json").write_text(json.dumps(doc))
    (d / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    return d


@pytest.mark.parametrize("argv,needle", [
    (["design", "--ts", "1e-6"], "600 samples at Ts = 1e-06 s, above the 30 whole samples"),
    (["design", "--delay", "10"], "25000 samples at Ts = 0.0004 s"),
    (["export", "--c", "out", "--vectors", "1e8"], "vectors must be at most 1000000, got 100000000"),
    (["design", "--r-model", "R200.json"], "holds a model of 200 states, above the 40"),
    (["design", "--r-model", "deep.json"], "is nested too deeply to read"),
])
def test_refused_in_one_line_within_the_memory_limit(argv, needle, files):
    code, _, err = run_limited(argv, files)
    assert needle in one_line(code, err)


def test_chunked_solve_agrees_with_one_solve(monkeypatch):
    """freqresp's per-point solve (a delay chain's eigenvectors are defective) in chunks of a few
    points gives what one stacked solve gives."""
    import control as ct

    import qsynth.core.frequency_response as frequency_response

    n = 60
    A = np.diag(np.ones(n - 1), -1)
    A[0, 0] = 0.5
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, -1] = 1.0
    G = ct.ss(A, B, C, [[0.0]], 1e-5)
    w = np.logspace(0, np.log10(np.pi / 1e-5), 301)
    whole = frequency_response.freqresp(G, w)
    monkeypatch.setattr(frequency_response, "_SOLVE_CHUNK_BYTES", 7 * 16 * n * n)  # 7 points a chunk, a short last chunk
    chunked = frequency_response.freqresp(G, w)
    assert np.array_equal(chunked, whole)
    z = np.exp(1j * w[::50] * 1e-5)
    ref = [complex((C @ np.linalg.solve(zk * np.eye(n) - A, B))[0, 0]) for zk in z]
    assert np.max(np.abs(whole[::50] - ref) / np.abs(ref)) < 1e-12


@pytest.mark.slow
def test_largest_accepted_delay_chain_fits_in_the_limit(tmp_path):
    """The per-point solve of a delay chain is chunked: 400 points of a 607-state discrete system
    (what ``--ts 1e-6`` with the default 0.6 ms delay produced) asked for 2.2 GiB at once; under
    the limit it now runs, and agrees with a solve per point."""
    script = """
import numpy as np, control as ct
from qsynth.core.lti import freqresp
n = 607
A = np.diag(np.ones(n - 1), -1); A[0, 0] = 0.5
B = np.zeros((n, 1)); B[0, 0] = 1.0
C = np.zeros((1, n)); C[0, -1] = 1.0
G = ct.ss(A, B, C, [[0.0]], 1e-6)
w = np.logspace(0, np.log10(np.pi / 1e-6), 400)
h = freqresp(G, w)
z = np.exp(1j * w[::97] * 1e-6)
ref = [complex((C @ np.linalg.solve(zk * np.eye(n) - A, B))[0, 0]) for zk in z]
print(float(np.max(np.abs(h[::97] - ref) / np.abs(ref))))
"""
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=180,
                          preexec_fn=_limit_memory)
    assert proc.returncode == 0, proc.stderr
    assert float(proc.stdout.strip()) < 1e-9


# --- the same bounds, in process (no subprocess start-up) ----------------------------------------

def test_sampled_plant_refuses_a_long_delay():
    import qsynth as qs

    plant, _ = qs.presets.paper_case1()
    with pytest.raises(qs.DataError, match=r"plant delay 10 s is 25000 samples at Ts = 0.0004 s"):
        qs.sample_plant(plant.tf, 400e-6, delay=10.0)
    qs.sample_plant(plant.tf, 400e-6, delay=limits.DELAY_SAMPLES_MAX * 400e-6)  # the longest accepted


def test_design_problem_refuses_a_model_above_the_order_bound():
    import control as ct

    import qsynth as qs

    plant, gains = qs.presets.paper_case1()
    fd = qs.factorize(plant, gains, Ts=400e-6)
    n = limits.R_ORDER_MAX + 1
    R = ct.ss(0.5 * np.eye(n), np.ones((n, 1)), np.ones((1, n)) / n, [[0.0]], 400e-6)
    with pytest.raises(qs.DataError, match=r"R has 41 states, above the 40"):
        qs.DesignProblem(fd, R)
    with pytest.raises(qs.DataError, match=r"21 models, above the 20"):
        qs.DesignProblem(fd, [R] * (limits.MODELS_MAX + 1))


def test_frequency_data_rows_bounded(tmp_path, monkeypatch):
    import qsynth.core.data_files as io
    from qsynth.core.errors import DataError

    assert io.FREQUENCY_DATA_POINTS_MAX == limits.FREQUENCY_DATA_POINTS_MAX
    monkeypatch.setattr(io, "FREQUENCY_DATA_POINTS_MAX", 100)
    n = 101
    w = np.logspace(0, 3, n)
    p = tmp_path / "R.csv"
    np.savetxt(p, np.column_stack([w, np.ones(n), np.zeros(n)]), delimiter=",", header="omega_rad_s,re,im", comments="")
    with pytest.raises(DataError, match=r"more than 100 data rows"):
        io.read_frequency_data(p)
    np.savetxt(p, np.column_stack([w[:100], np.ones(100), np.zeros(100)]), delimiter=",", header="omega_rad_s,re,im",
               comments="")
    assert len(io.read_frequency_data(p)) == 100


def test_record_rows_bounded(tmp_path, monkeypatch):
    import qsynth.core.data_files as io

    monkeypatch.setattr(io, "RECORD_SAMPLES_MAX", 100)
    p = tmp_path / "rec.csv"
    np.savetxt(p, np.ones((101, 2)), delimiter=",", header="xi,beta", comments="")
    with pytest.raises(io.DataError, match=r"more than 100 data rows"):
        io.read_record(p)
    np.savetxt(p, np.ones((100, 2)), delimiter=",", header="xi,beta", comments="")
    assert io.read_record(p)[0].size == 100


def test_file_sizes_and_lines_bounded(tmp_path):
    from qsynth.core.errors import DataError
    from qsynth.core.data_files import read_model, read_record

    big = tmp_path / "big.csv"
    with big.open("wb") as fh:  # sparse: no disk used
        fh.truncate(limits.CSV_BYTES_MAX + 1)
    with pytest.raises(DataError, match=r"above the 256 MiB"):
        read_record(big)
    bigj = tmp_path / "big.json"
    with bigj.open("wb") as fh:
        fh.truncate(limits.JSON_BYTES_MAX + 1)
    with pytest.raises(DataError, match=r"above the 8 MiB"):
        read_model(bigj)
    wide = tmp_path / "wide.csv"
    wide.write_text("xi,beta\n" + "," * (limits.CSV_LINE_MAX + 10) + "\n")
    with pytest.raises(DataError, match=r"a line longer than 65536 characters"):
        read_record(wide)
    nested = tmp_path / "nested.json"
    nested.write_text('{"kind": "statespace", "A": ' + "[" * 40 + "]" * 40 + "}")
    with pytest.raises(DataError, match=r"nested 41 levels deep, above the 32"):
        read_model(nested)


def test_identification_sizes_bounded():
    import qsynth as qs

    x = np.random.default_rng(0).standard_normal(2 * limits.FREQUENCY_POINTS_MAX + 2)
    with pytest.raises(qs.DataError, match=r"a step estimate has a frequency bin per two samples"):
        qs.estimate_deviation_step(x, x, 400e-6)
    with pytest.raises(qs.DataError, match=r"nperseg = 65536 is above 32768"):
        qs.estimate_deviation(np.tile(x, 2), np.tile(x, 2), 400e-6, nperseg=65536)
    with pytest.raises(qs.DesignError, match=r"fit order 13 must lie in 1 … 12"):
        qs.fit_rational(qs.FrequencyData([1.0, 2.0], [1.0, 1.0]), 13)


@pytest.mark.parametrize("argv,needle", [
    (["identify", "rec.csv", "--fit-order", "50"], "fit order must be at most 12, got 50"),
    (["identify", "rec.csv", "--nperseg", "100000"], "nperseg must be at most 32768"),
    (["design", "--plant-tf", "1;" + ",".join(["1"] * 22), "--continuous"], "--plant-tf has 21 poles, above the 20"),
    (["design", "--ts", "1e-5", "--delay", "1e-3"], "use Ts above 3.23e-05 s, a delay of at most 0.0003 s"),
])
def test_typed_sizes_bounded_before_any_numerics(argv, needle, capsys):
    from qsynth.app.cli import main

    code = main(argv)
    assert needle in one_line(code, capsys.readouterr().err)
