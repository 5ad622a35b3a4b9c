"""Design files into C: text that reaches the generated code is made safe or refused, a design
file's Q is re-certified against the models it records, and a failed export writes nothing."""

import contextlib
import copy
import hashlib
import io
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

import qsynth as qs
from qsynth.app.cli import main
from qsynth.codegen.design_file import MAX_Q_STATES, r_models_record
from qsynth.codegen.design_verify import NORM_RTOL, verify_design
from qsynth.core.errors import ExportError
from qsynth.core.lti import as_ss, freqresp

#: Closes the header comment, includes a file and declares a variable, then reopens a comment.
PAYLOAD = 'x */ #include "/etc/passwd" int injected = 1; /*'
#: What must never appear in the code outside comments.
MARKERS = ("passwd", "injected")


@pytest.fixture(scope="module")
def design_doc():
    """The JSON of the default ``qsynth design --json`` (discrete paper design), as a user writes it."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["design", "--json"]) == 0
    return json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def cc():
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def export(doc, tmp_path, capsys, *extra, path=None, out=None):
    """``qsynth export`` of ``doc`` written to ``path``: (exit code, stdout, stderr, output folder)."""
    path = tmp_path / "design.json" if path is None else path
    if doc is not None:
        path.write_text(json.dumps(doc))
    out = tmp_path / "c" if out is None else out
    code = main(["export", "--c", str(out), "--design", str(path), "--vectors", "10", *extra])
    cap = capsys.readouterr()
    return code, cap.out, cap.err, out


def refused(code, err, *needles):
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("qsynth: error:") and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def _comments(src: str) -> list[tuple[int, int]]:
    """(start, end) of every C comment, with string and character literals skipped."""
    spans, i, n = [], 0, len(src)
    while i < n:
        if src.startswith("/*", i):
            j = src.find("*/", i + 2)
            assert j >= 0, f"comment opened at {i} is never closed"
            spans.append((i, j + 2))
            i = j + 2
        elif src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
            spans.append((i, j))
            i = j
        elif src[i] in "\"'":
            q, j = src[i], i + 1
            while src[j] != q:
                assert src[j] != "\n", f"unterminated literal at {i}"
                j += 2 if src[j] == "\\" else 1
            i = j + 1
        else:
            i += 1
    return spans


def _code_only(src: str) -> str:
    out, last = [], 0
    for a, b in _comments(src):
        out.append(src[last:a])
        last = b
    return "".join(out) + src[last:]


def check_header(h: str, guard: str) -> None:
    """The header comment opens at the top, every line of it is a comment line, and its first ``*/``
    is the one on its own last line, right before the include guard; no comment holds ``/*``."""
    spans = _comments(h)
    a, b = spans[0]
    assert a == 0 and h.startswith("/*\n")
    assert h[b - 4:b] == "\n */" and h[b:].lstrip("\n").startswith(f"#ifndef {guard}"), h[b - 200:b + 40]
    for line in h[3:b - 4].split("\n"):
        assert line == " *" or line.startswith(" * "), line
    for s, e in spans:
        assert "/*" not in h[s + 2:e - 2], h[s:e]
    assert "\\\n" not in h and "??" not in h  # no line splice, no trigraph
    assert all(" " <= c <= "~" or c == "\n" for c in h[:b]), "the header comment is printable ASCII"


def check_clean_export(out, cc, name="qsynth_ctrl"):
    """Every generated file: comments closed where intended, no payload outside comments; and the
    sources compile with -std=c99 -Wall -Werror (skipped without a compiler, after the parse)."""
    for nm in (name, name + "_f32"):
        check_header((out / f"{nm}.h").read_text(), f"{nm.upper()}_H")
    sources = sorted(out.glob("*.c")) + sorted(out.glob("*.h"))
    assert len(sources) == 9  # two variants × (API .h, .c, CasADi .c, .h) and the driver
    for p in sources:
        code = _code_only(p.read_text())
        for m in MARKERS:
            assert m not in code, f"{p.name}: {m!r} outside a comment"
    if not cc:
        pytest.skip("no C compiler ('cc', 'gcc', 'clang' not on PATH and $CC unset): the comment parse passed, "
                    "the compile check is skipped")
    for p in sorted(out.glob("*.c")):
        for flags in ([], ["-DTEST_F32"]) if p.name == "test_driver.c" else ([],):
            r = subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-fsyntax-only", *flags, "-I", str(out), str(p)],
                               capture_output=True, text=True, timeout=120)
            assert r.returncode == 0, r.stderr


