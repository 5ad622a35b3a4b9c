"""The 2-DOF compensator of the paper's Fig. 2 / Fig. 4 as a discrete-time controller.

Continuous structure (paper eq. 7, 8, Fig. 4 with the feedforward ``K = U⁻¹``, so ``U K = 1``
and the reference enters ξ directly)::

    β = D q − N u                  disturbance-observer output (eq. 7)
    ξ = r − Q β                    reference minus the estimated disturbance
    u = Y⁻¹ (ξ − X q)              so that ξ = Y u + X q (eq. 8)

With the PID-extended factors of eq. (15) (``X = 1``, ``Y = 1/C_PID``) this is
``u = C_PID (r − Q β − q)``: a PID loop extended by a disturbance observer. ``Q = 0`` gives the
plain PID and ``ξ = r`` (the paper identifies R with ``Q = 0`` and a step in ξ, §5.3).
On the nominal plant ``β = 0`` and ``u = D U⁻¹ r``, ``q = N U⁻¹ r`` (the PID's own tracking).

Discretization (one block at a time, so the three paths stay explicit)
---------------------------------------------------------------------
* ``N`` — zero-order hold. The command u reaches the plant through a ZOH, so N sees exactly
  the staircase input that ZOH assumes, and ZOH(N) is exact for it. N is strictly proper, so
  ZOH(N) has no feedthrough: β_k depends on u_0 … u_{k−1} only. This is what breaks the
  algebraic loop β_k → ξ_k → u_k → β_k.
* ``D``, ``Y⁻¹``, ``X``, ``Q`` — Tustin by default (optionally prewarped). Their inputs
  (the sampled angle q, ξ, β) are samples of signals, not staircases, so ZOH would be the
  wrong model: ZOH(D) of ``D = s/(τ s + 1)`` has the low-frequency gain
  ``(Ts/τ)/(1 − e^{−Ts/τ}) = 1.10`` times that of D at τ = 2 ms, Ts = 400 µs. Tustin maps the
  left half-plane into the unit disc (a stable Q stays stable), keeps DC gains, and, since
  D applied to q has no delay while the ZOH-sampled plant and ZOH(N) both carry the hold's
  half-sample delay, ``Tustin(D)·ZOH(P) ≈ ZOH(N)`` to second order in ω Ts: on the nominal
  plant driven through a ZOH, β is small, not exactly zero (``tests/test_controller.py``
  measures it).

Discrete factors (``factorize(..., Ts=...)``)
---------------------------------------------
Factors designed in z (dt = Ts) are run as they are: N (which carries the computation delay
z⁻¹ and so has no feedthrough), D, X, Y⁻¹ and a discrete Q with the same Ts are the blocks,
with no discretization step (``method = "exact"``), so :meth:`TwoDOFController.coefficients`
gives the designed coefficients. On the nominal sampled plant β is then exactly zero.

Realization of the per-sample step
----------------------------------
The blocks define the controller (:func:`_block_step_expr`), but the step runs their lumped
realization from [r, q] to [u, ξ, β] (:func:`_lumped_delta`): the pole at z = 1 its own last state,
the other states in Gramian-balanced coordinates, in delta form ``z⁺ = z + (F z + G w)``, F = A − I. With Q(0) = Y(0)/N(0) the
observer's integral action is a pole at z = 1 that is no block's state (the loop β → Q → ξ → Y⁻¹ →
u → N → β has DC gain 1); spread over the blocks' states, every rounding in that loop is
integrated, and rounding A's entries near 1 moves the slow poles. In this realization it is one
state, F's entries are small, and the balanced coordinates keep the float32 roundoff of the other
states small on u, ξ and β alike. It is the same input-output map: u, ξ, β are the signals
defined above, the state coordinates differ (``tests/test_controller.py`` compares the step
with the block formula over 1e5 samples).

The per-sample update is written once (:func:`_step_expr`) with matrix products and sums only,
so the same code runs on numpy arrays (:meth:`TwoDOFController.step`), on CasADi symbols
(:meth:`TwoDOFController.casadi_function`) and, with symbolic coefficients, in the C export.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

import casadi as ca
import control as ct
import numpy as np
import scipy.linalg as sl

from qsynth.core.errors import DesignError, ImproperError
from qsynth.core.lti import (
    DEFAULT_TS,
    as_ss,
    is_discrete,
    relative_degree,
    require_proper,
    require_stable,
    sampling_period,
    ss_inverse,
    timebase,
)
from qsynth.factors.coprime import CoprimeFactors

__all__ = ["TwoDOFController", "DiscreteBlock", "BlockCoefficients", "BLOCK_ORDER", "DEFAULT_TS"]

#: Order of the blocks in the controller state vector.
BLOCK_ORDER = ("N", "D", "Q", "X", "Yinv")
_METHODS = ("tustin", "bilinear", "zoh", "foh", "backward_diff", "forward_diff")


@dataclass(frozen=True)
class BlockCoefficients:
    """Difference-equation coefficients of one block, in powers of z⁻¹::

        a[0] y_k + a[1] y_{k−1} + … = b[0] v_k + b[1] v_{k−1} + …     (a[0] = 1)
    """

    name: str
    b: np.ndarray
    a: np.ndarray
    method: str


@dataclass(frozen=True)
class DiscreteBlock:
    """One discretized block ``x⁺ = A x + B v``, ``y = C x + D v`` (SISO) and how it was made."""

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    method: str
    continuous: ct.StateSpace = field(compare=False, repr=False)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def statespace(self, Ts: float) -> ct.StateSpace:
        return ct.ss(self.A, self.B, self.C, self.D, Ts)


def _discretize(name: str, sys: ct.StateSpace, Ts: float, method: str, prewarp) -> DiscreteBlock:
    sys = as_ss(sys)
    if sys.nstates == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        D = np.array(sys.D, dtype=float).reshape(1, 1)
    else:
        kw = {"prewarp_frequency": prewarp} if (prewarp is not None and method in ("tustin", "bilinear")) else {}
        sd = ct.sample_system(ct.ss(sys.A, sys.B, sys.C, sys.D), Ts, method=method, **kw)
        A, B, C, D = (np.array(m, dtype=float) for m in (sd.A, sd.B, sd.C, sd.D))
    return DiscreteBlock(name, A, B.reshape(-1, 1), C.reshape(1, -1), D.reshape(1, 1), method, sys)


def _exact(name: str, sys: ct.StateSpace) -> DiscreteBlock:
    """A block that is already discrete, used as it is (no discretization)."""
    sys = as_ss(sys)
    if sys.nstates == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    else:
        A, B, C = (np.array(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    D = np.array(sys.D, dtype=float).reshape(1, 1)
    return DiscreteBlock(name, A, B.reshape(-1, 1), C.reshape(1, -1), D, "exact", sys)


def _as_discrete_q(Q, Ts: float) -> ct.StateSpace:
    """Validate a free parameter for discrete factors: discrete with dt = Ts, proper, |poles| < 1."""
    if Q is None:
        return as_ss(0.0, dt=Ts)
    if np.isscalar(Q):
        return as_ss(Q, dt=Ts)
    if getattr(Q, "dt", 0) is None and as_ss(Q).nstates == 0:  # a static gain without time base
        return as_ss(float(as_ss(Q).D[0, 0]), dt=Ts)
    if not is_discrete(Q):
        raise DesignError(f"Q is continuous (dt = {Q.dt!r}) but the factors are discrete with Ts = {Ts!r} s; "
                          "design Q in z with the factors' Ts")
    if timebase(Q) != Ts:
        raise DesignError(f"Q has dt = {Q.dt!r} but the factors have Ts = {Ts!r} s; they must be equal")
    if isinstance(Q, ct.TransferFunction):
        require_proper(Q, "free parameter Q")
    return require_stable(as_ss(Q), "free parameter Q")


def _as_q(Q) -> ct.StateSpace:
    """Validate the free parameter: continuous, proper and stable (Q ∈ RH∞)."""
    if Q is None:
        return as_ss(0.0)
    if isinstance(Q, (ct.StateSpace, ct.TransferFunction)) and Q.dt not in (0, None):
        raise DesignError(f"Q must be a continuous-time system (dt = 0), got dt = {Q.dt!r}")
    if isinstance(Q, ct.TransferFunction):
        require_proper(Q, "free parameter Q")
    Qs = as_ss(Q)  # raises ImproperError for an improper transfer function
    return require_stable(Qs, "free parameter Q")


def _block_step_expr(x, r, q, M):
    """The block structure of one sample (numpy), from which the lumped realization is read off.

    ``x`` is a column of size nx, ``r`` and ``q`` are 1×1, ``M`` from :func:`_matrices`. Block i
    has state ``S_i x`` and writes back through ``E_i = S_iᵀ``::

        β_k  = C_D x_D + D_D q_k − C_N x_N             (eq. 7; D_N = 0, ZOH of strictly proper N)
        ξ_k  = r_k − (C_Q x_Q + D_Q β_k)               (ξ = r − Q β)
        e_k  = ξ_k − (C_X x_X + D_X q_k)
        u_k  = C_Y x_Y + D_Y e_k                        (u = Y⁻¹ (ξ − X q), eq. 8)
        x⁺   = Σ_i E_i (A_i S_i x + B_i v_i),  v = (u, q, β, q, e) for (N, D, Q, X, Y⁻¹)
    """
    xs = {b: M["S_" + b] @ x for b in BLOCK_ORDER}
    beta = M["C_D"] @ xs["D"] + M["D_D"] @ q - M["C_N"] @ xs["N"]
    xi = r - (M["C_Q"] @ xs["Q"] + M["D_Q"] @ beta)
    e = xi - (M["C_X"] @ xs["X"] + M["D_X"] @ q)
    u = M["C_Yinv"] @ xs["Yinv"] + M["D_Yinv"] @ e
    inputs = {"N": u, "D": q, "Q": beta, "X": q, "Yinv": e}
    x_next = np.zeros((x.shape[0], 1))
    for b in BLOCK_ORDER:
        x_next = x_next + M["E_" + b] @ (M["A_" + b] @ xs[b] + M["B_" + b] @ inputs[b])
    return x_next, u, xi, beta


#: Eigenvalues of the lumped controller within this distance of z = 1 are the observer's integral
#: action (Q(0) = Y(0)/N(0)) and a PID integrator (Ki > 0): they go last in the real Schur form, the
#: nearest its own last state. The slowest other poles (N's, 1.7e-3 from 1 at 400 µs) are far from it.
INTEGRATOR_TOL = 1e-6


def _solve_ld(M, b):
    """``M⁻¹ b`` by Gaussian elimination with partial pivoting in ``M``'s precision (long double)."""
    M = M.copy()
    b = b.copy()
    n = M.shape[0]
    for k in range(n):
        p = k + int(np.argmax(np.abs(M[k:, k])))
        M[[k, p]], b[[k, p]] = M[[p, k]], b[[p, k]]
        f = M[k + 1:, k] / M[k, k]
        M[k + 1:, k:] -= np.outer(f, M[k, k:])
        b[k + 1:] -= f * b[k]
    x = np.zeros_like(b)
    for k in range(n - 1, -1, -1):
        x[k] = (b[k] - M[k, k + 1:] @ x[k + 1:]) / M[k, k]
    return x


