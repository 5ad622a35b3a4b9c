"""Identification runs on the robot (§5.2): Q = 0, joints 2 and 3 moving together, 12 500
(ξ, β) pairs per joint and run; R estimated as frequency data with coherence and as a stable
rational fit."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qsynth.core.errors import DataError, SimulationError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.lti import freqresp
from qsynth.jobs.robot_setup import JOINTS, RobotSetup
from qsynth.models.deviation_estimate import estimate_deviation, estimate_deviation_step
from qsynth.models.excitation import multisine_lines
from qsynth.models.rational_fit import RationalFit, fit_rational
from qsynth.robot.sampled_loop import N_SAMPLES, SimulationResult

__all__ = ["ID_PERIOD", "IdentificationResult", "identify", "whole_axis_band", "OUTSIDE_FACTOR", "stated_outside"]

@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """R of joints 2 and 3 from one Q = 0 run."""

    excitation: str
    run: SimulationResult
    data: dict[int, FrequencyData]  # joint -> H1 estimate
    fits: dict[int, RationalFit]  # joint -> stable rational fit

    def xi(self, joint: int) -> np.ndarray:
        return self.run.xi[:, joint - 1]

    def beta(self, joint: int) -> np.ndarray:
        return self.run.beta[:, joint - 1]


#: Period of the identification multisine [samples]: 2500 × 400 µs = 1 s, so the 12 500-pair
#: record holds 5 periods; the first (transient) is discarded and the other 4 are averaged.
ID_PERIOD = 2500
#: Above this frequency [Hz] the multisine's lines fall as 1/|C_PID| (:func:`_torque_weights`).
ID_KNEE_HZ = 40.0
#: Top of the identification band as a fraction of Nyquist (lines above it would carry too little
#: signal through the sampled loop's hold to be coherent).
ID_TOP_FRACTION = 0.9
#: What the robot's experiments state about |R| where their data do not reach (below the first
#: multisine line, above 0.9 Nyquist or, in continuous time, above the band): at most this many
#: times the largest |R| known — the largest coherent |R̂| and, with a fit, the fit's DC gain
#: (|R| rises towards DC on the robot: gravity's stiffness). An assumption, not a measurement:
#: the certificates that use it say so.
OUTSIDE_FACTOR = 1.25


def whole_axis_band(Ts: float) -> tuple[float, float]:
    """The identification band [Hz] that covers the loop's axis: 1 Hz (the multisine's period)
    to :data:`ID_TOP_FRACTION` × Nyquist."""
    return 1.0, ID_TOP_FRACTION / (2.0 * Ts)


def stated_outside(data, fit=None) -> float:
    """The bound the experiments state on |R| outside the band of ``data``:
    :data:`OUTSIDE_FACTOR` × the largest of its coherent |R̂| and, given the rational ``fit``,
    the fit's DC gain."""
    v = np.abs(np.asarray(data.values))
    if data.coherence is not None:
        ok = np.asarray(data.coherence) >= 0.5
        v = v[ok] if ok.any() else v
    if fit is not None:
        v = np.append(v, abs(complex(freqresp(fit, [1e-4])[0])))
    return float(OUTSIDE_FACTOR * np.max(v))


