"""Frequency data between their points: the log-linear interpolation raised by the bend the data
show (FrequencyData.magnitude_between) is never below the true response of a peak the data
resolve, and the bins and the deviation model's envelope carry it."""

import numpy as np
import pytest

from qsynth.core import presets
from qsynth.core.frequency_data import BEND_FACTOR, FrequencyData
from qsynth.core.lti import freqresp
from qsynth.jobs.suite import reference_problem
from qsynth.models.data_bands import data_bins
from qsynth.models.plant_deviation import deviation, perturbed_plant


def test_straight_and_convex_stretches_get_no_allowance():
    w = np.geomspace(1.0, 1e3, 50)
    line = FrequencyData(w, 3.0 * w ** -1.5 + 0j)
    assert np.all(line.bend() < 1e-9)
    wd = np.geomspace(1.0, 1e3, 997)
    np.testing.assert_allclose(line.magnitude_between(wd), np.abs(line.at(wd)), rtol=1e-12)
    bowl = FrequencyData(w, np.exp(0.3 * np.log(w) ** 2) + 0j)  # convex in log-log: interpolation is above
    assert np.all(bowl.bend() == 0.0)


def test_a_parabola_is_covered_by_the_allowance_with_the_factor_to_spare():
    """log|G| = −a (log ω)²: the second differences read the curvature exactly, so c = 1 would give
    the true values; with c = BEND_FACTOR the bound is above them by the rest."""
    a = 0.7
    w = np.geomspace(0.1, 10.0, 31)
    d = FrequencyData(w, np.exp(-a * np.log(w) ** 2) + 0j)
    np.testing.assert_allclose(d.bend(), 2 * a, rtol=1e-9)
    wd = np.geomspace(0.1, 10.0, 3001)
    true = np.exp(-a * np.log(wd) ** 2)
    between = d.magnitude_between(wd)
    assert np.all(between >= true * (1 - 1e-12))
    lw, x = np.log(w), np.log(wd)
    i = np.clip(np.searchsorted(lw, x, "right") - 1, 0, w.size - 2)
    excess = np.log(between / true)
    np.testing.assert_allclose(excess, (BEND_FACTOR - 1) * a * (x - lw[i]) * (lw[i + 1] - x), atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_resolved_resonances_are_never_above_the_allowance(seed):
    """Second-order peaks with at least two points in their half-power band, sampled at a random
    offset: the true |G| on a grid 40× denser stays within 1e-5 of the bound (the interpolation
    alone misses them by up to ~10 %)."""
    rng = np.random.default_rng(seed)
    zeta, wn = 10 ** rng.uniform(-2.0, -0.7), 10 ** rng.uniform(0, 3)
    h = 2 * zeta / rng.uniform(2.0, 20.0)  # spacing in log ω: 2–20 points per half-power band
    lo = wn / 10 ** rng.uniform(0.5, 1.5)
    n = int(np.log(wn * 30 / lo) / h)
    w = lo * np.exp(h * (np.arange(n) + rng.uniform()))

    def G(s):
        return wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2) * (1 + 0.3 * s / (s + 3 * wn))

    d = FrequencyData(w, G(1j * w))
    wd = np.exp(np.linspace(np.log(w[0]), np.log(w[-1]), 40 * n))
    true = np.abs(G(1j * wd))
    assert np.max(true / d.magnitude_between(wd)) <= 1 + 1e-5
    assert np.max(true / np.abs(d.at(wd))) > 1 + 1e-4, "the interpolation alone must miss the peak"


def test_the_bins_are_never_below_the_allowance():
    rng = np.random.default_rng(3)
    w = np.geomspace(1.0, 1e4, 3000)
    wn, zeta = 300.0, 0.01
    d = FrequencyData(w, wn ** 2 / ((1j * w) ** 2 + 2j * zeta * wn * w + wn ** 2) * (1 + 0.01 * rng.normal(size=w.size)))
    bins = data_bins(d, None)
    wd = np.geomspace(1.0, 1e4, 200_000)
    assert np.all(bins.envelope(wd) >= d.magnitude_between(wd) * (1 - 1e-12))


TRUE = dict(inertia=1.2, damping=1.0, delay=0.4e-3, resonance=(150.0, 0.05))


@pytest.fixture(scope="module")
def resonance():
    prob = reference_problem("frequency-data-resonance")
    plant, _ = presets.paper_case1()
    (model,) = prob.compiled.models
    return prob, model, plant


def test_the_envelope_of_resonant_data_is_above_the_true_r(resonance):
    prob, model, plant = resonance
    lo, hi = model.band
    w = np.geomspace(lo, hi, 400_000)
    true = np.abs(deviation(prob.factors, perturbed_plant(plant, **TRUE), omega=w).values)
    assert np.max(true / model.envelope(w)) <= 1 + 1e-7


@pytest.mark.parametrize("method", ["paper", "convex"])
def test_certified_designs_on_resonant_data_hold_for_the_true_r(resonance, method):
    """The certificate's ‖RQ‖ on data is an upper bound of the true ‖RQ‖ on the band (a dense grid
    of the true R, which the design never saw between the data's points)."""
    from qsynth.synth import synthesize

    prob, model, plant = resonance
    d = synthesize(prob, method, **({"order": 16} if method == "convex" else {}))
    assert d.certificate.accepted
    lo, hi = model.band
    w = np.geomspace(lo, hi, 200_000)
    true = np.abs(deviation(prob.factors, perturbed_plant(plant, **TRUE), omega=w).values) * np.abs(freqresp(d.Q, w))
    assert true.max() <= prob.bound * (1 + 1e-9)
