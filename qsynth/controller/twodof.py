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
The blocks define the controller (:func:`~qsynth.controller.blocks.block_step_expr`), but the
step runs their lumped realization from [r, q] to [u, ξ, β]
(:func:`~qsynth.controller.realization.lumped_delta`): the pole at z = 1 its own last state, the
other states in Gramian-balanced coordinates, in delta form ``z⁺ = z + (F z + G w)``, F = A − I.
It is the same input-output map: u, ξ, β are the signals defined above, the state coordinates
differ (``tests/test_controller.py`` compares the step with the block formula over 1e5 samples).

Actuator limit
--------------
With ``u_max`` the command is saturated inside the controller, ``ū = sat(u)``, and N is driven by
ū: ``β = D q − N ū``. On the nominal plant driven by ū, β then stays the disturbance estimate it
is, and the observer's integral action (the pole at z = 1) does not wind up while the actuator
is at its limit. In the lumped realization this is one column ``K`` of the state update per unit
of ``ū − u`` (:func:`~qsynth.controller.realization.command_column`); while ``|u| ≤ u_max`` the
term is an exact zero and the step is the linear one bit for bit.

The per-sample update is written once (:func:`_step_expr`) with matrix products and sums only,
so the same code runs on numpy arrays (:meth:`TwoDOFController.step`), on CasADi symbols
(:meth:`TwoDOFController.casadi_function`) and, with symbolic coefficients, in the C export.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType

import casadi as ca
import control as ct
import numpy as np

from qsynth.controller.blocks import (
    BLOCK_ORDER,
    BlockCoefficients,
    DiscreteBlock,
    block_coefficients,
    discretize_block,
    exact_block,
)
from qsynth.controller.realization import lumped_delta
from qsynth.core.errors import DesignError, ImproperError
from qsynth.core.lti import (
    DEFAULT_TS,
    as_ss,
    is_discrete,
    require_proper,
    require_stable,
    sampling_period,
    ss_inverse,
    timebase,
)
from qsynth.factors.coprime import CoprimeFactors

__all__ = ["TwoDOFController", "DiscreteBlock", "BlockCoefficients", "BLOCK_ORDER", "DEFAULT_TS"]

_METHODS = ("tustin", "bilinear", "zoh", "foh", "backward_diff", "forward_diff")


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


def _clip(u, u_max):
    """``u`` limited to [−u_max, u_max]: numpy arrays by numpy, CasADi matrices by ``fmin``/``fmax``."""
    if isinstance(u, np.ndarray) and isinstance(u_max, np.ndarray):
        return np.minimum(np.maximum(u, -u_max), u_max)
    return ca.fmin(ca.fmax(u, -u_max), u_max)


def _step_expr(z, r, q, M):
    """One sample of the controller, matrix products, sums and a clip only (numpy or CasADi).

    ``z`` is a column of size nx (the lumped state, in :func:`~qsynth.controller.realization.lumped_delta`'s
    coordinates), ``r`` and ``q`` are 1×1, ``M`` maps ``F, G, H, J`` (and, for a saturated controller,
    ``K`` and ``u_max``; :func:`~qsynth.controller.realization.lumped_delta`) to matrices of the same kind
    (numpy arrays, ``casadi.DM`` or symbols)::

        [u_k; ξ_k; β_k] = H z + J [r_k; q_k]        (the same u, ξ = r − Q β, β = D q − N u)
        dz              = F z + G [r_k; q_k]        (F = A − I: delta form)

    With ``u_max`` in M the command is saturated and N is driven by the command applied::

        ū_k = min(max(u_k, −u_max), u_max),    dz ← dz + K (ū_k − u_k)

    so that β = D q − N ū (the observer sees the applied command) and u_k is returned as ū_k.
    Without ``u_max`` no clip and no ``K`` term are evaluated.

    Returns ``(dz, u, ξ, β)``; the caller advances the state as ``z⁺ = z + dz`` (one addition per
    state, which the C export keeps in the state's type).
    """
    F, G, H, J = M["F"], M["G"], M["H"], M["J"]
    dz = F @ z + G[:, 0:1] @ r + G[:, 1:2] @ q
    y = H @ z + J[:, 0:1] @ r + J[:, 1:2] @ q
    u = y[0:1, :]
    if "u_max" in M:
        applied = _clip(u, M["u_max"])
        dz = dz + M["K"] @ (applied - u)
        u = applied
    return dz, u, y[1:2, :], y[2:3, :]


