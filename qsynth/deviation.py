"""The plant deviation R of a perturbed plant (paper eq. 5–6).

A perturbed plant stabilized by the nominal controller C0 = Y⁻¹X is written

    P̃ = (N + R Y)(D − R X)⁻¹                                   (eq. 5)

and, in the SISO case, R is what the internal signals measure with Q = 0:

    R = β / ξ = (D P̃ − N) / (Y + X P̃)                           (eq. 6–8)

With X = 1 this is ``R · Y N⁻¹ = (P̃/P − 1) / (1 + P̃ C_PID)``: the multiplicative plant
error seen through the actual PID sensitivity.

:func:`deviation` returns R as a stable :class:`control.StateSpace` when P̃ is rational, and
as :class:`FrequencyData` when it is not (a time delay kept exact, or measured P̃(jω)).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .errors import DataError, GainsError
from .limits import PADE_MAX
from .factorization import CoprimeFactors
from .frequency_data import FrequencyData
from .lti import freqresp, log_grid
from .loop import closed_loop, require_stable_loop
from .plant import JointPlant

__all__ = ["PerturbedPlant", "perturbed_plant", "deviation", "deviation_response", "NEGLIGIBLE_DELAY"]

#: Delays shorter than this [s] are treated as zero in rational models (see PerturbedPlant.rational).
NEGLIGIBLE_DELAY = 1e-9


@dataclass(frozen=True)
class PerturbedPlant:
    """A rational plant ``tf`` followed by a pure delay ``delay`` [s].

    ``rational(pade_order)`` gives a rational model (Padé for the delay); ``response(ω)``
    the exact frequency response.
    """

    tf: ct.TransferFunction
    delay: float = 0.0
    label: str = ""

    def __post_init__(self):
        if not (np.isfinite(self.delay) and self.delay >= 0):
            raise DataError(f"delay = {self.delay!r} s must be non-negative and finite")

    def rational(self, pade_order: int | None = None) -> ct.TransferFunction:
        """The plant as a transfer function; a nonzero delay needs ``pade_order`` ≥ 1.

        A delay below :data:`NEGLIGIBLE_DELAY` is dropped: its phase lag is under 1e-3 rad up
        to 1e6 rad/s, while its Padé poles (at ~1/delay) would make the realization of R so
        stiff that the Hamiltonian H∞ computation loses accuracy.
        """
        if self.delay < NEGLIGIBLE_DELAY:
            return self.tf
        if pade_order is None or int(pade_order) < 1:
            raise DataError(f"a plant with delay {self.delay:g} s needs a Padé order ≥ 1, got {pade_order!r}")
        if int(pade_order) > PADE_MAX:
            raise DataError(f"Padé order {int(pade_order)} is above {PADE_MAX}: beyond it the rational model of R loses "
                            f"accuracy to rounding (see qsynth.limits); use an order from 1 to {PADE_MAX}, or pade_order=None "
                            "for R as exact frequency data")
        num, den = ct.pade(self.delay, int(pade_order))
        return self.tf * ct.tf(num, den)

    def response(self, omega) -> np.ndarray:
        w = np.asarray(omega, float)
        return freqresp(self.tf, w) * np.exp(-1j * w * self.delay)


def perturbed_plant(
    plant: JointPlant,
    inertia: float = 1.0,
    damping: float = 1.0,
    delay: float = 0.0,
    resonance: tuple[float, float] | None = None,
) -> PerturbedPlant:
    """The nominal joint with J×``inertia``, B×``damping``, a ``delay`` [s] and optionally a
    lightly damped mode ``resonance = (ω_r [rad/s], ζ)``: P̃ = P_scaled · ω_r²/(s² + 2ζω_r s + ω_r²).
    """
    for name, v in (("inertia factor", inertia), ("damping factor", damping)):
        if not (np.isfinite(v) and v > 0):
            raise DataError(f"{name} = {v!r} must be positive")
    tf = plant.scaled(inertia, damping).tf
    parts = [f"J×{inertia:g}", f"B×{damping:g}"]
    if resonance is not None:
        wr, zeta = map(float, resonance)
        if not (wr > 0 and zeta > 0):
            raise DataError(f"resonance (ω_r, ζ) = {resonance!r} needs ω_r > 0 and ζ > 0")
        tf = tf * ct.tf([wr**2], [1.0, 2 * zeta * wr, wr**2])
        parts.append(f"mode {wr:g} rad/s ζ={zeta:g}")
    if delay:
        parts.append(f"delay {delay * 1e3:g} ms")
    return PerturbedPlant(tf, float(delay), ", ".join(parts))


def deviation_response(factors: CoprimeFactors, plant_response, omega) -> np.ndarray:
    """R(jω) = (D P̃ − N)/(Y + X P̃) from the values P̃(jω) on ``omega`` (eq. 6)."""
    w = np.asarray(omega, float)
    Pt = np.asarray(plant_response, complex)
    N, D, X, Y = (freqresp(f, w) for f in (factors.N, factors.D, factors.X, factors.Y))
    return (D * Pt - N) / (Y + X * Pt)


def deviation(factors: CoprimeFactors, perturbed, omega=None, pade_order: int | None = None):
    """The plant deviation R of ``perturbed`` relative to ``factors`` (eq. 5–6).

    Parameters
    ----------
    factors : CoprimeFactors
    perturbed : PerturbedPlant, JointPlant, control LTI, or FrequencyData of P̃(jω)
    omega : array, optional
        Grid for frequency-data results (default 1e-2 … 1e4 rad/s, 2000 points).
    pade_order : int, optional
        For a plant with a delay: give an order to get a rational R (Padé), or leave None
        to keep the delay exact and get R as FrequencyData.

    Returns
    -------
    control.StateSpace or FrequencyData

    Raises
    ------
    GainsError
        The nominal controller C0 does not stabilize P̃ (the paper's assumption 2).
    """
    w = log_grid(1e-2, 1e4, 2000) if omega is None else np.asarray(omega, float)
    if isinstance(perturbed, FrequencyData):
        return FrequencyData(perturbed.omega, deviation_response(factors, perturbed.values, perturbed.omega),
                             perturbed.coherence, f"R of {perturbed.label or 'measured plant'}")
    if isinstance(perturbed, JointPlant):
        perturbed = PerturbedPlant(perturbed.tf, 0.0, str(perturbed))
    if isinstance(perturbed, (ct.TransferFunction, ct.StateSpace)):
        perturbed = PerturbedPlant(ct.tf(perturbed), 0.0, "")
    if not isinstance(perturbed, PerturbedPlant):
        raise TypeError(f"cannot form R from a {type(perturbed).__name__}")
    if perturbed.delay >= NEGLIGIBLE_DELAY and pade_order is None:
        # Stability of the delayed loop is not checked here (it needs a Nyquist test);
        # the Padé route below checks it for a rational approximation.
        values = deviation_response(factors, perturbed.response(w), w)
        return FrequencyData(w, values, None, f"R of {perturbed.label}")
    P = perturbed.rational(pade_order)
    loop = require_stable_loop(
        closed_loop(factors, 0.0, P),
        f"the nominal controller does not stabilize the perturbed plant {perturbed.label or P}",
    )
    # The loop's own realization is kept: it is stable by construction, and a minimal
    # realization (SLICOT, tol 1e-9) was seen to cost four digits of R at low frequency.
    return loop.channel("r", "beta")
