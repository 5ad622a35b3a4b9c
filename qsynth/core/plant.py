"""The joint plant P(s) = Kt / ((J s + B) s) and PID gains (paper eq. 14–15)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import control as ct

from qsynth.core.errors import GainsError

__all__ = ["JointPlant", "PIDGains"]


def _real(name: str, value) -> float:
    """``value`` as a float, or a GainsError naming it when it is not a real number (a string,
    None, a complex number, a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        if isinstance(value, str):
            shown = f"the string {value[:40]!r}"
        elif value is None or isinstance(value, bool):
            shown = repr(value)
        else:
            shown = f"a {type(value).__name__}"
        raise GainsError(f"{name} must be a real number, got {shown}")
    return float(value)


def _positive(name: str, value) -> float:
    v = _real(name, value)
    if not (math.isfinite(v) and v > 0):
        raise GainsError(f"{name} = {v!r} must be positive and finite")  # v is a float: no np.float64(...)
    return v


def _nonnegative(name: str, value) -> float:
    v = _real(name, value)
    if not (math.isfinite(v) and v >= 0):
        raise GainsError(f"{name} = {v!r} must be non-negative and finite")
    return v


@dataclass(frozen=True)
class JointPlant:
    """One direct-drive joint, torque command in, joint angle out (paper eq. 14).

    ``P(s) = Kt / ((J s + B) s)``

    Parameters
    ----------
    Kt : float
        Torque constant [Nm per unit of the command u]. The paper's presets use Kt = 1,
        i.e. J and B "per unit of Kt".
    J : float
        Inertia [kg m²] (or per unit of Kt).
    B : float
        Viscous damping [Nm s/rad] (the paper's "D"; here ``B`` because D is a coprime factor).
    """

    Kt: float
    J: float
    B: float

    def __post_init__(self):  # stored as plain floats (np.float64, ints and Fractions accepted)
        object.__setattr__(self, "Kt", _positive("torque constant Kt", self.Kt))
        object.__setattr__(self, "J", _positive("inertia J", self.J))
        object.__setattr__(self, "B", _nonnegative("damping B", self.B))

    @property
    def tf(self) -> ct.TransferFunction:
        """P(s) as a transfer function (pole at s = 0: not in RH∞)."""
        return ct.tf([self.Kt], [self.J, self.B, 0.0])

    def scaled(self, inertia: float = 1.0, damping: float = 1.0) -> "JointPlant":
        """The same joint with J and B multiplied by the given factors (a perturbed plant)."""
        return JointPlant(self.Kt, self.J * inertia, self.B * damping)

    def __str__(self) -> str:
        return f"P(s) = {self.Kt:g} / (({self.J:g} s + {self.B:g}) s)"


@dataclass(frozen=True)
class PIDGains:
    """PID gains of ``C_PID = Kp + Ki/s + Kv s/(1 + τ_d s)`` (paper eq. 15).

    ``Kv`` is the derivative (velocity) gain and ``tau_d`` [s] its filter time constant.
    With ``Kv > 0`` a ``tau_d > 0`` is required for U to be unimodular (with ``tau_d = 0`` C_PID
    is improper, and so is U⁻¹).
    """

    Kp: float
    Ki: float = 0.0
    Kv: float = 0.0
    tau_d: float = 1e-3

    def __post_init__(self):
        object.__setattr__(self, "Kp", _positive("proportional gain Kp", self.Kp))
        object.__setattr__(self, "Ki", _nonnegative("integral gain Ki", self.Ki))
        object.__setattr__(self, "Kv", _nonnegative("derivative gain Kv", self.Kv))
        object.__setattr__(self, "tau_d", _nonnegative("derivative filter tau_d", self.tau_d))

    @property
    def tf(self) -> ct.TransferFunction:
        """C_PID(s) = [(Kv + Kp τ_d) s² + (Kp + Ki τ_d) s + Ki] / [s (τ_d s + 1)]."""
        num = [self.Kv + self.Kp * self.tau_d, self.Kp + self.Ki * self.tau_d, self.Ki]
        if self.Ki == 0.0:
            return ct.tf(num[:2], [self.tau_d, 1.0]) if self.tau_d > 0 else ct.tf(num[:2], [1.0])
        return ct.tf(num, [self.tau_d, 1.0, 0.0])

    def with_tau_d(self, tau_d: float) -> "PIDGains":
        return PIDGains(self.Kp, self.Ki, self.Kv, tau_d)

    def __str__(self) -> str:
        return f"Kp = {self.Kp:g}, Ki = {self.Ki:g}, Kv = {self.Kv:g}, tau_d = {self.tau_d:g} s"