def _set(doc, path, value):
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value


def _string_leaves(x, path=()):
    if isinstance(x, str):
        yield path
    elif isinstance(x, dict):
        for k, v in x.items():
            yield from _string_leaves(v, path + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _string_leaves(v, path + (i,))


def _snapshot(folder):
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))}


# -- text into C -------------------------------------------------------------------------------------
def test_comment_rendering_cannot_close_or_open_a_comment():
    """Random strings over the characters that matter: the rendering is printable ASCII with no
    comment delimiter, no trigraph start and no final backslash, and keeps safe text as it is."""
    from qsynth.codegen.header_comment import comment_safe

    rng = np.random.default_rng(0)
    alphabet = list("*/?\\ a\n\t\r\x00\x7f\u00e9\u2016") + ["*/", "/*", "??/"]
    for _ in range(3000):
        text = "".join(rng.choice(alphabet, size=int(rng.integers(0, 12))))
        out = comment_safe(text)
        assert all(" " <= c <= "~" for c in out), repr(out)
        assert "*/" not in out and "/*" not in out and "??" not in out and not out.endswith("\\"), (text, out)
    safe = "R = model file /data/R.csv, ||R Q||inf = 0.37"
    assert comment_safe(safe) == safe
    assert comment_safe("a\\") == "a<U+005C>" and comment_safe("x */ y") == "x * / y"


def test_templates_are_package_data_filled_in_one_pass():
    """Every template shipped in the package is valid and fully filled; a value is inserted as it
    is (a placeholder inside it stays text); missing, extra or non-text values are refused."""
    from importlib import resources
    from string import Template

    from qsynth.codegen.c_template import render, template_text

    shipped = sorted(p.name for p in (resources.files("qsynth.codegen") / "templates").iterdir())
    assert shipped == ["api.c.in", "api.h.in", "test_driver.c.in"]
    for name in shipped:
        t = Template(template_text(name))
        assert t.is_valid() and t.get_identifiers(), name
        keys = t.get_identifiers()
        text = render(name, **{k: f"<{k}>" for k in keys})
        assert "$" not in text and all(f"<{k}>" in text for k in keys), name
    out = render("test_driver.c.in", name="${up}", up="X")
    assert '#include "${up}.h"' in out and "CTRL_NP X_NP" in out
    with pytest.raises(ExportError, match=r"placeholders \['name', 'up'\], given \['name'\]"):
        render("test_driver.c.in", name="a")
    with pytest.raises(ExportError, match="given \\['extra', 'name', 'up'\\]"):
        render("test_driver.c.in", name="a", up="A", extra="x")
    with pytest.raises(ExportError, match="takes text only, got up"):
        render("test_driver.c.in", name="a", up=1)


