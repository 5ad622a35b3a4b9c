"""A bound on the true plant deviation the frequency-data tests state outside their data."""

from __future__ import annotations

import numpy as np

from qsynth.models.plant_deviation import phase_free_bound


def r_bound(f, perturbed, lo, hi, points=4000) -> float:
    """A bound on the true |R| over [lo, hi] whatever the delay's phase (the phase-free bound on a
    dense grid), 5 % up."""
    return 1.05 * phase_free_bound(f, perturbed, np.geomspace(lo, hi, points))
