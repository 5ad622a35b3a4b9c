"""A bound on the true plant deviation the frequency-data tests state outside their data."""

from __future__ import annotations

import numpy as np

from qsynth.core.lti import freqresp


def r_bound(f, perturbed, lo, hi, points=4000) -> float:
    """A bound on the true |R| over [lo, hi] whatever the delay's phase: |R| = |D P̃ − N| / |Y + X P̃|
    ≤ (|D||P̃| + |N|) / (|Y| − |X||P̃|), on a dense grid, 5 % up."""
    w = np.geomspace(lo, hi, points)
    P = np.abs(freqresp(perturbed.tf, w))
    N, D, X, Y = (np.abs(freqresp(g, w)) for g in (f.N, f.D, f.X, f.Y))
    den = Y - X * P
    assert np.all(den > 0)
    return 1.05 * float(np.max((D * P + N) / den))
