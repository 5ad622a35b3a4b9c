"""Closed-loop modes and the settling constraint on Q.

With stable factors and a stable Q the nominal loop's closed-loop maps are affine in Q with
stable coefficients (S = S₀ − N Q U⁻¹ D, P S = N Y U⁻¹ − N N Q U⁻¹), so their poles are those of
the Q = 0 loop (the PID's, in U⁻¹) together with Q's own and the factors' (up to cancellations). A
requirement "no mode slower than τ" is then a requirement on Q alone: every pole of Q in the disc
|z| ≤ ρ = e^{−Ts/τ} (discrete), or with Re s ≤ −1/τ (continuous). A slow tail of small amplitude
is a pole–zero dipole of Q near z = 1; the constraint removes its room.

The time constant of a pole is τ = −Ts/ln|z| (discrete) or −1/Re s (continuous).
"""

from __future__ import annotations

import numpy as np

from qsynth.core.errors import DesignError
from qsynth.core.lti import as_ss, is_discrete, minreal, timebase

__all__ = ["time_constant", "slowest_time_constant", "nominal_time_constant", "closed_loop_time_constant",
           "model_loop_time_constant", "slowest_nominal_pole", "slow_mode_point", "slow_mode_record", "slow_mode_rows",
           "pole_radius", "poles_within", "prototype_floor", "POLE_TOL"]

#: Relative slack of "every pole of Q inside the settling region" (rounding of the eigenvalues).
POLE_TOL = 1e-9


def _poles(G) -> np.ndarray:
    G = as_ss(G)
    return np.linalg.eigvals(np.asarray(G.A, float)) if G.nstates else np.array([], complex)


def time_constant(pole: complex, Ts: float | None) -> float:
    """τ of one pole [s] (inf for a pole on the stability boundary or beyond)."""
    if Ts is None:
        return float(np.inf) if pole.real >= 0 else float(-1.0 / pole.real)
    r = abs(pole)
    if r >= 1.0:
        return float(np.inf)
    if r == 0.0:
        return 0.0
    return float(-Ts / np.log(r))


def slowest_time_constant(G) -> float:
    """The largest τ of the poles of ``G`` [s] (0 for a static system)."""
    Gs = as_ss(G)
    if Gs.nstates == 0:
        return 0.0
    dt = timebase(Gs) if is_discrete(Gs) else None
    return max(time_constant(z, dt) for z in _poles(Gs))


def _nominal_loop(factors):
    """A minimal U⁻¹: its poles are the nominal (Q = 0) loop's."""
    Ui = as_ss(factors.Uinv)
    return minreal(Ui, tol=1e-9) if Ui.nstates else Ui


def nominal_time_constant(factors) -> float:
    """The slowest time constant of the nominal (Q = 0) loop [s]: the poles of a minimal U⁻¹."""
    return slowest_time_constant(_nominal_loop(factors))


def slowest_nominal_pole(factors) -> complex:
    """The pole of the nominal (Q = 0) loop with the largest time constant (a pole of a minimal
    U⁻¹; of a complex pair the one with Im ≥ 0), in s or, for a discrete loop, in z."""
    Um = _nominal_loop(factors)
    p = _poles(Um)
    if p.size == 0:
        raise DesignError("the nominal loop has no poles, so it has no slowest mode")
    dt = timebase(Um) if is_discrete(Um) else None
    taus = np.array([time_constant(z, dt) for z in p])
    slow = p[np.isclose(taus, taus.max(), rtol=1e-9)]
    return complex(slow[np.argmax(slow.imag)])


def slow_mode_point(problem) -> tuple:
    """(p, s_p, Q_min(p)) of ``slow_mode``: the nominal loop's slowest pole p, its prototype point
    s_p (p itself in continuous time; (2/Ts)(p − 1)/(p + 1) on the unit circle, the map of
    :class:`~qsynth.core.axis.Axis`) and the value Q must take there. Its residue in the
    disturbance response N (Y − N Q) U⁻¹ is N(p)² (Q_min(p) − Q(p)) Res U⁻¹(p)."""
    from qsynth.synth.loop_maps import value_at

    f = problem.factors
    p = slowest_nominal_pole(f)
    n_p = value_at(f.N, p)
    if not abs(n_p) > 0:
        raise DesignError(f"slow_mode: N vanishes at the loop's slowest pole {p:.6g}, so no Q moves its residue")
    s_p = p if problem.Ts is None else (2.0 / problem.Ts) * (p - 1.0) / (p + 1.0)
    return p, complex(s_p), value_at(f.Y, p) / n_p