def _interleaved_lines(period: int, Ts: float, band_hz, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Log-spaced harmonics of 1/(period Ts) in ``band_hz``, dealt alternately to joints 2, 3."""
    f0 = 1.0 / (period * Ts)
    h = np.unique(np.round(np.logspace(np.log10(band_hz[0] / f0), np.log10(band_hz[1] / f0), count)).astype(int))
    h = h[(h >= 1) & (h < period // 2)]
    return h[0::2], h[1::2]


def _torque_weights(setup: RobotSetup, joint: int, harmonics) -> np.ndarray:
    """Line amplitudes 1 / max(1, |C_PID(jω)| / |C_PID(jω₀)|), ω₀ = 2π·ID_KNEE_HZ: above the knee each
    line drives about the same torque through the PID (whose derivative path rises with ω), so
    lines up to Nyquist stay within the torque limit without starving the low band."""
    w = 2 * np.pi * np.asarray(harmonics, float) / (ID_PERIOD * setup.Ts)
    g = setup.joint_gains(joint)
    c = np.abs(freqresp(g.tf, np.append(w, 2 * np.pi * ID_KNEE_HZ)))
    return 1.0 / np.maximum(1.0, c[:-1] / c[-1])


def _commands(setup: RobotSetup, joints: tuple[int, ...], excitation: str, amplitude: float, band_hz,
              lines: int, n_samples: int, seed: int) -> dict[int, np.ndarray]:
    """The command of every joint for the realization with random phases of ``seed`` (joint k
    of ``joints`` takes seed + k)."""
    r = {}
    if excitation == "multisine":
        sets = _interleaved_lines(ID_PERIOD, setup.Ts, band_hz, lines)
        reps = int(math.ceil(n_samples / ID_PERIOD))
        for k, j in enumerate(joints):
            one = multisine_lines(ID_PERIOD, sets[k], amplitude=amplitude, seed=seed + k,
                                  weights=_torque_weights(setup, j, sets[k]))
            r[j] = setup.config[j - 1] + np.tile(one, reps)[:n_samples]
    else:
        for j in joints:
            r[j] = setup.config[j - 1] + np.full(n_samples, float(amplitude))
    return r


def _estimate(setup: RobotSetup, joint: int, xi: np.ndarray, beta: np.ndarray, excitation: str,
              fit_order: int, min_coherence: float, sampled: bool) -> tuple[FrequencyData, RationalFit]:
    """R of ``joint`` from its pairs (ξ, β): H1 over whole periods, or the step's ETFE; and its fit."""
    if excitation == "multisine":
        # Segments are whole periods of one realization each: the average over periods and
        # realizations turns the friction's deterministic distortion into noise (lower
        # coherence) instead of a jagged "best linear approximation".
        fd = estimate_deviation(xi, beta, setup.Ts, nperseg=ID_PERIOD, window="boxcar",
                                noverlap=0, detrend=False, label=f"R joint {joint} (H1, multisine)")
    else:
        fd = estimate_deviation_step(xi, beta, setup.Ts, label=f"R joint {joint} (step ETFE)")
    fit = fit_rational(fd, fit_order, min_coherence=min_coherence if fd.coherence is not None else 0.0,
                       Ts=setup.Ts if sampled else None)
    return fd, fit

def identify(
    setup: RobotSetup,
    excitation: str = "multisine",
    amplitude: float = 0.02,
    band_hz: tuple[float, float] = (1.0, 40.0),
    n_samples: int = N_SAMPLES,
    fit_order: int = 4,
    seed: int = 0,
    min_coherence: float = 0.9,
    lines: int = 200,
    realizations: int = 8,
    joints: tuple[int, ...] = JOINTS,
    sampled: bool = False,
) -> IdentificationResult:
    """Identification run (§5.2): Q = 0 on joints 2 and 3, both excited at once.

    With Q = 0 the internal signal ξ equals the command r (relative to the start), so the
    excitation is the command.

    * ``"multisine"`` (default): a periodic random-phase multisine of period 1 s on about
      ``lines`` log-spaced harmonics in ``band_hz``, dealt alternately to joints 2 and 3 so
      that neither joint's excitation lands on the other's lines (the coupling through M(q)
      then shows at the other joint's lines only, not as noise on its own). R = β/ξ by H1
      with one period per segment and a rectangular window (leakage-free for a periodic
      signal), averaged over the periods after the first of ``realizations`` runs of
      12 500 pairs with independent random phases; coherence from the same average. Lines
      above :data:`ID_KNEE_HZ` fall as 1/|C_PID| (:func:`_torque_weights`), so that a band up to
      :data:`ID_TOP_FRACTION` × Nyquist (``band_hz=(1, ID_TOP_FRACTION / (2 Ts))``) stays within the
      torque limit; data that stop below Nyquist leave R unmeasured above them, and a design on
      them is accepted only under a stated bound on |R| there.
    * ``"step"``: the paper's step of ``amplitude`` rad at t = 0 on both joints; R from the
      ETFE of the increments (resolution 1/(n Ts)).

    ``sampled=True`` runs the controllers of the sampled factors (:meth:`RobotSetup.sampled_factors`),
    so that β/ξ is the discrete R of those factors, and fits it in z (dt = Ts).

    Each R is fitted with a stable rational model of ``fit_order`` on its coherent band.
    ``joints`` may be reduced to ``(3,)`` (joint 2 then locked), which makes joint 3's plant
    linear when gravity and Coulomb friction are switched off — the case with a known R.

    Defaults: peak 0.02 rad on 1–40 Hz, 8 realizations (8 × 12 500 pairs). Larger amplitudes or
    bands drive joint 2's derivative path into the 30 Nm torque limit; a single realization
    leaves the Coulomb friction's distortion as a jagged, fully "coherent" estimate (measured:
    rational fits 38 % off with one realization, 7 % with eight).
    """
    if excitation not in ("multisine", "step"):
        raise DataError(f"excitation = {excitation!r} must be 'multisine' or 'step'")
    joints = tuple(joints)
    if not joints or any(j not in JOINTS for j in joints):
        raise DataError(f"joints = {joints!r} must be a non-empty subset of {JOINTS}")
    controllers = {j: setup.controller(j, sampled=sampled) for j in joints}
    loop = setup.loop(controllers, n_samples)
    n_real = int(realizations) if excitation == "multisine" else 1
    if n_real < 1:
        raise DataError(f"realizations = {realizations!r} must be at least 1")
    runs, xis, betas = [], {j: [] for j in joints}, {j: [] for j in joints}
    skip = ID_PERIOD if (excitation == "multisine" and n_samples >= 3 * ID_PERIOD) else 0
    usable = skip + (n_samples - skip) // ID_PERIOD * ID_PERIOD if excitation == "multisine" else n_samples
    for m in range(n_real):
        r = _commands(setup, joints, excitation, amplitude, band_hz, lines, n_samples, seed + 2 * m)
        run = loop.run(r=r, x0=setup.x0())
        if not run.stable:
            raise SimulationError(f"the identification run went unstable at {run.unstable_at:.3f} s: {run.message}")
        runs.append(run)
        for j in joints:
            xis[j].append(run.xi[skip:usable, j - 1])
            betas[j].append(run.beta[skip:usable, j - 1])
    data, fits = {}, {}
    for j in joints:
        data[j], fits[j] = _estimate(setup, j, np.concatenate(xis[j]), np.concatenate(betas[j]), excitation,
                                     fit_order, min_coherence, sampled)
    return IdentificationResult(excitation, runs[0], data, fits)
