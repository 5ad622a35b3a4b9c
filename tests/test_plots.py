"""Figures and the report's measured numbers (issue 11, "Figures and report")."""

from dataclasses import replace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from qsynth.core.frequency_data import FrequencyData
from qsynth.app.plots import disturbance_plot, gain_panels, gain_plot, identification_plot, log_axis, violation_plot
from qsynth.jobs.diagnoses import oscillation
from qsynth.jobs.responses import settled_metrics


def _labels(fig):
    fig.canvas.draw()
    return [[t.get_text() for t in ax.get_xticklabels(minor=m) if t.get_text()] for ax in fig.axes for m in (False, True)]


@pytest.mark.parametrize("lo,hi", [(13.0, 250.0), (30.0, 45.0), (1e-2, 1e4)])
def test_log_axis_labels_majors_only(lo, hi):
    """No minor tick labels (they collided as "3×10¹4×10¹"), and at least two labelled majors."""
    fig, ax = plt.subplots()
    w = np.logspace(np.log10(lo), np.log10(hi), 50)
    ax.semilogx(w, w)
    ax.set_xlim(lo, hi)
    log_axis(ax, lo, hi)
    fig.canvas.draw()
    minor = [t.get_text() for t in ax.get_xticklabels(minor=True) if t.get_text()]
    major = [t.get_text() for t in ax.get_xticklabels() if t.get_text()
             and lo <= t.get_position()[0] <= hi]
    plt.close(fig)
    assert minor == []
    assert len(major) >= 2 or hi / lo < 2


def test_gain_plot_data_as_points_bands_and_subtitle():
    w = np.logspace(0, 3, 50)
    fig = gain_panels(None, [{"lines": {"|R| fit": (w, 1 / (1 + 1j * w))},
                              "points": {"|R| data": (w[10:30], 1 / (1 + 1j * w[10:30]))}, "bound": 0.95}],
                      title="Fig. 7", subtitle="joint 3, P(s) = 1/(s (s + 1)); PID Kp = 1; design paper",
                      data_band=(w[10], w[29]), model_band=(w[0], w[-1]))
    ax = fig.axes[0]
    data = [ln for ln in ax.get_lines() if ln.get_label() == "|R| data"][0]
    assert data.get_linestyle() == "None" and data.get_marker() == "."
    assert len(ax.patches) == 2  # the data band and the model band
    text = fig._suptitle.get_text()
    assert "P(s)" in text and "Kp" in text and "design" in text
    assert ax.get_xscale() == "log" and "rad/s" in ax.get_xlabel()
    plt.close(fig)


def test_gain_plot_legacy_call_writes_png(tmp_path):
    w = np.logspace(0, 2, 20)
    p = gain_plot(tmp_path / "g.png", w, {"R": 1 / (1 + 1j * w)}, bound=0.95, title="t")
    assert p.exists() and p.stat().st_size > 1000


def test_identification_plot_has_gain_phase_coherence():
    w = np.logspace(0, 2, 20)
    fd = FrequencyData(w, 1 / (1 + 1j * w), np.full(20, 0.99), "H1")
    fig = identification_plot(None, fd, w, 1 / (1 + 1j * w), step=FrequencyData(w, 2 / (1 + 1j * w), None, "step"),
                              min_coherence=0.9, title="Joint 2", subtitle="nominal P(s); PID Kp = 0.632")
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert any("dB" in y for y in ylabels) and any("phase" in y for y in ylabels)
    assert any("coherence" in y for y in ylabels)
    plt.close(fig)


def test_violation_plot_separates_rad_and_torque():
    t = np.arange(0, 1, 4e-4)
    e = 1e-3 * np.sin(2 * np.pi * 230 * t)
    tau = 30 * np.sign(np.sin(2 * np.pi * 230 * t + 2))
    fig = violation_plot(None, t, e, tau, tau_max=30, onset=0.1, zoom=(0.9, 0.92), title="Fig. 11",
                         subtitle="joint 3, P(s); PID Kp; Q_min Q_filter")
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert any("mrad" in y for y in ylabels) and any("[Nm]" in y for y in ylabels)
    assert not any("rad" in y and "Nm" in y for y in ylabels)  # no mixed axis
    assert len(fig.axes) == 4  # deviation, torque, zoom with a twin axis
    plt.close(fig)


def _first_order_step(T, tau=8.0, t_step=0.1, dt=4e-4, offset=0.0):
    """A deviation like the PID baseline's: a rise to a peak, then exp(−t/τ) back to ``offset``."""
    t = np.arange(0, T, dt)
    s = np.maximum(t - t_step, 0)
    e = (1 - np.exp(-s / 0.3)) * (offset + (1 - offset) * np.exp(-s / tau))
    return t, e


def test_settled_metrics_window_independent():
    """Doubling a settled window changes the IAE by < 1 % and leaves the peak unchanged."""
    m1 = settled_metrics(*_first_order_step(80.0), t_step=0.1)
    m2 = settled_metrics(*_first_order_step(160.0), t_step=0.1)
    assert m1.settled and m2.settled and m1.returns_to_zero
    assert abs(m2.iae / m1.iae - 1) < 0.01
    assert m1.peak == pytest.approx(m2.peak, rel=1e-9)
    assert abs(m1.iae_half_change) < 0.01
    assert m1.settling_time == pytest.approx(m2.settling_time, abs=0.1)


def test_settled_metrics_short_window_is_not_settled():
    """The old 2 s window of Fig. 9: the slow PID is still moving, and the metric says so."""
    m = settled_metrics(*_first_order_step(2.0), t_step=0.1)
    assert not m.settled