#: Inverse iterations (long double) that refine the left eigenvector of the pole nearest z = 1, and
#: the shift from that pole's double estimate (a pole at exactly 1 would make the shifted matrix singular).
_REFINE_ITERATIONS = 10
_REFINE_SHIFT = 1e-9


def _lumped_blocks(blocks: dict, nx: int, dtype=float) -> tuple:
    """Lumped ``A, B, C, D`` of [r, q] → [u, ξ, β], read off :func:`_block_step_expr` column by column."""
    M = {k: np.asarray(v, dtype) for k, v in _matrices(blocks, nx).items()}
    A, C = np.zeros((nx, nx), dtype), np.zeros((3, nx), dtype)
    B, D = np.zeros((nx, 2), dtype), np.zeros((3, 2), dtype)
    z1 = np.zeros((1, 1), dtype)
    for i in range(nx):
        e = np.zeros((nx, 1), dtype)
        e[i] = 1
        xn, u, xi, beta = _block_step_expr(e, z1, z1, M)
        A[:, i] = np.ravel(xn)
        C[:, i] = [u[0, 0], xi[0, 0], beta[0, 0]]
    for j in range(2):
        w = [z1, z1]
        w[j] = np.ones((1, 1), dtype)
        xn, u, xi, beta = _block_step_expr(np.zeros((nx, 1), dtype), w[0], w[1], M)
        B[:, j] = np.ravel(xn)
        D[:, j] = [u[0, 0], xi[0, 0], beta[0, 0]]
    return A, B, C, D


