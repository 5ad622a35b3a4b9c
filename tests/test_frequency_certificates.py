"""Certificates on frequency data against a truth they cannot see.

Each case samples a known rational R (the exact deviation of a sampled true plant) at points, with
H1-like noise of a given coherence where stated. A certificate that is accepted must be a bound:
the true sup |RQ| on a dense grid is at most the bound and at most the norm the certificate
states (up to the coherence radius for noisy data), and the true sampled loop — the true plant,
built here with python-control, in feedback with the equivalent controller of Q — is stable.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.lti import DEFAULT_TS, freqresp, hinf_norm
from qsynth.models.deviation_model import coherence_radius
from qsynth.synth import synthesize
from qsynth.core.band_peak import band_sup

TS = DEFAULT_TS
NYQ = np.pi / TS
METHODS = [("paper", {}), ("convex", {"order": 8}), ("fixed-order", {"order": 2})]


@pytest.fixture(scope="module")
def case1():
    plant, gains = qs.presets.paper_case1()
    return plant, qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=TS)


def true_plant(plant, inertia=1.0, damping=1.0, delay_samples=0, resonance=None) -> ct.StateSpace:
    """The true plant sampled at TS (ZOH, a whole-sample delay), from python-control alone."""
    P = ct.tf([plant.Kt], [plant.J * inertia, plant.B * damping, 0.0])
    if resonance is not None:
        wr, z = resonance
        P = P * ct.tf([wr * wr], [1.0, 2 * z * wr, wr * wr])
    Pd = ct.c2d(ct.ss(P), TS, "zoh")
    if delay_samples:
        Pd = Pd * ct.tf([1.0], [1.0] + [0.0] * delay_samples, TS)
    return ct.ss(Pd)


def true_loop_stable(f, Pd, Q) -> bool:
    """The true plant in negative feedback with C_Q = (X + D Q)/(Y − N Q): every eigenvalue of the
    interconnection inside the unit circle (no R involved)."""
    Qs = ct.ss(Q)
    num = ct.ss(f.X) + ct.ss(f.D) * Qs
    den = ct.ss(f.Y) - ct.ss(f.N) * Qs
    d = float(den.D[0, 0])
    assert d != 0.0
    inv = ct.ss(den.A - den.B @ den.C / d, den.B / d, -den.C / d, [[1.0 / d]], TS)
    loop = ct.feedback(Pd * num * inv, 1)
    return bool(np.max(np.abs(np.linalg.eigvals(loop.A))) < 1.0)


def true_sup(R, Q) -> float:
    """sup |R Q| on the unit circle: the Hamiltonian value and a 40 000-point dense grid."""
    w = np.geomspace(1e-3, NYQ, 40_000)
    return max(float(hinf_norm(R * ct.ss(Q)).value), float(np.max(np.abs(freqresp(R, w) * freqresp(Q, w)))))


def measured(R, w, coherence=None, averages=None, seed=0) -> qs.FrequencyData:
    """R at the points ``w``, with the H1 estimator's complex Gaussian error for ``coherence``."""
    v = freqresp(R, w)
    coh = None
    if coherence is not None:
        eps = np.sqrt(1 - coherence) / (np.sqrt(coherence) * np.sqrt(2 * averages))
        rng = np.random.default_rng(seed)
        v = v * (1 + eps * (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size)) / np.sqrt(2))
        coh = np.full(w.size, coherence)
    return qs.FrequencyData(w, v, coh, "R", averages)


def outside_truth(R, data) -> float:
    return max(band_sup(R, 0.0, data.omega[0])[0], band_sup(R, data.omega[-1], NYQ)[0])


def check_accepted_designs(f, Pd, R, data, slack, **problem):
    """Every method: accepted ⇒ true sup |RQ| ≤ bound and ≤ the stated norm (× ``slack``), and the true
    loop stable. Returns the designs."""
    prob = qs.DesignProblem(f, data, **problem)
    out = []
    for method, kw in METHODS:
        d = synthesize(prob, method, **kw)
        truth = true_sup(R, d.Q)
        if d.accepted:
            assert truth <= prob.bound * slack, f"{method}: accepted, true sup |RQ| = {truth:.4g}"
            assert truth <= d.certificate.norm * slack * (1 + 1e-6), (
                f"{method}: the certificate states {d.certificate.norm:.4g}, the truth is {truth:.4g}")
            assert true_loop_stable(f, Pd, d.Q), f"{method}: accepted, but the true sampled loop is unstable"
        out.append((d, truth))
    return out