@pytest.mark.parametrize("field", ["method", "status", "order"])
def test_injection_in_a_checked_field_is_refused(field, design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    doc[field] = PAYLOAD
    code, _, err, out = export(doc, tmp_path, capsys)
    line = refused(code, err, field)
    assert "\n" not in line and not out.exists()


@pytest.mark.parametrize("field", ["Q_zpk", "R_source"])
def test_injection_in_a_descriptive_field_never_reaches_the_code(field, design_doc, tmp_path, capsys, cc):
    """Q and R in the header come from the verified matrices, not from the file's text."""
    doc = copy.deepcopy(design_doc)
    true_zpk = design_doc["Q_zpk"]  # what the design command wrote from the matrices
    doc[field] = PAYLOAD
    code, _, err, out = export(doc, tmp_path, capsys)
    assert code == 0, err
    h = (out / "qsynth_ctrl.h").read_text()
    assert "injected" not in h and true_zpk in h
    check_clean_export(out, cc)


def test_injection_in_every_text_field(design_doc, tmp_path, capsys):
    """Every string of the file in turn: refused with one line, or exported with a sound header."""
    leaves = list(_string_leaves(design_doc))
    assert len(leaves) >= 15
    outcomes = {}
    for k, path in enumerate(leaves):
        doc = copy.deepcopy(design_doc)
        _set(doc, path, PAYLOAD + "\n\t\x00??/\\")
        d = tmp_path / f"case{k}"
        d.mkdir()
        code, _, err, out = export(doc, d, capsys)
        if code == 0:
            check_header((out / "qsynth_ctrl.h").read_text(), "QSYNTH_CTRL_H")
            for p in out.iterdir():
                assert not any(m in _code_only(p.read_text()) for m in MARKERS), (path, p.name)
        else:
            refused(code, err)
            assert not out.exists()
        outcomes[path] = code
    assert outcomes[("method",)] == 2 and outcomes[("R_models", 0, "kind")] == 2 and outcomes[("Q_zpk",)] == 0


def test_injection_in_a_model_origin_path(design_doc, tmp_path, capsys, cc):
    """The origin path is the one file string the header shows: made safe, not refused."""
    doc = copy.deepcopy(design_doc)
    doc["R_models"][0]["origin"] = {"kind": "model file", "path": PAYLOAD + "\n??/\\", "sha256": "0" * 64}
    code, _, err, out = export(doc, tmp_path, capsys)
    assert code == 0, err
    h = (out / "qsynth_ctrl.h").read_text()
    assert "x * / #include" in h and "/ *<U+000A>? ?/\\ (sha256" in h  # shown, but harmless
    check_clean_export(out, cc)


def test_design_path_with_comment_delimiters(design_doc, tmp_path, capsys, cc):
    """A design file at …/x */ #include "passwd" int injected = 1; /*/design.json, exported into a
    folder whose path holds */ too."""
    folder = tmp_path / "x *" / ' #include "passwd" int injected = 1; ' / "*"
    folder.mkdir(parents=True)
    path = folder / "design.json"
    assert "*/" in str(path) and "/*" in str(path)
    out = tmp_path / "o*" / "c"
    out.parent.mkdir()
    code, _, err, out = export(design_doc, tmp_path, capsys, path=path, out=out)
    assert code == 0, err
    h = (out / "qsynth_ctrl.h").read_text()
    assert hashlib.sha256(path.read_bytes()).hexdigest() in h  # the file is named by its bytes too
    check_clean_export(out, cc)


@pytest.mark.parametrize("name", ["x */", "int", "_Bool", "_ctrl", "casadi_step", "test_driver", "a" * 41, "ctrl\n",
                                  "9lives", "ctrl-1"])
def test_bad_names_are_refused(name, design_doc, tmp_path, capsys):
    code, _, err, out = export(design_doc, tmp_path, capsys, "--name", name)
    refused(code, err, "name")
    assert not out.exists()


def test_a_valid_name_prefixes_everything(design_doc, tmp_path, capsys, cc):
    code, _, err, out = export(design_doc, tmp_path, capsys, "--name", "joint3")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["joint3.h", "joint3.c", "joint3_casadi.c", "joint3_casadi.h", "joint3_f32.h", "joint3_f32.c",
         "joint3_f32_casadi.c", "joint3_f32_casadi.h", "joint3_vectors.csv", "test_driver.c"])
    check_clean_export(out, cc, "joint3")


