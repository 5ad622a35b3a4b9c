"""A stable low-order rational model of frequency data by vector fitting, with its fit error.

:func:`fit_rational` fits ``Ĝ(s) = d + Σ_i c_i/(s − a_i)`` to data ``G(jω_k)`` (continuous), or
``Ĝ(z) = d + Σ_i c_i/(z − a_i)`` on the unit circle ``z_k = e^{jω_k Ts}`` (discrete, dt = Ts), and
returns the model with its errors in a :class:`RationalFit`.

Vector fitting (Gustavsen & Semlyen, IEEE Trans. Power Delivery 14(3), 1999): from starting
poles spread over the band, each iteration solves the linear least-squares problem
``σ(s_k) G_k ≈ p(s_k)`` with ``σ = 1 + Σ c̃_i/(s − a_i)``, ``p = d + Σ c_i/(s − a_i)`` and moves the
poles to the zeros of σ (``eig(A − b c̃ᵀ)``), reflecting any unstable pole — into the left
half-plane (continuous) or to ``1/ā`` inside the unit circle (discrete, same magnitude response
shape) — so that every iterate is stable. A final least-squares step with the poles fixed gives
the residues. Neither scipy nor python-control offers a frequency-domain rational fit with
stable poles.

In z the starting poles are the continuous ones mapped by ``e^{a Ts}``. Data sampled at Ts is
periodic in ω with period 2π/Ts, so a z-model is valid on the whole band (0, π/Ts], as the
identified R is.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.errors import DataError, DesignError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import FIT_ORDER_MAX, sampling_period
from qsynth.core.lti import freqresp

__all__ = ["fit_rational", "RationalFit"]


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


# ----------------------------------------------------------------- the partial fractions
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


def _basis_realization(poles: np.ndarray):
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


def _stable_poles_z(eigs: np.ndarray) -> np.ndarray:
    """Stable discrete poles (reflected into the unit disc, p → 1/p̄), one entry per real pole
    or pair; the z-domain counterpart of :func:`_stable_poles`."""
    eigs = np.asarray(eigs, dtype=complex)
    out = np.where(np.abs(eigs) > 1.0, 1.0 / np.conj(eigs), eigs)
    out = np.where(np.abs(out) >= 1.0 - 1e-9, out * (1.0 - 1e-9) / np.maximum(np.abs(out), 1e-300), out)
    tol = 1e-9
    real = out[np.abs(out.imag) <= tol].real
    cplx = out[out.imag > tol]
    return np.array([complex(r, 0.0) for r in real] + list(cplx), dtype=complex)


def _stable_poles(eigs: np.ndarray) -> np.ndarray:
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


def _partial_fractions_model(poles: np.ndarray, c: np.ndarray, d: float, dt=0) -> ct.StateSpace:
    """State space of ``d + Σ`` partial fractions, each real pole or pair as a real block."""
    A, b = _basis_realization(poles)
    # Φ(s) = (sI − A)⁻¹ b column-wise is the basis of _basis (b = 2 on the first state of a pair),
    # so Ĝ(s) = c·Φ(s) + d is realized by block-diagonal (A, b) and C = c (a fit of a known
    # system recovers it through this realization: tests/test_identification.py).
    # The same algebra holds in z with (zI − A)⁻¹ b (dt = Ts).
    return ct.ss(A, b.reshape(-1, 1), np.asarray(c, dtype=float).reshape(1, -1), [[d]], dt)


# ------------------------------------------------------------------------ the fit's steps
def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise DesignError(f"fit order {order!r} must be an integer from 1 to {FIT_ORDER_MAX}")
    order = int(order)
    if not 1 <= order <= FIT_ORDER_MAX:
        raise DesignError(f"fit order {order!r} must lie in 1 … {FIT_ORDER_MAX}")
    return order


def _check_nyquist(w: np.ndarray, Ts) -> float | None:
    """``Ts`` checked, and the data below its Nyquist frequency π/Ts; None for a continuous fit."""
    if Ts is None:
        return None
    Ts = sampling_period(Ts, DataError)
    if np.max(w) > np.pi / Ts * (1 + 1e-12):
        raise DataError(
            f"data reach {np.max(w):.6g} rad/s, above the Nyquist frequency π/Ts = {np.pi / Ts:.6g} rad/s of Ts = {Ts:g} s"
        )
    return Ts


def _point_weights(fd: FrequencyData, weight) -> np.ndarray:
    """Per-point weights: the coherence (when known, else uniform), uniform (None), or given."""
    w = fd.omega
    if weight is None or (isinstance(weight, str) and weight == "coherence" and fd.coherence is None):
        return np.ones(w.size)
    if isinstance(weight, str):
        if weight != "coherence":
            raise DataError(f"weight {weight!r} must be 'coherence', None or an array")
        return fd.coherence.copy()
    wt = np.asarray(weight, dtype=float).ravel()
    if wt.shape != w.shape or not np.all(np.isfinite(wt)) or np.any(wt < 0):
        raise DataError(f"weight must be {w.size} finite non-negative numbers")
    return wt


def _fitted_points(fd: FrequencyData, wt: np.ndarray, min_coherence: float, band, n_unknowns: int) -> np.ndarray:
    """Mask of the points fitted: coherence above ``min_coherence`` (when known), inside ``band``,
    of positive weight; enough of them for ``n_unknowns`` real unknowns."""
    w = fd.omega
    keep = np.ones(w.size, dtype=bool)
    if fd.coherence is not None:
        keep &= fd.coherence > min_coherence
    if band is not None:
        lo, hi = (float(v) for v in band)
        if not (0 < lo < hi):
            raise DataError(f"fit band {band!r} rad/s must satisfy 0 < lo < hi")
        keep &= (w >= lo) & (w <= hi)
    keep &= wt > 0
    if 2 * keep.sum() < n_unknowns + 1:
        raise DataError(
            f"only {int(keep.sum())} points (coherence > {min_coherence:g}{', inside the band' if band else ''}) "
            f"for a fit with {n_unknowns} unknowns"
        )
    return keep


def _starting_poles(w: np.ndarray, order: int, Ts) -> np.ndarray:
    """Complex pairs with damping 1 % spread log-uniformly over the band, plus one real pole at
    the geometric centre for an odd order; mapped by ``e^{a Ts}`` for a discrete fit."""
    npairs = order // 2
    betas = np.logspace(np.log10(w[0]), np.log10(w[-1]), npairs + 2)[1:-1] if npairs else np.array([])
    poles = [complex(-b / 100.0, b) for b in betas]
    if order % 2:
        poles.append(complex(-np.sqrt(w[0] * w[-1]), 0.0))
    poles = np.array(poles, dtype=complex)
    if Ts is not None:
        poles = np.exp(poles * Ts)
    return poles


def _relocate_poles(s, G, wt, poles, order: int, strictly_proper: bool, n_iter: int, stable_poles):
    """Vector fitting's pole relocation from ``poles``: (the settled poles, iterations run)."""
    it = 0
    for it in range(1, int(n_iter) + 1):
        Phi = _basis(s, poles)
        cols = [Phi] + ([] if strictly_proper else [np.ones((s.size, 1))]) + [-G[:, None] * Phi]
        M = np.hstack(cols) * wt[:, None]
        sol = _lstsq(M, G * wt)
        if not np.all(np.isfinite(sol)):
            raise DesignError(f"vector fitting of order {order} failed: non-finite least-squares solution at iteration {it}")
        c_sigma = sol[-order:]
        A, b = _basis_realization(poles)
        # The zeros of σ are the new poles; a pair may split into two real poles or merge
        # back, so the structure of ``poles`` is rebuilt each time.
        new = stable_poles(np.linalg.eigvals(A - np.outer(b, c_sigma)))
        if not np.all(np.isfinite(new)):
            raise DesignError(f"vector fitting of order {order} failed: non-finite poles at iteration {it}")
        settled = new.size == poles.size and np.allclose(np.sort_complex(new), np.sort_complex(poles), rtol=1e-10, atol=0)
        poles = new
        if settled:
            break
    return poles, it


