"""Deviation models: what a design's constraint ‖R_k Q‖∞ ≤ bound is proven against.

A :class:`DesignProblem` holds a set of models R_k (one or several: poses, payloads). The
constraint is on magnitudes only, so "|R_k Q| ≤ bound for every k" is one constraint on |Q|
against the pointwise envelope max_k |R_k(jω)| (:meth:`DesignProblem.R_response`); each model
is verified on its own and the certificate lists every one.

A model is one of:

* **rational** — a stable LTI R. Exact: ‖R Q‖∞ by the Hamiltonian method over the whole axis
  (or the whole unit circle).
* **data with a fit** — frequency data R(jω_k) (measured: an H1 estimate with coherence) and a
  stable rational fit of it (made here when not given, the lowest order 2…12 whose rms relative
  error is ≤ :data:`FIT_TARGET`, or within 10 % of the best, with at most one unknown per two
  points). The magnitude the constraint and the check use is the larger
  of

  - the fit, at every frequency (exact on the fit: Hamiltonian);
  - inside the data's band, the data interpolated between points (log-magnitude linear in
    log ω, raised where the data bend down by what that misses of a peak as curved as the data
    around it show: :meth:`~qsynth.core.frequency_data.FrequencyData.magnitude_between`) and
    enlarged by the coherence radius: the H1 estimator's normalized random error
    is ε = √(1 − γ²) / (|γ| √(2 n_d)) with n_d Welch averages (Bendat & Piersol, *Random
    Data*, §9.2.4); |R| is taken as |R̂| (1 + :data:`RADIUS_SIGMAS` · ε). With coherence but no
    count of averages n_d = 1 is assumed (the widest radius);
  - outside the data's band, where nothing was measured, the user's stated bound ``r_outside``
    (both sides); without one, the largest enlarged |R̂| of the band's top decade above it and of
    its lowest decade below it, which shapes the design but is not a bound: the check then holds
    only if |R| there stays within what the bound tolerates, bound ÷ sup |Q| (exact, per band;
    :mod:`qsynth.models.data_bands`), and says so. Above the band the problem also moves the
    noise corner down to the band's top, so the roll-off bound on |Q| holds wherever R was not
    measured;
  - at peaks the data do not resolve (a lightly damped pole pair of the fit whose half-power
    bandwidth 2ζω_n is narrower than the spacing of the data there and whose fit rises more
    than :data:`BUMP_RATIO` above both neighbouring points, or a data point more than
    √2 above both neighbours), between the neighbouring points: ``unresolved_factor`` (default
    :data:`UNRESOLVED_FACTOR`) times the largest |R| the data or the fit show there, because
    the true peak between two points is not measured. These peaks are listed.

So the synthesizers are constrained by, and the certificate checks, one envelope per model.
Data of more than :data:`~qsynth.models.data_bands.REDUCE_ABOVE` points are designed from their
log-spaced bins (per bin the largest enlarged |R̂|, and a fit of the bins' mean response), an
envelope never below the data; the check still evaluates every measured point.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control as ct
import numpy as np

from qsynth.core.errors import DataError, DesignError, UnstableError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import FREQUENCY_DATA_POINTS_MAX, R_ORDER_MAX
from qsynth.core.lti import (
    as_ss,
    freqresp,
    hinf_norm,
    is_discrete,
    is_stable,
    require_finite,
    timebase,
)
from qsynth.models.data_bands import REDUCE_ABOVE, DataBins, abs_response, data_bins, outside_bands

__all__ = ["DeviationModel", "UnresolvedPeak", "ModelCheck", "deviation_model", "RADIUS_SIGMAS", "UNRESOLVED_FACTOR",
           "FIT_TARGET", "PEAK_RATIO", "coherence_radius"]

#: Radius of the coherence uncertainty in standard errors of the H1 magnitude (≈ 95 %).
RADIUS_SIGMAS = 2.0
#: Factor on the largest |R| seen around a peak that the data do not resolve.
UNRESOLVED_FACTOR = 10.0
#: The automatic fit takes the lowest order whose rms relative error is at most this.
FIT_TARGET = 0.02
#: A data point this many times above both neighbours is a peak the data do not resolve.
PEAK_RATIO = float(np.sqrt(2.0))
#: A narrow fit pole pair between two points counts as a peak when the fit rises this much above
#: both points there (a pair nearly cancelled by a zero does not).
BUMP_RATIO = 1.2
#: Points of the dense check per interval between data points (and on out-of-band ranges).
DENSE = 10
#: Coherence below this is treated as this in the radius (ε stays finite; such a point is noise).
MIN_COHERENCE = 0.05


def coherence_radius(coherence, averages: int | None) -> np.ndarray:
    """Relative radius RADIUS_SIGMAS·ε of |R̂| at each point (module docstring); 0 without coherence."""
    if coherence is None:
        return None
    g2 = np.clip(np.asarray(coherence, float), MIN_COHERENCE, 1.0)
    nd = 1 if averages is None else max(1, int(averages))
    return RADIUS_SIGMAS * np.sqrt(1.0 - g2) / (np.sqrt(g2) * np.sqrt(2.0 * nd))


@dataclass(frozen=True)
class UnresolvedPeak:
    """A peak of |R| that the data do not resolve, and what the constraint assumes there."""

    frequency: float  #: where the peak is seen [rad/s]
    lo: float  #: the neighbouring data points [rad/s]
    hi: float
    seen: float  #: largest |R| of the data and the fit on [lo, hi]
    assumed: float  #: the |R| the constraint and check use on [lo, hi]
    source: str  #: what revealed it

    def as_dict(self) -> dict:
        return dict(frequency=self.frequency, lo=self.lo, hi=self.hi, seen=self.seen, assumed=self.assumed,
                    source=self.source)


@dataclass(frozen=True)
class ModelCheck:
    """‖R_k Q‖∞ of one model, by every route the model has, and whether it holds."""

    label: str
    kind: str  #: "rational" or "data+fit"
    order: int  #: order of the rational model (given or fit)
    norm: float  #: the largest of the routes below
    peak_frequency: float
    exact: float  #: ‖R̂ Q‖∞ on the rational model, Hamiltonian (whole axis)
    exact_peak: float
    fit_error: float | None = None  #: max relative error of the fit at the coherent points
    data_norm: float | None = None  #: on the data (10× interpolated) with the coherence radius, inside the band
    radius: float | None = None  #: largest relative coherence radius inside the band
    band: tuple | None = None  #: the data's band [rad/s]
    outside_norm: float | None = None  #: the assumed |R| × |Q| outside the band, largest (dense grid)
    r_outside: float | None = None  #: assumed |R| above the band
    r_below: float | None = None  #: assumed |R| below the band
    q_outside: float | None = None  #: sup |Q| above the band
    unresolved_norm: float | None = None  #: assumed |R| × sup |Q| on the unresolved intervals
    unresolved: tuple = ()
    holds: bool = False
    outside: tuple = ()  #: OutsideBand per part of the axis the data do not cover
    stated: bool = False  #: the |R| outside the band is the user's stated bound (``r_outside``)
    points_norm: float | None = None  #: max over every measured point of |R̂|(1 + radius)|Q|

    @property
    def assumption(self) -> str | None:
        """"|R| ≤ X above Y rad/s" (and below) when the check rests on an unstated bound on |R|
        where the data were not measured, None when it does not."""
        need = sorted((b for b in self.outside if b.required), key=lambda b: b.side != "above")
        if self.stated or not need:
            return None
        return " and ".join(b.condition() for b in need)

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("label", "kind", "order", "norm", "peak_frequency", "exact", "exact_peak",
                                            "fit_error", "data_norm", "radius", "band", "outside_norm", "r_outside", "r_below",
                                            "q_outside", "unresolved_norm", "holds", "stated", "points_norm")}
        d["band"] = None if self.band is None else list(self.band)
        d["outside"] = [b.as_dict() for b in self.outside]
        d["assumption"] = self.assumption
        d["unresolved"] = [u.as_dict() for u in self.unresolved]
        return d

    def sentence(self, bound: float) -> str:
        if self.kind == "rational":
            return (f"{self.label}: exact on the rational model (order {self.order}, Hamiltonian over every "
                    f"frequency) ‖RQ‖∞ = {self.exact:.4f} at {self.exact_peak:.4g} rad/s")
        parts = [f"{self.label}: exact on its stable rational fit (order {self.order}, max relative error "
                 f"{self.fit_error:.3g} at the coherent points) {self.exact:.4f} at {self.exact_peak:.4g} rad/s",
                 f"on the data over {self.band[0]:.4g}–{self.band[1]:.4g} rad/s (10× interpolated"
                 + (f", |R| enlarged by the coherence radius ≤ {self.radius:.3g}" if self.radius else ", no coherence")
                 + f") {self.data_norm:.4f}"]
        if self.outside:
            how = "the stated bound" if self.stated else "assumed from the data's edge decades, not stated"
            sides = ", ".join(f"{b.side} {b.edge:.4g} rad/s |R| ≤ {b.r_assumed:.4g} with sup |Q| = {b.q_peak:.4g} "
                              f"there (tolerated: {b.condition()})" for b in self.outside)
            parts.append(f"outside that band ({how}): {sides}: {self.outside_norm:.4f}")
        if self.unresolved:
            fs = ", ".join(f"{u.frequency:.4g}" for u in self.unresolved)
            parts.append(f"{len(self.unresolved)} peak(s) the data do not resolve (near {fs} rad/s), assumed "
                         f"{self.unresolved[0].assumed / max(self.unresolved[0].seen, 1e-300):.3g}× what is seen: "
                         f"{self.unresolved_norm:.4f}")
        return "; ".join(parts)


def _poles_s(model: ct.StateSpace) -> np.ndarray:
    p = np.linalg.eigvals(np.asarray(model.A, float)) if model.nstates else np.array([])
    if is_discrete(model):
        with np.errstate(divide="ignore"):
            p = np.log(p.astype(complex)) / timebase(model)
    return p


def _dense_between(w: np.ndarray, factor: int = DENSE) -> np.ndarray:
    lw = np.log(w)
    t = np.linspace(0.0, 1.0, factor, endpoint=False)
    return np.exp(np.append((lw[:-1, None] + t[None, :] * np.diff(lw)[:, None]).ravel(), lw[-1]))


@dataclass(frozen=True, eq=False)
class DeviationModel:
    """One R_k of a problem's model set (module docstring). Build with :func:`deviation_model`."""

    label: str
    model: ct.StateSpace
    data: FrequencyData | None = None
    fit_error: float | None = None
    radius: np.ndarray | None = None
    r_outside: float | None = None  #: assumed |R| above the data's band
    r_below: float | None = None  #: assumed |R| below the data's band
    unresolved: tuple = ()
    top: float | None = None  #: π/Ts for a discrete model, None for a continuous one
    stated: bool = False  #: ``r_outside`` is the user's stated bound (else assumed from the edge decades)
    floor: float | None = None  #: the problem's lowest grid frequency (data starting above it leave a band below)
    bins: DataBins | None = None  #: the reduced set of many data points (:mod:`qsynth.models.data_bands`)

    @property
    def kind(self) -> str:
        return "rational" if self.data is None else "data+fit"

    @property
    def order(self) -> int:
        return int(self.model.nstates)

    @property
    def band(self) -> tuple | None:
        return None if self.data is None else (float(self.data.omega[0]), float(self.data.omega[-1]))

    def response(self, omega) -> np.ndarray:
        """R(jω) of a rational model (complex), else the envelope |R| (real, module docstring)."""
        if self.data is None:
            return freqresp(self.model, omega)
        return self.envelope(omega)

    def _data_mag(self, w: np.ndarray) -> np.ndarray:
        d = self.data
        m = d.magnitude_between(w)
        if self.radius is not None:
            m = m * (1.0 + np.interp(np.log(w), np.log(d.omega), self.radius))
        return m

    def envelope(self, omega) -> np.ndarray:
        w = np.asarray(omega, float)
        e = np.abs(freqresp(self.model, w))
        if self.data is None:
            return e
        lo, hi = self.band
        inside = (w >= lo * (1 - 1e-12)) & (w <= hi * (1 + 1e-12))
        if inside.any():
            wi = np.clip(w[inside], lo, hi)
            e[inside] = np.maximum(e[inside], self.bins.envelope(wi) if self.bins is not None else self._data_mag(wi))
        if self.r_outside is not None:
            above, below = w > hi, w < lo
            e[above] = np.maximum(e[above], self.r_outside)
            e[below] = np.maximum(e[below], self.r_below)
        for u in self.unresolved:
            m = (w >= u.lo) & (w <= u.hi)
            e[m] = np.maximum(e[m], u.assumed)
        return e

    def constraint_frequencies(self) -> np.ndarray:
        """Frequencies the constraint grid should contain: the data points (of many: the bins'
        edges and centres) and the unresolved intervals."""
        if self.data is None:
            return np.array([])
        pts = [self.data.omega if self.bins is None else self.bins.frequencies()]
        for u in self.unresolved:
            pts.append(np.geomspace(u.lo, u.hi, 9))
        w = np.concatenate(pts)
        return w if self.top is None else w[w <= self.top]

    def _data_routes(self, Qs) -> tuple[float, float, float]:
        """(largest |R̂|(1 + radius)|Q| on the data interpolated DENSE× between points, where, the
        largest at the measured points alone); many points are dense already and are evaluated
        at the points, a chunk at a time."""
        d = self.data
        mag = np.abs(d.values) * (1.0 if self.radius is None else 1.0 + self.radius)
        vp = mag * abs_response(Qs, d.omega)
        kp = int(np.argmax(vp))
        if self.bins is not None:
            return float(vp[kp]), float(d.omega[kp]), float(vp[kp])
        wd = _dense_between(d.omega)
        v = self._data_mag(wd) * abs_response(Qs, wd)
        k = int(np.argmax(v))
        return (float(v[k]), float(wd[k]), float(vp[kp])) if v[k] >= vp[kp] else (float(vp[kp]), float(d.omega[kp]),
                                                                               float(vp[kp]))

    def check(self, Q, bound: float, peak=None) -> ModelCheck:
        """‖R Q‖∞ of this model by every route (module docstring); ``peak(Q, lo, hi) -> (sup, where)``
        is the band peak used outside the data's band (default a dense grid,
        :func:`~qsynth.models.data_bands.grid_peak`)."""
        Qs = as_ss(Q)
        h = hinf_norm(self.model * Qs)
        routes = [(h.value, h.peak_frequency)]
        if self.data is None:
            return ModelCheck(label=self.label, kind=self.kind, order=self.order, norm=float(h.value),
                              peak_frequency=float(h.peak_frequency), exact=float(h.value),
                              exact_peak=float(h.peak_frequency), holds=bool(h.value <= bound * (1 + 1e-9)))
        data_norm, data_w, points_norm = self._data_routes(Qs)
        routes.append((data_norm, data_w))
        outside = outside_bands(self.band, self.top, self.floor, Qs, bound, self.r_below, self.r_outside, peak)
        routes += [(b.norm, b.q_peak_frequency) for b in outside]
        unres = None
        for u in self.unresolved:
            wu = np.geomspace(u.lo, u.hi, 4 * DENSE + 1)
            qu = np.abs(freqresp(Qs, wu))
            k = int(np.argmax(qu))
            val = u.assumed * float(qu[k])
            unres = val if unres is None else max(unres, val)
            routes.append((val, float(wu[k])))
        norm, peak_w = max(routes, key=lambda t: t[0])
        above = [b for b in outside if b.side == "above"]
        mc = ModelCheck(label=self.label, kind=self.kind, order=self.order, norm=float(norm), peak_frequency=float(peak_w),
                        exact=float(h.value), exact_peak=float(h.peak_frequency), fit_error=self.fit_error,
                        data_norm=data_norm, radius=None if self.radius is None else float(np.max(self.radius)),
                        band=self.band, outside_norm=max((b.norm for b in outside), default=None),
                        r_outside=self.r_outside, r_below=self.r_below,
                        q_outside=above[0].q_peak if above else None, unresolved_norm=unres,
                        unresolved=tuple(self.unresolved), outside=outside, stated=self.stated,
                        points_norm=points_norm)
        ok = bool(np.isfinite(norm) and norm <= bound * (1 + 1e-9) and mc.assumption is None)
        return replace(mc, holds=ok)