def test_the_true_loop_check_sees_instability(case1):
    """The loop check is not vacuous: a Q far above the small-gain bound destabilizes the true loop."""
    plant, f = case1
    Pd = true_plant(plant, inertia=1.6, damping=1.2, delay_samples=2)
    assert true_loop_stable(f, Pd, ct.ss([], [], [], [[0.0]], TS))
    R = qs.deviation(f, Pd)
    d = synthesize(qs.DesignProblem(f, R), "convex", order=8)
    assert d.accepted and true_loop_stable(f, Pd, d.Q)
    unstable = [g for g in (2.0, 4.0, 8.0, 16.0) if not true_loop_stable(f, Pd, g * d.Q)]
    assert unstable, "some gain on Q must break the true loop"
    assert true_sup(R, unstable[0] * d.Q) > 1.0


def test_full_band_data_need_no_stated_bound(case1):
    """Data from the lowest grid frequency to Nyquist: nothing is assumed, designs are accepted and
    their stated norm bounds the truth within the coherence radius."""
    plant, f = case1
    Pd = true_plant(plant, inertia=1.6, damping=1.2, delay_samples=2)
    R = qs.deviation(f, Pd)
    w = np.geomspace(1e-2, NYQ, 600)
    data = measured(R, w, coherence=0.98, averages=16, seed=1)
    slack = 1 + float(coherence_radius(np.array([0.98]), 16)[0])
    res = check_accepted_designs(f, Pd, R, data, slack)
    assert all(not d.certificate.models[0].outside or not any(b.required for b in d.certificate.models[0].outside)
               for d, _ in res)
    assert any(d.accepted for d, _ in res)


def test_band_limited_data_hold_only_under_a_stated_bound(case1):
    """Noisy data on 1–1000 rad/s: without a bound on |R| outside, nothing is accepted and each
    certificate says which |R| it tolerates; with a true bound stated, the accepted ones hold."""
    plant, f = case1
    Pd = true_plant(plant, inertia=1.6, damping=1.2, delay_samples=2)
    R = qs.deviation(f, Pd)
    data = measured(R, np.geomspace(1.0, 1000.0, 300), coherence=0.95, averages=8, seed=2)
    prob = qs.DesignProblem(f, data)
    d = synthesize(prob, "convex", order=8)
    assert not d.accepted
    (mc,) = d.certificate.models
    above = next(b for b in mc.outside if b.side == "above")
    assert above.tolerated == pytest.approx(prob.bound / band_sup(d.Q, 1000.0, NYQ)[0], rel=1e-6)
    assert any(f"holds only if |R| ≤ {above.tolerated:.4g} above 1000 rad/s" in r for r in d.certificate.reasons)
    slack = 1 + float(coherence_radius(np.array([0.95]), 8)[0])
    res = check_accepted_designs(f, Pd, R, data, slack, r_outside=outside_truth(R, data))
    assert any(d.accepted for d, _ in res)


@pytest.mark.slow  # fast form: test_certificates.py, test_no_accepted_design_breaks_the_true_bound[mode-beyond-band]
def test_a_mode_above_the_band(case1):
    """A ζ = 0.01 mode at 2000 rad/s above data that stop at 1000 rad/s: the unstated assumption is
    refused (and what it would tolerate is below the true |R| there for every design that breaks
    the truth); under the true |R| there, accepted designs hold, the paper's with a roll-off too."""
    plant, f = case1
    Pd = true_plant(plant, inertia=1.3, delay_samples=1, resonance=(2000.0, 0.01))
    R = qs.deviation(f, Pd)
    data = measured(R, np.geomspace(10.0, 1000.0, 200))
    r_above = band_sup(R, 1000.0, NYQ)[0]
    for method, kw in METHODS:
        d = synthesize(qs.DesignProblem(f, data), method, **kw)
        assert not d.accepted
        above = next(b for b in d.certificate.models[0].outside if b.side == "above")
        if true_sup(R, d.Q) > 0.95:
            assert above.tolerated < r_above
    res = check_accepted_designs(f, Pd, R, data, 1.0, r_outside=outside_truth(R, data))
    paper = synthesize(qs.DesignProblem(f, data, r_outside=outside_truth(R, data)), "paper", rolloff=2)
    if paper.accepted:
        assert true_sup(R, paper.Q) <= 0.95 * (1 + 1e-9) and true_loop_stable(f, Pd, paper.Q)
    assert any(d.accepted for d, _ in res) or paper.accepted


@pytest.mark.slow  # fast form: test_certificates.py, test_no_accepted_design_breaks_the_true_bound[mode-between-points]
def test_a_mode_between_points_inside_the_band(case1):
    """A ζ = 0.002 mode between two of 300 points of full-band data: the unresolved-peak rule keeps
    the accepted certificates bounds of the truth."""
    plant, f = case1
    w = np.geomspace(1e-2, NYQ, 300)
    k = int(np.searchsorted(w, 600.0))
    mid = float(np.sqrt(w[k] * w[k + 1]))
    Pd = true_plant(plant, inertia=1.3, delay_samples=1, resonance=(mid, 0.002))
    R = qs.deviation(f, Pd)
    data = measured(R, w)
    prob = qs.DesignProblem(f, data)
    assert any(u.lo <= mid <= u.hi for u in prob.models[0].unresolved)
    res = check_accepted_designs(f, Pd, R, data, 1.0)
    assert any(d.accepted for d, _ in res)