#: Relative regularization of the Gramians in :func:`_lumped_delta`: a mode that (nearly) cancels
#: between the blocks (uncontrollable or unobservable from [r, q] to [u, ξ, β]) leaves a (nearly)
#: singular Gramian, so each gets this fraction of its mean diagonal added before its Cholesky factor.
GRAMIAN_REG = 1e-10


def _ordered_schur(A):
    """Real Schur form ``A = Z T Zᵀ`` with the poles in decreasing distance from z = 1 (the pole
    nearest 1 last)."""
    n = A.shape[0]
    T, Z = sl.schur(A, output="real")
    j = 0
    for d in sorted(set(np.round(np.abs(np.linalg.eigvals(A) - 1.0), 12)), reverse=True):
        if j >= n:
            break
        T2, Z2, k = sl.schur(T[j:, j:], output="real",
                             sort=lambda re, im, d=d: abs(complex(re, im) - 1.0) >= d * (1 - 1e-9))
        if k == 0:
            continue
        T, Z = T.copy(), Z.copy()
        T[:j, j:] = T[:j, j:] @ Z2
        T[j:, j:] = T2
        Z[:, j:] = Z[:, j:] @ Z2
        j += k
    return T, Z


def _refine_integrator_row(AL, row, lam):
    """The left eigenvector of the pole at z ≈ 1 refined in long double (inverse iteration on
    ``AL``ᵀ shifted next to ``lam``, sign kept as ``row``'s) and λ − 1 from its Rayleigh quotient,
    kept small in long double: (the row in long double, λ − 1 in long double)."""
    L = AL.dtype.type
    nx = AL.shape[0]
    y0 = np.asarray(row, L)
    y = y0 / np.sqrt(y0 @ y0)
    shifted = AL.T - (L(lam) + L(_REFINE_SHIFT)) * np.eye(nx, dtype=L)
    for _ in range(_REFINE_ITERATIONS):
        y = _solve_ld(shifted, y)
        y = y / np.sqrt(y @ y)
    y = y if y @ y0 > 0 else -y
    dlam = (y @ ((AL - np.eye(nx, dtype=L)) @ y)) / (y @ y)
    return y, dlam


