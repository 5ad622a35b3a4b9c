"""The reproduce job: its records (what it computed), and the files and text rendered from them.

One quick run through the command line serves every test of the module; the job's records are
taken from the same run (the renderer's call of the job is observed, not replaced). That run takes
most of a minute, so the tests on it are marked slow (CI runs them); the table formatter's test
needs no run and stays in the default suite."""

import contextlib
import io
import json
import math

import numpy as np
import pytest

from qsynth.app.cli import main
from qsynth.app.report import command
from qsynth.app.report.text import format_table
from qsynth.jobs.reproduce_records import BASELINE, ReproduceResult

ACCEPTED = ("optimal", "feasible")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """(records, stdout, output folder) of ``qsynth reproduce --quick``."""
    out = tmp_path_factory.mktemp("reproduce")
    seen, job = [], command.run

    def observed(**kw):
        seen.append(job(**kw))
        return seen[-1]

    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(io.StringIO()) as text:
        mp.setattr(command, "run", observed)
        code = main(["reproduce", "--quick", "--out", str(out)])
    assert code == 0, text.getvalue()
    assert len(seen) == 1 and isinstance(seen[0], ReproduceResult)
    return seen[0], text.getvalue(), out


# --- the records ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_every_accepted_design_holds_the_bound_on_the_fit_and_ran_on_the_robot(quick):
    result, _, _ = quick
    dj = result.designs
    labels = {r.label for r in dj.rows}
    assert labels >= {"PID only (Q = 0)", "paper (cutoff 100)", "convex 4", "fixed-order 2"}
    for r in dj.rows:
        if r.design.status in ACCEPTED:
            assert r.design.rs_norm <= dj.problem.bound * (1 + 1e-9), r.label
            assert r.disturbance is not None and r.command is not None, r.label
    assert set(dj.disturbance) == {BASELINE} | {r.label for r in dj.rows if r.design.status in ACCEPTED}


@pytest.mark.slow
def test_the_disturbance_runs_settle_and_a_given_iae_does_not_move_with_the_window(quick):
    result, _, _ = quick
    for label, (_, m) in result.designs.disturbance.items():
        # the paper's table settles; a design with a mode slower than the longest window gets no IAE
        assert m.settled or (not math.isfinite(m.iae) and not label.startswith(("paper", "PID"))), (label, m)
        if m.returns_to_zero and math.isfinite(m.iae):
            assert abs(m.iae_half_change) < 0.01, (label, m)


@pytest.mark.slow
def test_the_ratios_are_to_the_pid_baseline_and_the_paper_design(quick):
    result, _, _ = quick
    dj = result.designs
    base = dj.baseline
    paper = dj.commands[dj.paper_label][1]
    for r in dj.rows:
        if r.disturbance is not None:
            assert r.peak_ratio == pytest.approx(r.disturbance.peak / base.peak, rel=1e-12)
            assert r.command_iae_ratio == pytest.approx(r.command.iae / paper.iae, rel=1e-12)
    assert [r.command_iae_ratio for r in dj.rows if r.label == dj.paper_label] == [1.0]


@pytest.mark.slow
def test_fig7_peaks_lie_on_the_grid_below_the_bound(quick):
    result, _, _ = quick
    dj = result.designs
    assert [p.design for p in dj.peaks] == [r.label for r in dj.shown]
    for p, r in zip(dj.peaks, dj.shown):
        assert p.at_rad_s in dj.curves.omega
        assert p.max_rq_grid <= r.rs_norm_fit_exact * (1 + 1e-6)


@pytest.mark.slow
def test_the_violation_case_goes_unstable_at_a_frequency_above_the_data(quick):
    result, _, _ = quick
    v, lc = result.violation.case, result.violation.diagnosis.limit_cycle
    assert v.before.rs_norm > 1 and v.after.rs_norm <= v.after.bound * (1 + 1e-9)
    assert not v.runs["before"][1].stable and v.runs["after"][1].stable
    assert lc.deviation.freq_rad_s > v.identification.data[3].omega[-1] and lc.deviation.half_ptp > 0
    assert lc.window_s[0] < lc.window_s[1]


