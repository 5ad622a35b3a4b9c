"""Start-up: help, argument checks and one-line errors load none of the heavy libraries
(correctness, checked in sys.modules of a fresh interpreter; the timings are in
benchmarks/startup.py)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("control", "casadi", "cvxpy", "matplotlib", "scipy.signal")
ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import json, sys
import qsynth.app.cli
code = None
try:
    code = qsynth.app.cli.main({argv!r})
except SystemExit as exc:
    code = exc.code
print(json.dumps({{"code": code, "loaded": [m for m in {heavy!r} if m in sys.modules]}}))
"""


def probe(argv):
    proc = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv, heavy=HEAVY)], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


@pytest.mark.parametrize(
    "argv,code",
    [
        (["--help"], 0),
        (["design", "--help"], 0),
        (["identify", "--help"], 0),
        (["reproduce", "--help"], 0),
        (["campaign", "--help"], 0),
        (["campaign", "--n", "0", "--out", "x"], 2),
        (["campaign", "--n", "2", "--out", "x", "--cluster", "local", "--scheduler", "tcp://h:1"], 2),
        (["design", "--kp", "-1"], 2),
        (["design", "--delay", "-1e-3"], 2),
        (["design", "--method", "convex", "--order", "10000"], 2),
        (["design", "--method", "fixed-order", "--order", "50"], 2),
        (["design", "--bode", "/nonexistent_dir_qsynth/fig.png"], 2),
        (["design", "--r-data", "/nonexistent/R.csv"], 2),
        (["design", "--B", "0"], 2),
        (["design", "--ts", "1"], 2),
        (["design", "--ts", "1e-6"], 2),
        (["design", "--delay", "10"], 2),
        (["design", "--plant-tf", "1;" + ",".join(["1"] * 30), "--continuous"], 2),
        (["export", "--c", "x", "--vectors", "1e8"], 2),
        (["export", "--c", "x", "--u-max", "0"], 2),
        (["sil", "--help"], 0),
        (["sil", "--design", "/nonexistent/design.json"], 2),
        (["identify", "x.csv", "--fit-order", "50"], 2),
        (["identify", "x.csv", "--nperseg", "100000"], 2),
        (["frobnicate"], 2),
    ],
)
def test_help_and_errors_import_no_heavy_library(argv, code):
    doc, err = probe(argv)
    assert doc["code"] == code, err
    assert doc["loaded"] == [], f"{argv} loaded {doc['loaded']}"


def test_import_qsynth_is_lazy_and_complete():
    script = f"""
import sys, json
import qsynth as qs
cheap = [m for m in {HEAVY!r} if m in sys.modules]
names = {{n: type(getattr(qs, n)).__name__ for n in qs.__all__}}
import qsynth.models.plant_deviation  # importing a module must not replace a public function
print(json.dumps({{"cheap": cheap, "names": names, "dir": sorted(dir(qs)), "deviation": callable(qs.deviation),
                   "module": type(qs.deviation).__name__}}))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["cheap"] == []
    assert set(doc["names"]) == set(__import__("qsynth").__all__)
    assert doc["names"]["factorize"] == "function" and doc["names"]["lti"] == "module"
    assert doc["names"]["DesignProblem"] == "type"
    assert set(doc["names"]) <= set(doc["dir"])
    assert {"synth", "lti", "presets", "robot", "experiments"} <= set(doc["dir"])
    assert doc["deviation"] and doc["module"] == "function"


def test_unknown_attribute():
    import qsynth as qs

    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        qs.nonexistent  # noqa: B018


BENCH_PROBE = """
import json, runpy, sys
sys.argv = [{path!r}, "--help"]
code = None
try:
    runpy.run_path({path!r}, run_name="__main__")
except SystemExit as exc:
    code = exc.code
print("\\n@@" + json.dumps({{"code": code, "loaded": [m for m in {heavy!r} if m in sys.modules]}}))
"""


@pytest.mark.parametrize("script", sorted((ROOT / "benchmarks").glob("*.py")), ids=lambda p: p.name)
def test_benchmark_answers_help_without_running(script):
    proc = subprocess.run([sys.executable, "-c", BENCH_PROBE.format(path=str(script), heavy=HEAVY)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    help_text, _, tail = proc.stdout.rpartition("\n@@")
    doc = json.loads(tail)
    assert doc["code"] == 0, proc.stdout
    assert doc["loaded"] == [], f"{script.name} --help loaded {doc['loaded']}"
    assert help_text.lstrip().startswith("usage:")
    # the description is the whole docstring: its last paragraph is in the help
    import ast

    first = ast.get_docstring(ast.parse(script.read_text())).strip().splitlines()
    assert " ".join(first[-1].split()) in " ".join(help_text.split()), script.name
