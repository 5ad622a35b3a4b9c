"""Broadband excitation signals for identifying the plant deviation R with Q = 0.

* :func:`multisine` — a random-phase multisine over a band, exactly one period per record;
* :func:`multisine_lines` — one period of a multisine over chosen harmonics (e.g. interleaved
  sets on two joints moving together);
* :func:`prbs` — a pseudo-random binary sequence (maximum-length sequence) with a hold.

A step in ξ, the paper's excitation, needs no generator; its estimate is
:func:`qsynth.models.deviation_estimate.estimate_deviation_step`.
"""

from __future__ import annotations

import numpy as np
import scipy.signal as sps

from qsynth.core.errors import DataError
from qsynth.core.limits import sampling_period

__all__ = ["multisine", "multisine_lines", "prbs"]


def _require_amplitude(what: str, amplitude: float) -> None:
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise DataError(f"{what} amplitude {amplitude!r} must be positive")


def multisine_lines(period: int, harmonics, amplitude: float = 1.0, seed=None, weights=None) -> np.ndarray:
    """One period of ``period`` samples of ``Σ_l a_l cos(2π l k/period + φ_l)`` over the given
    integer ``harmonics`` l (random phases; the Nyquist line l = period/2 of an even period with
    φ = 0), scaled to peak ``amplitude``; ``weights`` are the relative line amplitudes a_l (one per
    harmonic, in the order given; default all 1), e.g. falling where the loop turns a command into
    a large torque so that the whole axis is excited within the torque limit.

    Tile it to excite a chosen set of lines periodically, e.g. interleaved sets on two joints
    moving together so that neither joint's excitation lands on the other's lines.
    """
    period = int(period)
    given = np.asarray(harmonics, dtype=int).ravel()
    h, first = np.unique(given, return_index=True)
    if period < 4 or h.size == 0 or h[0] < 1 or h[-1] > period // 2 or (h[-1] == period // 2 and period % 2):
        raise DataError(f"harmonics {harmonics!r} must be integers in [1, period/2] for period = {period}")
    _require_amplitude("multisine", amplitude)
    a = np.ones(h.size)
    if weights is not None:
        wts = np.asarray(weights, dtype=float).ravel()
        if wts.shape != given.shape or not np.all(np.isfinite(wts) & (wts > 0)):
            raise DataError(f"multisine weights must be one positive number per harmonic ({given.size}), got {weights!r:.80}")
        a = wts[first]
    rng = np.random.default_rng(seed)
    spec = np.zeros(period // 2 + 1, dtype=complex)
    spec[h] = a * np.exp(2j * np.pi * rng.random(h.size))
    if h[-1] == period // 2:
        spec[h[-1]] = a[-1]  # the Nyquist line is real
    x = np.fft.irfft(spec, period)
    return amplitude * x / np.max(np.abs(x))


def multisine(n: int, Ts: float, f_band: tuple[float, float], amplitude: float = 1.0, seed=None) -> np.ndarray:
    """Random-phase multisine, periodic over the record of ``n`` samples.

    ``x_k = Σ_{l ∈ L} cos(2π l k / n + φ_l)``, scaled so that ``max |x| = amplitude``, with
    the harmonics ``l`` of ``1/(n Ts)`` whose frequency lies in ``f_band`` (Hz) and phases φ_l
    uniform on [0, 2π). Built by an inverse real FFT, so the record is exactly one period.

    Parameters
    ----------
    n : int
        Number of samples (≥ 4).
    Ts : float
        Sampling period [s].
    f_band : (float, float)
        Excited band [Hz], ``0 ≤ f_lo < f_hi ≤ 1/(2 Ts)``; DC is never excited.
    amplitude : float
        Peak value.
    seed : int or numpy.random.Generator, optional
    """
    n = int(n)
    Ts = sampling_period(Ts, DataError)
    if n < 4:
        raise DataError(f"a multisine needs at least 4 samples, got n = {n}")
    f_lo, f_hi = (float(v) for v in f_band)
    if not (0 <= f_lo < f_hi <= 0.5 / Ts * (1 + 1e-12)):
        raise DataError(f"multisine band {f_band!r} Hz must satisfy 0 ≤ f_lo < f_hi ≤ Nyquist = {0.5 / Ts:g} Hz")
    _require_amplitude("multisine", amplitude)
    f = np.fft.rfftfreq(n, Ts)
    lines = (f >= f_lo) & (f <= f_hi) & (f > 0)
    if not lines.any():
        raise DataError(f"no harmonic of 1/(n Ts) = {1 / (n * Ts):.4g} Hz lies in the band {f_band!r} Hz")
    rng = np.random.default_rng(seed)
    spec = np.zeros(f.size, dtype=complex)
    spec[lines] = np.exp(2j * np.pi * rng.random(int(lines.sum())))
    x = np.fft.irfft(spec, n)
    return amplitude * x / np.max(np.abs(x))


def prbs(n: int, amplitude: float = 1.0, *, hold: int = 1, nbits: int | None = None, seed=None) -> np.ndarray:
    """Pseudo-random binary sequence ±amplitude (a maximum-length sequence, ``scipy.signal.max_len_seq``).

    Each bit is held for ``hold`` samples, which moves the first spectral null to
    ``1/(hold Ts)`` Hz and concentrates the energy below it. ``nbits`` defaults to the smallest
    register whose period ``2^nbits − 1`` covers ``n / hold`` bits; ``seed`` picks the
    register's initial state (the sequence is shifted, its spectrum unchanged).
    """
    n, hold = int(n), int(hold)
    if n < 2:
        raise DataError(f"a PRBS needs at least 2 samples, got n = {n}")
    if hold < 1:
        raise DataError(f"PRBS hold = {hold!r} must be a positive integer")
    _require_amplitude("PRBS", amplitude)
    bits = -(-n // hold)
    nb = int(np.ceil(np.log2(bits + 1))) if nbits is None else int(nbits)
    nb = min(max(nb, 2), 32)
    rng = np.random.default_rng(seed)
    state = rng.integers(0, 2, nb).astype(np.int8)
    if not state.any():
        state[0] = 1
    seq, _ = sps.max_len_seq(nb, state=state, length=bits)
    return amplitude * np.repeat(2.0 * seq - 1.0, hold)[:n]
