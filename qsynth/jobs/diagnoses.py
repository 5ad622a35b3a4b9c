"""Measured numbers behind the figures: an oscillation's frequency and amplitude, the limit
cycle of Fig. 11 and the settled run of Fig. 13, and why the paper's step ETFE differs from
the multisine (H1) estimate of R."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from qsynth.jobs.responses import controllers_for, settled_metrics
from qsynth.jobs.robot_setup import JOINTS, RobotSetup
from qsynth.jobs.violation_cases import ViolationResult
from qsynth.models.deviation_estimate import estimate_deviation_step
from qsynth.robot.params import RobotParams
from qsynth.robot.sampled_loop import N_SAMPLES, ClosedLoop, SimulationResult

__all__ = ["Oscillation", "oscillation", "Chatter", "LimitCycle", "RestoredRun", "ViolationDiagnosis",
           "violation_diagnosis", "StepEtfeGap", "step_etfe_diagnosis"]


@dataclass(frozen=True)
class Oscillation:
    """Frequency [Hz, rad/s] and amplitude of an oscillation: half its peak-to-peak and √2 × its
    RMS; ``samples_per_period`` at the record's sampling."""

    freq_hz: float
    freq_rad_s: float
    half_ptp: float
    rms_amplitude: float
    samples_per_period: float


#: Periods of the oscillation that :func:`oscillation`'s moving average spans (``about_hz``).
SLOW_PART_PERIODS = 5


def oscillation(t, y, t_from: float = 0.0, about_hz: float | None = None) -> Oscillation:
    """Frequency and amplitude of a (limit-cycle) oscillation in ``y`` after ``t_from``: the peak
    of the Hann-windowed spectrum of y minus its slow part, refined by a parabola through the
    three bins about it; amplitude half the peak-to-peak and √2 × RMS.

    The slow part is y's linear trend, or, with ``about_hz`` (the oscillation's frequency, known
    from another signal), y's centred moving average over :data:`SLOW_PART_PERIODS` of its periods:
    a record still settling (an exponential tail) bends away from a line by far more than a chatter
    of a fraction of an encoder quantum, and the line would measure the bend."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = t >= t_from
    dt = float(t[1] - t[0])
    if about_hz is None:
        y = y[keep] - np.polyval(np.polyfit(t[keep] - t_from, y[keep], 1), t[keep] - t_from)
    else:
        y = y[keep]
        n = max(3, int(round(SLOW_PART_PERIODS / (float(about_hz) * dt))))
        if y.size < 2 * n:
            raise ValueError(f"the record after t = {t_from:g} s is shorter than two moving-average windows")
        slow = np.convolve(y, np.ones(n) / n, mode="valid")
        y = y[n // 2:n // 2 + slow.size] - slow
    F = np.abs(np.fft.rfft(y * np.hanning(y.size)))
    k = int(np.argmax(F[1:-1])) + 1
    a, b, c = np.log(F[k - 1:k + 2] + 1e-300)
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    f = (k + shift) / (y.size * dt)
    return Oscillation(float(f), float(2 * np.pi * f), float(0.5 * np.ptp(y)), float(np.sqrt(2) * np.std(y)),
                       float(1 / (f * dt)))


@dataclass(frozen=True)
class Chatter:
    """Torque chatter over the second half of a run: RMS and peak-to-peak of τ − mean [Nm]."""

    rms: float
    ptp: float


def _chatter(run: SimulationResult) -> Chatter:
    k = run.t >= run.t[-1] / 2
    x = run.torque[k, 2] - np.mean(run.torque[k, 2])
    return Chatter(float(np.std(x)), float(np.ptp(x)))


@dataclass(frozen=True)
class LimitCycle:
    """Fig. 11: the limit cycle of joint 3's deviation [rad] and torque [Nm] over ``window_s``."""

    deviation: Oscillation
    torque: Oscillation
    window_s: tuple[float, float]


@dataclass(frozen=True)
class RestoredRun:
    """Fig. 13: the step-disturbance run after step 2c.

    The deviation's final value, peak [rad], 2 % settling time [s after the onset], whether it
    settled in the window's first half, the time constant of its slow approach [s] and the window
    [s]; the PID's own offset (Q = 0) and 1 − g of step 2c; the torque chatter as run, with the
    encoder quantization off and with Coulomb friction off; the chatter's oscillation in the last
    second (torque and deviation); the encoder quantum [rad], joint 3's Coulomb friction [Nm] and
    the run's verdict.
    """

    final_rad: float
    peak_rad: float
    settling_time_s: float
    settled: bool
    slow_time_constant_s: float
    window_s: float
    pid_only_offset_rad: float
    one_minus_gain: float
    chatter_nm: Chatter
    chatter_torque: Oscillation
    chatter_deviation: Oscillation
    chatter_no_quantization_nm: Chatter
    chatter_no_coulomb_nm: Chatter
    encoder_quantum_rad: float
    coulomb_nm: float
    verdict: str


@dataclass(frozen=True)
class ViolationDiagnosis:
    """The numbers behind Fig. 11 (``limit_cycle``) and Fig. 13 (``after``)."""

    limit_cycle: LimitCycle
    after: RestoredRun


def _dist_run(setup: RobotSetup, params: RobotParams, Q, torque: float, n: int, t_step: float = 0.1,
              quantize: bool = True) -> SimulationResult:
    loop = ClosedLoop(params, controllers_for(setup, Q, None), n_samples=n, quantize=quantize)
    d3 = np.zeros(n)
    d3[int(round(t_step / setup.Ts)):] = torque
    return loop.run(r={2: setup.config[1], 3: setup.config[2]}, tau_d={3: d3}, x0=setup.x0())