@pytest.mark.parametrize("path,value", [
    (("rs_norm",), "0.37"), (("bound",), True), (("controller", "Ts"), "0.0004"), (("controller", "gains", "Kp"), None),
    (("controller", "Q", "A", 0, 0), "0.9"), (("controller", "plant", "J"), [0.0375]),
    (("R_models", 0, "model", "C", 0, 0), "1e3"),
])
def test_numbers_must_be_json_numbers(path, value, design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    _set(doc, path, value)
    code, _, err, out = export(doc, tmp_path, capsys)
    refused(code, err)
    assert not out.exists()


def test_nan_in_the_file_is_refused(design_doc, tmp_path, capsys):
    path = tmp_path / "design.json"
    path.write_text(json.dumps(design_doc).replace(f'"rs_norm": {design_doc["rs_norm"]!r}', '"rs_norm": NaN', 1))
    assert "NaN" in path.read_text()
    code, _, err, _ = export(None, tmp_path, capsys, path=path)
    refused(code, err, "NaN")


# -- the certificate is re-verified ------------------------------------------------------------------
def test_the_header_states_the_recomputed_certificate(design_doc, tmp_path, capsys):
    code, _, err, out = export(design_doc, tmp_path, capsys)
    assert code == 0, err
    h = (out / "qsynth_ctrl.h").read_text()
    assert f"||R Q||inf = {design_doc['rs_norm']:.4f} exact (Hamiltonian)" in h and "recomputed on export" in h
    assert "R = perturbed plant (J x 1.6, B x 1.2, delay 0.6 ms, exact), sampled at Ts = 0.0004 s" in h
    # the design is in z: its polynomials and Q are labelled so, never as s-polynomials
    assert "[coefficients of descending powers of z (discrete)]" in h and "Q(z): zeros and poles in the z-plane" in h
    assert "s-polynomials" not in h and "powers of s" not in h


def test_recomputed_norm_equals_the_designs(design_doc):
    v = verify_design(design_doc)
    assert abs(v.rs_norm - design_doc["rs_norm"]) <= NORM_RTOL * design_doc["rs_norm"]
    assert v.order == design_doc["order"] == v.Q.nstates and v.exact


def _stable_q(n, dt, seed=0):
    rng = np.random.default_rng(seed)
    A = np.diag(rng.uniform(0.1, 0.9, n))
    return {"dt": dt, "A": A.tolist(), "B": np.ones((n, 1)).tolist(), "C": (1e-3 * np.ones((1, n))).tolist(),
            "D": [[0.0]]}


@pytest.mark.parametrize("order_field", ["keep", "match"])
def test_a_swapped_order_400_q_is_refused(order_field, design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    doc["controller"]["Q"] = _stable_q(400, doc["controller"]["Q"]["dt"])
    if order_field == "match":
        doc["order"] = 400
    code, _, err, out = export(doc, tmp_path, capsys)
    line = refused(code, err)
    assert "400" in line and str(MAX_Q_STATES) in line
    assert not out.exists()


@pytest.mark.parametrize("how", ["gain", "pole"])
def test_a_subtly_different_q_of_the_same_order_is_refused(how, design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    Q = doc["controller"]["Q"]
    if how == "gain":
        Q["C"] = (1.001 * np.array(Q["C"])).tolist()
    else:
        A = np.array(Q["A"])
        Q["A"] = (A + 1e-4 * np.eye(A.shape[0])).tolist()
    code, _, err, out = export(doc, tmp_path, capsys)
    refused(code, err, "rs_norm", f"{design_doc['rs_norm']:.10g}")
    assert not out.exists()


def test_an_edited_norm_is_refused(design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    doc["rs_norm"] = 0.1
    code, _, err, _ = export(doc, tmp_path, capsys)
    refused(code, err, "rs_norm = 0.1", "recomputed")


def test_a_norm_above_the_bound_is_refused(design_doc, tmp_path, capsys):
    """R recorded 10× larger: ‖R Q‖∞ ≈ 3.7 > 0.95, whatever the file claims."""
    doc = copy.deepcopy(design_doc)
    m = doc["R_models"][0]["model"]
    m["C"] = (10 * np.array(m["C"])).tolist()
    code, _, err, _ = export(doc, tmp_path, capsys)
    refused(code, err, "not below the bound 0.95")


@pytest.mark.parametrize("value", ["no", "true", 1, None, False, [True]])
def test_accepted_must_be_the_json_boolean_true(value, design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    doc["accepted"] = value
    code, _, err, out = export(doc, tmp_path, capsys)
    refused(code, err, "not accepted", "accepted")
    assert not out.exists()


@pytest.mark.parametrize("field,value,needle", [
    ("status", "violated", "status 'violated'"),
    ("usable", False, "'usable' = False"),
    ("order", 3, "order 3"),
    ("order", True, "order True"),
    ("bound", 1.5, "above 1"),
    ("rs_norm_exact", False, "rs_norm_exact"),
])
def test_other_claims_are_checked(field, value, needle, design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    doc[field] = value
    code, _, err, _ = export(doc, tmp_path, capsys)
    refused(code, err, needle)


def test_a_file_without_models_asks_for_a_new_one(design_doc, tmp_path, capsys):
    doc = copy.deepcopy(design_doc)
    del doc["R_models"]
    code, _, err, _ = export(doc, tmp_path, capsys)
    refused(code, err, "re-run qsynth design --json")


def test_frequency_data_designs_are_re_verified(case1, perturbed):
    """A design on frequency data (coherence, Welch averages): the recorded data and fit give back
    its norm by every route; data scaled up afterwards do not."""
    _, _, f = case1
    R = qs.deviation(f, perturbed, pade_order=3)
    w = np.geomspace(1.0, 3000.0, 120)
    data = qs.FrequencyData(w, freqresp(R, w), np.full(w.size, 0.98), "R", 20)
    from qsynth.core.band_peak import band_sup

    # a true bound on |R| where the data were not measured (below 1 and above 3000 rad/s)
    r_outside = 1.05 * max(band_sup(R, 0.0, 1.0)[0], band_sup(R, 3000.0, np.inf)[0])
    problem = qs.DesignProblem(f, data, r_outside=r_outside)
    d = qs.synthesize(problem, "paper", cutoff=100.0)
    assert d.accepted and not d.rs_exact
    Q = as_ss(d.Q)
    doc = {"method": d.method, "status": d.status, "accepted": True, "order": d.order, "bound": d.bound,
           "rs_norm": d.rs_norm, "rs_norm_exact": d.rs_exact, "certificate": d.certificate.as_dict(),
           "controller": {"Q": {"dt": 0.0, **{k: np.asarray(getattr(Q, k)).tolist() for k in "ABCD"}}},
           "R_models": r_models_record(problem, [{"kind": "frequency data", "path": "R.csv", "sha256": "a" * 64}])}
    doc = json.loads(json.dumps(doc))  # as read back from the file
    v = verify_design(doc)
    assert v.rs_norm == pytest.approx(d.rs_norm, rel=NORM_RTOL) and not v.exact
    assert v.checks[0].kind == "data+fit" and v.checks[0].data_norm is not None
    tampered = copy.deepcopy(doc)
    for k in ("re", "im"):
        tampered["R_models"][0]["data"][k] = (3 * np.array(doc["R_models"][0]["data"][k])).tolist()
    with pytest.raises(ExportError, match="recomputed"):
        verify_design(tampered)


# -- nothing partial -----------------------------------------------------------------------------------
@pytest.fixture
def existing_out(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    (out / "qsynth_ctrl.h").write_text("/* an earlier export */\n")
    return out


def _fail_vectors(*args, **kwargs):
    raise ExportError("simulated failure of the test-vector check")


@pytest.mark.parametrize("exists", [True, False])
def test_a_failure_after_the_code_is_written_leaves_nothing(exists, design_doc, tmp_path, capsys, monkeypatch,
                                                             existing_out):
    """The C files are generated, then a check fails: the output folder is as it was."""
    import qsynth.codegen.c_export as ex

    monkeypatch.setattr(ex, "make_test_vectors", _fail_vectors)
    out = existing_out if exists else tmp_path / "new"
    before = _snapshot(tmp_path)
    code, _, err, _ = export(design_doc, tmp_path, capsys, out=out)
    refused(code, err, "simulated failure")
    after = _snapshot(tmp_path)
    after.pop("design.json")
    before.pop("design.json", None)
    assert after == before
    assert exists == out.exists()


def test_a_failure_while_moving_files_into_place_is_rolled_back(design_doc, tmp_path, capsys, monkeypatch,
                                                                existing_out):
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 4:  # after an old file was set aside and two new ones moved in
            raise OSError(28, "No space left on device")
        return real(src, dst)

    before = _snapshot(existing_out)
    monkeypatch.setattr(os, "replace", flaky)
    code, _, err, _ = export(design_doc, tmp_path, capsys, out=existing_out)
    monkeypatch.undo()
    refused(code, err, "No space left on device")
    assert len(calls) >= 4 and _snapshot(existing_out) == before
    assert not [p for p in tmp_path.rglob(".qsynth-export-*")]


def test_a_refused_design_leaves_an_existing_folder_alone(design_doc, tmp_path, capsys, existing_out):
    doc = copy.deepcopy(design_doc)
    doc["accepted"] = "no"
    before = _snapshot(existing_out)
    code, _, err, _ = export(doc, tmp_path, capsys, out=existing_out)
    refused(code, err)
    assert _snapshot(existing_out) == before


def test_a_successful_export_keeps_other_files(design_doc, tmp_path, capsys, existing_out):
    code, _, err, _ = export(design_doc, tmp_path, capsys, out=existing_out)
    assert code == 0, err
    assert (existing_out / "notes.txt").read_text() == "mine\n"
    assert "earlier export" not in (existing_out / "qsynth_ctrl.h").read_text()
    assert len(list(existing_out.iterdir())) == 11
    assert not [p for p in tmp_path.rglob(".qsynth-export-*")]


@pytest.mark.slow
def test_cli_design_on_data_and_a_model_exports_re_verified(tmp_path, capsys, cc):
    """identify → design --r-data --r-model --json → export: both models recorded and re-verified;
    the data file changed afterwards does not matter (the data are in the design file)."""
    import control as ct

    from qsynth.models.excitation import multisine

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2))
    Ts, n = 400e-6, 12500
    xi = multisine(n, Ts, (0.5, 300.0), amplitude=0.05, seed=1)
    beta = ct.forced_response(ct.sample_system(R, Ts, method="tustin"), U=xi).outputs
    rec = tmp_path / "rec.csv"
    np.savetxt(rec, np.column_stack([xi, beta]), delimiter=",", header="xi,beta", comments="")
    assert main(["identify", str(rec), "--out", str(tmp_path), "--fit-order", "4"]) == 0
    capsys.readouterr()
    # the data end at 300 Hz, below Nyquist: state a true bound on |R| outside them (1.1 × its H∞ norm)
    r_out = 1.1 * qs.hinf_norm(R).value
    assert main(["design", "--r-data", str(tmp_path / "R.csv"), "--r-model", str(tmp_path / "R_model.json"),
                 "--cutoff", "100", "--r-outside", f"{r_out:.6g}", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    kinds = [(m["kind"], m["origin"]["kind"]) for m in doc["R_models"]]
    assert kinds == [("data+fit", "frequency data"), ("rational", "model file")]
    assert doc["R_models"][0]["origin"]["sha256"] == hashlib.sha256((tmp_path / "R.csv").read_bytes()).hexdigest()
    (tmp_path / "R.csv").write_text("not the data any more\n")
    code, _, err, out = export(doc, tmp_path, capsys)
    assert code == 0, err
    h = (out / "qsynth_ctrl.h").read_text()
    assert "2 models of R" in h and "R1 = frequency data" in h and "R2 = model file" in h
    assert f"||R Q||inf = {doc['rs_norm']:.4f} bounded on the data" in h
    check_clean_export(out, cc)