def _lumped_delta(blocks: dict, nx: int) -> dict:
    """``F, G, H, J`` of the lumped controller [r, q] → [u, ξ, β] in balanced coordinates, delta form.

    The lumped ``A, B, C, D`` are read off :func:`_block_step_expr`. Coordinates ``z = P x``:

    * the pole nearest z = 1 (within :data:`INTEGRATOR_TOL`; the observer's integral action, a PID
      integrator), if any, is decoupled from the others and made the last state: A is balanced by a
      diagonal similarity (LAPACK's gebal; the blocks' states can differ in scale by orders of
      magnitude, and unbalanced, the Schur form placed that pole 1e-5 off 1 on the reproduce
      design), put in real Schur form with that pole last, and one Sylvester equation removes its
      coupling to the other states;
    * further poles within :data:`INTEGRATOR_TOL` of 1 (a PID integrator besides the observer's)
      stay in Schur coordinates next to it, decoupled from the rest by the same Sylvester equation;
    * the other, stable, states are put in Gramian-balanced coordinates (controllability and
      observability Gramians from [r, q] to [u, ξ, β] equal and diagonal), the realization whose
      roundoff noise is near the least (Mullis–Roberts): in float32, a modal form decouples the
      slow poles but forms u as a small sum of modal terms ~500× larger on the convex design
      (u 1.4e-4 of its range), an orthogonal Schur form couples the slow poles to the fast ones
      (ξ, β ~1e-3); ``benchmarks/float32_designs.py``, ``benchmarks/modal_realization.py``. If
      a pole of theirs is not inside the unit circle or a regularized Gramian is not positive
      definite, they keep the Schur coordinates.

    Then ``F = P A P⁻¹ − I``, ``G = P B``, ``H = C P⁻¹``, ``J = D``, evaluated in long double from A,
    B, C built in long double, so that :func:`_step_expr` runs ``z⁺ = z + (F z + G w)``,
    ``[u; ξ; β] = H z + J w``, ``w = [r; q]``.

    The pole at z = 1: an error δ in its pole or in what it integrates is summed over every sample,
    so it must match the blocks' own pole to far below a double's resolution of 1 (δ ~ 1e-14 from
    the Schur algorithm already moves β by ~1e-9 over 1e5 samples, more on badly scaled discrete
    factors). That row is therefore made exact: P's last row is (a power of 2 times) the left
    eigenvector y of A (yᵀA = λ yᵀ), refined by inverse iteration in long double on A built in long
    double, so that row of F is exactly ``[0 … 0, λ − 1]`` and ``G_n = yᵀB``, both evaluated in long
    double; the power of 2 makes that state's rows of G and column of H equal in norm.
    """
    A, B, C, D = _lumped_blocks(blocks, nx)
    if nx == 0:
        out = {"F": A, "G": B, "H": C, "J": D}
    else:
        L = np.longdouble
        AL, BL, CL, _ = _lumped_blocks(blocks, nx, L)
        Ab, (sbal, _) = sl.matrix_balance(A, permute=False, separate=True)
        T, Z = _ordered_schur(Ab)
        integrator = abs(T[-1, -1] - 1.0) <= INTEGRATOR_TOL and (nx == 1 or T[-1, -2] == 0.0)
        m = int(np.sum(np.abs(np.diag(T) - 1.0) > INTEGRATOR_TOL))  # poles away from 1: the first m
        V = np.eye(nx)
        if m < nx and m:  # T V = V diag(T₁₁, T₂₂): P's last row stays Zᵀ's (over the balancing)
            V[:m, m:] = sl.solve_sylvester(T[:m, :m], -T[m:, m:], -T[:m, m:])
        P = np.linalg.solve(V, Z.T) / sbal[None, :]
        if integrator:
            y, dlam = _refine_integrator_row(AL, P[-1], T[-1, -1])
            P[-1] = np.asarray(y, float)
        if m and np.all(np.abs(np.linalg.eigvals(T[:m, :m])) < 1.0):  # the stable states: square-root balancing
            Pinv = np.linalg.inv(P)
            A1, B1, C1 = P[:m] @ A @ Pinv[:, :m], P[:m] @ B, C @ Pinv[:, :m]
            Wc = sl.solve_discrete_lyapunov(A1, B1 @ B1.T)
            Wo = sl.solve_discrete_lyapunov(A1.T, C1.T @ C1)
            try:
                Lc = np.linalg.cholesky((Wc + Wc.T) / 2 + GRAMIAN_REG * np.trace(Wc) / m * np.eye(m))
                Lo = np.linalg.cholesky((Wo + Wo.T) / 2 + GRAMIAN_REG * np.trace(Wo) / m * np.eye(m))
                U, hsv, _ = np.linalg.svd(Lo.T @ Lc)
                P[:m] = ((U.T @ Lo.T) / np.sqrt(hsv)[:, None]) @ P[:m]  # z = Σ^(-1/2) Uᵀ Loᵀ x
            except np.linalg.LinAlgError:  # not positive definite even regularized: keep the Schur coordinates
                pass
        if integrator:
            g, h = np.linalg.norm(P[-1] @ B), np.linalg.norm(C @ np.linalg.inv(P)[:, -1])
            if g > 0 and h > 0:
                P[-1] *= 2.0 ** np.round(np.log2(np.sqrt(h / g)))  # exact in binary
        PL = np.asarray(P, L)
        PinvL = np.asarray(np.linalg.inv(P), L)
        PinvL = PinvL + PinvL @ (np.eye(nx, dtype=L) - PL @ PinvL)  # one Newton step: P⁻¹ in long double
        F = np.asarray(PL @ AL @ PinvL - np.eye(nx, dtype=L), float)
        G, H = np.asarray(PL @ BL, float), np.asarray(CL @ PinvL, float)
        if integrator:
            F[-1] = 0.0
            F[-1, -1] = float(dlam)
            G[-1] = np.asarray(PL[-1] @ BL, float)
        out = {"F": F, "G": G, "H": H, "J": D}
    for v in out.values():
        v.setflags(write=False)
    return out


