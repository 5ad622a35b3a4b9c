"""Frequency data of R against the whole axis: where they were measured, what is assumed where
they were not, and a reduced set to design from when they are many.

* :func:`outside_bands` — the parts of the axis the data do not cover: below the band (when the
  data start above the problem's lowest grid frequency) and above it (when they end below π/Ts,
  or always in continuous time). Each band gets sup |Q| there (exact when the caller gives a band
  peak, :mod:`qsynth.core.band_peak`) and so the |R| the bound tolerates there, bound ÷ sup |Q|.
  A certificate on such data holds only under a stated bound on |R| there (``r_outside``).
* :class:`DataBins` — the data reduced to log-spaced bins: per bin the largest |R̂| its points,
  the two neighbouring points and the interpolation between them reach (with its bend,
  :meth:`~qsynth.core.frequency_data.FrequencyData.interval_peaks`), times 1 + the largest
  coherence radius there, and the bin's mean response (to fit from).
  The bins' envelope is never below the interpolated, enlarged data, so a Q that meets the bound
  against the bins meets it against every measured point; the check still evaluates every point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.core.frequency_data import FrequencyData
from qsynth.core.lti import as_ss, freqresp, is_discrete

__all__ = ["OutsideBand", "outside_bands", "DataBins", "data_bins", "abs_response", "grid_peak", "REDUCE_ABOVE",
           "BINS_PER_DECADE", "CHUNK"]

#: Frequency data with more points than this are designed from their bins (:class:`DataBins`).
REDUCE_ABOVE = 2000
#: Log-spaced bins per decade of the reduced set.
BINS_PER_DECADE = 100
#: Frequencies evaluated at once when checking many points (bounds the memory of a check).
CHUNK = 65_536
#: A band edge this close (relative) to the axis's end counts as reaching it.
EDGE_RTOL = 1e-9


def abs_response(G, omega) -> np.ndarray:
    """|G(jω)| on ``omega``, evaluated :data:`CHUNK` frequencies at a time."""
    w = np.asarray(omega, float).ravel()
    if w.size <= CHUNK:
        return np.abs(freqresp(G, w))
    return np.concatenate([np.abs(freqresp(G, w[k:k + CHUNK])) for k in range(0, w.size, CHUNK)])


def grid_peak(G, lo: float, hi: float) -> tuple[float, float]:
    """(max |G|, where) on a dense log grid of [lo, hi] (``hi`` may be ∞ for a continuous G: its
    limit |D| counts): a lower estimate, for callers without an exact band peak."""
    Gs = as_ss(G)
    top = hi if np.isfinite(hi) else max(1e4 * max(lo, 1.0), 1e6)
    w = np.geomspace(max(lo, 1e-6), top, 2000) if lo < top else np.array([lo])
    v = abs_response(Gs, w)
    k = int(np.argmax(v))
    best = (float(v[k]), float(w[k]))
    if not np.isfinite(hi) and not is_discrete(Gs):
        d = abs(float(Gs.D[0, 0]))
        if d > best[0]:
            best = (d, float("inf"))
    return best


@dataclass(frozen=True)
class OutsideBand:
    """A part of the axis where R was not measured, and what the bound tolerates there."""

    side: str  #: "below" or "above"
    lo: float  #: [rad/s]
    hi: float  #: [rad/s] (∞: the continuous axis's end)
    required: bool  #: part of the axis the certificate must cover (below: the data start above the grid)
    q_peak: float  #: sup |Q| on [lo, hi]
    q_peak_frequency: float
    r_assumed: float  #: the |R| the check uses there
    tolerated: float  #: bound ÷ sup |Q|: the largest |R| there under which the bound holds

    @property
    def norm(self) -> float:
        return self.r_assumed * self.q_peak

    @property
    def edge(self) -> float:
        """The data's band edge this band starts (above) or ends (below) at."""
        return self.lo if self.side == "above" else self.hi

    def condition(self) -> str:
        """"|R| ≤ X above Y rad/s" (or below)."""
        tol = "any |R|" if not np.isfinite(self.tolerated) else f"|R| ≤ {self.tolerated:.4g}"
        return f"{tol} {self.side} {self.edge:.4g} rad/s"

    def as_dict(self) -> dict:
        """The band as JSON numbers (∞, the continuous axis's end or no limit on |R|: None)."""
        def fin(x):
            return float(x) if np.isfinite(x) else None

        return dict(side=self.side, lo=self.lo, hi=fin(self.hi), required=self.required, q_peak=self.q_peak,
                    q_peak_frequency=fin(self.q_peak_frequency), r_assumed=self.r_assumed,
                    tolerated=fin(self.tolerated))


