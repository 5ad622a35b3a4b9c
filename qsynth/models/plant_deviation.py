"""The plant deviation R of a perturbed plant (paper eq. 5–6).

A perturbed plant stabilized by the nominal controller C0 = Y⁻¹X is written

    P̃ = (N + R Y)(D − R X)⁻¹                                   (eq. 5)

and, in the SISO case, R is what the internal signals measure with Q = 0:

    R = β / ξ = (D P̃ − N) / (Y + X P̃)                           (eq. 6–8)

With X = 1 this is ``R · Y N⁻¹ = (P̃/P − 1) / (1 + P̃ C_PID)``: the multiplicative plant
error seen through the actual PID sensitivity.

:func:`deviation` returns R as a stable :class:`control.StateSpace` when P̃ is rational, and
as :class:`FrequencyData` when it is not (a time delay kept exact, or measured P̃(jω)).

With discrete factors (``factors.Ts``) R is exact and rational in z whatever the delay: P̃ is
sampled as the controller sees it, ``P̃_d = z⁻¹ ZOH{P̃(s) e^{−s·delay}}`` (fractional delays
included, :func:`qsynth.core.sampled.sample_plant`), and ``R = (D P̃_d − N)/(Y + X P̃_d)`` is the
r → β channel of the sampled loop with Q = 0, realized on N's states shared with D
(:func:`_beta_row`), which makes it minimal without a tolerance-based reduction.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.errors import DataError, FactorizationError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import PADE_MAX
from qsynth.core.lti import (
    as_ss,
    freqresp,
    is_discrete,
    log_grid,
    require_stable,
    ss_inverse,
    timebase,
)
from qsynth.core.plant import JointPlant
from qsynth.core.sampled import sample_plant
from qsynth.factors.coprime import CoprimeFactors
from qsynth.factors.loop import closed_loop, require_stable_loop

__all__ = ["PerturbedPlant", "perturbed_plant", "deviation", "deviation_response", "phase_free_bound",
           "NEGLIGIBLE_DELAY"]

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
                            f"accuracy to rounding (see qsynth.core.limits); use an order from 1 to {PADE_MAX}, or pade_order=None "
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
        For discrete factors always a stable discrete StateSpace (dt = Ts), except for
        FrequencyData input, whose values are then read as the sampled plant P̃_d(e^{jωTs})
        the controller sees (computation delay included); ``pade_order`` is not used.

    Raises
    ------
    GainsError
        The nominal controller C0 does not stabilize P̃ (the paper's assumption 2); for
        discrete factors the message names the closed-loop pole outside the unit circle.
    UnstableError
        The reduced discrete R has a pole outside the unit circle (named).
    """
    if getattr(factors, "Ts", None) is not None and not isinstance(perturbed, FrequencyData):
        return _discrete_deviation(factors, perturbed)
    w = log_grid(1e-2, 1e4, 2000) if omega is None else np.asarray(omega, float)
    if isinstance(perturbed, FrequencyData):
        return FrequencyData(perturbed.omega, deviation_response(factors, perturbed.values, perturbed.omega),
                             perturbed.coherence, f"R of {perturbed.label or 'measured plant'}")
    if isinstance(perturbed, JointPlant):
        perturbed = PerturbedPlant(perturbed.tf, 0.0, str(perturbed))
    if isinstance(perturbed, (ct.TransferFunction, ct.StateSpace)):
        perturbed = PerturbedPlant(ct.tf(perturbed), 0.0, "")
    if not isinstance(perturbed, PerturbedPlant):
        raise DataError(f"cannot form R from a {type(perturbed).__name__}")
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


def _discrete_deviation(factors: CoprimeFactors, perturbed) -> ct.StateSpace:
    """Exact R in z (module docstring) for discrete ``factors``."""
    Ts = factors.Ts
    label = ""
    if isinstance(perturbed, JointPlant):
        perturbed = PerturbedPlant(perturbed.tf, 0.0, str(perturbed))
    if isinstance(perturbed, (ct.TransferFunction, ct.StateSpace)):
        if is_discrete(perturbed):
            if timebase(perturbed) != Ts:
                raise DataError(
                    f"a discrete perturbed plant with dt = {perturbed.dt!r} does not match the factors' Ts = {Ts!r} s"
                )
            Pd, label = ct.ss(perturbed), "sampled plant"
        else:
            perturbed = PerturbedPlant(ct.tf(perturbed), 0.0, "")
    if isinstance(perturbed, PerturbedPlant):
        Pd = sample_plant(perturbed.tf, Ts, perturbed.delay, computation_delay=1)
        label = perturbed.label or str(perturbed.tf)
    elif not label:
        raise DataError(f"cannot form R from a {type(perturbed).__name__}")
    # Stability is checked on the implemented structure (separate N and D blocks, as the
    # controller runs them); R itself is built on the shared-state β row, minimal by construction.
    require_stable_loop(
        closed_loop(factors, 0.0, Pd),
        f"the nominal discrete controller does not stabilize the sampled perturbed plant ({label})",
    )
    return require_stable(_r_minimal(factors, Pd), f"R of {label}")


