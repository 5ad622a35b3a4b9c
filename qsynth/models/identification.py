"""Identification of the plant deviation R from recorded internal signals (paper §3, §5.2).

With ``Q = 0`` the loop of Fig. 3 reduces to ``β = R ξ`` (paper eq. 7–8; in the SISO case
``U R U⁻¹ = R``), so R is the transfer function from ξ to β. With the PID-extended factors
(eq. 15) and a perturbed plant P̃::

    R = β / ξ = (D P̃ − N) / (Y + X P̃)          (design.md §1, from eq. 5)

The paper records 12 500 (ξ, β) pairs at 400 µs (5 s) with a 1 rad step in ξ (§5.3).

This module gives

* :func:`estimate_deviation` — the H1 estimate ``R̂ = P_ξβ / P_ξξ`` with Welch averaging and
  magnitude-squared coherence, for broadband records (multisine, PRBS, noise);
* :func:`estimate_deviation_step` — the empirical transfer-function estimate (ETFE) of the
  increments, for the paper's step excitation;
* :func:`multisine`, :func:`prbs` — broadband excitation signals;
* :func:`fit_rational` — a stable low-order rational model of R from frequency data (vector
  fitting), continuous, or discrete with ``Ts`` (fitted in z on the unit circle, valid up to
  Nyquist, as the identified R is), returned with its fit error in a :class:`RationalFit`.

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

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.signal as sps

from qsynth.core.errors import DataError, DesignError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import (
    FIT_ORDER_MAX,
    FREQUENCY_POINTS_MAX,
    NPERSEG_MAX,
    RECORD_SAMPLES_MAX,
)
from qsynth.core.lti import freqresp, sampling_period

__all__ = [
    "estimate_deviation",
    "estimate_deviation_step",
    "multisine",
    "multisine_lines",
    "prbs",
    "fit_rational",
    "RationalFit",
]


# ---------------------------------------------------------------------------------- checks
def _record(name: str, x) -> np.ndarray:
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


def _sampling_period(Ts) -> float:
    """The one check of :func:`qsynth.core.lti.sampling_period`, raising :class:`DataError`."""
    return sampling_period(Ts, DataError)


def _pair(xi, beta, Ts):
    x, y = _record("xi", xi), _record("beta", beta)
    if x.size != y.size:
        raise DataError(f"records xi and beta must have equal lengths, got {x.size} and {y.size}")
    return x, y, _sampling_period(Ts)


_ZERO_BETA = ("record beta is identically zero (degenerate data: no response to estimate R from; β = D q − N u "
              "is exactly zero only when nothing was recorded)")


def _default_nperseg(n: int) -> int:
    """Largest power of two ≤ n/4 (at least 7 Welch averages with 50 % overlap), ≥ 16, and at
    most :data:`~qsynth.core.limits.NPERSEG_MAX`."""
    return int(min(NPERSEG_MAX, max(16, 2 ** int(np.floor(np.log2(max(n / 4, 1)))))))


# ------------------------------------------------------------------------------ estimation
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
        estimate and the coherence. Bins where ξ has no energy (``P_ξξ`` below 1e-14 of its
        peak, e.g. outside a multisine's band) are left out. The first bin above DC lies
        inside the Hann main lobe (±2 bins) of DC, which detrending empties, so it is the
        least reliable one where R changes fast at low frequency (measured on the paper's
        case 1 with inertia ×1.6: 4.7 %, 4.2° there against < 2.4 %, 0.61° elsewhere, with
        nperseg = 2048; use a longer segment to move it lower).

    Raises
    ------
    DataError
        Records not 1-D, of unequal length, with a NaN/inf (index named), shorter than
        ``nperseg``, ``Ts ≤ 0``, or ξ identically zero (no excitation).
    """
    x, y, Ts = _pair(xi, beta, Ts)
    if differentiate:
        x, y = np.diff(x), np.diff(y)
    n = x.size
    seg = _default_nperseg(n) if nperseg is None else int(nperseg)
    if seg < 8:
        raise DataError(f"nperseg = {nperseg!r} is too small; use at least 8 samples per segment")
    if seg > NPERSEG_MAX:
        raise DataError(f"nperseg = {seg} is above {NPERSEG_MAX}: its {seg // 2 + 1} frequency bins would exceed the "
                        f"{FREQUENCY_POINTS_MAX} points a model of R may have")
    if n < seg:
        raise DataError(f"records have {n} samples, fewer than nperseg = {seg}")
    if not np.any(x):
        what = "constant (its increments are zero)" if differentiate else "identically zero"
        raise DataError(f"excitation xi is {what}, so R is not identifiable")
    if not np.any(y):
        raise DataError(_ZERO_BETA.replace("identically zero", "constant (its increments are zero)")
                        if differentiate else _ZERO_BETA)
    kw = dict(fs=1.0 / Ts, window=window, nperseg=seg, noverlap=seg // 2 if noverlap is None else int(noverlap), detrend=detrend)
    f, pxx = sps.welch(x, **kw)
    _, pxy = sps.csd(x, y, **kw)
    with np.errstate(invalid="ignore", divide="ignore"):  # β ≡ 0 gives 0/0; handled below
        _, coh = sps.coherence(x, y, **kw)
    if not np.any(pxx[1:] > 0):
        raise DataError("excitation xi has no energy above DC after detrending; R is not identifiable")
    keep = np.arange(f.size) > 0  # drop the DC bin
    keep &= pxx > 1e-14 * np.max(pxx[1:])
    if keep.sum() < 2:
        raise DataError(f"only {int(keep.sum())} frequency bins carry excitation; R needs at least 2")
    H = pxy[keep] / pxx[keep]
    step = seg - kw["noverlap"]
    averages = 1 + (n - seg) // step if step > 0 else 1  # Welch segments behind each bin
    return FrequencyData(2 * np.pi * f[keep], H, np.clip(np.nan_to_num(coh[keep]), 0.0, 1.0), label or "R (H1, Welch)",
                         averages)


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
    x, y, Ts = _pair(xi, beta, Ts)
    if x.size < 4:
        raise DataError(f"records have {x.size} samples; a step estimate needs at least 4")
    if x.size // 2 > FREQUENCY_POINTS_MAX:
        raise DataError(f"records have {x.size} samples: a step estimate has a frequency bin per two samples, "
                        f"{x.size // 2} here, above the {FREQUENCY_POINTS_MAX} points a model of R may have; use at "
                        f"most {2 * FREQUENCY_POINTS_MAX} samples, or a broadband (Welch) estimate")
    # The first increment is taken against the rest state 0, so a step at k = 0 is seen.
    dx, dy = np.diff(x, prepend=0.0), np.diff(y, prepend=0.0)
    if not np.any(dx):
        raise DataError("excitation xi is identically zero, so R is not identifiable")
    if not np.any(dy):
        raise DataError(_ZERO_BETA)
    X, Y = np.fft.rfft(dx), np.fft.rfft(dy)
    f = np.fft.rfftfreq(dx.size, Ts)
    keep = (np.arange(f.size) > 0) & (np.abs(X) > min_pulse * np.max(np.abs(X)))
    if keep.sum() < 2:
        raise DataError(f"only {int(keep.sum())} frequency bins carry excitation; R needs at least 2")
    return FrequencyData(2 * np.pi * f[keep], Y[keep] / X[keep], None, label or "R (ETFE of increments)")


# ----------------------------------------------------------------------------- excitation
def multisine_lines(period: int, harmonics, amplitude: float = 1.0, seed=None) -> np.ndarray:
    """One period of ``period`` samples of ``Σ_l cos(2π l k/period + φ_l)`` over the given
    integer ``harmonics`` l (random phases), scaled to peak ``amplitude``.

    Tile it to excite a chosen set of lines periodically, e.g. interleaved sets on two joints
    moving together so that neither joint's excitation lands on the other's lines.
    """
    period = int(period)
    h = np.unique(np.asarray(harmonics, dtype=int))
    if period < 4 or h.size == 0 or h[0] < 1 or h[-1] >= period // 2:
        raise DataError(f"harmonics {harmonics!r} must be integers in [1, period/2) for period = {period}")
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise DataError(f"multisine amplitude {amplitude!r} must be positive")
    rng = np.random.default_rng(seed)
    spec = np.zeros(period // 2 + 1, dtype=complex)
    spec[h] = np.exp(2j * np.pi * rng.random(h.size))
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
    Ts = _sampling_period(Ts)
    if n < 4:
        raise DataError(f"a multisine needs at least 4 samples, got n = {n}")
    f_lo, f_hi = (float(v) for v in f_band)
    if not (0 <= f_lo < f_hi <= 0.5 / Ts * (1 + 1e-12)):
        raise DataError(f"multisine band {f_band!r} Hz must satisfy 0 ≤ f_lo < f_hi ≤ Nyquist = {0.5 / Ts:g} Hz")
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise DataError(f"multisine amplitude {amplitude!r} must be positive")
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
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise DataError(f"PRBS amplitude {amplitude!r} must be positive")
    bits = -(-n // hold)
    nb = int(np.ceil(np.log2(bits + 1))) if nbits is None else int(nbits)
    nb = min(max(nb, 2), 32)
    rng = np.random.default_rng(seed)
    state = rng.integers(0, 2, nb).astype(np.int8)
    if not state.any():
        state[0] = 1
    seq, _ = sps.max_len_seq(nb, state=state, length=bits)
    return amplitude * np.repeat(2.0 * seq - 1.0, hold)[:n]


# --------------------------------------------------------------------------- rational fit
@dataclass(frozen=True)
class RationalFit:
    """A stable rational model of frequency data and how well it fits.

    Attributes
    ----------
    model : control.StateSpace
        Stable and proper: continuous time (all poles in the open left half-plane), or
        discrete with dt = Ts (all poles inside the unit circle) for a fit with ``Ts``.
    order : int
        Number of poles.
    rel_error : float
        ``max_k |Ĝ(jω_k) − G_k| / |G_k|`` over the fitted (coherent) points.
    rms_rel_error : float
        ``sqrt(Σ |Ĝ − G|² / Σ |G|²)`` over the same points.
    band : (float, float)
        Lowest and highest fitted frequency [rad/s].
    n_points : int
        Number of fitted frequency points.
    iterations : int
        Pole-relocation iterations of vector fitting.
    poles : ndarray
        Poles of the model [rad/s], or in z for a discrete fit.
    """

    model: ct.StateSpace
    order: int
    rel_error: float
    rms_rel_error: float
    band: tuple
    n_points: int
    iterations: int
    poles: np.ndarray


def _basis(s: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Real-coefficient partial-fraction basis of vector fitting, one column per real unknown.

    A real pole a gives ``1/(s − a)``; a complex pole a (Im a > 0) stands for the pair a, ā and
    gives ``1/(s − a) + 1/(s − ā)`` and ``j/(s − a) − j/(s − ā)``.
    """
    cols = []
    for a in poles:
        if a.imag == 0:
            cols.append(1.0 / (s - a.real))
        else:
            p, pc = 1.0 / (s - a), 1.0 / (s - np.conj(a))
            cols += [p + pc, 1j * p - 1j * pc]
    return np.stack(cols, axis=1)


def _realform(poles: np.ndarray):
    """(A, b) of the basis above: ``Φ(s) = (s I − A)⁻¹ b`` column by column."""
    blocks, bs = [], []
    for a in poles:
        if a.imag == 0:
            blocks.append(np.array([[a.real]]))
            bs.append([1.0])
        else:
            blocks.append(np.array([[a.real, a.imag], [-a.imag, a.real]]))
            bs.append([2.0, 0.0])
    n = sum(b.shape[0] for b in blocks)
    A = np.zeros((n, n))
    i = 0
    for blk in blocks:
        k = blk.shape[0]
        A[i : i + k, i : i + k] = blk
        i += k
    return A, np.concatenate(bs)


def _canonical_z(eigs: np.ndarray) -> np.ndarray:
    """Stable discrete poles (reflected into the unit disc, p → 1/p̄), one entry per real pole
    or pair; the z-domain counterpart of :func:`_canonical`."""
    eigs = np.asarray(eigs, dtype=complex)
    out = np.where(np.abs(eigs) > 1.0, 1.0 / np.conj(eigs), eigs)
    out = np.where(np.abs(out) >= 1.0 - 1e-9, out * (1.0 - 1e-9) / np.maximum(np.abs(out), 1e-300), out)
    tol = 1e-9
    real = out[np.abs(out.imag) <= tol].real
    cplx = out[out.imag > tol]
    return np.array([complex(r, 0.0) for r in real] + list(cplx), dtype=complex)


def _canonical(eigs: np.ndarray) -> np.ndarray:
    """Stable poles (flipped into the left half-plane), one entry per real pole or pair."""
    eigs = np.asarray(eigs, dtype=complex)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(eigs))))
    real = eigs[np.abs(eigs.imag) <= tol].real
    cplx = eigs[eigs.imag > tol]
    out = [complex(-abs(r) if r != 0 else -tol, 0.0) for r in real]
    out += [complex(-abs(c.real) if c.real != 0 else -tol, c.imag) for c in cplx]
    return np.array(out, dtype=complex)


def _lstsq(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Real least squares with column scaling (the basis columns differ by decades)."""
    A = np.vstack([M.real, M.imag])
    b = np.concatenate([rhs.real, rhs.imag])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    sol, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    return sol / scale


def fit_rational(
    fd: FrequencyData,
    order: int,
    *,
    weight="coherence",
    min_coherence: float = 0.9,
    band: tuple[float, float] | None = None,
    relative: bool = True,
    strictly_proper: bool = False,
    n_iter: int = 30,
    max_rel_error: float | None = None,
    Ts: float | None = None,
) -> RationalFit:
    """Stable low-order rational fit ``Ĝ(s) = d + Σ_i c_i/(s − a_i)`` of data, or in z with ``Ts``.

    With ``Ts`` the same algorithm runs on the unit circle, ``z_k = e^{jω_k Ts}``: the fit is
    ``Ĝ(z) = d + Σ_i c_i/(z − a_i)`` (dt = Ts), poles of σ outside the unit circle are
    reflected to ``1/ā`` (same magnitude response shape, stable), and the starting poles are
    the continuous ones mapped by ``e^{a Ts}``. Data sampled at Ts is periodic in ω with
    period 2π/Ts, so the z-model is valid on the whole band (0, π/Ts] (design.md §6).

    Vector fitting (Gustavsen & Semlyen, IEEE Trans. Power Delivery 14(3), 1999): from starting
    poles spread over the band, each iteration solves the linear least-squares problem
    ``σ(s_k) G_k ≈ p(s_k)`` with ``σ = 1 + Σ c̃_i/(s − a_i)``, ``p = d + Σ c_i/(s − a_i)`` and moves
    the poles to the zeros of σ (``eig(A − b c̃ᵀ)``), reflecting any right-half-plane pole into
    the left half-plane so that every iterate is stable. A final least-squares step with the
    poles fixed gives the residues. Written here because neither scipy nor python-control
    offers a frequency-domain rational fit with stable poles.

    Parameters
    ----------
    fd : FrequencyData
        Data G(jω_k), e.g. R from :func:`estimate_deviation`.
    order : int
        Number of poles (1 … 12; 2–4 for the paper's R).
    weight : "coherence", None or array_like
        Per-point weight: the coherence (when known, else uniform), uniform, or given.
    min_coherence : float
        Only points whose coherence exceeds it are fitted (when coherence is known).
    band : (float, float), optional
        Fit only inside this band [rad/s] (e.g. below a fraction of Nyquist, where a
        continuous-time model of sampled data is meaningful).
    relative : bool
        Divide the weights by |G_k| (relative rather than absolute accuracy).
    strictly_proper : bool
        Force d = 0.
    n_iter : int
        Maximum number of pole relocations (stops earlier when the poles settle).
    max_rel_error : float, optional
        Raise :class:`DesignError` when the pointwise relative error exceeds it.
    Ts : float, optional
        Sampling period [s]: fit a discrete model (dt = Ts) in z. Data above Nyquist π/Ts is
        an error.

    Returns
    -------
    RationalFit

    Raises
    ------
    DataError
        Fewer coherent points than the fit has unknowns, or bad weights.
    DesignError
        A bad ``order``, a fit that does not converge to finite values, or one whose error
        exceeds ``max_rel_error``.
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise DesignError(f"fit order {order!r} must be an integer from 1 to {FIT_ORDER_MAX}")
    order = int(order)
    if not 1 <= order <= FIT_ORDER_MAX:
        raise DesignError(f"fit order {order!r} must lie in 1 … {FIT_ORDER_MAX}")
    if not isinstance(fd, FrequencyData):
        raise DataError(f"fit_rational needs FrequencyData, got a {type(fd).__name__}")
    w, G = fd.omega, fd.values
    if Ts is not None:
        Ts = _sampling_period(Ts)
        if np.max(w) > np.pi / Ts * (1 + 1e-12):
            raise DataError(
                f"data reach {np.max(w):.6g} rad/s, above the Nyquist frequency π/Ts = {np.pi / Ts:.6g} rad/s of Ts = {Ts:g} s"
            )
    if weight is None or (isinstance(weight, str) and weight == "coherence" and fd.coherence is None):
        wt = np.ones(w.size)
    elif isinstance(weight, str):
        if weight != "coherence":
            raise DataError(f"weight {weight!r} must be 'coherence', None or an array")
        wt = fd.coherence.copy()
    else:
        wt = np.asarray(weight, dtype=float).ravel()
        if wt.shape != w.shape or not np.all(np.isfinite(wt)) or np.any(wt < 0):
            raise DataError(f"weight must be {w.size} finite non-negative numbers")
    keep = np.ones(w.size, dtype=bool)
    if fd.coherence is not None:
        keep &= fd.coherence > min_coherence
    if band is not None:
        lo, hi = (float(v) for v in band)
        if not (0 < lo < hi):
            raise DataError(f"fit band {band!r} rad/s must satisfy 0 < lo < hi")
        keep &= (w >= lo) & (w <= hi)
    keep &= wt > 0
    n_unknowns = 2 * order + (0 if strictly_proper else 1)
    if 2 * keep.sum() < n_unknowns + 1:
        raise DataError(
            f"only {int(keep.sum())} points (coherence > {min_coherence:g}{', inside the band' if band else ''}) "
            f"for a fit with {n_unknowns} unknowns"
        )
    w, G, wt = w[keep], G[keep], wt[keep]
    if not np.any(G):
        raise DataError(f"the frequency data {fd.label!r} are zero at every fitted point (degenerate data: no "
                        "response to fit; was β recorded, and with Q = 0?)")
    if relative:
        wt = wt / np.maximum(np.abs(G), 1e-12 * np.max(np.abs(G)))
    s = 1j * w if Ts is None else np.exp(1j * w * Ts)
    canonical = _canonical if Ts is None else _canonical_z

    # Starting poles: complex pairs with damping 1 % spread log-uniformly over the band,
    # plus one real pole at the geometric centre for an odd order.
    npairs = order // 2
    betas = np.logspace(np.log10(w[0]), np.log10(w[-1]), npairs + 2)[1:-1] if npairs else np.array([])
    poles = [complex(-b / 100.0, b) for b in betas]
    if order % 2:
        poles.append(complex(-np.sqrt(w[0] * w[-1]), 0.0))
    poles = np.array(poles, dtype=complex)
    if Ts is not None:
        poles = np.exp(poles * Ts)

    it = 0
    for it in range(1, int(n_iter) + 1):
        Phi = _basis(s, poles)
        cols = [Phi] + ([] if strictly_proper else [np.ones((s.size, 1))]) + [-G[:, None] * Phi]
        M = np.hstack(cols) * wt[:, None]
        sol = _lstsq(M, G * wt)
        if not np.all(np.isfinite(sol)):
            raise DesignError(f"vector fitting of order {order} failed: non-finite least-squares solution at iteration {it}")
        c_sigma = sol[-order:]
        A, b = _realform(poles)
        # The zeros of σ are the new poles; a pair may split into two real poles or merge
        # back, so the structure of ``poles`` is rebuilt each time.
        new = canonical(np.linalg.eigvals(A - np.outer(b, c_sigma)))
        if not np.all(np.isfinite(new)):
            raise DesignError(f"vector fitting of order {order} failed: non-finite poles at iteration {it}")
        settled = new.size == poles.size and np.allclose(np.sort_complex(new), np.sort_complex(poles), rtol=1e-10, atol=0)
        poles = new
        if settled:
            break

    # Residues with the poles fixed.
    Phi = _basis(s, poles)
    M = (Phi if strictly_proper else np.hstack([Phi, np.ones((s.size, 1))])) * wt[:, None]
    sol = _lstsq(M, G * wt)
    if not np.all(np.isfinite(sol)):
        raise DesignError(f"vector fitting of order {order} failed: non-finite residues")
    c, d = (sol, 0.0) if strictly_proper else (sol[:-1], float(sol[-1]))
    model = _model(poles, c, d, 0 if Ts is None else Ts)
    Ghat = freqresp(model, w)
    err = np.abs(Ghat - G)
    rel = float(np.max(err / np.maximum(np.abs(G), 1e-300)))
    rms = float(np.sqrt(np.sum(err**2) / np.sum(np.abs(G) ** 2)))
    if not np.isfinite(rel):
        raise DesignError(f"vector fitting of order {order} failed: the model's response is not finite")
    if max_rel_error is not None and rel > max_rel_error:
        raise DesignError(f"rational fit of order {order} has relative error {rel:.3g}, above max_rel_error = {max_rel_error:g}")
    p = np.linalg.eigvals(model.A) if model.nstates else np.array([])
    return RationalFit(model, model.nstates, rel, rms, (float(w[0]), float(w[-1])), int(w.size), it, p)


def _model(poles: np.ndarray, c: np.ndarray, d: float, dt=0) -> ct.StateSpace:
    """State space of ``d + Σ`` partial fractions, each real pole or pair as a real block."""
    A, b = _realform(poles)
    # Φ(s) = (sI − A)⁻¹ b column-wise is the basis of _basis (b = 2 on the first state of a pair),
    # so Ĝ(s) = c·Φ(s) + d is realized by diag-structured (A, b) and C = c — checked against
    # the basis in tests/test_identification.py.
    # The same algebra holds in z with (zI − A)⁻¹ b (dt = Ts).
    return ct.ss(A, b.reshape(-1, 1), np.asarray(c, dtype=float).reshape(1, -1), [[d]], dt)