def outside_bands(band: tuple, top: float | None, floor: float | None, Q, bound: float, r_below: float,
                  r_above: float, peak=None) -> tuple[OutsideBand, ...]:
    """The bands of the axis outside the data's ``band`` (module docstring). ``top`` is π/Ts (None:
    continuous, the axis ends at ∞), ``floor`` the problem's lowest grid frequency (None: unknown,
    the band below is then not required), ``peak(Q, lo, hi) -> (sup, where)`` the band peak
    (default :func:`grid_peak`)."""
    peak = grid_peak if peak is None else peak
    lo, hi = band
    out = []
    if lo > 0:
        q, wq = peak(Q, 0.0, lo)
        out.append(OutsideBand("below", 0.0, lo, bool(floor is not None and lo > floor * (1 + EDGE_RTOL)), float(q),
                               float(wq), float(r_below), _tolerated(bound, q)))
    end = np.inf if top is None else float(top)
    if hi < end * (1 - EDGE_RTOL):
        q, wq = peak(Q, hi, end)
        out.append(OutsideBand("above", hi, end, True, float(q), float(wq), float(r_above), _tolerated(bound, q)))
    return tuple(out)


def _tolerated(bound: float, q: float) -> float:
    return float(bound / q) if q > 0 else float("inf")


@dataclass(frozen=True, eq=False)
class DataBins:
    """Frequency data reduced to log-spaced bins (module docstring)."""

    edges: np.ndarray  #: bin edges [rad/s], n_bins + 1
    r_max: np.ndarray  #: per bin: the largest enlarged |R̂| the interpolated data reach in it
    mean: FrequencyData  #: per occupied bin: mean ω (geometric), mean response and coherence

    def envelope(self, omega) -> np.ndarray:
        """The bins' |R| at ``omega`` (inside the edges; at an edge the larger of both bins)."""
        w = np.asarray(omega, float)
        n = self.r_max.size
        k1 = np.clip(np.searchsorted(self.edges, w, "right") - 1, 0, n - 1)
        k0 = np.clip(np.searchsorted(self.edges, w, "left") - 1, 0, n - 1)
        return np.maximum(self.r_max[k1], self.r_max[k0])

    def frequencies(self) -> np.ndarray:
        """The edges and the geometric centres of the bins."""
        e = self.edges
        return np.unique(np.concatenate([e, np.sqrt(e[:-1] * e[1:])]))


def data_bins(data: FrequencyData, radius, per_decade: int = BINS_PER_DECADE) -> DataBins:
    """The :class:`DataBins` of ``data`` with the relative coherence ``radius`` per point (None: none)."""
    w, mag = data.omega, np.abs(data.values)
    rad = np.zeros(w.size) if radius is None else np.asarray(radius, float)
    n_bins = max(1, int(np.ceil(np.log10(w[-1] / w[0]) * per_decade)))
    edges = np.geomspace(w[0], w[-1], n_bins + 1)
    first = np.clip(np.searchsorted(w, edges[:-1], "right") - 1, 0, w.size - 1)  # last point ≤ left edge
    last = np.clip(np.searchsorted(w, edges[1:], "left"), 0, w.size - 1)  # first point ≥ right edge
    peaks = data.interval_peaks()  # the largest the interpolation with its bend reaches per interval
    r_max = np.array([(np.max(peaks[a:b]) if b > a else mag[a]) * (1.0 + np.max(rad[a:b + 1]))
                      for a, b in zip(first, last)])
    which = np.clip(np.searchsorted(edges, w, "right") - 1, 0, n_bins - 1)
    count = np.bincount(which, minlength=n_bins)
    occ = count > 0
    c = count[occ]
    lw = np.bincount(which, np.log(w), n_bins)[occ] / c
    re = np.bincount(which, data.values.real, n_bins)[occ] / c
    im = np.bincount(which, data.values.imag, n_bins)[occ] / c
    coh = None if data.coherence is None else np.bincount(which, data.coherence, n_bins)[occ] / c
    mean = FrequencyData(np.exp(lw), re + 1j * im, coh, data.label, data.averages)
    r_max.setflags(write=False)
    edges.setflags(write=False)
    return DataBins(edges, r_max, mean)
