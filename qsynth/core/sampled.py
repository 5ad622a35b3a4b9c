"""The exact sampled plant: zero-order hold, a plant delay of any length, computation delay.

With the command held over each period (ZOH), a continuous plant ``ẋ = A x + B u(t − τ)``,
``y = C x + D u(t − τ)`` and a delay ``τ = l·Ts + m`` (``l`` whole samples, ``0 ≤ m < Ts``),
the samples ``y_k = y(k Ts)`` obey (the modified z-transform; Åström & Wittenmark,
*Computer-Controlled Systems*, ch. 2)::

    x_{k+1} = Φ x_k + Γ_b v_k + Γ_a v_{k−1},       v_k = u_{k−l}
    y_k     = C x_k + D (v_{k−1} if m > 0 else v_k)

    Φ   = e^{A Ts}
    Γ_b = ∫₀^{Ts−m} e^{As} ds B
    Γ_a = e^{A(Ts−m)} ∫₀^{m} e^{As} ds B

so that ``P_d(z) = z^{−c} z^{−l} [C (zI − Φ)⁻¹ (Γ_b + Γ_a z⁻¹) + D z^{−[m>0]}]`` with ``c``
samples of computation delay. The integrals come from the matrix exponential of the block
``[[A, B], [0, 0]]``: ``exp([[A, B], [0, 0]] t) = [[e^{At}, ∫₀^t e^{As} ds B], [0, 1]]``,
evaluated at ``t = Ts − m`` and ``t = m``. It is exact for any fractional delay (no Padé
model) and for a plant with an integrator (``A`` singular: the block exponential needs no
``A⁻¹``; the pole s = 0 maps to z = 1).
"""

from __future__ import annotations

import control as ct
import numpy as np
from scipy.linalg import expm

from qsynth.core.errors import DataError
from qsynth.core.limits import DELAY_SAMPLES_MAX, check_delay_samples
from qsynth.core.lti import as_ss, is_discrete, sampling_period

__all__ = ["sample_plant", "split_delay"]


def split_delay(delay: float, Ts: float) -> tuple[int, float]:
    """``(l, m)`` with ``delay = l·Ts + m``, ``0 ≤ m < Ts``.

    A remainder within 1e-9·Ts of a whole sample is rounded to it, so that a delay written as
    ``3 * Ts`` is three samples and not two samples and a sliver.
    """
    Ts = sampling_period(Ts)
    d = float(delay)
    if not (np.isfinite(d) and d >= 0):
        raise DataError(f"plant delay = {delay!r} s must be non-negative and finite")
    ratio = d / Ts
    l = int(np.floor(ratio))
    if ratio - l > 1 - 1e-9:
        l += 1
    m = d - l * Ts
    if abs(m) <= 1e-9 * Ts:
        m = 0.0
    return l, max(m, 0.0)


def _hold_integrals(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{At}, ∫₀^t e^{As} ds B)`` from one exponential of ``[[A, B], [0, 0]] t``."""
    n, p = B.shape
    M = np.zeros((n + p, n + p))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * t)
    return E[:n, :n], E[:n, n:]


def _delay_chain(k: int, Ts: float) -> ct.StateSpace:
    """``z^{−k}`` as a shift register (k states), or a unit static gain for k = 0."""
    if k == 0:
        return ct.ss([], [], [], [[1.0]], Ts)
    A = np.diag(np.ones(k - 1), -1)
    B = np.zeros((k, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, k))
    C[0, -1] = 1.0
    return ct.ss(A, B, C, [[0.0]], Ts)


def sample_plant(P, Ts: float, delay: float = 0.0, computation_delay: int = 1) -> ct.StateSpace:
    """The plant as a sampled controller sees it: ``z^{−c} · ZOH{P(s) e^{−s·delay}}`` exactly.

    Parameters
    ----------
    P : control.StateSpace, control.TransferFunction
        Continuous SISO plant, proper; may have poles at s = 0 (the joint's integrator).
    Ts : float
        Sampling period [s].
    delay : float
        Plant delay τ ≥ 0 [s], any fraction of Ts (module docstring).
    computation_delay : int
        Whole samples ``c`` between reading the angle and applying the command (default 1:
        the command computed at t_k is applied from t_{k+1}, as in
        :mod:`qsynth.robot.sampled_loop`).

    Returns
    -------
    control.StateSpace
        Discrete (dt = Ts), of order n + l + c (+ 1 when m > 0); not reduced, so a pole of P
        at s = 0 is exactly the eigenvalue 1 of Φ.

    Raises
    ------
    DataError
        Ts, delay or computation_delay invalid, P already discrete, or a delay of more than
        :data:`~qsynth.core.limits.DELAY_SAMPLES_MAX` whole samples (each one a state).
    """
    Ts = sampling_period(Ts)
    if is_discrete(P):
        raise DataError(f"sample_plant needs a continuous plant; got one with dt = {P.dt!r}")
    c = computation_delay
    if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 0:
        raise DataError(f"computation_delay = {computation_delay!r} must be a non-negative whole number of samples")
    l, m = split_delay(delay, Ts)
    check_delay_samples(delay, Ts)
    if c > DELAY_SAMPLES_MAX:
        raise DataError(f"computation_delay = {c} samples is above the {DELAY_SAMPLES_MAX} samples a sampled plant holds")
    G = as_ss(P)
    A, B, C, D = (np.asarray(x, dtype=float) for x in (G.A, G.B, G.C, G.D))
    n = A.shape[0]
    if n == 0:
        core = ct.ss([], [], [], D, Ts) if m == 0 else ct.ss([[0.0]], [[1.0]], D, [[0.0]], Ts)
    else:
        Ea, Gb = _hold_integrals(A, B, Ts - m)  # e^{A(Ts−m)}, ∫₀^{Ts−m} e^{As} ds B
        if m == 0:
            core = ct.ss(Ea, Gb, C, D, Ts)
        else:
            Em, Im = _hold_integrals(A, B, m)  # e^{Am}, ∫₀^{m} e^{As} ds B
            Phi = Ea @ Em
            Ga = Ea @ Im
            # State [x; v_{k−1}]: the held value still acting during the first m of the period.
            Ad = np.block([[Phi, Ga], [np.zeros((1, n)), np.zeros((1, 1))]])
            Bd = np.vstack([Gb, [[1.0]]])
            Cd = np.hstack([C, D])
            core = ct.ss(Ad, Bd, Cd, [[0.0]], Ts)
    out = core * _delay_chain(l + c, Ts)
    return ct.ss(out.A, out.B, out.C, out.D, Ts)