def slow_mode_rows(s_p: complex) -> int:
    """Equality rows of the slow-mode condition Q(s_p) = q_p: 1 at a real point, 2 at a complex one."""
    s_p = complex(s_p)
    return 1 if abs(s_p.imag) <= 1e-12 * abs(s_p) else 2


def slow_mode_record(problem, point: tuple, Q) -> tuple:
    """(τ of the slow pole [s], |1 − Q(p)/Q_min(p)| of ``Q``) for a synthesizer's steps record
    (``point`` from :func:`slow_mode_point`)."""
    from qsynth.synth.loop_maps import value_at

    p, _, q_p = point
    resid = float("nan") if Q is None else float(abs(1.0 - value_at(Q, p) / q_p))
    return time_constant(p, problem.Ts), resid


def closed_loop_time_constant(factors, Q) -> float:
    """The slowest time constant of the nominal loop with Q [s]: the poles of a minimal
    realization of the maps it shapes, [S; P S] = [(Y − N Q) U⁻¹ D; N (Y − N Q) U⁻¹]."""
    import control as ct

    Qs = as_ss(Q)
    e = factors.Y - factors.N * Qs
    S = e * factors.Uinv * factors.D
    PS = factors.N * e * factors.Uinv
    G = ct.ss(np.block([[S.A, np.zeros((S.nstates, PS.nstates))], [np.zeros((PS.nstates, S.nstates)), PS.A]]),
              np.vstack([S.B, PS.B]), np.block([[S.C, np.zeros((1, PS.nstates))], [np.zeros((1, S.nstates)), PS.C]]),
              np.vstack([S.D, PS.D]), S.dt)
    Gm = ct.minreal(G, tol=1e-8, verbose=False) if G.nstates else G
    p = np.linalg.eigvals(np.asarray(Gm.A, float)) if Gm.nstates else np.array([], complex)
    Ts = getattr(factors, "Ts", None)
    return max((time_constant(z, Ts) for z in p), default=0.0)


def model_loop_time_constant(R, Q) -> float:
    """The slowest time constant of the loop with Q on the plant P̃ whose exact deviation is R [s].

    R = (D P̃ − N)/(Y + X P̃) solved for P̃ gives P̃ = (N + Y R)/(D − X R), and the loop of the 2-DOF
    controller around P̃ closes R and Q on each other: its modes are the roots of 1 + R Q (R's states
    carry the PID's own loop on P̃, Q's its own), beside the factors' fast pole of the derivative
    filter — the eigenvalues of the unity feedback of R Q. The nominal loop's poles
    (:func:`closed_loop_time_constant`) are not among them: an exact R takes the value D/X at each
    of them, and they cancel. So a settling bound met on the nominal loop says nothing by itself
    about P̃ (tests/test_model_loop_modes.py compares this with the lumped controller closed around
    the sampled P̃ by ``control.interconnect``).

    Only for an R computed from a plant (:func:`qsynth.models.plant_deviation.deviation`): a fitted R
    need not meet those interpolation conditions, and the "plant" it describes need not even be
    strictly proper, so this number is not a certificate statement.
    """
    import control as ct

    Rs, Qs = as_ss(R), as_ss(Q)
    L = Rs * Qs
    if L.nstates == 0:
        return 0.0
    p = np.linalg.eigvals(np.asarray(ct.feedback(L, 1, sign=-1).A, float))
    Ts = timebase(L) if is_discrete(L) else None
    return max((time_constant(z, Ts) for z in p), default=0.0)


def pole_radius(settle_time: float, Ts: float) -> float:
    """ρ = e^{−Ts/τ}: a discrete pole inside |z| ≤ ρ has a time constant of at most τ."""
    return float(np.exp(-Ts / settle_time))


def prototype_floor(settle_time: float | None, Ts: float | None) -> float:
    """Smallest magnitude of a real prototype pole −a whose mode has a time constant of at most
    ``settle_time``: 1/τ in continuous time; on the unit circle the pole maps to
    z = (1 − aTs/2)/(1 + aTs/2), and z ≤ ρ = e^{−Ts/τ} ⇔ a ≥ (2/Ts) tanh(Ts/(2τ)). 0 without a
    settling constraint."""
    if settle_time is None:
        return 0.0
    if Ts is None:
        return 1.0 / settle_time
    return float(2.0 / Ts * np.tanh(Ts / (2.0 * settle_time)))


def poles_within(Q, settle_time: float) -> tuple[bool, float]:
    """(every pole of Q has τ ≤ settle_time, Q's slowest τ)."""
    tq = slowest_time_constant(Q)
    return bool(tq <= settle_time * (1 + POLE_TOL)), tq
