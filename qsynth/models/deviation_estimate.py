"""The frequency response of the plant deviation R estimated from recorded internal signals (paper §3, §5.2).

With ``Q = 0`` the loop of Fig. 3 reduces to ``β = R ξ`` (paper eq. 7–8; in the SISO case
``U R U⁻¹ = R``), so R is the transfer function from ξ to β. With the PID-extended factors
(eq. 15) and a perturbed plant P̃::

    R = β / ξ = (D P̃ − N) / (Y + X P̃)          (from eq. 5)

The paper records 12 500 (ξ, β) pairs at 400 µs (5 s) with a 1 rad step in ξ (§5.3).

* :func:`estimate_deviation` — the H1 estimate ``R̂ = P_ξβ / P_ξξ`` with Welch averaging and
  magnitude-squared coherence, for broadband records (multisine, PRBS, noise);
* :func:`estimate_deviation_step` — the empirical transfer-function estimate (ETFE) of the
  increments, for the paper's step excitation.

A step in ξ and what to do with it
----------------------------------
A step has the spectrum ``1/(1 − e^{−jωTs}) ≈ 1/(jωTs)``: its energy falls as 1/ω², so in the
presence of noise the coherence of a Welch estimate from the raw records falls at high
frequency, and Welch's Hann segments see the step only in the few segments that contain it.
Because R is linear and time invariant, the increments obey the same relation,
``Δβ = R Δξ``, and the increment of a step is a unit pulse, whose spectrum is flat. So for a
step use :func:`estimate_deviation_step` (ETFE of the increments over the whole record, exact
for a noiseless record once β has settled) or :func:`estimate_deviation` with
``differentiate=True``; trust the result only where the pulse's energy is above the noise, i.e.
at low and middle frequencies.
"""

from __future__ import annotations

import numpy as np
import scipy.signal as sps

from qsynth.core.errors import DataError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import (
    FREQUENCY_POINTS_MAX,
    NPERSEG_MAX,
    RECORD_SAMPLES_MAX,
    sampling_period,
)

__all__ = ["estimate_deviation", "estimate_deviation_step"]


