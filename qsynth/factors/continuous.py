"""Coprime factorization P = N D⁻¹ with Bezout identity X N + Y D = U (paper eq. 1–3, 15).

Two constructors return the same :class:`CoprimeFactors`:

* :func:`factorize` — the paper's PID-extended factorization (eq. 15)::

      N = Kt / ((J s + B)(τ s + 1))     D = s / (τ s + 1)
      X = 1                              Y = 1 / C_PID

* :func:`factorize_general` — any rational SISO plant with any stabilizing proper
  controller C0 = Y⁻¹ X, so a user's own axis fits.

``factorize(..., Ts=...)`` gives the discrete factors of the loop the sampled controller runs
(z⁻¹ ZOH plant, Tustin PID; :mod:`qsynth.factors.discrete`), with every attribute in z
(dt = Ts) and ``Ts`` set; ``Ts = None`` (default) is the continuous factorization.

U is unimodular (stable with a stable inverse) exactly when the controller stabilizes the
plant and the degree condition holds; both constructors check this and raise a named error
otherwise. U is built from its closed form (closed-loop characteristic polynomial over the
factor denominators), so the Bezout residual ``X N + Y D − U`` is a real check.
"""

from __future__ import annotations

import control as ct
import numpy as np

from qsynth.core.errors import FactorizationError
from qsynth.core.lti import require_proper, sampling_period
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.factors.coprime import (
    CoprimeFactors,
    _finish,
    _hurwitz_or_raise,
    _poly,
    _tf,
)

__all__ = ['factorize', 'factorize_general']


def factorize(
    plant: JointPlant,
    gains: PIDGains,
    tau: float = 2e-3,
    tau_d: float | None = None,
    Ts: float | None = None,
    *,
    delay: float = 0.0,
) -> CoprimeFactors:
    """The PID-extended coprime factorization of paper eq. (15), continuous or sampled.

    ``N = Kt/((J s + B)(τ s + 1))``, ``D = s/(τ s + 1)``, ``X = 1``, ``Y = 1/C_PID`` with
    ``C_PID = Kp + Ki/s + Kv s/(1 + τ_d s)``. Then ``U = X N + Y D`` has the closed form

    ``U = φ(s) / ((τ s + 1)(J s + B) n_c(s))``,  ``φ = s (J s + B) d_c(s) + Kt n_c(s)``

    where ``C_PID = n_c/d_c`` and φ is the PID loop's characteristic polynomial.

    Parameters
    ----------
    plant, gains : JointPlant, PIDGains
    tau : float
        Time constant τ of the factors [s] (default 2 ms).
    tau_d : float, optional
        Derivative filter [s]; overrides ``gains.tau_d``.
    Ts : float, optional
        Sampling period [s]. Given, the factors are discrete (dt = Ts) for the plant as the
        controller sees it, ``P_d = z⁻¹ ZOH{P(s) e^{−s·delay}}``, and the Tustin PID it runs
        (:mod:`qsynth.factors.discrete`); None keeps the continuous factors above.
    delay : float
        Plant delay [s] in the discrete factors (default 0; any fraction of Ts).

    Raises
    ------
    GainsError
        The PID does not stabilize P (φ not Hurwitz).
    FactorizationError
        U is not unimodular (e.g. ``Kv > 0`` with ``tau_d = 0``).
    """
    if not (np.isfinite(tau) and tau > 0):
        raise FactorizationError(f"factor time constant tau = {tau!r} s must be positive")
    if tau_d is not None:
        gains = gains.with_tau_d(tau_d)
    if Ts is not None:
        from qsynth.factors.discrete import factorize_discrete

        return factorize_discrete(plant, gains, tau, sampling_period(Ts, FactorizationError), delay)
    if delay:
        raise FactorizationError(f"a plant delay = {delay!r} s needs discrete factors (give Ts)")
    Kt, J, B = plant.Kt, plant.J, plant.B
    C = gains.tf
    nc = _poly(C.num[0][0])
    dc = _poly(C.den[0][0])
    js_b = np.array([J, B])
    phi = np.polyadd(np.polymul(np.polymul([1.0, 0.0], js_b), dc), Kt * nc)
    _hurwitz_or_raise(phi, f"PID gains ({gains}) do not stabilize {plant}")
    _hurwitz_or_raise(nc, f"PID gains ({gains}) give Y = 1/C_PID an unstable pole", err=FactorizationError)
    tau_p = np.array([tau, 1.0])
    N = _tf([Kt], np.polymul(js_b, tau_p))
    D = _tf([1.0, 0.0], tau_p)
    X = ct.tf([1.0], [1.0])
    Y = _tf(dc, nc)
    U_tf = _tf(phi, np.polymul(np.polymul(tau_p, js_b), nc))
    info = {"kind": "pid", "plant": plant, "gains": gains, "tau": float(tau), "tau_d": float(gains.tau_d)}
    return _finish(N, D, X, Y, U_tf, plant.tf, C, info)


def _factor_denominator(poly, degree: int, tau: float) -> np.ndarray:
    """Monic stable polynomial of the given degree: the stable roots of ``poly`` kept,
    the rest (closed right half-plane, or missing degree) placed at −1/τ."""
    roots = np.roots(_poly(poly)) if _poly(poly).size > 1 else np.array([])
    stable = roots[roots.real < -1e-9]
    stable = stable[:degree]
    fill = np.full(degree - stable.size, -1.0 / tau)
    return np.real(np.poly(np.concatenate([stable, fill]))) if degree > 0 else np.array([1.0])


def factorize_general(plant, controller, tau: float = 2e-3) -> CoprimeFactors:
    """Coprime factors of any proper rational SISO plant and stabilizing proper controller.

    With ``P = n_p/d_p`` and ``C0 = n_c/d_c``, choose monic stable λ (degree of d_p) and μ
    (degree of d_c), keeping the stable roots of d_p and n_c and placing the others at −1/τ:

    ``N = n_p/λ``, ``D = d_p/λ``, ``X = n_c/μ``, ``Y = d_c/μ``, ``U = (n_p n_c + d_p d_c)/(λ μ)``.

    Raises
    ------
    GainsError
        C0 does not stabilize P.
    ImproperError
        P or C0 is improper.
    """
    P = plant if isinstance(plant, ct.TransferFunction) else ct.tf(plant)
    C = controller if isinstance(controller, ct.TransferFunction) else ct.tf(controller)
    require_proper(P, "plant P")
    require_proper(C, "controller C0")
    npl, dpl = _poly(P.num[0][0]), _poly(P.den[0][0])
    ncl, dcl = _poly(C.num[0][0]), _poly(C.den[0][0])
    kp, kc = dpl[0], dcl[0]
    npl, dpl, ncl, dcl = npl / kp, dpl / kp, ncl / kc, dcl / kc
    phi = np.polyadd(np.polymul(npl, ncl), np.polymul(dpl, dcl))
    _hurwitz_or_raise(phi, "controller C0 does not stabilize the plant")
    lam = _factor_denominator(dpl, dpl.size - 1, tau)
    # μ: stable zeros of the controller kept (they are not cancelled in X), the rest at −1/τ.
    mu = _factor_denominator(ncl, dcl.size - 1, tau)
    U_tf = _tf(phi, np.polymul(lam, mu))
    info = {"kind": "general", "tau": float(tau), "lambda": lam, "mu": mu}
    return _finish(_tf(npl, lam), _tf(dpl, lam), _tf(ncl, mu), _tf(dcl, mu), U_tf, P, C, info)
