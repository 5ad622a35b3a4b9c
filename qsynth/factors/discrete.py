"""Discrete PID-extended coprime factors of the loop the controller runs.

The controller samples the angle at t_k, computes u_k and applies it from t_{k+1} through a
zero-order hold (:mod:`qsynth.robot.sampled_loop`). The plant it sees is therefore

    P_d(z) = z⁻¹ · ZOH{P(s) e^{−s·delay}}                         (:func:`sampled.sample_plant`)

and the PID it runs is the Tustin image of paper eq. (15)'s PID,

    C_d(z) = C_PID(s) at s = (2/Ts)(z − 1)/(z + 1),   C_PID = Kp + Ki/s + Kv s/(1 + τ_d s),

which is the law the robot's baseline controller implements
(``TwoDOFController.from_factors(continuous_factors, Q=None)`` discretizes Y⁻¹ = C_PID by
Tustin; :class:`qsynth.robot.sampled_loop.DiscretePID` is a separate backward-Euler test fixture).
Tustin maps the stable zeros of C_PID into the unit disc, so Y = 1/C_d is stable whenever the
continuous Y is.

The factors are the discrete counterpart of eq. (15): the integrator's pole z = 1 of P_d is
moved by state feedback to ``p_τ = e^{−Ts/τ}`` (the image of s = −1/τ), every other pole of
P_d kept. With ``wᵀ`` the left eigenvector of Φ_d for the eigenvalue 1 and
``F = (p_τ − 1)/(wᵀΓ_d) · wᵀ`` only that eigenvalue moves, and (Nett, Jacobson & Balas 1984)

    D = k [1 + F (zI − Φ_d − Γ_d F)⁻¹ Γ_d] = k (z − 1)/(z − p_τ),     k = (1 − p_τ)/Ts
    N = k C_d (zI − Φ_d − Γ_d F)⁻¹ Γ_d      (= P_d D: same poles as P_d, z = 1 replaced by p_τ)
    X = 1,   Y = 1/C_d,   U = X N + Y D = D (1 + P_d C_d) Y

so that D(1) = 0, N carries the computation and plant delays (relative degree ≥ 2) and U is
unimodular exactly when C_d stabilizes P_d (its zeros are the closed-loop poles). The unit
k gives D the low-frequency slope of the continuous ``s/(τ s + 1)`` (D ≈ jω as ω → 0, and
D(−1) = 2/(Ts(1 + p_τ)) ≈ 1/τ at Nyquist), so N, R and Q_min = Y N⁻¹ keep the continuous
factors' scale: Q_min(z → 1) = Y(1)/N(1) is B/(Kt Kp) for a PD, as for the continuous factors. Without k
the factors are a valid but τ/Ts-rescaled pair (Q_min 1/k ≈ 450 times larger at τ = 2 ms).
"""

from __future__ import annotations

import control as ct
import numpy as np

from qsynth.core.errors import FactorizationError, GainsError
from qsynth.core.lti import (
    STABILITY_TOL,
    as_ss,
    require_stable,
    sampling_period,
    ss_inverse,
    zpk_tf,
)
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.core.sampled import sample_plant, split_delay

__all__ = ["discrete_pid", "factorize_discrete"]


def discrete_pid(gains: PIDGains, Ts: float) -> ct.StateSpace:
    """The discrete PID the controller runs: Tustin of ``C_PID`` (module docstring), dt = Ts.

    Raises
    ------
    FactorizationError
        ``Kv > 0`` with ``tau_d = 0``: C_PID is improper and has no discrete realization.
    """
    Ts = sampling_period(Ts, FactorizationError)
    C = gains.tf
    if len(np.trim_zeros(np.asarray(C.num[0][0], float), "f")) > len(np.trim_zeros(np.asarray(C.den[0][0], float), "f")):
        raise FactorizationError(
            f"C_PID with Kv = {gains.Kv:g} and tau_d = {gains.tau_d:g} s is improper (relative degree -1), so U⁻¹ "
            "is improper and U is not unimodular; with a derivative gain Kv > 0 the derivative filter tau_d must be > 0"
        )
    Cs = ct.ss(C)
    if Cs.nstates == 0:
        return ct.ss([], [], [], Cs.D, Ts)
    Cd = ct.sample_system(Cs, Ts, method="tustin")
    return ct.ss(Cd.A, Cd.B, Cd.C, Cd.D, Ts)


def _pole_text(p: complex) -> str:
    return f"z = {p:.6g} (|z| = {abs(p):.6g})"


