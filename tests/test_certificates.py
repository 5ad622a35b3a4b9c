"""Certificates (issue 10) and model sets (issue 12): what a design proves, against what.

A certificate is checked against the truth it cannot see: frequency-data cases keep their true
rational R (:mod:`qsynth.jobs.frf_cases`), and no accepted design may have a true ‖RQ‖∞ above
the bound. Model sets are checked model by model with the exact norm.
"""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import DEFAULT_TS, freqresp, hinf_norm
from qsynth.synth import synthesize
from qsynth.jobs.frf_cases import frf_cases, true_rs_norm
from qsynth.models.deviation_model import RADIUS_SIGMAS, UNRESOLVED_FACTOR, coherence_radius, deviation_model

FAST = [("paper", {}), ("convex", {"order": 8}), ("fixed-order", {"order": 2})]
FULL = FAST + [("convex", {"order": 16}), ("fixed-order", {"order": 4})]


@pytest.fixture(scope="module")
def cases():
    return {c.name: c for c in frf_cases()}


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    return plant, qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=DEFAULT_TS)


def _true_outside(case) -> float:
    """The true sup |R| where the case's data were not measured (below and above the band)."""
    from qsynth.core.band_peak import band_sup

    lo, hi = case.data.omega[0], case.data.omega[-1]
    return max(band_sup(case.true_R, 0.0, lo)[0], band_sup(case.true_R, hi, np.inf)[0])


def _no_false_acceptance(case, methods):
    """Every method on the case's data with a true bound on |R| outside their band stated."""
    prob = qs.DesignProblem(case.factors, case.data, r_outside=_true_outside(case))
    out = []
    for method, kw in methods:
        d = synthesize(prob, method, **kw)
        true = true_rs_norm(case, d.Q)
        assert not (d.accepted and true > prob.bound * (1 + 1e-9)), (
            f"{case.name} {method}{kw}: accepted with certified {d.rs_norm:.4f} but true ‖RQ‖∞ {true:.4f}")
        # the certificate's norm is the design's verified norm, and it bounds the truth where it is accepted
        assert d.certificate.norm == pytest.approx(d.rs_norm)
        out.append((d, true))
    return out


@pytest.mark.parametrize("name", ["mode-between-points", "mode-beyond-band", "smooth-to-1000"])
def test_no_accepted_design_breaks_the_true_bound(cases, name):
    res = _no_false_acceptance(cases[name], FAST)
    assert any(d.accepted for d, _ in res), "the suite must accept something, or it proves nothing"


def test_data_short_of_the_axis_are_not_accepted_without_a_stated_bound(cases):
    """Data that stop below Nyquist and start above the grid: the certificate states what it
    tolerates there and is not accepted until a bound on |R| there is stated."""
    case = cases["smooth-to-1000"]
    d = synthesize(qs.DesignProblem(case.factors, case.data), "convex", order=8)
    assert not d.accepted
    (mc,) = d.certificate.models
    above = [b for b in mc.outside if b.side == "above"][0]
    assert above.lo == pytest.approx(1000.0) and above.tolerated == pytest.approx(0.95 / above.q_peak)
    assert any(f"holds only if |R| ≤ {above.tolerated:.4g} above 1000 rad/s" in r for r in d.certificate.reasons)
    assert "holds only if" in d.certificate.paragraph()


@pytest.mark.slow
@pytest.mark.parametrize("name", [c.name for c in frf_cases()])
def test_no_accepted_design_breaks_the_true_bound_full(cases, name):
    _no_false_acceptance(cases[name], FULL)


def test_a_peak_between_points_is_found_and_assumed_larger(cases):
    case = cases["mode-between-points"]
    m = qs.DesignProblem(case.factors, case.data).models[0]
    assert m.unresolved, "a ζ = 0.002 mode between points of 1.9 % spacing is not resolved by the data"
    wr = float(case.description.split(" at ")[1].split(" rad/s")[0])
    assert any(u.lo <= wr <= u.hi for u in m.unresolved)
    for u in m.unresolved:
        assert u.assumed == pytest.approx(UNRESOLVED_FACTOR * u.seen)
        # the data alone (the two neighbours) show far less than the true peak
        assert u.seen > np.max(np.abs(case.data.values[(case.data.omega >= u.lo) & (case.data.omega <= u.hi)])) * 0.999


def test_data_points_alone_would_have_missed_the_peak(cases, case1):
    """Why the fit and the unresolved-peak rule are needed: a Q designed against the data points
    only (the envelope of the data, no fit) meets the bound at the points and breaks it between."""
    case = cases["mode-between-points"]
    fd = case.data
    w = fd.omega
    # a "model" that is just the data: |Q| = 0.95/|R_k| at every point, Q_min elsewhere does not matter
    q_at_points = 0.95 / np.abs(fd.values)
    between = np.sqrt(w[:-1] * w[1:])
    R_between = np.abs(freqresp(case.true_R, between))
    q_between = np.interp(np.log(between), np.log(w), q_at_points)
    assert np.max(R_between * q_between) > 2.0


def test_beyond_band_the_rolloff_is_what_holds(cases):
    case = cases["mode-beyond-band"]
    prob = qs.DesignProblem(case.factors, case.data)
    hi = case.data.omega[-1]
    assert prob.q_hf_frequency == pytest.approx(hi), "above the data, the noise corner moves to the data's top"
    d = synthesize(prob, "convex", order=16)
    mc = d.certificate.models[0]
    assert mc.q_outside is not None and mc.q_outside <= 2 * prob.q_hf_bound
    assert "tolerated" in mc.sentence(prob.bound)