@pytest.mark.slow
def test_the_step_etfe_gaps_name_both_joints_and_their_saturation(quick):
    result, _, _ = quick
    gaps = result.identification.step_gaps
    assert set(gaps) == {2, 3}
    for g in gaps.values():
        assert g.saturated_samples > 0 and g.saturated_ms == pytest.approx(0.4 * g.saturated_samples)
        assert g.band_rad_s[0] < g.band_rad_s[1]


# --- the files and the text rendered from them -----------------------------------------------------


@pytest.mark.slow
def test_results_json_holds_the_records_numbers_under_its_keys(quick):
    result, _, out = quick
    doc = json.loads((out / "results.json").read_text())
    assert list(doc) == ["units", "weight", "paper_cases", "paper_cases_sampled", "identification", "baseline_gains",
                         "designs_joint3", "step_command", "fig07", "violation", "two_payload", "joints",
                         "paper_cases_sampled_table", "table"]
    joints = doc["joints"]
    assert [r["joint"] for r in joints["rows"]] == [r.joint for r in result.joints.rows] == [2, 3]
    for r, rec in zip(joints["rows"], result.joints.rows):
        assert r["rs_norm_data"] == rec.design.rs_norm and r["certified_on_data"] == rec.certified
    assert set(joints["not_designed"]) == {"1"} and joints["robot_together"] == result.joints.run.message
    rows = doc["designs_joint3"]["rows"]
    assert [r["method"] for r in rows] == [r.label for r in result.designs.rows]
    for r, rec in zip(rows, result.designs.rows):
        assert r["rs_norm"] == rec.design.rs_norm and r["rs_norm_fit_exact"] == rec.rs_norm_fit_exact
    dist = doc["designs_joint3"]["disturbance"]
    assert set(dist) == set(result.designs.disturbance)
    for k, m in dist.items():
        assert (m["iae"] is None) == (not math.isfinite(result.designs.disturbance[k][1].iae))
    v = doc["violation"]
    assert v["rs_norm_before"] == result.violation.case.before.rs_norm
    assert v["diagnosis"]["limit_cycle"]["deviation"]["freq_rad_s"] == result.violation.diagnosis.limit_cycle.deviation.freq_rad_s
    assert set(doc["identification"]["step_etfe"]["joint 3"]) == {
        "as run", "saturated_samples", "saturated_ms", "band_rad_s", "no saturation", "alone", "alone, no saturation"}
    assert [r["design"] for r in doc["two_payload"]["rows"]] == [r.design for r in result.two_payload.rows]
    assert doc["table"] in quick[1]


@pytest.mark.slow
def test_report_and_figures_in_the_papers_order(quick):
    _, _, out = quick
    report = (out / "report.md").read_text()
    captions = [report.index(f"*Fig. {k}*") for k in range(7, 14)]
    assert captions == sorted(captions)
    assert "Hz" in report and "settles" in report and "saturation" in report
    assert (out / "fig09_step_disturbance.png").exists() and len(list(out.glob("*.png"))) == 9


@pytest.mark.slow
def test_stdout_prints_the_tables_and_the_sentences(quick):
    result, text, _ = quick
    for needle in ("The paper's two design cases (LTI):", "‖RQ‖∞ exact (fit)", "Violation case: ‖RQ‖∞ =",
                   "Step ETFE minus H1", "Step command 0.5 rad"):
        assert needle in text
    for r in result.designs.rows:
        assert r.label in text


def test_format_table_aligns_and_marks_missing_values():
    t = format_table([{"a": "x", "b": 1.23456}, {"a": "longer", "b": None}, {"a": "y", "b": np.inf}],
                     [("a", "name", "s"), ("b", "value", ".2f")])
    lines = t.splitlines()
    assert lines[0].startswith("name  ") and set(lines[1].replace(" ", "")) == {"-"}
    assert lines[2].split() == ["x", "1.23"] and lines[3].split() == ["longer", "—"] and lines[4].split() == ["y", "—"]
    assert len({len(x) for x in lines}) == 1