def _step_expr(z, r, q, M):
    """One sample of the controller, matrix products and sums only (numpy or CasADi).

    ``z`` is a column of size nx (the lumped state, :func:`_lumped_delta`'s coordinates), ``r`` and ``q`` are
    1×1, ``M`` maps ``F, G, H, J`` (:func:`_lumped_delta`) to matrices of the same kind (numpy
    arrays, ``casadi.DM`` or symbols)::

        [u_k; ξ_k; β_k] = H z + J [r_k; q_k]        (the same u, ξ = r − Q β, β = D q − N u)
        dz              = F z + G [r_k; q_k]        (F = A − I: delta form)

    Returns ``(dz, u, ξ, β)``; the caller advances the state as ``z⁺ = z + dz`` (one addition per
    state, which the C export keeps in the state's type).
    """
    F, G, H, J = M["F"], M["G"], M["H"], M["J"]
    dz = F @ z + G[:, 0:1] @ r + G[:, 1:2] @ q
    y = H @ z + J[:, 0:1] @ r + J[:, 1:2] @ q
    return dz, y[0:1, :], y[1:2, :], y[2:3, :]


@dataclass(frozen=True)
class TwoDOFController:
    """The paper's 2-DOF compensator (Fig. 2/4, eq. 7–8) at sampling period ``Ts``.

    Build with :meth:`from_factors`. At sample k it reads the reference r_k and the angle
    q_k and returns the command u_k and the internal signals ξ_k, β_k::

        β = D q − N u,    ξ = r − Q β,    u = Y⁻¹ (ξ − X q)

    Attributes
    ----------
    blocks : Mapping[str, DiscreteBlock]
        Read-only mapping of the discretized N (ZOH), D, Q, X, Y⁻¹ (``method``), in :data:`BLOCK_ORDER`.
    Ts : float
        Sampling period [s].
    nx : int
        Size of the controller state (sum of the block orders). The state is the lumped
        realization's (module docstring), not the blocks' states.
    factors : CoprimeFactors
        The factors it was made from (continuous, or discrete and run as they are).
    Q : control.StateSpace
        The free parameter as given (continuous, or discrete for discrete factors; a static 0
        for the plain PID).
    method : str
        Discretization of D, Q, X, Y⁻¹ (N is always ZOH); ``"exact"`` for discrete factors.
    """

    blocks: dict
    Ts: float
    nx: int
    factors: CoprimeFactors = field(repr=False, compare=False)
    Q: ct.StateSpace = field(repr=False, compare=False)
    method: str = "tustin"
    prewarp_frequency: float | None = None
    _num: dict = field(default=None, repr=False, compare=False)
    _dm: dict = field(default=None, repr=False, compare=False)

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_factors(
        cls,
        factors: CoprimeFactors,
        Q=None,
        Ts: float | None = None,
        method: str = "tustin",
        *,
        prewarp_frequency: float | None = None,
    ) -> "TwoDOFController":
        """Discretize the 2-DOF structure of ``factors`` with free parameter ``Q``.

        Parameters
        ----------
        factors : CoprimeFactors
            N, D, X, Y of the plant and nominal controller (paper eq. 1–3, 15), continuous,
            or discrete (``factors.Ts``), which are then run exactly as designed.
        Q : control.StateSpace, control.TransferFunction, float or None
            The free parameter, stable and proper (None or 0: plain C0 = Y⁻¹X); continuous
            for continuous factors, discrete with ``Q.dt == factors.Ts`` for discrete ones.
        Ts : float, optional
            Sampling period [s], > 0. Default: ``factors.Ts`` for discrete factors (another
            value is an error), else :data:`DEFAULT_TS` (400 µs, §5.2).
        method : str
            Discretization of D, Q, X and Y⁻¹ (``control.sample_system`` method; default
            Tustin). N is always discretized by ZOH (module docstring).
        prewarp_frequency : float, optional
            Tustin prewarp frequency [rad/s] (exact match there), e.g. the loop crossover.

        Raises
        ------
        DesignError
            ``Ts`` not positive and finite, unknown ``method``, Q not continuous-time (for
            continuous factors), or Q / Ts / ``method`` not matching discrete factors (the
            message names both values).
        ImproperError
            Q is improper (the message names its relative degree).
        UnstableError
            Q has a pole in the closed right half-plane (the message names it).
        """
        if getattr(factors, "Ts", None) is not None:
            return cls._from_discrete(factors, Q, Ts, method, prewarp_frequency)
        Ts = sampling_period(DEFAULT_TS if Ts is None else Ts, DesignError)
        if method not in _METHODS:
            raise DesignError(f"discretization method {method!r} is not one of {', '.join(_METHODS)}")
        if prewarp_frequency is not None and not (0 < prewarp_frequency < np.pi / Ts):
            raise DesignError(
                f"prewarp frequency {prewarp_frequency!r} rad/s must lie in (0, π/Ts = {np.pi / Ts:.6g})"
            )
        Qc = _as_q(Q)
        try:
            Yinv = ss_inverse(factors.Y, "Y")
        except ImproperError as exc:
            raise ImproperError(f"Y⁻¹ = C_PID is improper, so the feedforward path cannot be realized: {exc}") from exc
        blocks = {
            "N": _discretize("N", factors.N, Ts, "zoh", None),
            "D": _discretize("D", factors.D, Ts, method, prewarp_frequency),
            "Q": _discretize("Q", Qc, Ts, method, prewarp_frequency),
            "X": _discretize("X", factors.X, Ts, method, prewarp_frequency),
            "Yinv": _discretize("Yinv", Yinv, Ts, method, prewarp_frequency),
        }
        if abs(blocks["N"].D[0, 0]) > 0:  # cannot happen for a strictly proper N; guard the loop
            raise ImproperError(f"N must be strictly proper so that β_k needs no u_k; its D = {blocks['N'].D[0, 0]:g}")
        nx = sum(b.n for b in blocks.values())
        num = _lumped_delta(blocks, nx)
        dm = {k: ca.DM(v) for k, v in num.items()}
        return cls(MappingProxyType(blocks), Ts, nx, factors, Qc, method, prewarp_frequency, num, dm)

    @classmethod
    def _from_discrete(cls, factors, Q, Ts, method, prewarp_frequency) -> "TwoDOFController":
        """Discrete factors and Q run as designed (module docstring)."""
        Tf = factors.Ts
        if Ts is not None and sampling_period(Ts, DesignError) != Tf:
            raise DesignError(f"Ts = {Ts!r} s differs from the discrete factors' Ts = {Tf!r} s")
        if method != "tustin" or prewarp_frequency is not None:
            raise DesignError(
                f"discrete factors (Ts = {Tf!r} s) are run as designed; method = {method!r} and "
                f"prewarp_frequency = {prewarp_frequency!r} do not apply"
            )
        Qd = _as_discrete_q(Q, Tf)
        try:
            Yinv = ss_inverse(factors.Y, "Y")
        except ImproperError as exc:
            raise ImproperError(f"Y⁻¹ = C_d is improper, so the feedforward path cannot be realized: {exc}") from exc
        blocks = {"N": _exact("N", factors.N), "D": _exact("D", factors.D), "Q": _exact("Q", Qd),
                  "X": _exact("X", factors.X), "Yinv": _exact("Yinv", Yinv)}
        if abs(blocks["N"].D[0, 0]) > 0:
            raise ImproperError(f"N must be strictly proper so that β_k needs no u_k; its D = {blocks['N'].D[0, 0]:g}")
        nx = sum(b.n for b in blocks.values())
        num = _lumped_delta(blocks, nx)
        dm = {k: ca.DM(v) for k, v in num.items()}
        return cls(MappingProxyType(blocks), Tf, nx, factors, Qd, "exact", None, num, dm)

    # -- the contract the simulation engine uses --------------------------------------------
    def initial_state(self) -> np.ndarray:
        """Zero state, shape (nx,): all blocks at rest (q = 0, u = 0)."""
        return np.zeros(self.nx)

    def step(self, x, r, q):
        """One sample: ``(x_next, u_k, ξ_k, β_k)`` from the state x, reference r_k, angle q_k.

        ``x_next`` is an ndarray of shape (nx,), the rest are floats.
        """
        xc = np.asarray(x, dtype=float).reshape(self.nx, 1)
        dz, u, xi, beta = _step_expr(xc, np.array([[float(r)]]), np.array([[float(q)]]), self._num)
        xn = (xc + dz).reshape(self.nx)
        return xn, float(u[0, 0]), float(xi[0, 0]), float(beta[0, 0])

    def casadi_function(self, symbol=ca.SX) -> ca.Function:
        """``casadi.Function('ctrl', [x, r, q], [x_next, u, xi, beta])`` built from the same
        :func:`_step_expr` as :meth:`step` (x of size nx, the rest scalars)."""
        x = symbol.sym("x", self.nx)
        r = symbol.sym("r")
        q = symbol.sym("q")
        dz, u, xi, beta = _step_expr(x, r, q, self._dm)
        xn = x + dz
        return ca.Function("ctrl", [x, r, q], [xn, u, xi, beta], ["x", "r", "q"], ["x_next", "u", "xi", "beta"])

    # -- analysis and deployment ----------------------------------------------------------------
    def as_statespace(self) -> ct.StateSpace:
        """The lumped discrete controller from [r, q] to [u, ξ, β] (dt = Ts).

        The update is linear, so its matrices are read off :func:`_step_expr` column by column
        (the same definition the step function runs): the state is the step's, balanced
        coordinates with the pole at z = 1 last (:func:`_lumped_delta`), ``A = I + F``.
        """
        n = self.nx
        A = np.zeros((n, n))
        C = np.zeros((3, n))
        B = np.zeros((n, 2))
        D = np.zeros((3, 2))
        z1 = np.zeros((1, 1))
        for i in range(n):
            e = np.zeros((n, 1))
            e[i] = 1.0
            dz, u, xi, beta = _step_expr(e, z1, z1, self._num)
            A[:, i] = np.ravel(e + dz)
            C[:, i] = [u[0, 0], xi[0, 0], beta[0, 0]]
        for j in range(2):
            w = [z1, z1]
            w[j] = np.ones((1, 1))
            dz, u, xi, beta = _step_expr(np.zeros((n, 1)), w[0], w[1], self._num)
            B[:, j] = np.ravel(dz) if n else B[:, j]
            D[:, j] = [u[0, 0], xi[0, 0], beta[0, 0]]
        return ct.ss(A, B, C, D, self.Ts, inputs=["r", "q"], outputs=["u", "xi", "beta"])

    def coefficients(self) -> dict:
        """Difference-equation coefficients (in z⁻¹) of each block, for a DSP implementation.

        Returns ``{name: BlockCoefficients}`` for N, D, Q, X, Y⁻¹, each with ``a[0] = 1``::

            y_k = Σ_i b[i] v_{k−i} − Σ_{i≥1} a[i] y_{k−i}

        evaluated per sample in the order β (N, D), ξ (Q), u (X, Y⁻¹) of the block structure
        (:func:`_block_step_expr`; :meth:`step` runs its lumped realization).
        """
        out = {}
        for name, blk in self.blocks.items():
            if blk.n == 0:
                b, a = np.array([blk.D[0, 0]]), np.array([1.0])
            else:
                tf = ct.tf(blk.statespace(self.Ts))
                num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
                den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
                # Polynomials in z (descending) → in z⁻¹: pad the numerator to the denominator's length.
                num = np.concatenate([np.zeros(den.size - num.size), num])
                b, a = num / den[0], den / den[0]
                if blk.method == "exact":
                    # The tf conversion leaves ~1e-16 where the block's delay puts exact zeros
                    # (b[i] for i below its relative degree): write them as the zeros they are.
                    rd = relative_degree(blk.statespace(self.Ts))
                    b[: b.size if not np.isfinite(rd) else min(int(rd), b.size)] = 0.0
            b.setflags(write=False)
            a.setflags(write=False)
            out[name] = BlockCoefficients(name, b, a, blk.method)
        return out


def _matrices(blocks: dict, nx: int) -> dict:
    """Selection/embedding matrices and block matrices for :func:`_block_step_expr`."""
    M = {}
    offset = 0
    for name in BLOCK_ORDER:
        blk = blocks[name]
        S = np.zeros((blk.n, nx))
        S[np.arange(blk.n), offset + np.arange(blk.n)] = 1.0
        offset += blk.n
        M["S_" + name] = S
        M["E_" + name] = S.T.copy()
        M["A_" + name], M["B_" + name], M["C_" + name], M["D_" + name] = blk.A, blk.B, blk.C, blk.D
    for v in M.values():
        v.setflags(write=False)
    return M