def _fft_grid_data(f, n: int, seed: int = 0) -> tuple:
    plant, _ = qs.presets.paper_case1()
    Pd = true_plant(plant, inertia=1.6, damping=1.2, delay_samples=2)
    R = qs.deviation(f, Pd)
    w = np.arange(1, n + 1) * NYQ / n  # the bins of an FFT of 2n samples, up to Nyquist
    return R, Pd, measured(R, w, coherence=0.95, averages=8, seed=seed)


def test_many_points_are_designed_from_bins_and_checked_at_every_point(case1, tmp_path):
    """20 000 points (above the reduction threshold): the design sees the bins, the certificate every
    point; the bins' envelope is never below the enlarged data."""
    from qsynth.core.data_files import read_frequency_data, write_frequency_data

    _, f = case1
    R, Pd, data = _fft_grid_data(f, 20_000)
    path = write_frequency_data(tmp_path / "R.csv", data)
    data = read_frequency_data(path)
    prob = qs.DesignProblem(f, data, r_outside=outside_truth(R, data))
    m = prob.models[0]
    assert m.bins is not None and prob.constraint_omega.size < len(data) / 4
    mag = np.abs(data.values) * (1 + m.radius)
    assert np.all(m.envelope(data.omega) >= mag * (1 - 1e-12))
    d = synthesize(prob, "convex", order=8)
    mc = d.certificate.models[0]
    q = np.abs(freqresp(d.Q, data.omega))
    assert mc.points_norm == pytest.approx(float(np.max(mag * q)), rel=1e-9)
    assert mc.norm >= mc.points_norm
    if d.accepted:
        assert true_loop_stable(f, Pd, d.Q)
        assert true_sup(R, d.Q) <= 0.95 * (1 + float(coherence_radius(np.array([0.95]), 8)[0]))


@pytest.mark.slow
def test_65536_points_design_and_every_point_is_checked(case1):
    """The R.csv of a 131 072-sample record: 65 536 points design (timing: benchmarks/frf_large.py)
    and the certificate evaluates every one of them."""
    _, f = case1
    R, Pd, data = _fft_grid_data(f, 65_536)
    prob = qs.DesignProblem(f, data, r_outside=outside_truth(R, data))
    assert prob.constraint_omega.size < len(data) / 20
    d = synthesize(prob, "convex", order=8)
    mc = d.certificate.models[0]
    mag = np.abs(data.values) * (1 + prob.models[0].radius)
    assert mc.points_norm == pytest.approx(float(np.max(mag * np.abs(freqresp(d.Q, data.omega)))), rel=1e-9)
    if d.accepted:
        assert true_loop_stable(f, Pd, d.Q)


def test_multisine_lines_take_weights_and_the_nyquist_line():
    from qsynth.models.excitation import multisine_lines

    h = np.array([3, 10, 50])
    x = multisine_lines(100, h, amplitude=1.0, seed=0, weights=[1.0, 0.5, 0.25])
    a = np.abs(np.fft.rfft(x))[h]
    assert a / a[0] == pytest.approx([1.0, 0.5, 0.25], rel=1e-9)
    assert np.max(np.abs(x)) == pytest.approx(1.0)
    with pytest.raises(qs.DataError, match="weights"):
        multisine_lines(100, h, weights=[1.0, -1.0, 1.0])
    with pytest.raises(qs.DataError, match="period/2"):
        multisine_lines(100, [51])


def test_the_robot_is_identified_up_to_0_9_nyquist_within_the_torque_limit():
    """The robot's multisine over 1 Hz … 0.9 Nyquist: lines fall with the PID's gain, the torque stays
    within joint 3's 30 Nm and the H1 data reach 0.9 π/Ts."""
    from qsynth.jobs.identification_runs import ID_TOP_FRACTION, identify
    from qsynth.jobs.robot_setup import RobotSetup

    setup = RobotSetup()
    top_hz = ID_TOP_FRACTION / (2 * setup.Ts)
    ident = identify(setup, band_hz=(1.0, top_hz), realizations=1, joints=(3,), sampled=True)
    assert np.max(np.abs(ident.run.torque[:, 2])) < 30.0
    fd = ident.data[3]
    assert fd.omega[-1] >= 0.99 * ID_TOP_FRACTION * np.pi / setup.Ts


def test_r_outside_on_the_command_line_is_checked(capsys):
    from qsynth.app.cli import main

    code = main(["design", "--r-outside", "-1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("qsynth: error:") and len(err.splitlines()) == 1 and "r-outside" in err