def violation_diagnosis(v: ViolationResult, torque: float = 0.2, t_step: float = 0.1) -> ViolationDiagnosis:
    """The numbers behind Fig. 11 and 13, measured on the robot.

    Fig. 11: frequency and amplitude of the limit cycle (deviation and torque) over the second
    half of the run. Fig. 13: the deviation's settled value, its 2 % settling time and the time
    constant of its approach (log-linear fit of |e − final| between 20 % and 2 % of the
    peak), beside the PID's own offset (Q = 0) and 1 − g of step 2c; the torque chatter (RMS
    and peak-to-peak of τ − mean over the second half) as run, with the encoder quantization
    off and with Coulomb friction off, to show which causes it.
    """
    s = v.setup
    run_b, _ = v.runs["before"]
    run_a, m_a = v.runs["after"]
    n = run_a.t.size
    half = run_b.t[-1] / 2
    lc_e = oscillation(run_b.t, run_b.q[:, 2] - s.config[2], half)
    lc_tau = oscillation(run_b.t, run_b.torque[:, 2], half)
    e = run_a.q[:, 2] - s.config[2]
    sm = settled_metrics(run_a.t, e, t_step)
    r = np.abs(e - sm.final)
    after = run_a.t >= run_a.t[np.argmax((run_a.t > t_step) & (r < 0.2 * sm.peak))]
    sel = after & (r < 0.2 * sm.peak) & (r > 0.02 * sm.peak)
    tau_slow = float(-1.0 / np.polyfit(run_a.t[sel], np.log(r[sel]), 1)[0]) if sel.sum() > 10 else math.nan
    nofric = replace(s.params, joints=tuple(replace(j, coulomb=0.0) for j in s.params.joints))
    q0 = _dist_run(s, s.params, None, torque, n, t_step)
    chatter_tq = oscillation(run_a.t, run_a.torque[:, 2], run_a.t[-1] - 1.0)
    restored = RestoredRun(
        final_rad=sm.final, peak_rad=sm.peak, settling_time_s=sm.settling_time, settled=sm.settled,
        slow_time_constant_s=tau_slow, window_s=sm.window, pid_only_offset_rad=float(q0.q[-1, 2] - s.config[2]),
        one_minus_gain=1.0 - float(v.after.steps.gain), chatter_nm=_chatter(run_a),
        chatter_torque=chatter_tq,
        chatter_deviation=oscillation(run_a.t, e, run_a.t[-1] - 1.0, about_hz=chatter_tq.freq_hz),
        chatter_no_quantization_nm=_chatter(_dist_run(s, s.params, v.after.Q, torque, n, t_step, quantize=False)),
        chatter_no_coulomb_nm=_chatter(_dist_run(s, nofric, v.after.Q, torque, n, t_step)),
        encoder_quantum_rad=float(s.params.quantum[2]), coulomb_nm=float(s.params.coulomb[2]), verdict=m_a.verdict)
    return ViolationDiagnosis(LimitCycle(lc_e, lc_tau, (float(half), float(run_b.t[-1]))), restored)


@dataclass(frozen=True)
class StepEtfeGap:
    """Median gap [dB] of |R̂_step| / |R̂_H1| of one joint: the paper's step as run, with the
    torque saturation off, with the other joint locked, and with both changes; the samples (and
    ms) the step run spends at the torque limit, and the band [rad/s] the medians are taken on."""

    as_run: float
    no_saturation: float
    alone: float
    alone_no_saturation: float
    saturated_samples: int
    saturated_ms: float
    band_rad_s: tuple[float, float]


def step_etfe_diagnosis(setup: RobotSetup, reference: dict, amplitude: float = 0.5, f_max: float = 300.0,
                        controller_options: dict | None = None) -> dict[int, StepEtfeGap]:
    """Why the step ETFE differs from the H1 (multisine) estimate: the median gap [dB] of
    |R̂_step| / |R̂_H1| on the H1 band up to ``f_max`` rad/s, for the paper's step as run, with
    the torque saturation off, with the other joint locked, and for both changes; and the
    number of samples at the torque limit. ``reference``: joint → FrequencyData (H1);
    ``controller_options``: passed to :meth:`RobotSetup.controller` (the identification's).
    Returns joint → :class:`StepEtfeGap`."""
    out = {j: {} for j in reference}
    variants = [("as_run", JOINTS, True), ("no_saturation", JOINTS, False)]
    for j in reference:  # the other joint locked
        variants += [("alone", (j,), True), ("alone_no_saturation", (j,), False)]
    for key, joints, sat in variants:
        ctr = {j: setup.controller(j, **(controller_options or {})) for j in joints}
        run = ClosedLoop(setup.params, ctr, n_samples=N_SAMPLES, saturate=sat).run(
            r={j: setup.config[j - 1] + np.full(N_SAMPLES, float(amplitude)) for j in joints}, x0=setup.x0())
        for j in joints:
            if j not in reference:
                continue
            fd = estimate_deviation_step(run.xi[:, j - 1], run.beta[:, j - 1], setup.Ts)
            ref = reference[j]
            band = (fd.omega >= ref.omega[0]) & (fd.omega <= min(ref.omega[-1], f_max))
            gap = 20 * np.log10(np.abs(fd.values[band]) / np.interp(fd.omega[band], ref.omega, np.abs(ref.values)))
            out[j][key] = float(np.median(gap))
            if key == "as_run":
                n_sat = int(np.sum(np.abs(run.torque[:, j - 1]) >= 0.999 * setup.params.tau_max[j - 1]))
                out[j]["saturated_samples"] = n_sat
                out[j]["saturated_ms"] = 1e3 * n_sat * setup.Ts
                out[j]["band_rad_s"] = (float(fd.omega[band][0]), float(fd.omega[band][-1]))
    return {j: StepEtfeGap(**d) for j, d in out.items()}