# ---------------------------------------------------------------------------- the records
def _checked_record(name: str, x) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        flat = np.asarray(x, dtype=object).ravel() if np.ndim(x) else [x]
        k, v = next(((k, v) for k, v in enumerate(flat) if not _is_real(v)), (0, x))
        raise DataError(f"record {name} holds {v!r} at index {k}, not a number") from None
    if a.size > RECORD_SAMPLES_MAX:
        raise DataError(f"record {name} has {a.size} samples, above the {RECORD_SAMPLES_MAX} qsynth reads")
    if a.ndim != 1:
        raise DataError(f"record {name} must be 1-D, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataError(f"record {name} has a non-finite value {float(a[k])} at index {k}")
    return a


def _is_real(v) -> bool:
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True


def _checked_pair(xi, beta, Ts):
    x, y = _checked_record("xi", xi), _checked_record("beta", beta)
    if x.size != y.size:
        raise DataError(f"records xi and beta must have equal lengths, got {x.size} and {y.size}")
    return x, y, sampling_period(Ts, DataError)


_ZERO_BETA = ("record beta is identically zero (degenerate data: no response to estimate R from; β = D q − N u "
              "is exactly zero only when nothing was recorded)")


def _require_response(x: np.ndarray, y: np.ndarray, differentiate: bool) -> None:
    """DataError when the excitation ξ or the response β (or, differentiated, their increments) is all zero."""
    if not np.any(x):
        what = "constant (its increments are zero)" if differentiate else "identically zero"
        raise DataError(f"excitation xi is {what}, so R is not identifiable")
    if not np.any(y):
        raise DataError(_ZERO_BETA.replace("identically zero", "constant (its increments are zero)")
                        if differentiate else _ZERO_BETA)


# ------------------------------------------------------------------------- H1 (Welch)
def _default_nperseg(n: int) -> int:
    """Largest power of two ≤ n/4 (at least 7 Welch averages with 50 % overlap), ≥ 16, and at
    most :data:`~qsynth.core.limits.NPERSEG_MAX`."""
    return int(min(NPERSEG_MAX, max(16, 2 ** int(np.floor(np.log2(max(n / 4, 1)))))))


def _segment_length(n: int, nperseg) -> int:
    """The Welch segment length for ``n`` samples: ``nperseg`` or the default, checked."""
    seg = _default_nperseg(n) if nperseg is None else int(nperseg)
    if seg < 8:
        raise DataError(f"nperseg = {nperseg!r} is too small; use at least 8 samples per segment")
    if seg > NPERSEG_MAX:
        raise DataError(f"nperseg = {seg} is above {NPERSEG_MAX}: its {seg // 2 + 1} frequency bins would exceed the "
                        f"{FREQUENCY_POINTS_MAX} points a model of R may have")
    if n < seg:
        raise DataError(f"records have {n} samples, fewer than nperseg = {seg}")
    return seg


def _excited_bins(f: np.ndarray, pxx: np.ndarray) -> np.ndarray:
    """Mask of the bins above DC where ξ carries energy (``P_ξξ`` above 1e-14 of its peak), at least 2."""
    if not np.any(pxx[1:] > 0):
        raise DataError("excitation xi has no energy above DC after detrending; R is not identifiable")
    keep = np.arange(f.size) > 0  # drop the DC bin
    keep &= pxx > 1e-14 * np.max(pxx[1:])
    if keep.sum() < 2:
        raise DataError(f"only {int(keep.sum())} frequency bins carry excitation; R needs at least 2")
    return keep


def estimate_deviation(
    xi,
    beta,
    Ts: float,
    *,
    nperseg: int | None = None,
    detrend: str | bool = "constant",
    differentiate: bool = False,
    window: str = "hann",
    noverlap: int | None = None,
    label: str = "",
) -> FrequencyData:
    """H1 estimate of the deviation ``R(e^{jωTs}) = P_ξβ / P_ξξ`` from a Q = 0 record (paper §3).

    Welch averaging with a Hann window and 50 % overlap (``scipy.signal.welch``, ``csd``,
    ``coherence``). scipy's cross spectrum is ``csd(x, y) = E[conj(X) Y]``, so with x = ξ and
    y = β the ratio ``P_ξβ / P_ξξ = E[conj(Ξ) R Ξ] / E[|Ξ|²]`` is R itself (not its conjugate).
    H1 is unbiased by noise on β (it enters the magnitude-squared coherence
    ``γ² = |P_ξβ|² / (P_ξξ P_ββ)`` instead), biased by noise on ξ.

    Parameters
    ----------
    xi, beta : array_like, shape (n,)
        Recorded internal signals ξ_k, β_k (eq. 7, 8), finite, same length.
    Ts : float
        Sampling period [s] (400 µs in the paper).
    nperseg : int, optional
        Welch segment length (default: the largest power of two ≤ n/4). The frequency
        resolution is ``2π / (nperseg Ts)`` rad/s.
    detrend : str or False
        Per-segment detrending passed to scipy (``"constant"``, ``"linear"`` or ``False``).
    differentiate : bool
        Estimate from the increments Δξ, Δβ (same R; whitens a step or a drifting record).
    window : str
        Window of each segment (default Hann). For a periodic excitation whose period is
        ``nperseg``, ``"boxcar"`` with ``noverlap=0`` is leakage-free.
    noverlap : int, optional
        Overlap of segments (default ``nperseg // 2``).
    label : str
        Label of the returned data.

    Returns
    -------
    FrequencyData
        ω in rad/s from the first bin above DC up to the Nyquist frequency π/Ts, the complex
        estimate, the coherence and the number of Welch segments. Bins where ξ has no energy
        (``P_ξξ`` below 1e-14 of its peak, e.g. outside a multisine's band) are left out. The
        first bin above DC lies inside the Hann main lobe (±2 bins) of DC, which detrending
        empties, so it is the least reliable one where R changes fast at low frequency
        (measured on the paper's case 1 with inertia ×1.6: 4.7 %, 4.2° there against < 2.4 %,
        0.61° elsewhere, with nperseg = 2048; use a longer segment to move it lower).

    Raises
    ------
    DataError
        Records not 1-D, of unequal length, with a NaN/inf (index named), shorter than
        ``nperseg``, ``Ts ≤ 0``, or ξ identically zero (no excitation).
    """
    x, y, Ts = _checked_pair(xi, beta, Ts)
    if differentiate:
        x, y = np.diff(x), np.diff(y)
    n = x.size
    seg = _segment_length(n, nperseg)
    _require_response(x, y, differentiate)
    kw = dict(fs=1.0 / Ts, window=window, nperseg=seg, noverlap=seg // 2 if noverlap is None else int(noverlap), detrend=detrend)
    f, pxx = sps.welch(x, **kw)
    _, pxy = sps.csd(x, y, **kw)
    with np.errstate(invalid="ignore", divide="ignore"):  # β ≡ 0 gives 0/0; handled below
        _, coh = sps.coherence(x, y, **kw)
    keep = _excited_bins(f, pxx)
    H = pxy[keep] / pxx[keep]
    step = seg - kw["noverlap"]
    averages = 1 + (n - seg) // step if step > 0 else 1  # Welch segments behind each bin
    return FrequencyData(2 * np.pi * f[keep], H, np.clip(np.nan_to_num(coh[keep]), 0.0, 1.0), label or "R (H1, Welch)",
                         averages)


# --------------------------------------------------------------------- ETFE of a step
def estimate_deviation_step(xi, beta, Ts: float, *, min_pulse: float = 1e-8, label: str = "") -> FrequencyData:
    """ETFE of the increments for a step (or any pulse-like) excitation (paper §5.3).

    ``R̂(e^{jω_kTs}) = FFT(Δβ)_k / FFT(Δξ)_k`` on the FFT bins ``ω_k = 2πk/(n Ts)`` of the
    increments Δξ = ξ_k − ξ_{k−1} (a unit pulse for a unit step) and Δβ. Exact for a noiseless
    record whose β has settled before the end, because the increments of a step are a pulse
    and the pulse response of R is then fully recorded (no window is applied, so none is
    needed). A single record has no coherence (it would be 1 at every bin); the returned
    coherence is None.

    Parameters
    ----------
    xi, beta, Ts
        As in :func:`estimate_deviation`.
    min_pulse : float
        Bins where ``|FFT(Δξ)|`` is below ``min_pulse`` times its peak are left out.

    Raises
    ------
    DataError
        Bad records as in :func:`estimate_deviation`, or ξ constant.
    """
    x, y, Ts = _checked_pair(xi, beta, Ts)
    if x.size < 4:
        raise DataError(f"records have {x.size} samples; a step estimate needs at least 4")
    if x.size // 2 > FREQUENCY_POINTS_MAX:
        raise DataError(f"records have {x.size} samples: a step estimate has a frequency bin per two samples, "
                        f"{x.size // 2} here, above the {FREQUENCY_POINTS_MAX} points a model of R may have; use at "
                        f"most {2 * FREQUENCY_POINTS_MAX} samples, or a broadband (Welch) estimate")
    # The first increment is taken against the rest state 0, so a step at k = 0 is seen.
    dx, dy = np.diff(x, prepend=0.0), np.diff(y, prepend=0.0)
    _require_response(dx, dy, False)
    X, Y = np.fft.rfft(dx), np.fft.rfft(dy)
    f = np.fft.rfftfreq(dx.size, Ts)
    keep = (np.arange(f.size) > 0) & (np.abs(X) > min_pulse * np.max(np.abs(X)))
    if keep.sum() < 2:
        raise DataError(f"only {int(keep.sum())} frequency bins carry excitation; R needs at least 2")
    return FrequencyData(2 * np.pi * f[keep], Y[keep] / X[keep], None, label or "R (ETFE of increments)")
