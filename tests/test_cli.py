"""Command line: results on good input, one-line errors with exit status 2 on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from qsynth.app.cli import main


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
        (["design", "--method", "fixed-order", "--order", "0"], "--order 0 is outside the fixed-order range 1–8"),
        (["design", "--r-data", "/nonexistent/R.csv"], "does not exist"),
        (["design", "--margin", "1.5"], "margin must lie in [0, 1), got '1.5'"),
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
    from qsynth.models.excitation import multisine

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
    # the data stop below Nyquist: without a stated bound on |R| there the design is not accepted,
    # and it says which |R| it would tolerate
    code, out, err = run(["design", "--r-data", str(tmp_path / "R.csv"), "--cutoff", "100", "--json"], capsys)
    assert code == 1, err
    doc = json.loads(out)
    assert not doc["accepted"] and any("holds only if |R| ≤" in r and "above" in r for r in doc["certificate"]["reasons"])
    # a true bound on |R| where the data were not measured (the sampled R's own sup there, 10 % up)
    from qsynth.core.data_files import read_frequency_data
    from qsynth.core.band_peak import band_sup

    fd = read_frequency_data(tmp_path / "R.csv")
    Rz = ct.ss(Rd.A, Rd.B, Rd.C, Rd.D, Ts)
    r_true = max(band_sup(Rz, 0.0, fd.omega[0])[0], band_sup(Rz, fd.omega[-1], np.pi / Ts)[0])
    stated = ["--r-outside", f"{1.1 * r_true:.6g}"]
    code, out, err = run(["design", "--r-data", str(tmp_path / "R.csv"), "--cutoff", "100", "--json", *stated], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["accepted"] and doc["rs_norm_exact"] is False
    # the certificate as fields: the data's model with its fit, radius, band and out-of-band bound
    cert = doc["certificate"]
    assert cert["accepted"] == doc["accepted"] and cert["norm"] == pytest.approx(doc["rs_norm"])
    (m,) = cert["models"]
    assert m["kind"] == "data+fit" and m["order"] >= 1 and m["fit_error"] >= 0
    assert m["radius"] > 0, "identify records the Welch averages, so the coherence gives a radius"
    assert m["band"][0] > 0 and m["r_outside"] > 0 and m["data_norm"] <= m["norm"]
    assert m["stated"] and m["outside"] and all(b["r_assumed"] == pytest.approx(1.1 * r_true, rel=1e-5)
                                                for b in m["outside"])
    code, out, err = run(["design", "--r-data", str(tmp_path / "R.csv"), "--cutoff", "100", *stated], capsys)
    assert code == 0, err
    text = " ".join(out.split())  # the paragraph is wrapped
    assert "Certificate (ACCEPTED)" in text and "coherence radius" in text


def test_no_traceback_from_the_console_script():
    """The installed entry point, as a user runs it."""
    proc = subprocess.run([sys.executable, "-m", "qsynth.app.cli", "design", "--ki", "10"], capture_output=True, text=True)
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


# --- issue 11: messages, exit status, orders, help -------------------------------------------


def one_line_error(code, err, expected_code=2):
    lines = err.strip().splitlines()
    assert code == expected_code, err
    assert len(lines) == 1 and lines[0].startswith("qsynth: error:"), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["design", "--method", "convex", "--order", "65"], "order must be at most 64 (convex 0–64, fixed-order 1–8)"),
        (["design", "--method", "convex", "--order", "10000"], "order must be at most 64 (convex 0–64, fixed-order 1–8), got 10000"),
        (["design", "--method", "fixed-order", "--order", "9"], "outside the fixed-order range 1–8"),
        (["design", "--method", "fixed-order", "--order", "50"], "outside the fixed-order range 1–8"),
        (["design", "--order", "4"], "--order applies to the convex and fixed-order methods"),
        (["design", "--method", "convex", "--order", "2.5"], "order must be an integer, got '2.5'"),
    ],
)
def test_orders_bounded(argv, needle, capsys):
    code, _, err = run(argv, capsys)
    assert needle in one_line_error(code, err)


def test_convex_order_zero_is_a_static_gain(capsys):
    """The lower end of the documented convex range works (with the PID's own DC condition: a
    static Q cannot hold the observer's Q(0) = Q_min(0) inside the noise bound)."""
    code, out, err = run(["design", "--method", "convex", "--order", "0", "--dc", "auto", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["order"] == 0 and doc["accepted"] and doc["rs_norm"] <= doc["bound"] * (1 + 1e-9)


@pytest.mark.parametrize("argv", [["design", "--delay", "-1e-3"], ["design", "--delay=-1e-3"], ["design", "--delay", "-.5"]])
def test_negative_delay_says_what_is_wrong(argv, capsys):
    code, _, err = run(argv, capsys)
    line = one_line_error(code, err)
    assert "delay must be non-negative" in line and "expected one argument" not in line


def test_negative_number_for_a_positive_option(capsys):
    code, _, err = run(["design", "--kt", "-2e3"], capsys)
    assert "Kt must be positive, got '-2e3'" in one_line_error(code, err)


def test_nan_in_data_is_printed_as_a_plain_number(tmp_path, capsys):
    nan = _write(tmp_path / "nan.csv", "omega_rad_s,re,im\n1,1,0\n2,nan,0\n")
    code, _, err = run(["design", "--r-data", str(nan)], capsys)
    line = one_line_error(code, err)
    assert "line 3: column 're' holds nan" in line and "np.float64" not in line


@pytest.mark.parametrize("option", ["--r-data", "--r-model"])
def test_directory_given_as_a_file(option, tmp_path, capsys):
    code, _, err = run(["design", option, str(tmp_path)], capsys)
    line = one_line_error(code, err)
    assert "is a directory, not a file" in line and "does not exist" not in line


def test_identify_record_is_a_directory(tmp_path, capsys):
    code, _, err = run(["identify", str(tmp_path)], capsys)
    assert "is a directory, not a file" in one_line_error(code, err)


def test_identify_out_names_an_existing_file(tmp_path, capsys):
    rec = _write(tmp_path / "rec.csv", "xi,beta\n1,2\n3,4\n")
    target = _write(tmp_path / "taken", "")
    code, _, err = run(["identify", str(rec), "--out", str(target)], capsys)
    line = one_line_error(code, err)
    assert "is a file, not a folder" in line and "Errno" not in line


def test_reproduce_out_names_an_existing_file(tmp_path, capsys):
    target = _write(tmp_path / "taken", "")
    code, _, err = run(["reproduce", "--quick", "--out", str(target)], capsys)
    assert "is a file, not a folder" in one_line_error(code, err)


def test_bode_into_a_missing_folder_creates_nothing(tmp_path, capsys):
    missing = tmp_path / "nonexistent_dir"
    code, _, err = run(["design", "--bode", str(missing / "fig.png")], capsys)
    line = one_line_error(code, err)
    assert "does not exist" in line and "nonexistent_dir" in line
    assert not missing.exists()


def test_bode_names_a_directory(tmp_path, capsys):
    code, _, err = run(["design", "--bode", str(tmp_path)], capsys)
    assert "is a directory" in one_line_error(code, err)


def test_sampling_period_out_of_range(capsys):
    code, _, err = run(["design", "--ts", "1"], capsys)
    line = one_line_error(code, err)
    assert "Ts = 1 s is outside the range" in line and "0.1 s" in line


def test_sampling_period_below_the_pid_loop_bandwidth(capsys):
    """Stiff gains make the PID loop fast: Ts = 50 ms puts Nyquist (63 rad/s) below it."""
    code, _, err = run(["design", "--kp", "200", "--kv", "5", "--ts", "0.05"], capsys)
    line = one_line_error(code, err)
    assert "Nyquist frequency" in line and "below the bandwidth" in line


def test_sampling_period_near_the_designed_loop_is_noted(capsys):
    code, out, err = run(["design", "--continuous", "--ts", "0.01", "--noise-factor", "off", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    bw = doc["loop_bandwidth_rad_s"]
    assert np.pi / 0.01 < 10 * bw  # the premise: Nyquist within 10× of the loop with Q
    assert any("Nyquist" in n and "will not reproduce" in n for n in doc["notes"])


def test_frictionless_joint_is_rejected_with_the_reason(capsys):
    code, _, err = run(["design", "--B", "0"], capsys)
    line = one_line_error(code, err)
    assert "frictionless" in line and "B > 0" in line and "--B 1e-3" in line


def test_small_damping_works(capsys):
    """The remedy the --B 0 message gives."""
    code, out, err = run(["design", "--B", "1e-3", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["usable"] is True


def test_no_system_repr_in_messages(capsys):
    """An unstabilized plant: the message names the pole, not a `<TransferFunction>` object."""
    code, _, err = run(["design", "--plant-tf", "1;1,-1"], capsys)
    line = one_line_error(code, err)
    assert "<" not in line and "sys[" not in line and "np.float64" not in line


def test_violated_design_exits_1(capsys):
    code, out, err = run(["design", "--gain", "50"], capsys)
    assert code == 1, err
    assert "NOT a usable design" in out and "status violated" in out


def test_unstable_with_the_true_plant_exits_1(capsys, monkeypatch):
    """The exit status follows the printed verdict (the closed-loop check is stubbed to fail)."""
    import qsynth.app.design_cmd as design_cmd

    class Unstable:
        stable = False

    monkeypatch.setattr(design_cmd, "closed_loop", lambda *a, **k: Unstable())
    code, out, err = run(["design", "--cutoff", "100"], capsys)
    assert code == 1
    assert "UNSTABLE" in out and "NOT a usable design" in out


def test_library_warnings_become_one_sentence(capsys, monkeypatch):
    import warnings

    import qsynth.app.design_cmd as design_cmd

    real = design_cmd.synthesize

    def noisy(*a, **k):
        warnings.warn("Badly conditioned filter coefficients", RuntimeWarning)
        warnings.warn("second", RuntimeWarning)
        return real(*a, **k)

    monkeypatch.setattr(design_cmd, "synthesize", noisy)
    code, out, err = run(["design", "--cutoff", "100"], capsys)
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qsynth: note:"), err
    assert "RuntimeWarning: Badly conditioned filter coefficients and 1 more" in lines[0]
    assert ".py:" not in err  # no raw "file.py:123: RuntimeWarning" line


def test_help_shows_every_default():
    import argparse

    from qsynth.app.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        fmt = p._get_formatter()
        for action in p._actions:
            if not action.option_strings or isinstance(action, (argparse._HelpAction, argparse._StoreTrueAction)):
                continue
            text = fmt._get_help_string(action)
            assert "default" in text, (name, action.option_strings, text)


def test_help_states_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for piece in ("0 success", "1 design not usable", "2 bad input", "130 interrupted"):
        assert piece in " ".join(out.split()), out


def test_design_prints_sections_beside_the_direct_form(capsys):
    code, out, err = run(["design", "--method", "convex", "--order", "8"], capsys)
    assert code == 0, err
    assert "second-order sections [b0 b1 b2 1 a1 a2]" in out and "direct form" in out
    code, out, err = run(["design", "--method", "convex", "--order", "8", "--json"], capsys)
    sos = json.loads(out)["Q_discrete"]["sos"]
    assert len(sos["sos"]) == 4 and all(row[3] == 1.0 for row in sos["sos"]) and sos["Ts"] == 400e-6


@pytest.mark.parametrize("J,needle", [("0.05", "the string '0.05'"), (None, "got None"), (1j, "got a complex")])
def test_joint_plant_with_a_non_number(J, needle):
    import qsynth as qs

    with pytest.raises(qs.GainsError) as exc:
        qs.JointPlant(1, J, 0.2)
    assert "inertia J must be a real number" in str(exc.value) and needle in str(exc.value)


def test_joint_plant_stores_floats():
    import qsynth as qs

    p = qs.JointPlant(np.float64(1.0), 2, 0.5)
    assert type(p.Kt) is float and type(p.J) is float
    assert str(p) == "P(s) = 1 / ((2 s + 0.5) s)"
    with pytest.raises(qs.GainsError, match=r"inertia J = nan must be positive"):
        qs.JointPlant(1, np.float64("nan"), 0.2)


@pytest.fixture(scope="module")
def paper_problem():
    import qsynth as qs

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    return qs.DesignProblem(f, qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2)))


@pytest.mark.parametrize(
    "method,options,needles",
    [
        ("paper", {"order": 3}, ["method 'paper' has no option 'order'", "it is an option of convex, fixed-order",
                                 "its options are cutoff, gain"]),
        ("paper", {"cutof": 100.0}, ["no option 'cutof' (did you mean 'cutoff'?)"]),
        ("convex", {"ordr": 3}, ["no option 'ordr' (did you mean 'order'?)", "basis, pole"]),
        ("fixed-order", {"n_randm": 2}, ["did you mean 'n_random'?"]),
        ("convex", {"order": 65}, ["convex order = 65 is outside the supported range 0–64"]),
        ("fixed-order", {"order": 2.5}, ["fixed-order order = 2.5 must be an integer from 1 to 8"]),
        ("Paper", {}, ["unknown synthesis method 'Paper'; choose one of paper, convex, fixed-order"]),
    ],
)
def test_synthesize_names_the_bad_option(paper_problem, method, options, needles):
    import qsynth as qs

    with pytest.raises(qs.DesignError) as exc:
        qs.synthesize(paper_problem, method, **options)
    for n in needles:
        assert n in str(exc.value)


def test_synthesize_positional_option(paper_problem):
    import qsynth as qs

    with pytest.raises(qs.DesignError, match="go by keyword"):
        qs.synthesize(paper_problem, "convex", 4)
    with pytest.raises(qs.DesignError, match="must be a DesignProblem"):
        qs.synthesize("problem", "paper")


def test_synthesize_docstring_lists_every_option_of_every_method():
    """Checked against the synthesizers' real signatures (the docstring is built from source)."""
    import inspect
    from importlib import import_module

    import qsynth as qs

    doc = qs.synthesize.__doc__
    for method, (mod, fn) in qs.METHODS.items():
        f = getattr(import_module(mod), fn)
        section = doc.split(f'method="{method}"')[1].split('method="')[0]
        params = list(inspect.signature(f).parameters.values())[1:]
        assert params, method
        for p in params:
            assert f"    {p.name} = {p.default!r}" in section, (method, p.name)
    assert "cutoff" in doc and "n_random" in doc and "basis" in doc


def test_unstable_r_model_is_refused(tmp_path, capsys):
    model = _write(tmp_path / "R_model.json", '{"kind": "statespace", "A": [[1.0]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]}')
    code, _, err = run(["design", "--continuous", "--r-model", str(model)], capsys)
    line = one_line_error(code, err)
    assert "has a pole at 1, not in the open left half-plane" in line


def test_unstable_discrete_r_model_is_refused(tmp_path, capsys):
    model = _write(tmp_path / "R_model.json", '{"kind": "statespace", "time": "discrete", "dt": 0.0004, '
                   '"A": [[1.2]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]}')
    code, _, err = run(["design", "--r-model", str(model)], capsys)
    line = one_line_error(code, err)
    assert "pole at z = 1.2" in line and "unit circle" in line


@pytest.mark.parametrize(
    "text,needle",
    [
        ('{"kind": "statespace", "A": [[-1.0, 2]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]}', "A has shape 1×2, expected 1×1"),
        ('{"kind": "statespace", "A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]}', "lacks D"),
        ('{"kind": "statespace", "A": [[-1.0]], "B": [["x"]], "C": [[1.0]], "D": [[0]]}', "B is not a matrix of numbers"),
        ('[1, 2]', "is not a qsynth state-space model"),
        ('{"kind": "statespace", "A": [[-1.0]]', "is not a valid model file"),
    ],
)
def test_malformed_model_file(text, needle, tmp_path, capsys):
    model = _write(tmp_path / "R_model.json", text)
    code, _, err = run(["design", "--r-model", str(model)], capsys)
    assert needle in one_line_error(code, err)


def test_library_reprs_are_made_readable(capsys, monkeypatch):
    """A named error whose message quotes a library's system or numpy scalar by repr."""
    import qsynth.app.design_cmd as design_cmd
    from qsynth.core.errors import DataError

    def fail(opts):
        raise DataError("<TransferFunction>: sys[29] has gain np.float64(nan) at np.float64(1.5)\nsecond line")

    monkeypatch.setattr(design_cmd, "design_command", fail)
    code, _, err = run(["design"], capsys)
    assert one_line_error(code, err) == "qsynth: error: a transfer function has gain nan at 1.5"


INTERNAL = "(please report; QSYNTH_TRACEBACK=1 shows the traceback)"


@pytest.mark.parametrize("exc,line", [
    (ValueError("a library's own check failed"), "qsynth: internal error: ValueError: a library's own check failed"),
    (KeyError("Kp"), "qsynth: internal error: KeyError: 'Kp'"),
    (ZeroDivisionError(), "qsynth: internal error: ZeroDivisionError"),
])
def test_a_library_bug_is_an_internal_error_not_bad_input(exc, line, capsys, monkeypatch):
    """A builtin error that no qsynth check named is a bug: exit 1 and one line that says so."""
    import qsynth.app.design_cmd as design_cmd

    def fail(opts):
        raise exc

    monkeypatch.delenv("QSYNTH_TRACEBACK", raising=False)
    monkeypatch.setattr(design_cmd, "design_command", fail)
    code, out, err = run(["design"], capsys)
    assert code == 1 and out == ""
    assert err.strip().splitlines() == [f"{line} {INTERNAL}"]
    assert "Traceback" not in err


def test_the_traceback_of_an_internal_error_on_request(capsys, monkeypatch):
    import qsynth.app.identify_cmd as identify_cmd

    def fail(opts):
        raise KeyError("beta")

    monkeypatch.setenv("QSYNTH_TRACEBACK", "1")
    monkeypatch.setattr(identify_cmd, "identify_command", fail)
    with pytest.raises(KeyError, match="beta"):
        main(["identify", __file__])


def test_named_errors_keep_their_exit_status(capsys, monkeypatch):
    """Input errors (any QsynthError but a solver failure) exit 2, a solver failure 1; a traceback is
    shown for neither, whatever QSYNTH_TRACEBACK says."""
    import qsynth.app.design_cmd as design_cmd
    from qsynth.core.errors import DesignError, SolverFailure, WorkerLost

    monkeypatch.setenv("QSYNTH_TRACEBACK", "1")
    for exc, code in ((DesignError("margin = 2 must lie in [0, 1)"), 2), (SolverFailure("IPOPT stopped"), 1),
                      (WorkerLost("workers died"), 1), (FileNotFoundError(2, "No such file", "x.csv"), 2)):
        def fail(opts, exc=exc):
            raise exc

        monkeypatch.setattr(design_cmd, "design_command", fail)
        got, _, err = run(["design"], capsys)
        assert got == code and one_line_error(got, err, code).startswith("qsynth: error: "), (exc, err)


def test_slow_mode_flag_reaches_the_convex_program_and_is_refused_elsewhere(capsys):
    """``--slow-mode`` on the convex method designs with the slow-mode condition (its note when the
    basis cannot meet it; a design otherwise); on the paper's and the H∞ method it is a
    one-sentence usage error."""
    for method in ("paper", "hinf"):
        code, out, err = run(["design", "--method", method, "--slow-mode"], capsys)
        assert code == 2 and "--slow-mode applies to the convex and fixed-order methods" in err, err
    code, out, err = run(["design", "--method", "convex", "--order", "16", "--slow-mode"], capsys)
    assert code == 1 and "slow-mode condition" in out  # this basis cannot meet it: infeasible, says so
    code, out, err = run(["design", "--method", "convex", "--order", "32", "--slow-mode", "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["status"] == "optimal"


@pytest.mark.slow
def test_slow_mode_flag_reaches_the_fixed_order_nlp(capsys):
    """``--method fixed-order --slow-mode``: order 1 has no parameter left once the DC and the
    slow-mode conditions are met (exit 1, says so); order 2 designs with them."""
    code, out, err = run(["design", "--method", "fixed-order", "--order", "1", "--slow-mode"], capsys)
    assert code == 1 and "none is left to optimize" in out, out
    code, out, err = run(["design", "--method", "fixed-order", "--order", "2", "--slow-mode", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["accepted"] is True