def _residues(s, G, wt, poles, order: int, strictly_proper: bool):
    """Residues c and feedthrough d by least squares with the poles fixed."""
    Phi = _basis(s, poles)
    M = (Phi if strictly_proper else np.hstack([Phi, np.ones((s.size, 1))])) * wt[:, None]
    sol = _lstsq(M, G * wt)
    if not np.all(np.isfinite(sol)):
        raise DesignError(f"vector fitting of order {order} failed: non-finite residues")
    return (sol, 0.0) if strictly_proper else (sol[:-1], float(sol[-1]))


def _fit_record(model, w, G, order: int, iterations: int, max_rel_error) -> RationalFit:
    """The model with its errors on the fitted points; DesignError above ``max_rel_error``."""
    Ghat = freqresp(model, w)
    err = np.abs(Ghat - G)
    rel = float(np.max(err / np.maximum(np.abs(G), 1e-300)))
    rms = float(np.sqrt(np.sum(err**2) / np.sum(np.abs(G) ** 2)))
    if not np.isfinite(rel):
        raise DesignError(f"vector fitting of order {order} failed: the model's response is not finite")
    if max_rel_error is not None and rel > max_rel_error:
        raise DesignError(f"rational fit of order {order} has relative error {rel:.3g}, above max_rel_error = {max_rel_error:g}")
    p = np.linalg.eigvals(model.A) if model.nstates else np.array([])
    return RationalFit(model, model.nstates, rel, rms, (float(w[0]), float(w[-1])), int(w.size), iterations, p)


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
    """Stable low-order rational fit ``Ĝ(s) = d + Σ_i c_i/(s − a_i)`` of data, or in z with ``Ts``
    (vector fitting, module docstring).

    Parameters
    ----------
    fd : FrequencyData
        Data G(jω_k), e.g. R from :func:`~qsynth.models.deviation_estimate.estimate_deviation`.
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
    order = _check_order(order)
    if not isinstance(fd, FrequencyData):
        raise DataError(f"fit_rational needs FrequencyData, got a {type(fd).__name__}")
    Ts = _check_nyquist(fd.omega, Ts)
    wt = _point_weights(fd, weight)
    keep = _fitted_points(fd, wt, min_coherence, band, 2 * order + (0 if strictly_proper else 1))
    w, G, wt = fd.omega[keep], fd.values[keep], wt[keep]
    if not np.any(G):
        raise DataError(f"the frequency data {fd.label!r} are zero at every fitted point (degenerate data: no "
                        "response to fit; was β recorded, and with Q = 0?)")
    if relative:
        wt = wt / np.maximum(np.abs(G), 1e-12 * np.max(np.abs(G)))
    s = 1j * w if Ts is None else np.exp(1j * w * Ts)
    stable_poles = _stable_poles if Ts is None else _stable_poles_z
    poles, it = _relocate_poles(s, G, wt, _starting_poles(w, order, Ts), order, strictly_proper, n_iter, stable_poles)
    c, d = _residues(s, G, wt, poles, order, strictly_proper)
    return _fit_record(_partial_fractions_model(poles, c, d, 0 if Ts is None else Ts), w, G, order, it, max_rel_error)
