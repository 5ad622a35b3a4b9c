"""sup |G| over a band of the unit circle against a dense grid: discrete systems with a lightly
damped mode in the upper band (where the bilinear prototype's log grid has few points) and a pole
near z = −1 (an ill-conditioned prototype). The level set alone missed such peaks by up to 99 %."""

import control as ct
import numpy as np
import pytest

from qsynth.core.lti import freqresp
from qsynth.core.band_peak import band_peak

TS = 4e-4


def _system(rng):
    wn, zeta = rng.uniform(2400, 7000), 10 ** rng.uniform(-3, -1)
    mode = ct.c2d(ct.ss(ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2])), TS, "tustin")
    extra = ct.ss([[-rng.uniform(0.9, 0.9999)]], [[1.0]], [[rng.uniform(0.01, 1)]], [[rng.uniform(0, 0.1)]], TS)
    return ct.ss(ct.parallel(mode, extra))


@pytest.mark.parametrize("seed", range(4))
def test_band_peak_is_the_dense_grid_sup_or_above(seed):
    rng = np.random.default_rng(seed)
    lo, hi = 2356.0, np.pi / TS
    w = np.linspace(lo, hi, 200_000)
    for _ in range(10):
        G = _system(rng)
        dense = float(np.max(np.abs(freqresp(G, w))))
        v, where = band_peak(G, lo, hi)
        assert v >= dense * (1 - 1e-9)
        # and it is a value of |G| in the band, not an overestimate
        assert lo <= where <= hi
        assert abs(abs(complex(freqresp(G, [where])[0])) - v) <= 1e-9 * v