def test_settled_metrics_offset_has_no_iae():
    m = settled_metrics(*_first_order_step(40.0, tau=1.0, offset=0.5), t_step=0.1)
    assert m.settled and not m.returns_to_zero and m.iae == np.inf
    assert m.final == pytest.approx(0.5, rel=1e-3)


def test_settled_metrics_final_within_the_encoders_resolution_is_back_at_zero():
    """A response whose peak is so small that 2 % of it is below the encoder's resolution ends a
    few µrad off zero (a quantum): it has returned to zero as far as the drive can tell, as the
    settling band (never narrower than ``floor``) already says; a real offset above the floor
    has not."""
    t, e = _first_order_step(20.0, tau=0.1)
    # peak 0.2 mrad: 2 % of it is 4 µrad, and the response ends one 4.4 µrad step off zero
    e = 2e-4 * e / np.max(np.abs(e)) + 4.4e-6 * (t >= 2.0)
    m = settled_metrics(t, e, t_step=0.1, floor=2 * 1e-5)
    assert m.settled and m.returns_to_zero and np.isfinite(m.iae)
    assert abs(m.final) > 0.02 * m.peak
    off = settled_metrics(t, e + 5e-5 * (t >= 0.1), t_step=0.1, floor=2e-5)
    assert not off.returns_to_zero and off.iae == np.inf


def test_oscillation_measures_frequency_and_amplitude():
    t = np.arange(0, 5, 4e-4)
    y = 0.3 + 4e-4 * np.sin(2 * np.pi * 230.5 * t + 0.3)
    o = oscillation(t, y, 2.5)
    assert o.freq_hz == pytest.approx(230.5, rel=2e-3)
    assert o.half_ptp == pytest.approx(4e-4, rel=2e-2)
    assert o.rms_amplitude == pytest.approx(4e-4, rel=2e-2)


def test_oscillation_on_a_settling_record_measures_the_chatter_not_the_tail():
    """A chatter of 1 µrad at 240 Hz on a deviation still settling (τ = 0.64 s, as Fig. 13's): the
    linear trend leaves the tail's bend (tens of µrad); the moving average about the chatter's
    frequency leaves the chatter."""
    t = np.arange(0, 5, 4e-4)
    y = 0.044 * (1 - np.exp(-np.maximum(t - 0.1, 0) / 0.64)) + 1e-6 * np.sin(2 * np.pi * 240.0 * t)
    line = oscillation(t, y, 4.0)
    about = oscillation(t, y, 4.0, about_hz=240.0)
    assert line.half_ptp > 5e-6  # the bend, not the chatter
    assert about.half_ptp == pytest.approx(1e-6, rel=0.05)
    assert about.freq_hz == pytest.approx(240.0, rel=2e-3)


def test_disturbance_plot_marks_onset_and_every_design():
    runs = {}
    for k, tau in enumerate((8.0, 0.3, 0.5)):
        t, e = _first_order_step(20.0, tau=tau)
        runs[f"design {k}"] = (t, e * (1 if k == 0 else 0.03), settled_metrics(t, e, 0.1))
    fig = disturbance_plot(None, runs, onset=0.1, title="Fig. 9", subtitle="joint 3, P(s); PID Kp; designs")
    legend = [tx.get_text() for tx in fig.axes[0].get_legend().get_texts()]
    assert all(f"design {k}" in legend for k in range(3))
    assert any("onset" in s for s in legend)
    plt.close(fig)


def test_disturbance_sentence_tells_a_residual_from_a_slow_tail():
    """Two runs whose IAE is not given: one still decaying at the end (too slow), one settled
    early with a small residual inside the band that keeps adding IAE; the sentence names each
    under its own cause, and the settled one with its settling time."""
    from types import SimpleNamespace

    from qsynth.app.report.text import disturbance_sentence
    from qsynth.jobs.responses import IAE_STEADY

    t = np.arange(0.0, 80.0, 4e-4)
    fast = 0.3 * np.exp(-np.maximum(t - 0.1, 0) / 0.05) * (t >= 0.1)
    quantum = 1e-4
    residual = fast + quantum * np.sign(np.sin(2 * np.pi * 5.0 * t)) * (t > 0.5)  # ±1 quantum, within 2 % of 0.3
    slow = 0.3 * np.exp(-np.maximum(t - 0.1, 0) / 12.0) * (t >= 0.1)  # back within 2 % only after ~46 s
    runs = {"baseline": fast, "residual one": residual, "slow one": slow}
    metrics = {k: settled_metrics(t, e, t_step=0.1, floor=2 * quantum) for k, e in runs.items()}
    for k in ("residual one", "slow one"):  # as settled_disturbance gives them: IAE not given
        assert abs(metrics[k].iae_half_change) >= IAE_STEADY
        metrics[k] = replace(metrics[k], iae=np.inf)
    assert metrics["residual one"].settled and not metrics["slow one"].settled
    designs = SimpleNamespace(baseline=metrics["baseline"], torque=0.5, onset=0.1, windows=(80.0,),
                              disturbance={k: (None, m) for k, m in metrics.items()})
    s = disturbance_sentence(designs)
    too_slow = s.split("Returning to zero too slowly")[1].split(". ")[0]
    inside = s.split("Settled, but a residual inside the settling band")[1].split(". ")[0]
    assert "slow one" in too_slow and "residual one" not in too_slow
    assert f"residual one (settled after {metrics['residual one'].settling_time:.2f} s)" in inside
    assert "slow one" not in inside and "baseline" not in too_slow + inside
