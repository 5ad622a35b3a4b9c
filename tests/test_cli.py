"""Command line: results on good input, one-line errors with exit status 2 on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from qsynth.cli import main


def run(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_design_paper_default(capsys):
    code, out, err = run(["design", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["accepted"] and doc["rs_norm_exact"] and doc["rs_norm"] <= doc["bound"]
    assert doc["closed_loop_stable_with_true_plant"] is True
    assert doc["Q_discrete"]["a"][0] == 1.0


def test_design_writes_bode(tmp_path, capsys):
    png = tmp_path / "bode.png"
    code, out, err = run(["design", "--cutoff", "100", "--bode", str(png)], capsys)
    assert code == 0, err
    assert png.stat().st_size > 1000
    assert "‖RQ‖∞" in out


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["design", "--kp", "-1"], "Kp must be positive, got '-1'"),
        (["design", "--kv", "abc"], "Kv must be a number, got 'abc'"),
        (["design", "--ki", "10"], "do not stabilize"),
        (["design", "--tau-d", "0"], "not unimodular"),
        (["design", "--method", "convex", "--order", "0"], "order must be at least 1, got 0"),
        (["design", "--r-data", "/nonexistent/R.csv"], "does not exist"),
        (["design", "--margin", "1.5"], "margin = 1.5"),
        (["identify", "/nonexistent/rec.csv"], "does not exist"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_one_line_exit_2(argv, needle, capsys):
    code, out, err = run(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qsynth: error:") and needle in lines[0], err


def _write(path, text):
    path.write_text(text)
    return path


def test_malformed_csvs(tmp_path, capsys):
    bad = _write(tmp_path / "bad.csv", "xi,beta\n1.0,2.0\n1.0,oops\n")
    code, _, err = run(["identify", str(bad)], capsys)
    assert code == 2 and "line 3: column 'beta' holds 'oops'" in err
    nocol = _write(tmp_path / "nocol.csv", "a,b\n1,2\n3,4\n")
    code, _, err = run(["identify", str(nocol)], capsys)
    assert code == 2 and "no column 'xi'" in err
    nan = _write(tmp_path / "nan.csv", "omega_rad_s,re,im\n1,1,0\n2,nan,0\n")
    code, _, err = run(["design", "--r-data", str(nan)], capsys)
    assert code == 2 and "line 3" in err and "nan" in err


def test_identify_then_design(tmp_path, capsys):
    """A record from a linear loop with known R, through identify and into design."""
    import control as ct

    import qsynth as qs
    from qsynth.identification import multisine

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2))
    Ts = 400e-6
    n = 12500
    xi = multisine(n, Ts, (0.5, 300.0), amplitude=0.05, seed=1)
    Rd = ct.sample_system(R, Ts, method="tustin")
    beta = ct.forced_response(Rd, U=xi).outputs
    rec = tmp_path / "rec.csv"
    np.savetxt(rec, np.column_stack([xi, beta]), delimiter=",", header="xi,beta", comments="")
    code, out, err = run(["identify", str(rec), "--out", str(tmp_path), "--fit-order", "4"], capsys)
    assert code == 0, err
    assert (tmp_path / "R.csv").exists() and (tmp_path / "R_model.json").exists()
    code, out, err = run(["design", "--r-model", str(tmp_path / "R_model.json"), "--cutoff", "100", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["accepted"]
    code, out, err = run(["design", "--r-data", str(tmp_path / "R.csv"), "--cutoff", "100", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["rs_norm_exact"] is False


def test_no_traceback_from_the_console_script():
    """The installed entry point, as a user runs it."""
    proc = subprocess.run([sys.executable, "-m", "qsynth.cli", "design", "--ki", "10"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.startswith("qsynth: error:")


def test_help_reads_well(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["design", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--r-model" in out and "rad/s" in out


@pytest.mark.slow
def test_reproduce_full(tmp_path, capsys):
    """The main job as a user runs it: table, figures, report and results."""
    code = main(["reproduce", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "Violation case" in out and "fixed-order 4" in out
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["violation"]["rs_norm_before"] > 1 and doc["violation"]["rs_norm_after"] <= 0.95
    assert "limit cycle" in doc["violation"]["robot_before"] and doc["violation"]["robot_after"] == "stable"
    report = (tmp_path / "report.md").read_text()
    for name in ("fig07", "fig08", "fig09", "fig10", "fig11", "fig12", "fig13"):
        assert name in report
    assert len(list(tmp_path.glob("*.png"))) >= 9


def test_reproduce_quick(tmp_path, capsys):
    code = main(["reproduce", "--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    doc = json.loads((tmp_path / "results.json").read_text())
    rows = doc["designs_joint3"]["rows"]
    assert {r["method"] for r in rows} >= {"PID only (Q = 0)", "paper (cutoff 100)", "convex 4", "fixed-order 2"}
    for r in rows:
        if r["status"] in ("optimal", "feasible"):
            assert r["rs_norm"] <= 0.95 * (1 + 1e-9)
    assert (tmp_path / "report.md").exists() and (tmp_path / "fig09_step_disturbance.png").exists()
