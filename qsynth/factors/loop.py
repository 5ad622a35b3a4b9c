"""The linear 2-DOF closed loop of Fig. 2–4, built block by block with python-control.

Signals (paper eq. 7–8, with the feedforward K = U⁻¹ so that U K = 1)::

    β = D q − N u          disturbance-observer output
    ξ = r − Q β            = Y u + X q
    u = Y⁻¹ (ξ − X q)      with X = 1, Y = 1/C_PID:  u = C_PID (r − Q β − q)
    q = P̃ (u + d)          d: input disturbance, in units of u

The loop is assembled by :func:`control.interconnect` from the blocks' own realizations, so
its poles are those of the true interconnection (no pole–zero cancellation is assumed); this
gives a check of closed-loop stability that is independent of the small-gain argument.

With discrete factors (``factors.Ts``) every block is discrete and the loop is the sampled
one: a continuous plant P̃ is sampled as the controller sees it, ``z⁻¹ ZOH{P̃}``
(:func:`qsynth.core.sampled.sample_plant`), and stability means every pole inside the unit circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.errors import GainsError
from qsynth.core.lti import STABILITY_TOL, as_ss, is_discrete, ss_inverse
from qsynth.factors.coprime import CoprimeFactors

__all__ = ["LinearLoop", "closed_loop", "require_stable_loop"]


@dataclass(frozen=True)
class LinearLoop:
    """The linear 2-DOF closed loop: its map [r, d] → [q, u, ξ, β] and its poles.

    (The nonlinear robot in the loop is :class:`qsynth.robot.sampled_loop.ClosedLoop`.)
    """

    system: ct.StateSpace
    poles: np.ndarray

    @property
    def discrete(self) -> bool:
        return is_discrete(self.system)

    @property
    def stable(self) -> bool:
        if self.poles.size == 0:
            return True
        if self.discrete:
            return bool(np.max(np.abs(self.poles)) < 1.0 - STABILITY_TOL)
        return bool(np.max(self.poles.real) < -STABILITY_TOL)

    @property
    def worst_pole(self) -> complex:
        """The pole closest to instability (largest real part, or largest modulus in z)."""
        key = np.abs(self.poles) if self.discrete else self.poles.real
        return complex(self.poles[np.argmax(key)])

    @property
    def max_real_pole(self) -> float:
        return float(np.max(self.poles.real)) if self.poles.size else -np.inf

    def channel(self, inp: str, out: str) -> ct.StateSpace:
        """One SISO channel, e.g. ``channel('r', 'beta')``; inputs r, d; outputs q, u, xi, beta."""
        i = ["r", "d"].index(inp)
        o = ["q", "u", "xi", "beta"].index(out)
        s = self.system
        return ct.ss(s.A, s.B[:, [i]], s.C[[o], :], s.D[[o]][:, [i]], s.dt)


def closed_loop(factors: CoprimeFactors, Q=0.0, plant=None) -> LinearLoop:
    """Assemble the 2-DOF loop around ``plant`` (default: the nominal plant).

    Parameters
    ----------
    factors : CoprimeFactors
    Q : LTI or float
        Free parameter (stable, proper).
    plant : LTI, optional
        The true plant P̃ (rational; a delay as a Padé model). With discrete factors: a
        discrete P̃_d with the factors' Ts, taken as the plant the controller sees, or a
        continuous P̃ (or a :class:`~qsynth.models.plant_deviation.PerturbedPlant`, delay included),
        sampled here exactly as ``z⁻¹ ZOH{P̃ e^{−s·delay}}``.
    """
    Ts = getattr(factors, "Ts", None)
    if Ts is not None and plant is not None and hasattr(plant, "delay") and hasattr(plant, "tf"):
        from qsynth.core.sampled import (
            sample_plant,  # a PerturbedPlant: its delay sampled exactly
        )

        plant = sample_plant(plant.tf, Ts, plant.delay, computation_delay=1)
    elif Ts is not None and plant is not None and not is_discrete(plant) and not np.isscalar(plant):
        from qsynth.core.sampled import sample_plant

        plant = sample_plant(plant, Ts, 0.0, computation_delay=1)
    if Ts is not None and plant is None and "plant" in factors.info:
        from qsynth.core.sampled import (
            sample_plant,  # the nominal P_d in state space, not its polynomial form
        )

        plant = sample_plant(factors.info["plant"].tf, Ts, factors.info.get("delay", 0.0), computation_delay=1)
    P = ct.ss(factors.plant if plant is None else plant)
    Qb = factors.free_parameter(Q) if Ts is not None else as_ss(Q)
    blocks = [
        ct.ss(P, inputs="up", outputs="q", name="P"),
        ct.ss(as_ss(factors.N), inputs="u", outputs="nu", name="N"),
        ct.ss(as_ss(factors.D), inputs="q", outputs="dq", name="D"),
        ct.ss(as_ss(factors.X), inputs="q", outputs="xq", name="X"),
        ct.ss(ss_inverse(factors.Y, "Y"), inputs="e", outputs="u", name="Yinv"),
        ct.ss(Qb, inputs="beta", outputs="qb", name="Q"),
        ct.summing_junction(["dq", "-nu"], "beta", name="sum_beta"),
        ct.summing_junction(["r", "-qb"], "xi", name="sum_xi"),
        ct.summing_junction(["xi", "-xq"], "e", name="sum_e"),
        ct.summing_junction(["u", "d"], "up", name="sum_u"),
    ]
    sys = ct.interconnect(blocks, inplist=["r", "d"], outlist=["q", "u", "xi", "beta"], check_unused=False)
    sys = ct.ss(sys.A, sys.B, sys.C, sys.D, sys.dt)
    poles = np.linalg.eigvals(sys.A) if sys.nstates else np.array([])
    return LinearLoop(sys, poles)


def require_stable_loop(loop: LinearLoop, what: str) -> LinearLoop:
    """Raise :class:`GainsError` when the closed loop has a pole with Re ≥ 0."""
    if not loop.stable:
        p = loop.worst_pole
        if loop.discrete:
            raise GainsError(f"{what}: closed-loop pole at z = {p:.6g} (|z| = {abs(p):.6g}) is not inside the unit circle")
        raise GainsError(f"{what}: closed-loop pole at {p:.6g} is not in the open left half-plane")
    return loop