def _integrator_feedback(Pd: ct.StateSpace, p_tau: float) -> np.ndarray:
    """Row F moving the single eigenvalue 1 of Pd.A to ``p_tau``, leaving the others."""
    A, B = Pd.A, Pd.B
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    at_one = np.abs(eig - 1.0) < 1e-8
    if at_one.sum() != 1:
        raise FactorizationError(
            f"the sampled plant has {int(at_one.sum())} poles at z = 1; the PID-extended factors need exactly one "
            "(the joint's integrator, i.e. damping B > 0)"
        )
    others = eig[~at_one]
    if others.size and np.max(np.abs(others)) >= 1.0 - STABILITY_TOL:
        worst = others[np.argmax(np.abs(others))]
        raise FactorizationError(f"the sampled plant has a pole at {_pole_text(worst)} besides its integrator")
    # Left null vector of (A − I) from the SVD: robust with the nilpotent delay chain in A.
    Uu, _, _ = np.linalg.svd(A - np.eye(n))
    w = Uu[:, -1]
    wg = float(w @ B[:, 0])
    if abs(wg) < 1e-12 * max(1.0, np.linalg.norm(B)):
        raise FactorizationError("the integrator of the sampled plant is not reachable from the command")
    return ((p_tau - 1.0) / wg) * w[None, :]


def factorize_discrete(plant: JointPlant, gains: PIDGains, tau: float, Ts: float, delay: float = 0.0):
    """Discrete PID-extended factors (module docstring) at sampling period ``Ts``.

    Parameters
    ----------
    plant, gains : JointPlant, PIDGains
    tau : float
        Time constant of the factors [s]; their pole is ``e^{−Ts/τ}``.
    Ts : float
        Sampling period [s].
    delay : float
        Plant delay [s] (any fraction of Ts), added to the one sample of computation delay.

    Returns
    -------
    CoprimeFactors
        N, D, X, Y, U, Uinv with dt = Ts; ``plant`` is P_d, ``controller`` is C_d.

    Raises
    ------
    GainsError
        C_d does not stabilize P_d (the message names the closed-loop pole outside the disc).
    FactorizationError
        C_PID improper, Y = 1/C_d unstable, or U not unimodular.
    """
    from qsynth.factors.coprime import (
        finish_factors,  # local: factorization dispatches here
    )

    Ts = sampling_period(Ts, FactorizationError)
    l, m = split_delay(delay, Ts)
    Pd = sample_plant(plant.tf, Ts, delay, computation_delay=1)
    Cd = discrete_pid(gains, Ts)
    loop = ct.feedback(Pd * Cd, 1)
    cl = np.linalg.eigvals(loop.A)
    if cl.size and np.max(np.abs(cl)) >= 1.0 - STABILITY_TOL:
        worst = cl[np.argmax(np.abs(cl))]
        raise GainsError(
            f"PID gains ({gains}) do not stabilize the sampled plant z⁻¹ ZOH{{{plant}}} at Ts = {Ts:g} s "
            f"(delay {delay:g} s): closed-loop pole at {_pole_text(worst)} is not inside the unit circle"
        )
    try:
        Y = require_stable(ss_inverse(Cd, "C_d"), "Y = 1/C_d")
    except Exception as exc:
        raise FactorizationError(f"the discrete PID gives Y = 1/C_d that is not in RH∞: {exc}") from exc
    p_tau = float(np.exp(-Ts / tau))
    F = _integrator_feedback(Pd, p_tau)
    Af = Pd.A + Pd.B @ F
    k = (1.0 - p_tau) / Ts
    N = ct.ss(Af, Pd.B, k * (Pd.C + Pd.D @ F), k * Pd.D, Ts)
    D = ct.ss([[p_tau]], [[1.0]], [[k * (p_tau - 1.0)]], [[k]], Ts)
    X = as_ss(1.0, dt=Ts)
    # The sum's own realization (order of N + Y + 1; the pole p_τ of N and D appears twice):
    # a minimal realization (SLICOT, tol 1e-8) was measured to cost Bezout 1.1e-7 with a
    # 1.5-sample delay (1e-8 without delay), against 3e-13 for the sum itself.
    U = X * N + Y * D
    info = {
        "kind": "pid-discrete", "plant": plant, "gains": gains, "tau": float(tau), "tau_d": float(gains.tau_d),
        "Ts": Ts, "delay": float(delay), "delay_samples": (l, m), "computation_delay": 1,
        "pid_discretization": "tustin", "factor_pole": p_tau, "factor_gain": k, "integrator_feedback": F, "closed_loop_poles": cl,
    }
    return finish_factors(N, D, X, Y, U, q_min_tf(N, Y), zpk_tf(Pd), ct.tf(Cd), info, Ts)


def q_min_tf(N: ct.StateSpace, Y: ct.StateSpace) -> ct.TransferFunction:
    """Q_min = Y N⁻¹ as a (non-causal) discrete transfer function.

    N is taken in zeros/poles/gain form (:func:`qsynth.core.lti.zpk_tf`): ``ct.tf(N)`` of the
    delayed factor was measured to leave numerator coefficients of 1e13 beside ones of 1e-7
    in Y/N, and the wrong relative degree.
    """
    Nz = zpk_tf(N)
    inv_n = ct.tf(np.asarray(Nz.den[0][0], float), np.asarray(Nz.num[0][0], float), N.dt)
    return ct.minreal(ct.tf(Y) * inv_n, tol=1e-9, verbose=False)
