"""Frequency data: ω, complex values and, where known, coherence — one type for measured or
non-rational responses (an identified R, a plant with a time delay)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.core.errors import DataError

__all__ = ["FrequencyData", "BEND_FACTOR"]

#: The between-points allowance takes this many times the sharpest bend the data show around an
#: interval (:meth:`FrequencyData.bend`): a second difference reads the curvature at the top of a
#: peak low. Measured on 2000 sampled resonances (ζ 0.005–0.3, 40–2500 points, random offsets;
#: benchmarks/frf_between_points.py):
#: with 2 the interpolation misses no peak that has two or more points in its half-power band by
#: more than 1e-5 relative (1 leaves up to 4 %, plain interpolation up to 11 %).
BEND_FACTOR = 2.0


def _array(values, dtype, what: str) -> np.ndarray:
    """``values`` as a flat copy of ``dtype``, or :class:`DataError` naming the first entry that is
    not a number (a string, None, an object)."""
    try:
        return np.array(values, dtype=dtype, copy=True).ravel()
    except (TypeError, ValueError):
        pass
    flat = np.array(values, dtype=object).ravel() if np.ndim(values) else [values]
    for k, x in enumerate(flat):
        try:
            dtype(x)
        except (TypeError, ValueError):
            raise DataError(f"frequency data has the {what} {x!r} at index {k}; it must be a number") from None
    raise DataError(f"frequency data {what}s must be a flat list of numbers")


@dataclass(frozen=True)
class FrequencyData:
    """A SISO frequency response ``G(jω_k)`` on a strictly increasing grid.

    Attributes
    ----------
    omega : ndarray, shape (n,)
        Frequencies [rad/s], positive and strictly increasing.
    values : ndarray of complex, shape (n,)
        ``G(jω_k)``.
    coherence : ndarray, shape (n,), optional
        Magnitude-squared coherence in [0, 1] of the estimate at each ω (None when the
        data is computed, not measured).
    label : str
        What the data is (for tables and figures).
    averages : int, optional
        Number of Welch averages behind the coherence (the H1 estimate's variance shrinks with
        it; :func:`qsynth.models.deviation_model.coherence_radius`). None when not known.
    """

    omega: np.ndarray
    values: np.ndarray
    coherence: np.ndarray | None = None
    label: str = ""
    averages: int | None = None

    def __post_init__(self):
        w = _array(self.omega, float, "frequency")
        v = _array(self.values, complex, "value")
        if w.size < 2:
            raise DataError(f"frequency data needs at least 2 points, got {w.size}")
        if v.shape != w.shape:
            raise DataError(f"frequency data has {w.size} frequencies but {v.size} values")
        bad = ~np.isfinite(w)
        if bad.any():
            raise DataError(f"frequency data has a non-finite frequency {w[bad][0]!r} at index {int(np.flatnonzero(bad)[0])}")
        bad = ~np.isfinite(v)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DataError(f"frequency data has a non-finite value {v[k]!r} at ω = {w[k]:.6g} rad/s (index {k})")
        if w[0] <= 0:
            raise DataError(f"frequency data must start above 0 rad/s, got ω = {w[0]!r}")
        if np.any(np.diff(w) <= 0):
            k = int(np.flatnonzero(np.diff(w) <= 0)[0])
            raise DataError(f"frequencies must increase strictly; ω[{k + 1}] = {w[k + 1]:.6g} follows {w[k]:.6g}")
        c = None
        if self.coherence is not None:
            c = _array(self.coherence, float, "coherence")
            if c.shape != w.shape:
                raise DataError(f"coherence has {c.size} entries for {w.size} frequencies")
            bad = ~np.isfinite(c) | (c < -1e-12) | (c > 1 + 1e-12)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DataError(f"coherence {float(c[k])} at ω = {w[k]:.6g} rad/s (index {k}) must be finite and "
                                "within [0, 1]")
            c = np.clip(c, 0.0, 1.0)
            c.setflags(write=False)
        w.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "omega", w)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "coherence", c)
        if self.averages is not None:
            a = self.averages
            if isinstance(a, bool) or not isinstance(a, (int, np.integer)) or a < 1:
                raise DataError(f"number of averages = {a!r} must be a positive integer")
            object.__setattr__(self, "averages", int(a))

    @classmethod
    def from_system(cls, sys, omega, label: str = "") -> "FrequencyData":
        """Sample an LTI object (or anything :func:`qsynth.core.lti.freqresp` takes) on ``omega``."""
        from qsynth.core.lti import freqresp

        return cls(omega, freqresp(sys, omega), None, label)

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.values)

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.unwrap(np.angle(self.values)))

    def at(self, omega) -> np.ndarray:
        """Interpolate to ``omega`` (inside the data's band): log-magnitude and unwrapped
        phase linear in log ω, which is exact for a pure gain or delay-free slope."""
        w = np.asarray(omega, dtype=float)
        lo, hi = self.omega[0], self.omega[-1]
        if np.any(w < lo * (1 - 1e-12)) or np.any(w > hi * (1 + 1e-12)):
            raise DataError(f"cannot interpolate frequency data outside its band {lo:.4g} … {hi:.4g} rad/s")
        lw = np.log(self.omega)
        mag = np.interp(np.log(w), lw, np.log(np.maximum(self.magnitude, 1e-300)))
        ph = np.interp(np.log(w), lw, np.unwrap(np.angle(self.values)))
        return np.exp(mag) * np.exp(1j * ph)

    def bend(self) -> np.ndarray:
        """κ_i ≥ 0 of every interval [ω_i, ω_{i+1}]: the most concave second divided difference of
        log|G| in log ω at its two end points and their outer neighbours (each from the point and
        its two neighbours; an end point of the data takes its neighbour's): a second difference
        is the curvature at some point near it, and the neighbours' catch a peak's top between
        them. Zero where log|G| is straight or convex there."""
        x = np.log(self.omega)
        f = np.log(np.maximum(self.magnitude, 1e-300))
        if x.size < 3:
            return np.zeros(x.size - 1)
        h = np.diff(x)
        s = 2.0 * np.diff(np.diff(f) / h) / (h[:-1] + h[1:])
        s = np.concatenate([s[:1], s[:1], s, s[-1:], s[-1:]])  # nodes −1 … n: the ends repeated
        return np.maximum(0.0, -np.min(np.vstack([s[:-3], s[1:-2], s[2:-1], s[3:]]), axis=0))

    def magnitude_between(self, omega) -> np.ndarray:
        """|G| at ``omega`` inside the band, allowing for the bend between points: the log-linear
        interpolation of :meth:`at` times exp(c κ_i (x − x_i)(x_{i+1} − x) / 2), x = log ω, with κ_i
        from :meth:`bend` and c = :data:`BEND_FACTOR`. Linear interpolation misses a concave
        stretch (a peak) by exactly this much with c = 1 when log|G| is a parabola there; c = 2
        allows for a peak that is more curved at its top than the data's second differences read.
        A peak with fewer than two points in its half-power band can still be missed (by up to
        10 %); the deviation model bounds the ones narrower than the spacing (unresolved peaks)."""
        w = np.asarray(omega, dtype=float)
        m = np.abs(self.at(w))
        x, lw = np.log(w), np.log(self.omega)
        i = np.clip(np.searchsorted(lw, x, "right") - 1, 0, lw.size - 2)
        t = np.clip(x - lw[i], 0.0, None) * np.clip(lw[i + 1] - x, 0.0, None)
        return m * np.exp(0.5 * BEND_FACTOR * self.bend()[i] * t)

    def interval_peaks(self) -> np.ndarray:
        """Per interval, the largest :meth:`magnitude_between` can reach in it (an upper bound):
        the larger end point times exp(κ_i h_i² / 8)."""
        m = self.magnitude
        h = np.diff(np.log(self.omega))
        return np.maximum(m[:-1], m[1:]) * np.exp(BEND_FACTOR * self.bend() * h * h / 8.0)

    def densified(self, factor: int = 10) -> "FrequencyData":
        """The data interpolated onto a grid ``factor`` times denser (log-spaced in each interval)."""
        if int(factor) < 1:
            raise DataError(f"densify factor must be ≥ 1, got {factor!r}")
        lw = np.log(self.omega)
        t = np.linspace(0.0, 1.0, int(factor), endpoint=False)
        dense = np.concatenate([lw[:-1, None] + t[None, :] * np.diff(lw)[:, None]]).ravel()
        w = np.exp(np.append(dense, lw[-1]))
        coh = None if self.coherence is None else np.interp(np.log(w), lw, self.coherence)
        return FrequencyData(w, self.at(w), coh, self.label, self.averages)

    def where_coherent(self, threshold: float = 0.9) -> "FrequencyData":
        """Only the points whose coherence exceeds ``threshold`` (all points if none is known)."""
        if self.coherence is None:
            return self
        keep = self.coherence > threshold
        if keep.sum() < 2:
            raise DataError(f"fewer than 2 points have coherence above {threshold:g}")
        return FrequencyData(self.omega[keep], self.values[keep], self.coherence[keep], self.label, self.averages)

    def __len__(self) -> int:
        return self.omega.size