def test_coherence_radius_matches_the_h1_estimators_spread():
    """The radius's ε = √(1−γ²)/(|γ|√(2 n_d)) against a Monte-Carlo of scipy's H1 estimate: output
    noise of known level on a unit gain, n_d Welch segments; the spread of |H1| at one bin."""
    import scipy.signal as sps

    rng = np.random.default_rng(3)
    nper, nd = 256, 16
    n = nper * (nd + 1) // 2 + nper // 2
    mags, cohs = [], []
    for _ in range(300):
        x = rng.standard_normal(n)
        y = x + 0.5 * rng.standard_normal(n)
        kw = dict(nperseg=nper, noverlap=nper // 2, window="hann")
        _, pxx = sps.welch(x, **kw)
        _, pxy = sps.csd(x, y, **kw)
        _, coh = sps.coherence(x, y, **kw)
        mags.append(np.abs(pxy[40] / pxx[40]))
        cohs.append(coh[40])
    averages = 1 + (n - nper) // (nper // 2)
    predicted = coherence_radius(np.array([0.8]), averages)[0] / RADIUS_SIGMAS  # γ² = 1/(1 + 0.25)
    measured = np.std(mags)
    # Hann with 50 % overlap makes the averages partly dependent: the spread is within a factor 1.5
    assert predicted / 1.5 < measured < predicted * 1.5, (predicted, measured)


def test_averages_are_recorded_by_the_estimator():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(4096)
    fd = qs.estimate_deviation(x, 0.5 * x + 0.01 * rng.standard_normal(4096), 400e-6, nperseg=512)
    assert fd.averages == 1 + (4096 - 512) // 256


def test_model_set_keeps_every_model_within_the_bound(case1):
    plant, f = case1
    R1 = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.0, delay=2.0e-3))  # a delay: high frequency
    R2 = qs.deviation(f, qs.perturbed_plant(plant, inertia=0.45, damping=2.0))  # a lighter joint
    prob = qs.DesignProblem(f, [R1, R2])
    single = qs.DesignProblem(f, R1)
    for method, kw in FAST:
        d = synthesize(prob, method, **kw)
        assert d.accepted, (method, d.message)
        assert len(d.certificate.models) == 2
        for R, mc in zip((R1, R2), d.certificate.models):
            exact = hinf_norm(R * d.Q).value
            assert exact <= prob.bound * (1 + 1e-9)
            assert mc.norm == pytest.approx(exact, rel=1e-6)
        assert d.rs_norm == pytest.approx(max(m.norm for m in d.certificate.models))
    # the set matters: the convex design for R1 alone breaks R2
    d1 = synthesize(single, "convex", order=8)
    assert hinf_norm(R2 * d1.Q).value > prob.bound


def test_bad_model_sets_are_named_errors(case1):
    plant, f = case1
    with pytest.raises(qs.DataError, match="empty"):
        qs.DesignProblem(f, [])
    with pytest.raises(qs.DataError, match="model 2 of 2"):
        qs.DesignProblem(f, [qs.deviation(f, qs.perturbed_plant(plant, inertia=1.2)), "R.csv"])
    with pytest.raises(qs.UnstableError, match="pole"):
        qs.DesignProblem(f, [qs.deviation(f, qs.perturbed_plant(plant, inertia=1.2)),
                             qs.lti.as_ss(ct.tf([1.0], [1.0, -1.1], DEFAULT_TS))])


def test_a_violating_design_has_a_certificate_that_says_why(case1):
    plant, f = case1
    R = qs.deviation(f, qs.perturbed_plant(plant, inertia=1.6, damping=1.2, delay=0.6e-3))
    d = synthesize(qs.DesignProblem(f, R), "paper", gain=50.0)
    assert not d.accepted and not d.certificate.accepted
    assert any("exceeds" in r for r in d.certificate.reasons)
    assert "NOT accepted" in d.certificate.paragraph()
    json.dumps(d.certificate.as_dict())  # plain fields


def test_deviation_model_validates_its_options(cases):
    case = cases["smooth-to-1000"]
    with pytest.raises(qs.DesignError, match="r_outside"):
        deviation_model(case.data, DEFAULT_TS, r_outside=-1.0)
    with pytest.raises(qs.DesignError, match="unresolved-peak factor"):
        deviation_model(case.data, DEFAULT_TS, unresolved_factor=0.5)


def test_cli_designs_for_a_model_set(case1, tmp_path, capsys):
    from qsynth.app.cli import main
    from qsynth.core.data_files import write_model

    plant, f = case1
    paths = []
    for k, pert in enumerate((dict(inertia=1.0, delay=2.0e-3), dict(inertia=0.45, damping=2.0))):
        paths += ["--r-model", str(write_model(tmp_path / f"R{k}.json", qs.deviation(f, qs.perturbed_plant(plant, **pert))))]
    code = main(["design", "--method", "convex", "--order", "8", "--json", *paths])
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out)
    cert = doc["certificate"]
    assert len(cert["models"]) == 2 and all(m["holds"] for m in cert["models"])
    assert doc["rs_norm"] == pytest.approx(max(m["norm"] for m in cert["models"]))
    assert doc["R_source"].startswith("model set of 2")
