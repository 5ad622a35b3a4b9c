"""Q(z) in the forms a controller implements: zeros/poles/gain, second-order sections, direct form.

:func:`second_order_sections` gives the cascade (the DSP convention, each section scaled to a
peak gain of 1 on the unit circle), :func:`discrete_coefficients` the sections and the direct
form b(z⁻¹)/a(z⁻¹) of a designed Q at the controller's period, each with its error against the
state-space Q(z). ``qsynth design`` prints both and writes them to its design file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.errors import DataError
from qsynth.core.lti import zpk_discrete

__all__ = ["SecondOrderSections", "QCoefficients", "discrete_zpk", "second_order_sections", "sos_response",
           "discrete_coefficients"]


@dataclass(frozen=True)
class SecondOrderSections:
    """Q(z) = gain · Π_i (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²).

    Attributes
    ----------
    gain : float
        The overall gain (the product of the sections' normalizations).
    sections : tuple of tuple of float
        One row ``(b0, b1, b2, 1, a1, a2)`` per section.
    Ts : float
        The sampling period [s].
    """

    gain: float
    sections: tuple[tuple[float, ...], ...]
    Ts: float

    def as_dict(self) -> dict:
        """``{"gain", "sos": [[b0, b1, b2, 1, a1, a2], …], "Ts"}``, the design file's form."""
        return {"gain": self.gain, "sos": [list(row) for row in self.sections], "Ts": self.Ts}


@dataclass(frozen=True)
class QCoefficients:
    """The coefficients of Q(z) at ``Ts``: second-order sections and the direct form.

    Attributes
    ----------
    Ts : float
        The controller's sampling period [s].
    method : str
        "designed" (Q designed at ``Ts``, written as designed) or "tustin" (the Tustin image of
        a continuous Q).
    b, a : tuple of float
        The direct form b(z⁻¹)/a(z⁻¹), ``a[0] = 1``, ``b`` padded with leading zeros to the length of ``a``.
    direct_form_rel_error, sos_rel_error : float
        max |form − Q(z)| / max |Q(z)| on 200 frequencies up to Nyquist, against the state-space Q(z).
    sos : SecondOrderSections
    """

    Ts: float
    method: str
    b: tuple[float, ...]
    a: tuple[float, ...]
    direct_form_rel_error: float
    sos: SecondOrderSections
    sos_rel_error: float

    def as_dict(self) -> dict:
        """The design file's ``Q_discrete`` record."""
        return {"Ts": self.Ts, "method": self.method, "b": list(self.b), "a": list(self.a),
                "direct_form_rel_error": self.direct_form_rel_error, "sos": self.sos.as_dict(),
                "sos_rel_error": self.sos_rel_error}


def _check_discrete(Qd) -> ct.StateSpace:
    if not (isinstance(Qd, ct.StateSpace) and Qd.dt is not None and Qd.dt is not True and Qd.dt > 0):
        raise DataError("a discrete-time Q is needed: a control.StateSpace with a sampling period dt > 0")
    if Qd.ninputs != 1 or Qd.noutputs != 1:
        raise DataError(f"Q must be single-input single-output, not {Qd.noutputs}×{Qd.ninputs}")
    return Qd


def discrete_zpk(Qd) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain k of a discrete SISO Q(z) = k Π(z − zᵢ) / Π(z − pᵢ)
    (:func:`qsynth.core.lti.zpk_discrete`, which the printed zeros/poles/gain use too)."""
    return zpk_discrete(_check_discrete(Qd))


def _peak_gain(b, a, n_grid: int = 4096) -> float:
    """max over the unit circle of |b(z)/a(z)| for one section (grid plus the pole angles);
    inf for a section with a pole on the unit circle."""
    w = np.linspace(0.0, np.pi, n_grid)
    poles = np.roots(a) if np.any(a[1:]) else np.array([])
    if poles.size and np.any(np.abs(np.abs(poles) - 1.0) <= 1e-12):
        return math.inf
    w = np.concatenate([w, np.abs(np.angle(poles))]) if poles.size else w
    zi = np.exp(-1j * w)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)
    return float(np.max(np.abs(h)))


def _numerator_peak(b, n_grid: int = 4096) -> float:
    """max over the unit circle of |b0 + b1 z⁻¹ + b2 z⁻²|."""
    zi = np.exp(-1j * np.linspace(0.0, np.pi, n_grid))
    return float(np.max(np.abs(np.polyval(b[::-1], zi))))


def _delay_sections(sos: np.ndarray, r: int) -> np.ndarray:
    """Multiply the cascade by z⁻ʳ: shift the numerators of sections whose trailing coefficients
    are exactly zero one place right (b0 + b1 z⁻¹ → b0 z⁻¹ + b1 z⁻²), r shifts in all.

    :func:`scipy.signal.zpk2sos` pads the zeros with r zeros at the origin to make a strictly
    proper Q(z) = k Π(z − zᵢ)/Π(z − pᵢ) (r more poles than zeros) biproper, so its sections hold
    z^r Q(z); each padded zero leaves an exact 0 as a trailing numerator coefficient, which is
    where the shifts go.
    """
    out = np.array(sos, dtype=float, copy=True)
    left = r
    for row in out:
        while left and row[2] == 0.0 and np.any(row[:3]):
            row[:3] = [0.0, row[0], row[1]]
            left -= 1
        if not left:
            break
    if left:  # cannot happen for the padding above; kept so that a wrong cascade is never returned
        raise DataError(f"cannot place the {r} samples of delay of a strictly proper Q in its sections")
    return out


def second_order_sections(Qd) -> SecondOrderSections:
    """Q(z) as a cascade of second-order sections, the DSP convention.

    ``Qd`` is a discrete SISO ``control.StateSpace`` (dt > 0). The cascade is exactly Q (a
    strictly proper Q of relative degree r has r leading zero numerator coefficients among its
    sections: its z⁻ʳ). Sections come from :func:`scipy.signal.zpk2sos` (poles paired with
    their nearest zeros) and each section's numerator is normalized so that its peak gain on the
    unit circle is 1 (the overflow-safe scaling of a fixed-point cascade; a section with a pole
    on the unit circle has no finite peak and its numerator's own peak is normalized to 1
    instead); the overall gain is :attr:`SecondOrderSections.gain`.
    """
    from scipy.signal import zpk2sos

    Qd = _check_discrete(Qd)
    z, p, k = discrete_zpk(Qd)
    if k == 0.0:
        return SecondOrderSections(0.0, ((1.0, 0.0, 0.0, 1.0, 0.0, 0.0),), float(Qd.dt))
    if not (z.size or p.size):
        sos = np.array([[k, 0, 0, 1, 0, 0]], float)
    else:
        sos = _delay_sections(zpk2sos(z, p, k, pairing="nearest"), p.size - z.size)
    gain = 1.0
    rows = []
    for row in np.atleast_2d(sos):
        b, a = row[:3].astype(float), row[3:].astype(float)
        peak = _peak_gain(b, a)
        if peak == math.inf:
            peak = _numerator_peak(b)
        if not (math.isfinite(peak) and peak > 0):
            raise DataError(f"a second-order section of Q has peak gain {float(peak):g}; cannot normalize it")
        gain *= peak
        rows.append((*(b / peak).tolist(), *a.tolist()))
    return SecondOrderSections(float(gain), tuple(rows), float(Qd.dt))


def sos_response(sos: SecondOrderSections, omega) -> np.ndarray:
    """Frequency response of a cascade from :func:`second_order_sections` at ω [rad/s]."""
    zi = np.exp(-1j * np.asarray(omega, float) * sos.Ts)
    h = np.full(zi.shape, sos.gain, complex)
    for b0, b1, b2, a0, a1, a2 in sos.sections:
        h *= (b0 + b1 * zi + b2 * zi**2) / (a0 + a1 * zi + a2 * zi**2)
    return h


def _ss_response(Qd, omega) -> np.ndarray:
    """Q(e^{jωTs}) of a discrete state-space Q, from its matrices."""
    A, B, C, D = (np.asarray(M, float) for M in (Qd.A, Qd.B, Qd.C, Qd.D))
    z = np.exp(1j * np.asarray(omega, float) * Qd.dt)
    if A.shape[0] == 0:
        return np.full(z.shape, D[0, 0], complex)
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zk * eye - A, B))[0, 0] + D[0, 0] for zk in z])


def discrete_coefficients(Q, Ts: float) -> QCoefficients:
    """Q(z) at ``Ts``: second-order sections (:func:`second_order_sections`) and the direct
    form b(z⁻¹)/a(z⁻¹) with a₀ = 1, which loses accuracy beyond a few orders.

    The two errors say how much each form is off (:class:`QCoefficients`; sections lose digits
    too when poles cluster within ~1e-5 of z = 1: their coefficients cannot hold them closer in
    double precision). A discrete Q (designed at ``Ts``) is written as designed (``method``
    "designed"); a continuous one is its Tustin image ("tustin").
    """
    Qs = ct.ss(Q)
    if Qs.dt not in (0, None) and Qs.dt is not True:
        if abs(float(Qs.dt) - Ts) > 1e-15 * Ts:
            raise DataError(f"Q is designed at dt = {Qs.dt:g} s, not at Ts = {Ts:g} s")
        Qd, method = Qs, "designed"
    else:
        Qd, method = ct.sample_system(Qs, Ts, method="tustin"), "tustin"
    z, p, k = discrete_zpk(Qd)
    a = np.real(np.poly(p)) if p.size else np.array([1.0])
    b = k * np.real(np.poly(z)) if z.size else np.array([k])
    b = np.concatenate([np.zeros(a.size - b.size), b])
    w = np.logspace(-2, math.log10(math.pi / Ts), 200)
    ref = _ss_response(Qd, w)
    zi = np.exp(-1j * w * Ts)
    sos = second_order_sections(Qd)
    if k != 0.0:
        scale = np.max(np.abs(ref))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            direct = np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)
            err = float(np.max(np.abs(direct - ref)) / scale)
            sos_err = float(np.max(np.abs(sos_response(sos, w) - ref)) / scale)
    else:
        err = sos_err = 0.0
    return QCoefficients(Ts, method, tuple(b.tolist()), tuple(a.tolist()), err, sos, sos_err)