def _auto_fit(data: FrequencyData, Ts, order: int | None):
    """The stable rational fit of ``data``: the given order, or the lowest order 2 … n_max whose rms
    relative error is within FIT_TARGET or within 10 % of the best of those orders. n_max keeps
    the fit's 2n + 1 real unknowns at most half the points, so that it cannot interpolate noise
    (with 20 points a 12-pole fit invents lightly damped poles between them)."""
    from qsynth.models.rational_fit import fit_rational  # lazy for import time

    n_pts = int(np.sum(data.coherence > 0.9)) if data.coherence is not None else len(data)
    n_max = int(np.clip((n_pts // 2 - 1) // 2, 1, 12))
    orders = [int(order)] if order is not None else list(range(min(2, n_max), n_max + 1))
    fits = []
    for n in orders:
        try:
            fits.append(fit_rational(data, n, Ts=Ts))
        except (DataError, DesignError):
            if order is not None:
                raise
    if not fits:
        raise DataError(f"no stable rational fit of order {orders[0]}…{orders[-1]} could be made of the frequency data "
                        f"{data.label!r} ({n_pts} coherent points)")
    best = min(f.rms_rel_error for f in fits)
    return next(f for f in fits if f.rms_rel_error <= max(FIT_TARGET, 1.1 * best))


def _unresolved(model: ct.StateSpace, data: FrequencyData, factor: float, spacing_omega=None) -> tuple:
    """The peaks the data do not resolve (module docstring): narrow fit pole pairs between the
    points of ``spacing_omega`` (default the data's), and isolated high points of ``data``."""
    w, mag = data.omega, np.abs(data.values)
    ws = w if spacing_omega is None else np.asarray(spacing_omega, float)
    found = []
    for p in _poles_s(model):
        if not (np.isfinite(p) and p.imag > 0):
            continue
        wn = abs(p)
        zeta = -p.real / wn
        wd = p.imag
        if not (ws[0] < wd < ws[-1]):
            continue
        k = int(np.searchsorted(ws, wd))  # ws[k-1] < wd <= ws[k]
        spacing = ws[k] - ws[k - 1]
        a, b = float(ws[k - 1]), float(ws[k])
        bump = np.max(np.abs(freqresp(model, np.geomspace(a, b, 4 * DENSE + 1))))
        near = np.abs(freqresp(model, [a, b])) if spacing_omega is not None else mag[k - 1:k + 1]
        # a pole pair nearly cancelled by a zero shows no peak: only a bump above the points counts
        if 2 * zeta * wn < spacing and bump > BUMP_RATIO * max(near):
            found.append((wd, a, b, f"fit pole pair ζ = {zeta:.2g} at {wn:.4g} rad/s: half-power bandwidth "
                                    f"{2 * zeta * wn:.3g} rad/s < data spacing {spacing:.3g} rad/s"))
    high = np.flatnonzero(mag[1:-1] > PEAK_RATIO * np.maximum(mag[:-2], mag[2:])) + 1
    for k in high:
        found.append((w[k], w[k - 1], w[k + 1], f"data point at {w[k]:.4g} rad/s is more than √2 above both neighbours"))
    peaks = []
    for wd, lo, hi, why in sorted(found):
        wu = np.geomspace(lo, hi, 4 * DENSE + 1)
        inside = mag[(w >= lo) & (w <= hi)]
        seen = float(max(np.max(np.abs(freqresp(model, wu))), np.max(inside) if inside.size else 0.0))
        peaks.append(UnresolvedPeak(float(wd), float(lo), float(hi), seen, factor * seen, why))
    return tuple(peaks)


def _check_outside(r_outside) -> None:
    if not (isinstance(r_outside, (int, float, np.floating)) and not isinstance(r_outside, bool)
            and np.isfinite(r_outside) and r_outside >= 0):
        raise DesignError(f"r_outside = {r_outside!r} (assumed |R| outside the data's band) must be non-negative")


def deviation_model(R, Ts: float | None = None, *, label: str = "", fit=None, fit_order: int | None = None,
                    averages: int | None = None, r_outside: float | None = None,
                    unresolved_factor: float = UNRESOLVED_FACTOR) -> DeviationModel:
    """A :class:`DeviationModel` of ``R`` on the time base ``Ts`` (None: continuous).

    ``R`` is a stable LTI (rational), :class:`~qsynth.core.frequency_data.FrequencyData` (a stable
    rational fit is made unless ``fit`` gives one: a stable LTI on the same time base), or a
    :class:`DeviationModel` (returned as is). ``averages`` is the number of Welch averages
    behind the coherence (default the data's own, else 1); ``r_outside`` the assumed bound on
    |R| outside the data's band (default the largest enlarged |R̂|).
    """
    if isinstance(R, DeviationModel):
        if r_outside is None or R.data is None:
            return R
        _check_outside(r_outside)
        return replace(R, r_outside=float(r_outside), r_below=float(r_outside), stated=True)
    top = None if Ts is None else np.pi / Ts
    if isinstance(R, (ct.StateSpace, ct.TransferFunction)):
        return DeviationModel(label or "R", _rational(R, Ts, "R"), top=top)
    if not isinstance(R, FrequencyData):
        raise DataError(f"a deviation model must be a control.StateSpace or FrequencyData, got {type(R).__name__}")
    data = R
    if not np.any(data.values):
        raise DataError(f"the frequency data {data.label!r} are zero at every point (degenerate data: R = 0 has no "
                        "rational fit to certify against; was β recorded?)")
    if len(data) > FREQUENCY_DATA_POINTS_MAX:
        raise DataError(f"frequency data {data.label!r} have {len(data)} points, above the {FREQUENCY_DATA_POINTS_MAX} "
                        "a model of R may have; average neighbouring bins")
    if top is not None:
        if data.omega[0] >= top:
            raise DataError(f"R's frequency data start at {data.omega[0]:.6g} rad/s, above the Nyquist frequency "
                            f"π/Ts = {top:.6g} rad/s of the discrete factors")
        keep = data.omega <= top * (1 + 1e-12)
        if keep.sum() < 2:
            raise DataError("fewer than 2 points of R's frequency data lie below the Nyquist frequency")
        data = FrequencyData(data.omega[keep], data.values[keep],
                             None if data.coherence is None else data.coherence[keep], data.label,
                             data.averages)
    if not (isinstance(unresolved_factor, (int, float, np.floating)) and np.isfinite(unresolved_factor)
            and unresolved_factor >= 1):
        raise DesignError(f"unresolved-peak factor = {unresolved_factor!r} must be a number ≥ 1")
    n_avg = averages if averages is not None else data.averages
    radius = coherence_radius(data.coherence, n_avg)
    bins = data_bins(data, radius) if len(data) > REDUCE_ABOVE else None
    fitted = data if bins is None else bins.mean
    if fit is None:
        f = _auto_fit(fitted, Ts, fit_order)
        model, fit_error = f.model, float(f.rel_error)
    else:
        model = _rational(fit, Ts, "the fit of R")
        ref = fitted if fitted.coherence is None else fitted.where_coherent(0.9)
        fit_error = float(np.max(np.abs(freqresp(model, ref.omega) - ref.values) / np.maximum(np.abs(ref.values), 1e-300)))
    mag = np.abs(data.values) * (1.0 if radius is None else 1.0 + radius)
    if r_outside is None:
        r_above = float(np.max(mag[data.omega >= data.omega[-1] / 10]))
        r_below = float(np.max(mag[data.omega <= 10 * data.omega[0]]))
    else:
        _check_outside(r_outside)
        r_above = r_below = float(r_outside)
    peaks = _unresolved(model, data if bins is None else bins.mean, float(unresolved_factor), data.omega)
    return DeviationModel(label or data.label or "R data", model, data, fit_error, radius, r_above, r_below, peaks, top,
                          stated=r_outside is not None, bins=bins)


def _rational(R, Ts, name: str) -> ct.StateSpace:
    R = require_finite(R, name)
    if R.nstates > R_ORDER_MAX:
        raise DataError(f"{name} has {R.nstates} states, above the {R_ORDER_MAX} qsynth designs against (each check "
                        "solves with every state at thousands of frequencies); reduce it (a balanced truncation, "
                        "or a lower-order fit)")
    r_ts = timebase(R) if is_discrete(R) else None
    static = R.nstates == 0
    if Ts is not None and r_ts != Ts and not (static and r_ts is None):
        what = "continuous" if r_ts is None else f"discrete with dt = {r_ts:g} s"
        raise DesignError(f"{name} is {what} but the factors are discrete with Ts = {Ts:g} s; give it on the "
                          "factors' time base (qs.deviation(discrete_factors, plant) samples it exactly)")
    if Ts is None and r_ts is not None:
        raise DesignError(f"{name} is discrete with dt = {r_ts:g} s but the factors are continuous; "
                          f"factorize with Ts = {r_ts:g} for a discrete problem")
    if Ts is not None and static and r_ts is None:
        R = ct.ss([], [], [], R.D, Ts)
    if R.nstates and not is_stable(R):
        p = np.linalg.eigvals(np.asarray(R.A, float))
        if r_ts is None:
            worst = complex(p[np.argmax(p.real)])
            where = f"{worst.real:.6g}{worst.imag:+.6g}j, not in the open left half-plane"
        else:
            worst = complex(p[np.argmax(np.abs(p))])
            where = f"z = {worst.real:.6g}{worst.imag:+.6g}j (|z| = {abs(worst):.6g}), not inside the unit circle"
        raise UnstableError(f"{name} has a pole at {where}; the small-gain condition ‖RQ‖∞ < 1 (eq. 9) needs a "
                            "stable R")
    return R