def _command_limit(u_max) -> float | None:
    """``u_max`` as a float when it is None or a positive finite number, else DesignError."""
    if u_max is None:
        return None
    try:
        value = float(u_max)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"actuator limit u_max = {u_max!r} must be a positive finite number") from exc
    if isinstance(u_max, bool) or not (np.isfinite(value) and value > 0):
        raise DesignError(f"actuator limit u_max = {u_max!r} must be a positive finite number")
    return value


def _feedforward_inverse(factors: CoprimeFactors, name: str) -> ct.StateSpace:
    """Y⁻¹ of ``factors`` (the controller ``name``), or ImproperError when it has no realization."""
    try:
        return ss_inverse(factors.Y, "Y")
    except ImproperError as exc:
        raise ImproperError(f"Y⁻¹ = {name} is improper, so the feedforward path cannot be realized: {exc}") from exc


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
    u_max : float or None
        Actuator limit in units of u: the command is saturated to ±u_max inside the controller and
        N is driven by the saturated command (β = D q − N ū, :func:`_step_expr`), so the observer's
        integral action does not wind up. None: no saturation (the linear controller).
    """

    blocks: dict
    Ts: float
    nx: int
    factors: CoprimeFactors = field(repr=False, compare=False)
    Q: ct.StateSpace = field(repr=False, compare=False)
    method: str = "tustin"
    prewarp_frequency: float | None = None
    u_max: float | None = None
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
        u_max: float | None = None,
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
        u_max : float, optional
            Actuator limit (> 0, finite) in units of u: the command is saturated inside the
            controller and the observer sees the saturated command. None: no saturation.

        Raises
        ------
        DesignError
            ``Ts`` not positive and finite, unknown ``method``, Q not continuous-time (for
            continuous factors), Q / Ts / ``method`` not matching discrete factors (the
            message names both values), or ``u_max`` not a positive finite number.
        ImproperError
            Q is improper (the message names its relative degree).
        UnstableError
            Q has a pole in the closed right half-plane (the message names it).
        """
        u_max = _command_limit(u_max)
        if getattr(factors, "Ts", None) is not None:
            return cls._from_discrete(factors, Q, Ts, method, prewarp_frequency)._limited(u_max)
        Ts = sampling_period(DEFAULT_TS if Ts is None else Ts, DesignError)
        if method not in _METHODS:
            raise DesignError(f"discretization method {method!r} is not one of {', '.join(_METHODS)}")
        if prewarp_frequency is not None and not (0 < prewarp_frequency < np.pi / Ts):
            raise DesignError(
                f"prewarp frequency {prewarp_frequency!r} rad/s must lie in (0, π/Ts = {np.pi / Ts:.6g})"
            )
        Qc = _as_q(Q)
        Yinv = _feedforward_inverse(factors, "C_PID")
        blocks = {
            "N": discretize_block("N", factors.N, Ts, "zoh", None),
            "D": discretize_block("D", factors.D, Ts, method, prewarp_frequency),
            "Q": discretize_block("Q", Qc, Ts, method, prewarp_frequency),
            "X": discretize_block("X", factors.X, Ts, method, prewarp_frequency),
            "Yinv": discretize_block("Yinv", Yinv, Ts, method, prewarp_frequency),
        }
        return cls._realized(blocks, Ts, factors, Qc, method, prewarp_frequency)._limited(u_max)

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
        Yinv = _feedforward_inverse(factors, "C_d")
        blocks = {"N": exact_block("N", factors.N), "D": exact_block("D", factors.D), "Q": exact_block("Q", Qd),
                  "X": exact_block("X", factors.X), "Yinv": exact_block("Yinv", Yinv)}
        return cls._realized(blocks, Tf, factors, Qd, "exact", None)

    @classmethod
    def _realized(cls, blocks, Ts, factors, Q, method, prewarp_frequency) -> "TwoDOFController":
        """The controller of ``blocks`` with its step's lumped realization (numpy and CasADi)."""
        if abs(blocks["N"].D[0, 0]) > 0:  # cannot happen for a strictly proper N; guard the loop
            raise ImproperError(f"N must be strictly proper so that β_k needs no u_k; its D = {blocks['N'].D[0, 0]:g}")
        nx = sum(b.n for b in blocks.values())
        num = lumped_delta(blocks, nx)
        dm = {k: ca.DM(v) for k, v in num.items()}
        return cls(MappingProxyType(blocks), Ts, nx, factors, Q, method, prewarp_frequency, None, num, dm)

    def _limited(self, u_max: float | None) -> "TwoDOFController":
        """This controller with the actuator limit ``u_max`` (checked), the same realization."""
        if u_max is None:
            return self
        num = {k: v for k, v in self._num.items() if k != "u_max"}
        limit = np.array([[u_max]])
        limit.setflags(write=False)
        num["u_max"] = limit
        dm = {k: ca.DM(v) for k, v in num.items()}
        return replace(self, u_max=u_max, _num=num, _dm=dm)

    def with_limit(self, u_max: float | None) -> "TwoDOFController":
        """The same controller (blocks, realization, state coordinates) with the actuator limit
        ``u_max`` (> 0, finite, in units of u), or without one for None.

        Raises
        ------
        DesignError
            ``u_max`` is not None and not a positive finite number.
        """
        base = self if self.u_max is None else replace(
            self, u_max=None, _num={k: v for k, v in self._num.items() if k != "u_max"},
            _dm={k: v for k, v in self._dm.items() if k != "u_max"})
        return base._limited(_command_limit(u_max))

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
        coordinates with the pole at z = 1 last (:func:`~qsynth.controller.realization.lumped_delta`),
        ``A = I + F``. It is the linear controller: the actuator limit ``u_max`` is left out.
        """
        lin = {k: v for k, v in self._num.items() if k != "u_max"}
        n = self.nx
        A = np.zeros((n, n))
        C = np.zeros((3, n))
        B = np.zeros((n, 2))
        D = np.zeros((3, 2))
        z1 = np.zeros((1, 1))
        for i in range(n):
            e = np.zeros((n, 1))
            e[i] = 1.0
            dz, u, xi, beta = _step_expr(e, z1, z1, lin)
            A[:, i] = np.ravel(e + dz)
            C[:, i] = [u[0, 0], xi[0, 0], beta[0, 0]]
        for j in range(2):
            w = [z1, z1]
            w[j] = np.ones((1, 1))
            dz, u, xi, beta = _step_expr(np.zeros((n, 1)), w[0], w[1], lin)
            B[:, j] = np.ravel(dz) if n else B[:, j]
            D[:, j] = [u[0, 0], xi[0, 0], beta[0, 0]]
        return ct.ss(A, B, C, D, self.Ts, inputs=["r", "q"], outputs=["u", "xi", "beta"])

    def coefficients(self) -> dict:
        """Difference-equation coefficients (in z⁻¹) of each block, for a DSP implementation.

        Returns ``{name: BlockCoefficients}`` for N, D, Q, X, Y⁻¹, each with ``a[0] = 1``::

            y_k = Σ_i b[i] v_{k−i} − Σ_{i≥1} a[i] y_{k−i}

        evaluated per sample in the order β (N, D), ξ (Q), u (X, Y⁻¹) of the block structure
        (:func:`~qsynth.controller.blocks.block_step_expr`; :meth:`step` runs its lumped realization).
        """
        return {name: block_coefficients(blk, self.Ts) for name, blk in self.blocks.items()}
