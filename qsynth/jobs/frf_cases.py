"""Frequency-data cases whose truth is known: R measured at points, the true R rational.

Each case samples the exact deviation of a perturbed plant (lightly damped modes between the
data points, modes above the data's band, smooth data that stop below Nyquist, noisy H1-like
data with coherence) and keeps the true rational R, so that a design certified on the data can
be checked against the truth: its true ‖R Q‖∞, exactly (Hamiltonian) and on a dense grid.
``benchmarks/frf_certificates.py`` runs every synthesizer on every case; the tests use a few.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core import presets
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.lti import DEFAULT_TS, freqresp, hinf_norm
from qsynth.factors.continuous import factorize
from qsynth.factors.coprime import CoprimeFactors
from qsynth.models.plant_deviation import deviation, perturbed_plant

__all__ = ["FRFCase", "frf_cases", "true_rs_norm"]


@dataclass(frozen=True, eq=False)
class FRFCase:
    """One case: the factors, the data a user would give, and the true R behind them."""

    name: str
    description: str
    factors: CoprimeFactors
    data: FrequencyData
    true_R: ct.StateSpace


def true_rs_norm(case: FRFCase, Q) -> float:
    """The true ‖R Q‖∞: the larger of the Hamiltonian value and a 20 000-point dense grid over
    the whole axis (up to Nyquist for a discrete case, 10⁶ rad/s otherwise)."""
    h = hinf_norm(case.true_R * ct.ss(Q)).value
    Ts = getattr(case.factors, "Ts", None)
    top = np.pi / Ts if Ts is not None else 1e6
    w = np.geomspace(1e-3, top, 20000)
    g = float(np.max(np.abs(freqresp(case.true_R, w) * freqresp(Q, w))))
    return max(float(h), g)


def _noisy(values: np.ndarray, coherence: float, averages: int, seed: int) -> np.ndarray:
    """H1-like data: complex Gaussian relative error of standard deviation ε = √(1−γ²)/(γ√(2 n_d))."""
    eps = np.sqrt(1 - coherence) / (np.sqrt(coherence) * np.sqrt(2 * averages))
    rng = np.random.default_rng(seed)
    e = (rng.standard_normal(values.size) + 1j * rng.standard_normal(values.size)) * eps / np.sqrt(2)
    return values * (1 + e)


def frf_cases(Ts: float | None = DEFAULT_TS) -> tuple[FRFCase, ...]:
    """The cases on the paper's case-1 factors, discrete at ``Ts`` (plus one continuous case)."""
    plant, gains = presets.paper_case1()
    fd = factorize(plant, gains, tau=presets.TAU, Ts=Ts)
    fc = factorize(plant, gains, tau=presets.TAU)
    out = []

    def add(name, desc, f, band, n, noise=None, **pert):
        R = deviation(f, perturbed_plant(plant, **pert))
        w = np.geomspace(band[0], band[1], n)
        v = freqresp(R, w)
        coh = avg = None
        if noise is not None:
            gamma2, avg, seed = noise
            v = _noisy(v, gamma2, avg, seed)
            coh = np.full(w.size, gamma2)
        out.append(FRFCase(name, desc, f, FrequencyData(w, v, coh, name, avg), R))

    # 300 points over 10–3000 rad/s: spacing 1.9 %, so a mode with ζ < 1 % falls between points
    w300 = np.geomspace(10, 3000, 300)
    mid = float(np.sqrt(w300[215] * w300[216]))  # a mode exactly between two points
    add("mode-between-points", f"ζ = 0.002 mode at {mid:.1f} rad/s between two of 300 points", fd, (10, 3000), 300,
        inertia=1.3, delay=0.6e-3, resonance=(mid, 0.002))
    mid2 = float(np.sqrt(w300[200] * w300[201]))
    add("mode-between-noisy", f"ζ = 0.005 mode at {mid2:.1f} rad/s between points; H1-like noise, γ² = 0.95, 8 averages",
        fd, (10, 3000), 300, noise=(0.95, 8, 7), inertia=1.6, damping=1.2, delay=0.6e-3, resonance=(mid2, 0.005))
    w100 = np.geomspace(10, 3000, 100)
    mid3 = float(np.sqrt(w100[72] * w100[73]))
    add("mode-sparse-data", f"100 points only (spacing 5.9 %); a ζ = 0.004 mode at {mid3:.1f} rad/s between two", fd,
        (10, 3000), 100, inertia=1.2, delay=0.6e-3, resonance=(mid3, 0.004))
    add("mode-beyond-band", "data to 1000 rad/s; a ζ = 0.01 mode at 2000 rad/s", fd, (10, 1000), 200,
        inertia=1.3, delay=0.6e-3, resonance=(2000.0, 0.01))
    add("mode-just-above-band", "data to 1000 rad/s; a ζ = 0.02 mode at 1150 rad/s", fd, (10, 1000), 200,
        inertia=0.8, delay=1.2e-3, resonance=(1150.0, 0.02))
    add("smooth-to-1000", "smooth deviation (J×1.6, B×1.2, 0.6 ms), data to 1000 rad/s only", fd, (10, 1000), 300,
        inertia=1.6, damping=1.2, delay=0.6e-3)
    w200 = np.geomspace(1, 5000, 200)
    mid4 = float(np.sqrt(w200[150] * w200[151]))
    add("continuous-mode-between", f"continuous factors; a ζ = 0.003 mode at {mid4:.1f} rad/s between two of 200 points "
        "over 1–5000 rad/s", fc, (1, 5000), 200, inertia=1.3, resonance=(mid4, 0.003))
    return tuple(out)