def _beta_row(factors: CoprimeFactors) -> ct.StateSpace:
    """``[q; u] → β = D q − N u`` on N's states alone (the discrete factors' D has one pole,
    p = e^{−Ts/τ}, which N has too).

    With ``D = d₀ + r_D/(z − p)`` and ``v`` N's right eigenvector for p,
    ``g = v · r_D / (C_N v)`` gives ``C_N (zI − A_N)⁻¹ g = r_D/(z − p)``, so
    ``x⁺ = A_N x + g q − B_N u``, ``β = C_N x + d₀ q`` realizes the row with the states of N
    only (d₀ recomputed so that the row's D-part vanishes at z = 1 on these very matrices). The loop built on it has exactly the order of R (no removable mode), which a
    tolerance-based minimal realization was measured to find only at the cost of up to 2e-5
    of R at 1 rad/s (3000 rad/s mode, 2 ms delay).
    """
    N, D = factors.N, factors.D
    if D.nstates != 1:
        raise FactorizationError(f"the shared-state β row needs a first-order D; this D has {D.nstates} states")
    p = float(D.A[0, 0])
    r_D = float(D.C[0, 0] * D.B[0, 0])
    F = factors.info.get("integrator_feedback")
    n = N.A.shape[0]
    if F is not None:
        # Exact: A_N = A + B F moved only the eigenvalue 1 of A to p, so N's eigenvector for p
        # is (pI − A)⁻¹ B (one linear solve, no eigen-decomposition; see discrete_factors).
        v = np.linalg.solve(p * np.eye(n) - (N.A - N.B @ F), N.B)
    else:
        lam, V = np.linalg.eig(N.A)
        i = int(np.argmin(np.abs(lam - p)))
        if abs(lam[i] - p) > 1e-9:
            raise FactorizationError(f"N has no pole at D's pole {p:.9g}; the nearest is {lam[i]:.9g}")
        v = V[:, [i]].real
    cv = float((N.C @ v)[0, 0])
    g = v * (r_D / cv)
    # D(1) = 0 must hold exactly on these states, or the plant's integrator leaks into β: the
    # feedthrough is set from the row's own value at z = 1 (it differs from d₀ by rounding).
    d0 = -float((N.C @ np.linalg.solve(np.eye(N.A.shape[0]) - N.A, g))[0, 0])
    return ct.ss(N.A, np.hstack([g, -N.B]), N.C, [[d0, -float(N.D[0, 0])]], N.dt)


def _r_minimal(factors: CoprimeFactors, Pd: ct.StateSpace) -> ct.StateSpace:
    """R = β/ξ of the sampled loop with Q = 0 (ξ = r), built on the shared-state β row."""
    Ts = factors.Ts
    blocks = [
        ct.ss(Pd, inputs="u", outputs="q", name="P"),
        ct.ss(_beta_row(factors), inputs=["q", "u"], outputs="beta", name="B"),
        ct.ss(ss_inverse(factors.Y, "Y"), inputs="e", outputs="u", name="Yinv"),
        ct.ss(as_ss(factors.X), inputs="q", outputs="xq", name="X"),
        ct.summing_junction(["r", "-xq"], "e", name="sum_e"),
    ]
    sys = ct.interconnect(blocks, inplist=["r"], outlist=["beta"], check_unused=False)
    return ct.ss(sys.A, sys.B, sys.C, sys.D, Ts)


def phase_free_bound(f: CoprimeFactors, plant: "PerturbedPlant", omega) -> float:
    """The largest bound on the true |R| over the grid ``omega`` (rad/s) that holds whatever the
    delay's phase: |R| = |D P̃ − N| / |Y + X P̃| ≤ (|D||P̃| + |N|) / (|Y| − |X||P̃|) pointwise, with P̃
    the plant without its delay. DataError where |X P̃| ≥ |Y| (no such bound there)."""
    w = np.asarray(omega, float)
    P = np.abs(freqresp(plant.tf, w))
    N, D, X, Y = (np.abs(freqresp(g, w)) for g in (f.N, f.D, f.X, f.Y))
    den = Y - X * P
    if not np.all(den > 0):
        k = int(np.argmin(den))
        raise DataError(f"no phase-free bound on |R| at {w[k]:.4g} rad/s: |X P̃| ≥ |Y| there")
    return float(np.max((D * P + N) / den))
